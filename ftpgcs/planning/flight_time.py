"""Expected flight time: the paper's model plus what real autopilots do at every stop.

The paper's model flies each leg at constant speed. A copter accelerates and brakes at every
waypoint where its path turns (all of ours: corners, dives, climbs), takes off and lands with
its own speeds, and on PX4 climbs and descends at its parameters' speeds (PX4 reads any
DO_CHANGE_SPEED as its cruise speed, so missions carry only the ground speed). Each leg is a
trapezoidal speed profile: accelerate at a, cruise at v, brake at a; a leg too short to reach
v is a triangle. Each firmware's defaults live with the rest of what we know of it, in
``ftpgcs.autopilots``; a scenario may override them in its optional [autopilot] table.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace

from ftpgcs.errors import ScenarioError
from ftpgcs.planning.plan import Leg, LegKind


@dataclass(frozen=True)
class AutopilotParams:
    """How the autopilot flies a mission; None: use the speed the mission sets."""

    horizontal_accel_m_s2: float
    vertical_accel_m_s2: float
    climb_speed_m_s: float | None
    descent_speed_m_s: float | None
    takeoff_speed_m_s: float | None
    land_speed_m_s: float
    land_alt_low_m: float
    """Below this height the landing slows to land_speed_m_s."""
    land_speed_high_m_s: float | None
    """Above land_alt_low_m; None: the descent speed."""
    acceptance_radius_m: float
    """How far from a waypoint it passes on to the next one (the corner it cuts)."""
    position_error_m: float
    """How far the vehicle may be from where it thinks it is (GNSS, EKF, frame conventions)."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ScenarioError(f"must be a number, got {value!r}", field=f"autopilot.{f.name}")
            if not math.isfinite(value) or value < 0:
                raise ScenarioError(f"must be >= 0, got {value!r}", field=f"autopilot.{f.name}")
            if value == 0 and f.name not in _MAY_BE_ZERO:
                raise ScenarioError(f"must be > 0, got {value!r}", field=f"autopilot.{f.name}")


_MAY_BE_ZERO = frozenset({"land_alt_low_m", "acceptance_radius_m", "position_error_m"})
OVERRIDABLE = tuple(f.name for f in fields(AutopilotParams))


def with_overrides(params: AutopilotParams, overrides: dict[str, float] | None) -> AutopilotParams:
    """``params`` with a scenario's [autopilot] values in place (each checked, by name)."""
    return replace(params, **overrides) if overrides else params


def profile_time_s(distance_m: float, speed_m_s: float, accel_m_s2: float) -> float:
    """Time to cover ``distance_m`` from rest to rest, at most ``speed_m_s``, at ``accel_m_s2``.

    >>> profile_time_s(100.0, 10.0, 2.5)  # 4 s up, 6 s at 10 m/s, 4 s down
    14.0
    >>> round(profile_time_s(10.0, 10.0, 2.5), 6)  # too short for 10 m/s: a triangle
    4.0
    """
    if distance_m <= 0:
        return 0.0
    ramp_m = speed_m_s * speed_m_s / accel_m_s2  # accelerating and braking together
    if distance_m >= ramp_m:
        return distance_m / speed_m_s + speed_m_s / accel_m_s2
    return 2.0 * math.sqrt(distance_m / accel_m_s2)


def _landing_s(height_m: float, params: AutopilotParams, descent_m_s: float) -> float:
    low = min(params.land_alt_low_m, height_m)
    high_speed = params.land_speed_high_m_s or descent_m_s
    fast = profile_time_s(height_m - low, high_speed, params.vertical_accel_m_s2)
    return fast + low / params.land_speed_m_s


def expected_time_s(
    legs: Sequence[Leg],
    params: AutopilotParams,
    horizontal_speed_m_s: float,
    vertical_speed_m_s: float,
) -> float:
    """One vehicle's legs (a mission as written, turned into legs) as an autopilot flies them."""
    climb = params.climb_speed_m_s or vertical_speed_m_s
    descent = params.descent_speed_m_s or vertical_speed_m_s
    takeoff = params.takeoff_speed_m_s or climb
    total = 0.0
    for leg in legs:
        match leg.kind:
            case LegKind.HOVER:
                total += leg.hover_s
            case LegKind.TAKEOFF:
                total += profile_time_s(leg.vertical_m, takeoff, params.vertical_accel_m_s2)
            case LegKind.LAND:
                total += _landing_s(leg.vertical_m, params, descent)
            case LegKind.DIVE:
                total += profile_time_s(leg.vertical_m, descent, params.vertical_accel_m_s2)
            case LegKind.CLIMB:
                total += profile_time_s(leg.vertical_m, climb, params.vertical_accel_m_s2)
            case _:
                horizontal = profile_time_s(
                    leg.horizontal_m, horizontal_speed_m_s, params.horizontal_accel_m_s2
                )
                vertical = profile_time_s(
                    leg.vertical_m,
                    climb if leg.end[2] > leg.start[2] else descent,
                    params.vertical_accel_m_s2,
                )
                total += max(horizontal, vertical)
    return total
