"""Re-planning in flight: when a copter drops out, the others finish its work (``--replan``).

Each tick of the monitor, ``InFlightReplanner.tick`` looks at every vehicle's state and
decides that one is out of the mission when it

- has been silent for ``lost_after_s`` after it took off (its link is gone, or it is),
- has landed and disarmed more than ``LANDED_AWAY_M`` from the base (a crash, a forced
  landing), or
- flies in a return or land mode of its own before reaching its mission's landing (a battery
  failsafe, a pilot who took over).

Its data is on board, so it is lost with it: the sensors still to collect are those whose
data is not on a copter still flying or landed at the base, by the same estimate the live
view shows (``DataTally``). They are re-planned (planning/replan.py) onto the copters still
flying, from where each is now: each keeps the rest of its own route unless moving part of
it is better, within what is left of ``max_flight_time_s``. The new missions
(mission.replan_missions: no take-off, straight to the cruise altitude where the copter is)
are uploaded to the flying copters, verified by download, and each is set to its first item
(MISSION_SET_CURRENT): both ArduPilot and PX4 take an upload in AUTO and fly on.

A vehicle heard again after it was declared out is told to return to the base (it is not
given its old mission back: others have its sensors now). Everything is said on screen and
kept in ``replans``, which the summary and ``summary.json`` carry.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from ftpgcs.autopilots import autopilot
from ftpgcs.errors import FtpgcsError
from ftpgcs.link.commands import send_command
from ftpgcs.link.fleet import FleetLinks, VehicleTarget, upload_fleet
from ftpgcs.link.transport import AUTOPILOT_COMPID, encoder, mavlink
from ftpgcs.mission import planning_problem, replan_missions
from ftpgcs.planning.evaluate import collected_mask
from ftpgcs.planning.plan import sensor_order
from ftpgcs.planning.replan import Flying, replan
from ftpgcs.telemetry.state import LOST_AFTER_S, PlannedFleet, PlannedVehicle, VehicleSnapshot

if TYPE_CHECKING:
    from ftpgcs.telemetry.listener import Monitor

LANDED_AWAY_M = 10.0
"""A copter landed further than this from the base did not land at the base."""


@dataclass(frozen=True)
class ReplanEvent:
    """One re-plan, as said on screen and kept in summary.json."""

    at_s: float
    """Monitor seconds."""
    lost: tuple[int, ...]
    reasons: tuple[str, ...]
    moved: tuple[tuple[int, tuple[str, ...]], ...]
    """(vehicle, sensor ids it took over)."""
    routes: tuple[tuple[int, tuple[str, ...]], ...]
    """(vehicle, every sensor its new mission collects, in order)."""
    expected_s: tuple[tuple[int, float], ...]
    """(vehicle, its new mission's expected time from now, as the firmware flies it)."""
    unreachable: tuple[str, ...]
    failed: tuple[str, ...]
    """Vehicles whose new mission could not be put on board, and why."""
    seconds: float
    """From the decision to the last verified upload."""

    def lines(self) -> list[str]:
        head = ", ".join(
            f"vehicle {v} ({why})" for v, why in zip(self.lost, self.reasons, strict=True)
        )
        out = [f"re-plan: {head} out of the mission"]
        for vehicle, ids in self.moved:
            if ids:
                out.append(f"  vehicle {vehicle} takes over {', '.join(ids)}")
        for vehicle, ids in self.routes:
            out.append(f"  vehicle {vehicle} now collects {', '.join(ids) or 'nothing'}")
        times = ", ".join(f"vehicle {v} in {t:.0f} s" for v, t in self.expected_s)
        if times:
            out.append(f"  expected landings: {times} (verified on board in {self.seconds:.1f} s)")
        if self.unreachable and not self.expected_s:
            out.append(
                f"  no copter is left in the mission to take over: {', '.join(self.unreachable)} "
                "stay uncollected"
            )
        elif self.unreachable:
            out.append(
                f"  no copter can reach {', '.join(self.unreachable)} within its endurance: "
                "they stay uncollected"
            )
        out += [f"  FAILED: {why}" for why in self.failed]
        return out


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

    def __post_init__(self) -> None:
        self._routes = {
            k: sensor_order(vehicle.legs) for k, vehicle in enumerate(self.plan.plan.vehicles, 1)
        }
        self._last_heard_when_out: dict[int, float] = {}

    # -- deciding -------------------------------------------------------------------------

    def reason_out(self, snap: VehicleSnapshot) -> str | None:
        """Why ``snap``'s vehicle is out of the mission, or None while it is in it."""
        if not snap.counts or not snap.flew:
            return None
        if snap.landed_and_disarmed:
            here = snap.position
            if here is not None and math.hypot(here.east_m, here.north_m) > LANDED_AWAY_M:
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

    def tick(self, monitor: Monitor) -> None:
        """Look for vehicles newly out (re-plan for them) and lost ones back (send them home)."""
        snaps = {s.vehicle: s for s in monitor.snapshots()}
        for vehicle in sorted(self.out):
            snap = snaps[vehicle]
            # Heard since it was declared out, and still in the air: back from the silence.
            back = (snap.last_heard_s or 0.0) > self._last_heard_when_out[vehicle]
            if back and not snap.landed_and_disarmed and vehicle not in self.told_home:
                self._send_home(vehicle)
        new = {}
        for vehicle, snap in snaps.items():
            if vehicle in self.out:
                continue
            why = self.reason_out(snap)
            if why is not None:
                new[vehicle] = why
                self._last_heard_when_out[vehicle] = snap.last_heard_s or 0.0
        if not new:
            return
        self.out.update(new)
        monitor.set_out(self.out)
        try:
            self._replan(monitor, snaps, new)
        except FtpgcsError as error:
            # The monitor must go on following the fleet whatever a re-plan meets.
            for line in (
                f"re-plan for vehicle {', '.join(map(str, new))} failed: {error}",
                "  the others fly on with the missions they have",
            ):
                self.say(line)

    def _send_home(self, vehicle: int) -> None:
        target = next(t for t in self.targets if t.vehicle == vehicle)
        self.told_home.add(vehicle)
        try:
            send_command(self.links.link(target), mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH)
            self.say(
                f"vehicle {vehicle} is heard again after it was declared out: told to return "
                "to the base (its sensors are with the others now)"
            )
        except FtpgcsError as error:
            self.say(f"vehicle {vehicle} is heard again, but would not return to the base: {error}")

    # -- re-planning ----------------------------------------------------------------------

    def _replan(
        self, monitor: Monitor, snaps: dict[int, VehicleSnapshot], new: dict[int, str]
    ) -> None:
        started = time.monotonic()
        scenario, firmware = self.plan.scenario, self.plan.firmware
        problem = planning_problem(scenario, firmware)
        ids = [s.id for s in problem.sensors]
        kept = [0.0] * problem.n
        for vehicle, snap in snaps.items():
            if vehicle in self.out:
                continue  # its data is on board, lost with it
            for i, amount in enumerate(snap.collected):
                kept[i] += amount
        done = collected_mask(kept, problem.data)
        flying_snaps = [
            snap
            for vehicle, snap in sorted(snaps.items())
            if vehicle not in self.out
            and snap.flew
            and not snap.landed_and_disarmed
            and snap.position is not None
        ]
        flying = [
            Flying(
                snap.vehicle,
                (snap.position.east_m, snap.position.north_m, snap.position.up_m),
                tuple(i for i in self._routes.get(snap.vehicle, []) if not done[i]),
            )
            for snap in flying_snaps
            if snap.position is not None  # (as filtered above: for the type checker)
        ]
        ahead = {i for f in flying for i in f.ahead}
        orphans = [i for i in range(problem.n) if not done[i] and i not in ahead]
        lost, reasons = tuple(new), tuple(new.values())
        if not flying:
            self._record(
                ReplanEvent(
                    monitor.now(),
                    lost,
                    reasons,
                    (),
                    (),
                    (),
                    tuple(ids[i] for i in orphans),
                    (),
                    time.monotonic() - started,
                )
            )
            return
        limit = scenario.limits.max_flight_time_s
        endurance = (
            None if limit is None else [max(0.0, limit - snaps[f.vehicle].flown_s) for f in flying]
        )
        result = replan(problem, flying, orphans, endurance)
        missions = replan_missions(scenario, firmware, result, [f.at_m for f in flying])
        by_vehicle = {t.vehicle: t for t in self.targets}
        outcomes = upload_fleet(
            [by_vehicle[f.vehicle] for f in flying],
            list(missions.missions),
            firmware,
            links=self.links,
        )
        failed = []
        for outcome, mission, expected_s in zip(
            outcomes, missions.missions, missions.expected_time_s, strict=True
        ):
            if not outcome.ok:
                failed.append(f"vehicle {outcome.vehicle}: {outcome.error}")
                continue
            first = mission.flight_items[0].seq
            link = self.links.link(by_vehicle[outcome.vehicle])
            link.send(encoder.mission_set_current_encode(link.sysid, AUTOPILOT_COMPID, first))
            row = result.vehicles.index(outcome.vehicle)
            route = sensor_order(result.legs[row])
            # Times from the take-off, as the view compares them with the time flown.
            flown_s = snaps[outcome.vehicle].flown_s
            planned = PlannedVehicle.from_mission(
                mission, scenario.frame, flown_s + result.time_s[row], route, flown_s + expected_s
            )
            monitor.replace_mission(outcome.vehicle, planned)
            self._routes[outcome.vehicle] = route
        moved = tuple(
            (v, tuple(ids[i] for i in taken))
            for v, taken in zip(result.vehicles, result.taken, strict=True)
        )
        expected = tuple(
            (m.vehicle, t) for m, t in zip(missions.missions, missions.expected_time_s, strict=True)
        )
        routes = tuple(
            (v, tuple(ids[i] for i in sensor_order(legs)))
            for v, legs in zip(result.vehicles, result.legs, strict=True)
        )
        self._record(
            ReplanEvent(
                monitor.now(),
                lost,
                reasons,
                moved,
                routes,
                expected,
                tuple(ids[i] for i in result.unreachable),
                tuple(failed),
                time.monotonic() - started,
            )
        )

    def _record(self, event: ReplanEvent) -> None:
        self.replans.append(event)
        for line in event.lines():
            self.say(line)
