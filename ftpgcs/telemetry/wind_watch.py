"""The wind watch: says when a vehicle's measured wind departs from the wind the plan is for.

A subscriber (events.py): it reads each vehicle's WIND (ArduPilot) or WIND_COV (PX4) from the
``MessageHeard`` events, compares it with the plan's wind (the scenario's ``[wind]``, still
air without one) as vectors, and publishes a ``Notice`` when the difference first exceeds
the tolerance (``--wind-tolerance``), another when it is back within, and, as the monitor
ends, the largest difference it saw. Predicting the landings in the measured wind, and
re-planning for it, are not its job (yet).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from dataclasses import dataclass

from ftpgcs.errors import InputError
from ftpgcs.planning.wind import Wind
from ftpgcs.telemetry.events import Event, FleetEnding, MessageHeard, Notice, Tick
from ftpgcs.telemetry.state import MeasuredWind, measured_wind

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
    ) -> None:
        self.planned = planned
        self.tolerance_m_s = check_wind_tolerance(tolerance_m_s)
        self._publish = publish
        self._lock = threading.Lock()
        self._departed: dict[int, bool] = {}
        self._pending: list[str] = []
        self.largest: Departure | None = None
        """The largest departure beyond the tolerance, None while there was none."""

    def on_event(self, event: Event) -> None:
        if isinstance(event, MessageHeard) and event.vehicle is not None:
            wind = measured_wind(event.message)
            if wind is not None:
                self._take(event.vehicle, wind)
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
            else:
                back = departed and off_m_s <= BACK_WITHIN * self.tolerance_m_s
                if back:
                    self._departed[vehicle] = False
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

    def _ending_text(self, largest: Departure) -> str:
        return (
            f"wind: the largest departure from the planned {planned_text(self.planned)} was "
            f"{largest.departure_m_s:.1f} m/s (vehicle {largest.vehicle} measured "
            f"{largest.wind.text()}; tolerance {self.tolerance_m_s:g} m/s)"
        )


__all__ = [
    "DEFAULT_WIND_TOLERANCE_M_S",
    "Departure",
    "WindWatch",
    "check_wind_tolerance",
    "departure_m_s",
    "planned_text",
]
