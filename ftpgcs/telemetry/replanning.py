"""Re-planning in flight: when a copter drops out, the others finish its work (``--replan``).

Each tick of the monitor, ``InFlightReplanner.tick`` looks at every vehicle's state and
decides that one is out of the mission when it

- has been silent for ``lost_after_s`` after it took off (its link is gone, or it is),
- has landed and disarmed more than ``LANDED_AWAY_M`` from the base (a crash, a forced
  landing), or
- flies in a return or land mode of its own before reaching its mission's landing (a battery
  failsafe, a pilot who took over).

Its data is on board, so it counts only once it is at the base (state.data_kept): the
sensors still to collect are those whose data is not on a copter still in the mission or
landed at the base, by the same estimate the live view shows (``DataTally``). They are
re-planned (planning/replan.py) onto the copters still flying, from where each is now: each
keeps the rest of its own route unless moving part of it is better, within the scenario's
limits (limits.replan_within_limits: fence, distance, altitude, and what is left of
``max_flight_time_s`` as the firmware flies it). The new missions (mission.replan_missions:
no take-off, straight to the cruise altitude where the copter is) are uploaded to the flying
copters, verified by download, and each is set to its first item (MISSION_SET_CURRENT, until
MISSION_CURRENT shows it) once, as soon as its first upload attempt has gone out: ArduPilot
and PX4 take an upload in AUTO and fly on from the item index they had, so the attempts
after it (a retry) leave the copter flying its new mission. A copter whose upload fails holds an
unknown mission: it is told to return to the base, declared out, and the rest re-planned.

A vehicle heard again after it was declared out for silence is told to return to the base
(it is not given its old mission back: others have its sensors now); one out for a landing
or return of its own is left to it. Everything is said on screen and kept in ``replans``
(ReplanEvent), which the summary, ``summary.json`` and the flight report carry.

In a wind the plan did not expect: the wind watch (wind_watch.py) predicts each copter's
landing in the wind it measures and hands over (``wind_breach``) one that would break
``max_flight_time_s``. At its next tick every sensor still to collect is re-planned onto the
copters flying, for that measured wind (the scenario's problem ``with_wind``: the planner's
times, the limits' endurance check and the new missions' expected times all fly it), each
copter from where it is; what fits in no copter's endurance in that wind is named as
uncollected. Once per wind: a later breach re-plans again only for a wind that departs from
the one re-planned for by more than the watch's tolerance.

It is a subscriber of the monitor (``attach``): it acts on each ``Tick``, publishes what it
says (``Notice``) and each ``ReplanEvent``, and asks of the fleet only ``FleetHandle``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

from ftpgcs.autopilots import autopilot
from ftpgcs.errors import FtpgcsError
from ftpgcs.items import MavCmd
from ftpgcs.limits import replan_within_limits
from ftpgcs.link.commands import send_command, set_current_item
from ftpgcs.link.fleet import FleetLinks, VehicleTarget, upload_fleet
from ftpgcs.link.transport import mavlink
from ftpgcs.mission import Mission
from ftpgcs.planning.evaluate import collected_mask
from ftpgcs.planning.plan import Leg, sensor_order
from ftpgcs.planning.replan import Flying
from ftpgcs.planning.wind import Wind
from ftpgcs.telemetry.events import Event, Notice, Publisher, ReplanEvent, Tick, Xy
from ftpgcs.telemetry.planned import PlannedFleet, PlannedVehicle, data_kept, fleet_collected
from ftpgcs.telemetry.state import LOST_AFTER_S, Position, VehicleSnapshot
from ftpgcs.telemetry.wind_watch import (
    DEFAULT_WIND_TOLERANCE_M_S,
    Prediction,
    as_wind,
    departure_m_s,
)


class FleetHandle(Protocol):
    """What the re-planner needs of the watcher: its clock, the fleet's snapshots, and two
    things it may tell it (who is out, a vehicle's new mission)."""

    def now(self) -> float: ...

    def snapshots(self) -> list[VehicleSnapshot]: ...

    def set_out(self, out: dict[int, str]) -> None: ...

    def replace_mission(self, vehicle: int, planned: PlannedVehicle) -> None: ...


def _track(legs: Sequence[Leg]) -> tuple[Xy, ...]:
    """The horizontal track of ``legs``: where each starts, and where the last ends."""
    points: list[Xy] = []
    for leg in legs:
        for p in (leg.start, leg.end):
            xy = (round(float(p[0]), 2), round(float(p[1]), 2))
            if not points or points[-1] != xy:
                points.append(xy)
    return tuple(points)


@dataclass
class InFlightReplanner:
    plan: PlannedFleet
    links: FleetLinks
    targets: Sequence[VehicleTarget]
    lost_after_s: float = LOST_AFTER_S
    clock_scale: float = 1.0
    """The vehicles' seconds per ground station second (a sped-up simulation), for saying
    how long a copter was silent in its own time."""
    say: Callable[[str], None] = print
    out: dict[int, str] = field(default_factory=dict)
    """Vehicles out of the mission, and why."""
    told_home: set[int] = field(default_factory=set)
    replans: list[ReplanEvent] = field(default_factory=list)
    fleet: FleetHandle | None = None
    """The watcher it re-plans for, once ``attach``ed."""
    wind_tolerance_m_s: float = DEFAULT_WIND_TOLERANCE_M_S
    """A wind re-planned for is re-planned again only once the wind departs from it by
    more than this (the wind watch's ``--wind-tolerance``)."""
    publish: Callable[[Event], None] | None = None

    def __post_init__(self) -> None:
        self._routes = {
            k: sensor_order(vehicle.legs) for k, vehicle in enumerate(self.plan.plan.vehicles, 1)
        }
        # Vehicles declared out for their silence, and when they were last heard then.
        self._last_heard_when_out: dict[int, float] = {}
        self._wind_breach: Prediction | None = None
        self._replanned_wind: Wind | None = None

    def wind_breach(self, prediction: Prediction) -> None:
        """The wind watch: in the wind it measures, this copter would break its endurance.
        Re-planned at the next tick (the watch calls on the monitor's thread, mid-round)."""
        if prediction.vehicle not in self.out and self._wind_breach is None:
            self._wind_breach = prediction

    def attach(self, fleet: FleetHandle, publisher: Publisher) -> None:
        """Re-plan for ``fleet`` at each of its ``Tick``s; say things through ``publisher``."""
        self.fleet = fleet
        self.publish = publisher.publish
        self.say = lambda text: publisher.publish(Notice(text))
        publisher.subscribe(self)

    def on_event(self, event: Event) -> None:
        if isinstance(event, Tick) and self.fleet is not None:
            self.tick(self.fleet)

    # -- deciding -------------------------------------------------------------------------

    def reason_out(self, snap: VehicleSnapshot) -> str | None:
        """Why ``snap``'s vehicle is out of the mission, or None while it is in it."""
        if not snap.counts or not snap.flew:
            return None
        if snap.landed_and_disarmed:
            here = snap.position
            if here is not None and not snap.landed_at_base:
                distance = math.hypot(here.east_m, here.north_m)
                return f"landed {distance:,.0f} m from the base"
            return None
        if snap.silent_s is not None and snap.silent_s > self.lost_after_s:
            return f"silent for {snap.silent_s * self.clock_scale:.0f} s"
        pilot = autopilot(self.plan.firmware)
        own = pilot.return_modes | pilot.land_modes
        landing_item = snap.items_total
        if snap.mode in own and (snap.item is None or snap.item < landing_item):
            return f"switched to {snap.mode} on its own at item {snap.item or 0}/{snap.items_total}"
        return None

    def tick(self, monitor: FleetHandle) -> None:
        """Look for vehicles newly out (re-plan for them) and lost ones back (send them home)."""
        snaps = {s.vehicle: s for s in monitor.snapshots()}
        for vehicle in sorted(self._last_heard_when_out):
            snap = snaps[vehicle]
            # Heard since it was declared out silent, and still in the air: back from the
            # silence. (One out for a landing or a return of its own is left to it: a battery
            # failsafe knows better than the ground station.)
            back = (snap.last_heard_s or 0.0) > self._last_heard_when_out[vehicle]
            if back and not snap.landed_and_disarmed and vehicle not in self.told_home:
                self._send_home(
                    vehicle,
                    f"vehicle {vehicle} is heard again after it was declared out: told to "
                    "return to the base (its sensors are with the others now)",
                )
        new = {}
        for vehicle, snap in snaps.items():
            if vehicle in self.out:
                continue
            why = self.reason_out(snap)
            if why is not None:
                new[vehicle] = why
        # A round whose uploads fail leaves those copters out too, and re-plans again.
        while new:
            self._declare_out(monitor, snaps, new)
            try:
                failed = self._replan(monitor, snaps, new)
            except FtpgcsError as error:
                # The monitor must go on following the fleet whatever a re-plan meets.
                for line in (
                    f"re-plan for vehicle {', '.join(map(str, new))} failed: {error}",
                    "  the others fly on with the missions they have",
                ):
                    self.say(line)
                return
            new = {}
            for vehicle in failed:
                # What is on board after a failed upload is unknown: home is known.
                self._send_home(
                    vehicle,
                    f"vehicle {vehicle} could not take its new mission: told to return to the "
                    "base, its sensors are re-planned",
                )
                new[vehicle] = "its new mission could not be put on board"
            snaps = {s.vehicle: s for s in monitor.snapshots()}
        breach, self._wind_breach = self._wind_breach, None
        if breach is not None and breach.vehicle not in self.out:
            self._replan_for_wind(monitor, snaps, breach)

    def _replan_for_wind(
        self, monitor: FleetHandle, snaps: dict[int, VehicleSnapshot], breach: Prediction
    ) -> None:
        wind = as_wind(breach.wind)
        done = self._replanned_wind
        if done is not None and departure_m_s(breach.wind, done) <= self.wind_tolerance_m_s:
            return  # re-planned for this wind already
        self._replanned_wind = wind
        if breach.landing_s is None:
            why = f"could not finish its mission ({breach.refusal})"
        else:
            why = (
                f"would land at T+{breach.landing_s:.0f} s, after its endurance of "
                f"{breach.endurance_s:.0f} s"
            )
        cause = f"for the measured wind {breach.wind.text()}: vehicle {breach.vehicle} {why}"
        try:
            failed = self._replan(monitor, snaps, {}, wind=wind, cause=cause)
        except FtpgcsError as error:
            self.say(f"re-plan for the measured wind failed: {error}")
            self.say("  the copters fly on with the missions they have")
            return
        for vehicle in failed:
            self._send_home(
                vehicle,
                f"vehicle {vehicle} could not take its new mission: told to return to the base",
            )

    def _declare_out(
        self, monitor: FleetHandle, snaps: dict[int, VehicleSnapshot], new: dict[int, str]
    ) -> None:
        for vehicle in new:
            snap = snaps[vehicle]
            if snap.silent_s is not None and snap.silent_s > self.lost_after_s:
                self._last_heard_when_out[vehicle] = snap.last_heard_s or 0.0
        self.out.update(new)
        monitor.set_out(self.out)

    def _send_home(self, vehicle: int, said: str) -> None:
        target = next(t for t in self.targets if t.vehicle == vehicle)
        self.told_home.add(vehicle)
        try:
            send_command(self.links.link(target), mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)
            self.say(said)
        except FtpgcsError as error:
            self.say(f"vehicle {vehicle} would not return to the base: {error}")

    # -- re-planning ----------------------------------------------------------------------

    def _replan(
        self,
        monitor: FleetHandle,
        snaps: dict[int, VehicleSnapshot],
        new: dict[int, str],
        *,
        wind: Wind | None = None,
        cause: str | None = None,
    ) -> dict[int, str]:
        """Re-plan for the vehicles ``new``ly out; the copters whose upload failed, and why.

        ``wind``: re-plan for this measured wind instead (``cause`` says why): every sensor
        still to collect is shared afresh among the copters flying, none kept to its route."""
        started = time.monotonic()
        scenario, firmware = self.plan.scenario, self.plan.firmware
        if wind is not None:
            scenario = replace(scenario, problem=scenario.problem.with_wind(wind))
        problem = scenario.problem
        ids = [s.id for s in problem.sensors]
        # Data on a copter out of the mission counts only once it is at the base.
        kept = fleet_collected(
            (s.collected for v, s in snaps.items() if data_kept(v in self.out, s.landed_at_base)),
            problem.n,
        )
        done = collected_mask(kept, problem.data)
        flying = [
            Flying(
                snap.vehicle,
                (snap.position.east_m, snap.position.north_m, snap.position.up_m),
                tuple(i for i in self._routes.get(snap.vehicle, []) if not done[i]),
            )
            for vehicle, snap in sorted(snaps.items())
            if vehicle not in self.out
            and snap.flew
            and not snap.landed_and_disarmed
            and snap.position is not None
        ]
        if wind is not None:
            # In a wind the routes were not made for, the copter that breaks its endurance
            # must be able to give sensors up: nothing is kept to its route.
            flying = [replace(f, ahead=()) for f in flying]
        ahead = {i for f in flying for i in f.ahead}
        orphans = [i for i in range(problem.n) if not done[i] and i not in ahead]
        lost = tuple(new)
        lost_at = tuple(_xy(snaps[v].position) for v in lost)

        def record(**outcome: Any) -> None:
            event = ReplanEvent(
                monitor.now(),
                time.time(),
                lost,
                tuple(new.values()),
                lost_at,
                time.monotonic() - started,
                **outcome,
                cause=cause,
            )
            self.replans.append(event)
            if self.publish is not None:
                self.publish(event)
            for line in event.lines():
                self.say(line)

        if not flying:
            record(unreachable=tuple((ids[i], "no copter is left in the mission") for i in orphans))
            return {}
        flown = [snaps[f.vehicle].flown_s for f in flying]
        # What each had on its route: in a wind re-plan all is shared afresh, but a copter
        # given back its own sensor does not "take it over".
        kept_by = {
            f.vehicle: set(self._routes.get(f.vehicle, [])) if wind is not None else set()
            for f in flying
        }
        limited = replan_within_limits(scenario, firmware, flying, orphans, flown)
        result, missions = limited.result, limited.missions
        by_vehicle = {t.vehicle: t for t in self.targets}
        outcomes = upload_fleet(
            [by_vehicle[f.vehicle] for f in flying],
            list(missions.missions),
            firmware,
            links=self.links,
            uploaded=self._start_on_new_mission,
        )
        failed: dict[int, str] = {}
        for row, (outcome, mission, expected_s) in enumerate(
            zip(outcomes, missions.missions, missions.expected_time_s, strict=True)
        ):
            if not outcome.ok:
                failed[outcome.vehicle] = str(outcome.error)
                continue
            route = sensor_order(result.legs[row])
            # Times from the take-off, as the view compares them with the time flown.
            planned = PlannedVehicle.from_mission(
                mission,
                scenario.frame,
                flown[row] + result.time_s[row],
                route,
                flown[row] + expected_s,
            )
            monitor.replace_mission(outcome.vehicle, planned)
            self._routes[outcome.vehicle] = route
        ok = [row for row, o in enumerate(outcomes) if o.ok]
        record(
            moved=tuple(
                (
                    result.vehicles[k],
                    tuple(ids[i] for i in result.taken[k] if i not in kept_by[result.vehicles[k]]),
                )
                for k in ok
            ),
            routes=tuple(
                (result.vehicles[k], tuple(ids[i] for i in sensor_order(result.legs[k])))
                for k in ok
            ),
            expected_s=tuple((result.vehicles[k], missions.expected_time_s[k]) for k in ok),
            expected_flight_s=tuple(
                (result.vehicles[k], flown[k] + missions.expected_time_s[k]) for k in ok
            ),
            paper_flight_s=tuple((result.vehicles[k], flown[k] + result.time_s[k]) for k in ok),
            tracks_m=tuple((result.vehicles[k], _track(result.legs[k])) for k in ok),
            unreachable=tuple((ids[g], why) for g, why in limited.refused),
            failed=tuple(failed.values()),
        )
        return failed

    def _start_on_new_mission(self, target: VehicleTarget, mission: Mission) -> None:
        """Make the new mission's first item current, once: as soon as its first upload
        has gone out, not after the retries that write it again.

        A copter in AUTO flies on through an upload: ArduCopter keeps its item index (the
        old mission's) and restarts whatever item the new mission has there; PX4 keeps it
        too, clamped to the new count. Set after every attempt, or after the last of
        several, the first item would send a copter that has been flying its new mission
        since the first attempt back to the start of it: it would fly it twice."""
        items = mission.flight_items
        first = items[0].seq
        nav = next((i.seq for i in items if i.command != MavCmd.DO_CHANGE_SPEED), first)
        set_current_item(self.links.link(target), first, nav)


def _xy(position: Position | None) -> Xy | None:
    if position is None:
        return None
    return (round(position.east_m, 2), round(position.north_m, 2))
