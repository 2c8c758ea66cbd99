"""The wind watch: says when a vehicle's measured wind departs from the wind the plan is for.

A subscriber (events.py): it reads each vehicle's WIND (ArduPilot) or WIND_COV (PX4) from the
``MessageHeard`` events, compares it with the plan's wind (the scenario's ``[wind]``, still
air without one) as vectors, and publishes a ``Notice`` when the difference first exceeds
the tolerance (``--wind-tolerance``), another when it is back within, and, as the monitor
ends, the largest difference it saw.

When a vehicle's wind departs, it predicts that vehicle's landing in the wind it measured
(and again whenever, still departed, the measured wind drifts by more than the tolerance
from the wind it last predicted in):
the rest of its mission as on board, from where it is (``mission.mission_legs`` from its
position and current item), at the firmware's expected times in that wind
(``planning/flight_time.expected_time_s``), against the plan's landing and the scenario's
endurance (``[limits] max_flight_time_s``). A copter that would break its endurance is handed
to ``on_breach`` (the re-planner, with ``--replan``), which re-plans for the measured wind.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass

from ftpgcs.autopilots import autopilot
from ftpgcs.errors import FtpgcsError, InputError
from ftpgcs.mission import MavCmd, Mission, mission_legs
from ftpgcs.planning.flight_time import expected_time_s
from ftpgcs.planning.wind import Wind
from ftpgcs.telemetry.events import (
    Event,
    FleetEnding,
    FleetSnapshot,
    MessageHeard,
    Notice,
    Tick,
)
from ftpgcs.telemetry.planned import PlannedFleet, PlannedVehicle
from ftpgcs.telemetry.state import MeasuredWind, VehicleSnapshot, measured_wind

DEFAULT_WIND_TOLERANCE_M_S = 3.0
BACK_WITHIN = 0.9
"""A departed wind is back within once its difference is below this share of the tolerance:
an estimate that wanders about the threshold is said to depart once, not at every message."""


def check_wind_tolerance(tolerance_m_s: float) -> float:
    """The tolerance, if it is one (finite and > 0); else InputError (exit 2)."""
    if not (math.isfinite(tolerance_m_s) and tolerance_m_s > 0):
        raise InputError(f"--wind-tolerance {tolerance_m_s:g}: must be > 0 m/s")
    return tolerance_m_s


def planned_text(wind: Wind) -> str:
    """'5 m/s from 250 deg', or 'still air'."""
    return "still air" if wind.calm else f"{wind.speed_m_s:g} m/s from {wind.from_deg:g} deg"


def departure_m_s(measured: MeasuredWind, planned: Wind) -> float:
    """The length of the vector difference between the measured and the planned wind."""
    (me, mn), (pe, pn) = measured.towards_m_s, planned.towards_m_s
    return math.hypot(me - pe, mn - pn)


@dataclass(frozen=True)
class Departure:
    """The largest departure seen: which vehicle, what it measured, by how much."""

    vehicle: int
    wind: MeasuredWind
    departure_m_s: float


def as_wind(measured: MeasuredWind) -> Wind:
    """A measured wind as the wind a plan is made for (no gusts: an estimate is a mean)."""
    from_deg = measured.from_deg % 360.0
    return Wind(measured.speed_m_s, 0.0 if from_deg >= 360.0 else from_deg)


@dataclass(frozen=True)
class Prediction:
    """A vehicle's landing predicted in a measured wind, as seconds from its take-off."""

    vehicle: int
    wind: MeasuredWind
    landing_s: float | None
    """None: the rest of its mission cannot be flown in that wind (``refusal`` says why)."""
    planned_s: float | None
    """The plan's landing, as the firmware flies it (None: the plan does not give it)."""
    endurance_s: float | None
    refusal: str | None = None

    @property
    def breaks_endurance(self) -> bool:
        """It would land after its endurance, or cannot finish its mission at all."""
        if self.landing_s is None:
            return True
        return self.endurance_s is not None and self.landing_s > self.endurance_s

    def text(self) -> str:
        """'vehicle 1: in the measured wind 9.8 m/s from 245 deg it would land at T+812 s,
        95 s after the plan's; endurance 900 s, kept'."""
        head = f"vehicle {self.vehicle}: in the measured wind {self.wind.text()}"
        if self.landing_s is None:
            return f"{head} it could not finish its mission: {self.refusal}"
        text = f"{head} it would land at T+{self.landing_s:.0f} s"
        if self.planned_s is not None:
            late = self.landing_s - self.planned_s
            side = "after" if late >= 0 else "before"
            text += f", {abs(late):.0f} s {side} the plan's"
        if self.endurance_s is not None:
            over = self.landing_s - self.endurance_s
            verdict = f"broken by {over:.0f} s" if over > 0 else "kept"
            text += f"; endurance {self.endurance_s:.0f} s, {verdict}"
        return text


