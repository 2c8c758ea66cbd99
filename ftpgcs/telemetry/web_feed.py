"""The web map's subscriber: the monitor's events and snapshots turned into the map's live state.

It sets the map's scene from the plan when it is made, then, from what the monitor publishes:
each vehicle's record (mode, position, heading, battery, item k of N, times, sensors) at each
round's snapshot, its flown track from each position fix, each sensor's collected fraction,
and the event log (take-off, lost, back, re-plan with its new routes, landings, the end).
"""

from __future__ import annotations

import math
import threading
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ftpgcs.telemetry.events import (
    Event,
    FleetSnapshot,
    Landed,
    LinkBack,
    LinkLost,
    MessageHeard,
    MonitorEnded,
    Notice,
    PositionFix,
    ReplanEvent,
)
from ftpgcs.telemetry.planned import PlannedFleet, collected_sensors
from ftpgcs.telemetry.state import VehicleSnapshot, VehicleState, fleet_data
from ftpgcs.web.live import LiveMap
from ftpgcs.web.scene import lat_lon, scene

_NO_HEADING = 65535
"""GLOBAL_POSITION_INT.hdg when the vehicle does not know its heading."""


def _finite(x: float | None, digits: int = 1) -> float | None:
    return None if x is None or not math.isfinite(x) else round(float(x), digits)


