"""How the copter's body moves: straight segments, their speed limits, braking, landing steps.

A path is a list of ``Segment``s flown one after another, each a straight line on the speed
profile of ``profile.py``. Along a line with horizontal and vertical parts, the speed and
acceleration are the largest whose horizontal and vertical components fit the limits. A
segment starts from rest or from a velocity along its own line; any other velocity is braked
away first (a real copter stops where its path turns).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

from .air import Air
from .params import FlightParams
from .profile import EPS_D, profile_step
from .tangent import Vec


class SegmentKind(StrEnum):
    MOVE = "move"  # fly a straight line to the target, stopping there
    CLIMB = "climb"  # a take-off climb (own speed limit)
    ZONE = "zone"  # a landing step: own speed limit, arriving at end_speed
    LAND = "land"  # expands into ZONE steps down to the ground when it starts
    WAIT = "wait"  # hover for seconds
    BRAKE = "brake"  # stop along the current velocity


@dataclass
class Segment:
    """One piece of a path; the fields after ``marks_arrival`` are set when it starts."""

    kind: SegmentKind
    target: Vec = (0.0, 0.0, 0.0)
    max_speed_m_s: float | None = None
    end_speed_m_s: float = 0.0
    seconds: float = 0.0
    marks_arrival: bool = False
    # Set when the segment starts:
    start: Vec = (0.0, 0.0, 0.0)
    unit: Vec = (0.0, 0.0, 0.0)
    length_m: float = 0.0
    done_m: float = 0.0
    speed_m_s: float = 0.0
    wind_cap: tuple[float, float | None] | None = None
    """In a wind: (the commanded speed, the ground speed it makes along this leg), kept so
    that the triangle is solved once per leg and speed, not at every step."""


def sub(a: Vec, b: Vec) -> Vec:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def norm(a: Vec) -> float:
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def land_steps(
    params: FlightParams, position_m: Vec, ground_m: float, descent_m_s: float
) -> list[Segment]:
    """The descent from ``position_m`` to the ground, in steps of the firmware's speed schedule.

    ``descent_m_s``: the current descent speed, which ArduCopter's land controller keeps to.
    """
    p = params
    x, y, z = position_m
    ground = ground_m  # a flat field
    high = descent_m_s if p.land_uses_mission_descent_speed else p.speed_down_m_s
    low = min(p.land_speed_m_s, high)
    # (bottom of the step, its speed limit), as height above the ground, from the top.
    steps: list[tuple[float, float]] = [(p.land_alt_high_m, high)]
    span = p.land_alt_high_m - p.land_alt_low_m
    count = math.ceil(span - 1e-9) if span > 0 else 0
    for k in range(count):  # PX4's linear blend, one metre at a time
        bottom = p.land_alt_high_m - (k + 1) * span / count
        middle = bottom + 0.5 * span / count
        steps.append((bottom, low + (high - low) * (middle - p.land_alt_low_m) / span))
    steps.append((0.0, low))
    h = z - ground
    out: list[Segment] = []
    for k, (bottom, limit) in enumerate(steps):
        if h <= bottom + 1e-9:
            continue
        end = low if k + 1 == len(steps) else min(steps[k + 1][1], limit)
        out.append(Segment(SegmentKind.ZONE, (x, y, ground + bottom), limit, end))
        h = bottom
    if not out:
        out.append(Segment(SegmentKind.ZONE, (x, y, ground), low, low))
    return out


class Motion:
    """The copter's body: where it is, how fast it goes, and the speed limits it flies at.

    ``speed_xy_m_s``, ``speed_up_m_s`` and ``speed_down_m_s`` start at the parameters'; a
    DO_CHANGE_SPEED moves them. ``air``: the wind it flies in (None: still air).
    """

    def __init__(self, params: FlightParams, position_m: Vec) -> None:
        self.params = params
        self.air: Air | None = None
        self.position_m: Vec = position_m
        self.velocity_m_s: Vec = (0.0, 0.0, 0.0)
        self.heading_deg = 0.0
        self.speed_xy_m_s = params.speed_xy_m_s
        self.speed_up_m_s = params.speed_up_m_s
        self.speed_down_m_s = params.speed_down_m_s

    @property
    def moving(self) -> bool:
        return norm(self.velocity_m_s) > 1e-9

    def stop(self) -> None:
        self.velocity_m_s = (0.0, 0.0, 0.0)

    def reset_speeds(self) -> None:
        p = self.params
        self.speed_xy_m_s = p.speed_xy_m_s
        self.speed_up_m_s = p.speed_up_m_s
        self.speed_down_m_s = p.speed_down_m_s

    def limits(self, seg: Segment) -> tuple[float, float]:
        """Speed and acceleration along the segment's line, from the component limits."""
        p = self.params
        ux, uy, uz = seg.unit
        uh = math.hypot(ux, uy)
        up_speed = self.speed_up_m_s
        if seg.kind is SegmentKind.CLIMB and p.takeoff_speed_m_s is not None:
            up_speed = p.takeoff_speed_m_s
        speeds: list[float] = []
        accels: list[float] = []
        if uh > 1e-12:
            xy = self.speed_xy_m_s
            if seg.max_speed_m_s is None:
                # In a wind, the leg cruises at what the triangle allows (accelerations as
                # in still air, as the planner's model has them).
                ground = self.ground_speed_m_s(seg)
                if ground is not None:
                    xy = min(xy, ground)
            speeds.append(xy / uh)
            accels.append(p.accel_xy_m_s2 / uh)
        if uz > 1e-12:
            speeds.append(up_speed / uz)
            accels.append(p.accel_up_m_s2 / uz)
        elif uz < -1e-12:
            speeds.append(self.speed_down_m_s / -uz)
            accels.append(p.accel_down_m_s2 / -uz)
        speed = seg.max_speed_m_s if seg.max_speed_m_s is not None else min(speeds, default=1.0)
        return speed, min(accels, default=p.accel_xy_m_s2)

    def ground_speed_m_s(self, seg: Segment) -> float | None:
        """The horizontal ground speed the wind allows along a started segment, at the
        commanded speed: the commanded speed in still air (or straight up or down), None
        where the leg cannot be flown (a wind stronger than the copter)."""
        ux, uy, _ = seg.unit
        uh = math.hypot(ux, uy)
        air = self.air
        if air is None or air.calm or uh <= 1e-12:
            return self.speed_xy_m_s
        cached = seg.wind_cap
        if cached is None or cached[0] != self.speed_xy_m_s:
            ground = air.ground_speed_m_s((ux / uh, uy / uh), self.speed_xy_m_s)
            cached = seg.wind_cap = (self.speed_xy_m_s, ground)
        return cached[1]

    def start(self, seg: Segment) -> list[Segment]:
        """Set a MOVE, CLIMB, ZONE or BRAKE segment up from here.

        Returns the segments to fly before it (a brake, then the segment again) if the copter
        moves off its line, else none.
        """
        here = self.position_m
        vel = self.velocity_m_s
        speed = norm(vel)
        seg.start = here
        seg.done_m = 0.0
        seg.wind_cap = None
        if seg.kind is SegmentKind.BRAKE:
            if speed <= 1e-9:
                self.velocity_m_s = (0.0, 0.0, 0.0)
                seg.target, seg.length_m = here, 0.0
                return []
            unit: Vec = (vel[0] / speed, vel[1] / speed, vel[2] / speed)
            seg.unit = unit
            _, accel = self.limits(seg)
            dist = speed * speed / (2.0 * accel)
            seg.target = (
                here[0] + unit[0] * dist,
                here[1] + unit[1] * dist,
                here[2] + unit[2] * dist,
            )
            seg.length_m = dist
            seg.speed_m_s = seg.max_speed_m_s = speed
            return []
        delta = sub(seg.target, here)
        length = norm(delta)
        seg.length_m = length
        if length <= 1e-9:
            seg.unit = (0.0, 0.0, 0.0)
            seg.speed_m_s = 0.0
            if speed > 1e-9:
                return [Segment(SegmentKind.BRAKE), seg]
            return []
        unit = (delta[0] / length, delta[1] / length, delta[2] / length)
        seg.unit = unit
        along = vel[0] * unit[0] + vel[1] * unit[1] + vel[2] * unit[2]
        perp = norm((vel[0] - along * unit[0], vel[1] - along * unit[1], vel[2] - along * unit[2]))
        if speed > 1e-9 and (along < 0 or perp > 1e-6 * max(1.0, speed)):
            return [Segment(SegmentKind.BRAKE), seg]  # not along the new line: stop first
        seg.speed_m_s = max(along, 0.0)
        return []

    def fly(self, seg: Segment, dt_s: float, mark_m: float) -> tuple[float, bool]:
        """Fly along a started segment for ``dt_s``, or until ``mark_m`` before its end.

        Returns the seconds used and whether the segment ended (the copter is then exactly at
        its target, at its end speed).
        """
        speed, accel = self.limits(seg)
        moved, v, used = profile_step(
            seg.length_m - seg.done_m, seg.speed_m_s, speed, accel, seg.end_speed_m_s, dt_s, mark_m
        )
        seg.done_m += moved
        seg.speed_m_s = v
        ux, uy, uz = seg.unit
        sx, sy, sz = seg.start
        s = seg.done_m
        self.position_m = (sx + ux * s, sy + uy * s, sz + uz * s)
        self.velocity_m_s = (ux * v, uy * v, uz * v)
        if math.hypot(ux, uy) > 1e-6 and v > 0.05:
            self.heading_deg = math.degrees(math.atan2(ux, uy)) % 360.0
        if seg.length_m - seg.done_m > EPS_D:
            return used, False
        self.position_m = seg.target
        end = seg.end_speed_m_s
        self.velocity_m_s = (ux * end, uy * end, uz * end)
        return used, True

    def arrival_mark(self, seg: Segment) -> float:
        """How far before its end the segment enters the acceptance radius (and altitude)."""
        ux, uy, uz = seg.unit
        uh = math.hypot(ux, uy)
        p = self.params
        marks = []
        if uh > 1e-12:
            marks.append(p.acceptance_radius_m / uh)
        if abs(uz) > 1e-12:
            marks.append(p.acceptance_alt_m / abs(uz))
        return min(marks, default=0.0)