def predict_landing(
    fleet: PlannedFleet, planned: PlannedVehicle, snap: VehicleSnapshot, wind: MeasuredWind
) -> Prediction | None:
    """When ``snap``'s vehicle would land flying the rest of ``planned`` in ``wind``, from
    where it is (None: it is not flying its mission: on the ground, or never heard where)."""
    if snap.position is None or snap.landed_and_disarmed or not snap.flew:
        return None
    scenario = fleet.scenario
    endurance_s = scenario.limits.max_flight_time_s
    seq = snap.seq if snap.seq is not None else 0
    items = planned.flight_items
    # The speeds set before the current item still hold: keep those items.
    ahead = tuple(i for i in items if i.seq >= seq or i.command == MavCmd.DO_CHANGE_SPEED)
    if not any(i.seq >= seq for i in items):
        return None
    base = scenario.base
    mission = Mission(
        planned.vehicle, fleet.firmware, base.lat_deg, base.lon_deg, base.alt_amsl_m, ahead
    )
    here = snap.position
    try:
        flight = mission_legs(
            mission, scenario.frame, fleet.problem, (here.east_m, here.north_m, here.up_m)
        )
        params = autopilot(fleet.firmware).params(dict(scenario.autopilot))
        left_s = expected_time_s(
            flight.legs,
            params,
            flight.horizontal_speed_m_s,
            flight.vertical_speed_m_s,
            as_wind(wind),
            [s.id for s in fleet.problem.sensors],
        )
    except FtpgcsError as refused:
        return Prediction(snap.vehicle, wind, None, snap.expected_s, endurance_s, str(refused))
    return Prediction(snap.vehicle, wind, snap.flown_s + left_s, snap.expected_s, endurance_s)