class WebFeed:
    """Subscribes to a monitor of ``plan`` and keeps ``live`` (the web map's state) up to date.

    ``states`` are the monitor's vehicle states, read for each vehicle's current mission (a
    re-plan replaces it) so that its current target is marked where it now is.
    """

    def __init__(
        self,
        plan: PlannedFleet,
        live: LiveMap,
        states: Mapping[int, VehicleState],
        sysids: Sequence[int] | None = None,
    ) -> None:
        self.plan = plan
        self.live = live
        self.states = states
        self._heading: dict[int, float] = {}
        """As the vehicle reports it (GLOBAL_POSITION_INT.hdg)."""
        self._course: dict[int, float] = {}
        """The direction it last moved: for a vehicle that reports no heading."""
        self._last_m: dict[int, tuple[float, float]] = {}
        self._flew: set[int] = set()
        self._flew_lock = threading.Lock()
        """Fixes come on the links' threads, snapshots on the monitor's: one take-off each."""
        self._echo: list[str] = []
        """A re-plan's lines, which the re-planner says again as notices: logged once."""
        live.set_scene(scene(plan, sysids))

    def on_event(self, event: Event) -> None:
        if isinstance(event, MessageHeard):
            self._heard(event)
        elif isinstance(event, PositionFix):
            self._fix(event)
        elif isinstance(event, FleetSnapshot):
            self._snapshot(event.at_s, event.vehicles)
        elif isinstance(event, LinkLost):
            silent = (
                ""
                if event.last_heard_s is None
                else f" ({event.at_s - event.last_heard_s:.0f} s silent)"
            )
            self.live.add_event("lost", f"vehicle {event.vehicle} lost{silent}", event.at_s)
        elif isinstance(event, LinkBack):
            text = f"vehicle {event.vehicle} heard again after {event.silent_s:.0f} s"
            self.live.add_event("back", text, event.at_s)
        elif isinstance(event, Landed):
            where = "at the base" if event.at_base else "AWAY from the base"
            self.live.add_event("landed", f"vehicle {event.vehicle} landed {where}", event.at_s)
        elif isinstance(event, ReplanEvent):
            self._replan(event)
        elif isinstance(event, Notice):
            if self._echo and event.text == self._echo[0]:
                self._echo.pop(0)
                return
            self.live.add_event("note", event.text)
        elif isinstance(event, MonitorEnded):
            self._ended(event)

    def _heard(self, event: MessageHeard) -> None:
        message = event.message
        if event.vehicle is None or message.get_type() != "GLOBAL_POSITION_INT":
            return
        hdg = int(getattr(message, "hdg", _NO_HEADING))
        if hdg != _NO_HEADING:
            self._heading[event.vehicle] = hdg / 100.0

    def _fix(self, fix: PositionFix) -> None:
        p = fix.position
        last = self._last_m.get(fix.vehicle)
        if last is None or math.hypot(p.east_m - last[0], p.north_m - last[1]) > 0.5:
            if last is not None:
                bearing = math.degrees(math.atan2(p.east_m - last[0], p.north_m - last[1]))
                self._course[fix.vehicle] = bearing % 360.0
            self._last_m[fix.vehicle] = (p.east_m, p.north_m)
        if fix.in_air:
            # Here, as it is heard: the monitor's rounds can lag behind the link (it is busy
            # starting the fleet, or re-planning), a take-off should not.
            self._took_off(fix.vehicle, fix.mono_s)
        if fix.in_air or fix.armed:
            self.live.add_track_point(fix.vehicle, p.lat_deg, p.lon_deg, p.east_m, p.north_m)

    def _took_off(self, vehicle: int, at_s: float) -> None:
        with self._flew_lock:
            if vehicle in self._flew:
                return
            self._flew.add(vehicle)
        self.live.add_event("takeoff", f"vehicle {vehicle} took off", at_s)

    def _target(self, vehicle: int, seq: int | None) -> list[float] | None:
        state = self.states.get(vehicle)
        if state is None or seq is None:
            return None
        item = state.planned.nav_from(seq)
        point = None if item is None else state.planned.targets.get(item.seq)
        if point is None:
            return None
        return lat_lon(self.plan.frame, [(point[0], point[1])])[0]

    def _snapshot(self, at_s: float, snaps: Sequence[VehicleSnapshot]) -> None:
        problem = self.plan.problem
        total = fleet_data(snaps, problem.n)
        done = set(collected_sensors(total, problem.data))
        fractions = np.minimum(1.0, total / problem.data)
        for i in done:
            fractions[i] = 1.0  # the evaluator's tolerance: collected is shown as full
        self.live.set_fractions(fractions.tolist())
        for snap in snaps:
            if snap.flew:
                self._took_off(snap.vehicle, at_s)
            self.live.set_vehicle(snap.vehicle, self.record(snap, done))
        # Last: a page that shows this time has the round's vehicles too.
        self.live.set_clock({"t_s": round(at_s, 1)})

    def record(self, snap: VehicleSnapshot, done: set[int]) -> dict[str, Any]:
        """What the page shows of one vehicle."""
        p = snap.position
        heading = self._heading.get(snap.vehicle, self._course.get(snap.vehicle))
        own = [i for i in snap.planned_sensors if i in done]
        return {
            "vehicle": snap.vehicle,
            "sysid": snap.sysid,
            "heard": snap.heard,
            "mode": snap.mode,
            "armed": snap.armed,
            "phase": str(snap.phase),
            "battery_pct": snap.battery_pct,
            "item": snap.item,
            "items_done": snap.items_done,
            "items_total": snap.items_total,
            "flown_s": _finite(snap.flown_s),
            "expected_s": _finite(
                snap.expected_s if snap.expected_s is not None else snap.planned_s
            ),
            "sensors_done": len(own),
            "sensors_planned": len(snap.planned_sensors),
            "lat": None if p is None else round(p.lat_deg, 7),
            "lon": None if p is None else round(p.lon_deg, 7),
            "alt_m": None if p is None else _finite(p.alt_rel_m),
            "heading_deg": None if heading is None else round(heading, 1),
            "silent_s": _finite(snap.silent_s),
            "lost": snap.lost,
            "landed": snap.landed_and_disarmed,
            "at_base": snap.landed_at_base,
            "out": snap.out,
            "target": self._target(snap.vehicle, snap.seq)
            if not snap.landed_and_disarmed
            else None,
        }

    def _replan(self, event: ReplanEvent) -> None:
        lines = event.lines()
        self._echo = list(lines)
        self.live.add_event("replan", "\n".join(lines), event.at_s)
        routes = {
            vehicle: lat_lon(self.plan.frame, list(track))
            for vehicle, track in event.tracks_m
            if track
        }
        if routes:
            self.live.add_routes(routes, lines[0])

    def _ended(self, event: MonitorEnded) -> None:
        summary = event.summary
        self._snapshot(event.at_s, event.vehicles)
        landed = sum(1 for v in summary.vehicles if v.landed)
        text = (
            f"watch ended: {len(summary.collected)} of {len(summary.sensor_ids)} sensors "
            f"collected, {landed} of {len(summary.vehicles)} vehicles landed"
        )
        self.live.add_event("end", text, event.at_s)


__all__ = ["WebFeed"]