class WindWatch:
    """Watches every vehicle's wind estimate against ``planned``; says what departs through
    ``publish`` (the monitor's publisher). Messages come on the links' reader threads, so
    what is to be said waits (behind a lock) for the next ``Tick`` on the monitor's own thread,
    where the view draws: a notice printed from a reader thread could tear its redraw."""

    def __init__(
        self,
        planned: Wind,
        publish: Callable[[Event], None],
        tolerance_m_s: float = DEFAULT_WIND_TOLERANCE_M_S,
        *,
        fleet: PlannedFleet | None = None,
    ) -> None:
        self.planned = planned
        self.tolerance_m_s = check_wind_tolerance(tolerance_m_s)
        self._publish = publish
        self._lock = threading.Lock()
        self._departed: dict[int, bool] = {}
        self._pending: list[str] = []
        self._to_predict: dict[int, MeasuredWind] = {}
        self._predicted_for: dict[int, MeasuredWind] = {}
        """The wind each departed vehicle's landing was last predicted in."""
        self.largest: Departure | None = None
        """The largest departure beyond the tolerance, None while there was none."""
        self.fleet = fleet
        """The plan flown: with it, a departure comes with the landing predicted in it."""
        self.planned_of: Callable[[int], PlannedVehicle] | None = None
        """The mission a vehicle has on board now (after a re-plan, its new one); None: the
        plan's."""
        self.on_breach: Callable[[Prediction], None] | None = None
        """Told of each prediction that breaks the endurance (the re-planner, with
        --replan); called on the monitor's thread."""
        self.predictions: list[Prediction] = []

    def on_event(self, event: Event) -> None:
        if isinstance(event, MessageHeard) and event.vehicle is not None:
            wind = measured_wind(event.message)
            if wind is not None:
                self._take(event.vehicle, wind)
        elif isinstance(event, FleetSnapshot):
            self._predict(event)
        elif isinstance(event, Tick | FleetEnding):
            with self._lock:
                texts, self._pending = self._pending, []
                largest = self.largest
            if isinstance(event, FleetEnding) and largest is not None:
                texts.append(self._ending_text(largest))
            for text in texts:
                self._publish(Notice(text))

    def _take(self, vehicle: int, wind: MeasuredWind) -> None:
        off_m_s = departure_m_s(wind, self.planned)
        with self._lock:
            departed = self._departed.get(vehicle, False)
            if off_m_s > self.tolerance_m_s:
                if self.largest is None or off_m_s > self.largest.departure_m_s:
                    self.largest = Departure(vehicle, wind, off_m_s)
                self._departed[vehicle] = True
                say = not departed
                last = self._predicted_for.get(vehicle)
                if not say and last is not None:
                    # Departed still, but no longer the wind its landing was predicted in:
                    # predicted again (and so, with --replan, checked against the endurance).
                    drift_m_s = departure_m_s(wind, as_wind(last))
                    if drift_m_s > self.tolerance_m_s:
                        self._predicted_for[vehicle] = wind
                        self._to_predict[vehicle] = wind
                        self._pending.append(
                            f"vehicle {vehicle}: measured wind {wind.text()} has drifted by "
                            f"{drift_m_s:.1f} m/s from the {last.text()} its landing was "
                            "predicted in"
                        )
            else:
                back = departed and off_m_s <= BACK_WITHIN * self.tolerance_m_s
                if back:
                    self._departed[vehicle] = False
                    self._predicted_for.pop(vehicle, None)
                say = back
        if not say:
            return
        planned = planned_text(self.planned)
        if off_m_s > self.tolerance_m_s:
            text = (
                f"vehicle {vehicle}: measured wind {wind.text()} departs from the planned "
                f"{planned} by {off_m_s:.1f} m/s"
            )
        else:
            text = (
                f"vehicle {vehicle}: measured wind {wind.text()} is back within "
                f"{self.tolerance_m_s:g} m/s of the planned {planned} ({off_m_s:.1f} m/s off)"
            )
        with self._lock:
            self._pending.append(text)
            if off_m_s > self.tolerance_m_s:
                self._to_predict[vehicle] = wind
                self._predicted_for[vehicle] = wind

    def _predict(self, snapshot: FleetSnapshot) -> None:
        """The landings of the vehicles whose wind departed since the last snapshot."""
        with self._lock:
            due, self._to_predict = self._to_predict, {}
        fleet = self.fleet
        if fleet is None or not due:
            return
        for snap in snapshot.vehicles:
            wind = due.get(snap.vehicle)
            if wind is None:
                continue
            planned = (
                self.planned_of(snap.vehicle)
                if self.planned_of is not None
                else fleet.vehicles[snap.vehicle - 1]
            )
            prediction = predict_landing(fleet, planned, snap, wind)
            if prediction is None:
                continue
            self.predictions.append(prediction)
            self._publish(Notice(prediction.text()))
            if prediction.breaks_endurance and self.on_breach is not None:
                self.on_breach(prediction)

    def _ending_text(self, largest: Departure) -> str:
        return (
            f"wind: the largest departure from the planned {planned_text(self.planned)} was "
            f"{largest.departure_m_s:.1f} m/s (vehicle {largest.vehicle} measured "
            f"{largest.wind.text()}; tolerance {self.tolerance_m_s:g} m/s)"
        )


__all__ = [
    "DEFAULT_WIND_TOLERANCE_M_S",
    "Departure",
    "Prediction",
    "WindWatch",
    "as_wind",
    "check_wind_tolerance",
    "departure_m_s",
    "planned_text",
    "predict_landing",
]
