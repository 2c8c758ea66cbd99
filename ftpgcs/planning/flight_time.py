"""Expected flight time: what real autopilots do on each leg of a mission.

Calibrated on ArduCopter SITL (master 2025-07, copter.parm) and PX4 SITL with SIH (main
2025-07, sihsim_quadx) at 8 and 10 m/s, 30 and 60 m cruise, 20 m dives and turns of 0-180
degrees, against the flown time of 33 flights on the vehicle's clock (each firmware's values
and what they stand for are in ``ftpgcs.autopilots``; a scenario may override any of them in
its optional [autopilot] table, as a real airframe should).

Horizontal leg of length d at cruise v_e = v (cruise_factor - cruise_drag_s_m v), entered at
speed u0 and left at u1, accelerating and braking at a:
    t = d/v_e + ((v_e-u0)^2 + (v_e-u1)^2) / (2 a v_e)      if d >= (2 v_e^2 - u0^2 - u1^2)/(2a)
    t = (2 v_p - u0 - u1) / a,  v_p = sqrt(a d + (u0^2+u1^2)/2)   otherwise.
u = 0 where the vehicle stops (take-off, dive, climb, landing, a held hover); at a waypoint
passed without stopping, with turn angle theta between the two legs,
    u(theta) = min(v_e, corner_speed_90 cot(theta/2)^corner_exponent)
               - corner_reverse max(0, -cos theta),
a time-equivalent corner speed (negative past 90 degrees on PX4: it still moves along the old
leg). A hover of at most pass_hover_max_s is flown through like such a waypoint (PX4 does not
brake for it) and costs nothing; a held hover costs hover_s (+ hover_settle_s after a
horizontal leg: ArduCopter starts the timer only once it has settled). Take-off:
takeoff_extra_s + the climb through (takeoff_slow_alt_m at takeoff_speed, a linear ramp to
the climb speed by takeoff_ramp_top_m, the rest at the climb speed). Landing: land_start_s +
the descent (above land_alt_low_m at land_speed_high, a ramp to land_speed by
land_ramp_bottom_m, land_speed, the last land_crawl_alt_m at land_crawl_speed) +
land_detect_s (touchdown to landed and disarmed, where flown time ends). A speed change
between such segments costs (v-u)^2/(2 a v) in the faster one. Dives and climbs: a trapezoid
at the vertical speeds, climbs + climb_settle_s.

In a wind (planning/wind.py), each horizontal leg cruises at min(v_e, g), g the wind-triangle
ground speed along it for the commanded v and the firmware's max_airspeed_m_s, at the mean
wind; corners and stops keep their still-air form at that leg's speed. A leg or a held hover
that cannot be flown at the gust is refused (ScenarioError naming the sensor). Vertical legs,
take-off and landing are as in still air; a calm wind leaves every time as it was.
``wind_sweep`` turns a plan's wind through every direction at the same speed, for the plan's
longest mission in still air, in its wind, and from the worst direction.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields, replace

from ftpgcs.errors import ScenarioError
from ftpgcs.planning.plan import Leg, LegKind
from ftpgcs.planning.wind import (
    STILL_AIR,
    Airframe,
    Wind,
    ground_speed_m_s,
    ground_speed_sideslip_m_s,
    holds_hover,
)

_ZERO_OK = frozenset(
    {
        "land_alt_low_m",
        "land_ramp_bottom_m",
        "land_crawl_alt_m",
        "corner_speed_90_m_s",
        "corner_exponent",
        "corner_reverse_m_s",
        "cruise_drag_s_m",
        "sideslip_exponent",
        "pass_hover_max_s",
        "hover_settle_s",
        "climb_settle_s",
        "takeoff_extra_s",
        "takeoff_slow_alt_m",
        "takeoff_ramp_top_m",
        "land_start_s",
        "land_detect_s",
        "acceptance_radius_m",
        "position_error_m",
    }
)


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
    """Below this height the landing slows (down to land_speed_m_s by land_ramp_bottom_m)."""
    land_speed_high_m_s: float | None
    """Above land_alt_low_m; None: the descent speed."""
    acceptance_radius_m: float
    """How far from a waypoint it passes on to the next one (the corner it cuts)."""
    position_error_m: float
    """How far the vehicle may be from where it thinks it is (GNSS, EKF, frame conventions)."""
    cruise_factor: float = 1.0
    cruise_drag_s_m: float = 0.0
    corner_speed_90_m_s: float = 0.0
    corner_exponent: float = 0.0
    corner_reverse_m_s: float = 0.0
    pass_hover_max_s: float = 0.0
    hover_settle_s: float = 0.0
    climb_settle_s: float = 0.0
    takeoff_extra_s: float = 0.0
    takeoff_slow_alt_m: float = 0.0
    takeoff_ramp_top_m: float = 0.0
    land_start_s: float = 0.0
    land_ramp_bottom_m: float | None = None
    """None: land_alt_low_m (no ramp: the speed steps down there)."""
    land_crawl_alt_m: float = 0.0
    land_crawl_speed_m_s: float | None = None
    land_detect_s: float = 0.0
    max_airspeed_m_s: float | None = None
    """The fastest it flies through the air (lean angle against drag): what caps its ground
    speed into a wind; None: no cap known (a wind then changes no time)."""
    sideslip_exponent: float = 0.0
    """How the airspeed limit grows with the sideslip b of the air to the track:
    max_airspeed_m_s (cos^4 b + sin^4 b)^-exponent (planning/wind.py); 0: one limit."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ScenarioError(f"must be a number, got {value!r}", field=f"autopilot.{f.name}")
            if not math.isfinite(value) or value < 0:
                raise ScenarioError(f"must be >= 0, got {value!r}", field=f"autopilot.{f.name}")
            if value == 0 and f.name not in _ZERO_OK:
                raise ScenarioError(f"must be > 0, got {value!r}", field=f"autopilot.{f.name}")


OVERRIDABLE = tuple(f.name for f in fields(AutopilotParams))


def airframe_of(params: AutopilotParams) -> Airframe:
    """The terms of ``params`` the planners fly a wind with (carried in Problem.flight.air,
    so that planning reads no firmware table)."""
    return Airframe(
        params.max_airspeed_m_s,
        params.sideslip_exponent,
        params.cruise_factor,
        params.cruise_drag_s_m,
    )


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
    return leg_time_s(distance_m, speed_m_s, 0.0, 0.0, accel_m_s2)


def leg_time_s(
    distance_m: float, speed_m_s: float, u0: float, u1: float, accel_m_s2: float
) -> float:
    """Cover a distance from speed u0 to speed u1 (negative: moving away), cruising at most
    ``speed_m_s``.

    >>> round(leg_time_s(100.0, 10.0, 10.0, 0.0, 2.5), 6)  # no start-up, braking only
    12.0
    """
    d, v, a = distance_m, speed_m_s, accel_m_s2
    if d <= 0:
        return 0.0
    u0, u1 = min(u0, v), min(u1, v)
    if d >= (2 * v * v - u0 * u0 - u1 * u1) / (2 * a):
        return d / v + ((v - u0) ** 2 + (v - u1) ** 2) / (2 * a * v)
    peak = math.sqrt(a * d + (u0 * u0 + u1 * u1) / 2)
    if peak <= max(u0, u1):  # too short to change speed as asked: at the mean speed
        return d / max((u0 + u1) / 2, 0.1)
    return (2 * peak - u0 - u1) / a


def _segments_s(segments: Sequence[tuple[float, float]], a: float) -> float:
    segs = [(length, v) for length, v in segments if length > 1e-9]
    if len(segs) <= 1:
        return profile_time_s(segs[0][0], segs[0][1], a) if segs else 0.0
    total = 0.0
    for i, (length, v) in enumerate(segs):
        u_in = 0.0 if i == 0 else min(v, segs[i - 1][1])
        u_out = 0.0 if i == len(segs) - 1 else min(v, segs[i + 1][1])
        total += leg_time_s(length, v, u_in, u_out, a)
    return total


def _ramp(length: float, v_top: float, v_bottom: float) -> tuple[float, float]:
    """A segment with a linear speed ramp in height, as (length, equivalent constant speed)."""
    if length <= 0 or abs(v_top - v_bottom) < 1e-9:
        return (max(length, 0.0), v_top)
    t = length / (v_top - v_bottom) * math.log(v_top / v_bottom)
    return (length, length / t)


def _takeoff_s(h: float, p: AutopilotParams, climb: float) -> float:
    v0 = p.takeoff_speed_m_s or climb
    slow = min(h, p.takeoff_slow_alt_m)
    top = max(slow, min(h, p.takeoff_ramp_top_m))
    segs = [(slow, v0), _ramp(top - slow, climb, v0), (h - top, climb)]
    return p.takeoff_extra_s + _segments_s(segs, p.vertical_accel_m_s2)


def _landing_s(h: float, p: AutopilotParams, descent: float) -> float:
    high = p.land_speed_high_m_s or descent
    top = min(h, p.land_alt_low_m)
    bottom = min(top, h if p.land_ramp_bottom_m is None else p.land_ramp_bottom_m)
    if p.land_ramp_bottom_m is None:
        bottom = top
    crawl = min(bottom, p.land_crawl_alt_m)
    segs = [
        (h - top, high),
        _ramp(top - bottom, high, p.land_speed_m_s),
        (bottom - crawl, p.land_speed_m_s),
        (crawl, p.land_crawl_speed_m_s or p.land_speed_m_s),
    ]
    return p.land_start_s + _segments_s(segs, p.vertical_accel_m_s2) + p.land_detect_s


def _horizontal(leg: Leg) -> bool:
    return leg.kind in (LegKind.TRANSIT, LegKind.RETURN) and leg.horizontal_m > 1e-3


def _unit(leg: Leg) -> tuple[float, float]:
    dx, dy = leg.end[0] - leg.start[0], leg.end[1] - leg.start[1]
    n = math.hypot(dx, dy)
    return (dx / n, dy / n)


class _InWind:
    """One mission's legs in one wind: the legs and hovers it forbids (judged at the gust) and
    each leg's cruise speed (at the mean wind); see planning/wind.py."""

    def __init__(
        self,
        wind: Wind,
        max_airspeed_m_s: float | None,
        legs: Sequence[Leg],
        sensor_ids: Sequence[str],
        sideslip_exponent: float = 0.0,
    ) -> None:
        self.wind, self.legs, self.ids = wind, legs, sensor_ids
        self.sideslip = sideslip_exponent
        # No cap known, or no wind at all: nothing changes and nothing is refused.
        self.cap = max_airspeed_m_s if wind.peak_m_s > 0 else None

    def _sensor_id(self, k: int) -> str | None:
        """The sensor leg k serves or leads to; None: the base (take-off, return, landing)."""
        if self.legs[k].kind in (LegKind.RETURN, LegKind.TAKEOFF, LegKind.LAND):
            return None
        sensor = next((leg.sensor for leg in self.legs[k:] if leg.sensor is not None), None)
        if sensor is None:
            return None
        return self.ids[sensor] if sensor < len(self.ids) else f"#{sensor}"

    def _refuse(self, k: int, what: str, cap: float) -> ScenarioError:
        who = self._sensor_id(k)
        return ScenarioError(
            f"{what.format(it='it' if who else 'the base')} {self.wind.describe()}: the copter "
            f"holds at most {cap:.1f} m/s airspeed",
            field=None if who else "wind",
            sensor=who,
        )

    def check(self, held: Sequence[bool]) -> None:
        """Refuse the first leg the wind forbids (``held``: which legs hold position). Legs
        are checked first: a wind too strong to hover in also keeps the sensors upwind out of
        reach, and naming one of them tells the user more than naming the base."""
        cap = self.cap
        if cap is None:
            return
        for k, leg in enumerate(self.legs):
            if _horizontal(leg) and (
                ground_speed_m_s(_unit(leg), math.inf, self.wind.peak_towards_m_s, cap) is None
            ):
                raise self._refuse(k, "{it} cannot be reached against", cap)
        if not holds_hover(self.wind.peak_m_s, cap):
            # Name a sensor whose hover it cannot hold, else the base (take-off, landing).
            hovers = [k for k, h in enumerate(held) if h and self.legs[k].kind is LegKind.HOVER]
            k = hovers[0] if hovers else 0
            raise self._refuse(k, "cannot hold position over {it} in", cap)

    def cruise_m_s(self, unit: tuple[float, float], commanded: float, v_e: float) -> float:
        """A horizontal leg's cruise speed: v_e in still air, min(v_e, g) in a wind."""
        if self.cap is None or self.wind.calm:
            return v_e
        g = ground_speed_sideslip_m_s(
            unit, commanded, self.wind.towards_m_s, self.cap, self.sideslip
        )
        return v_e if g is None else min(v_e, g)  # None: refused by check() at the gust


def corner_speed_m_s(p: AutopilotParams, v: float, theta_rad: float) -> float:
    """The time-equivalent speed at a waypoint passed without stopping (turn theta)."""
    if theta_rad < 1e-3:
        return v
    reverse = p.corner_reverse_m_s * max(0.0, -math.cos(theta_rad))
    if theta_rad > math.pi - 1e-3 or p.corner_speed_90_m_s == 0:
        return -reverse
    cot = 1.0 / math.tan(theta_rad / 2)
    return float(min(v, p.corner_speed_90_m_s * cot**p.corner_exponent) - reverse)


def leg_times_s(
    legs: Sequence[Leg],
    params: AutopilotParams,
    horizontal_speed_m_s: float,
    vertical_speed_m_s: float,
    wind: Wind = STILL_AIR,
    sensor_ids: Sequence[str] = (),
) -> list[float]:
    """Each leg's expected time, in order, in ``wind`` (``sensor_ids``: Problem.sensors' ids,
    to name the sensor in an error about a leg the wind forbids)."""
    p = params
    climb = p.climb_speed_m_s or vertical_speed_m_s
    descent = p.descent_speed_m_s or vertical_speed_m_s
    v_e = horizontal_speed_m_s * (p.cruise_factor - p.cruise_drag_s_m * horizontal_speed_m_s)
    n = len(legs)

    def flown_through(k: int) -> bool:
        return legs[k].kind is LegKind.HOVER and legs[k].hover_s <= p.pass_hover_max_s

    def neighbour(k: int, step: int) -> Leg | None:
        j = k + step
        while 0 <= j < n and flown_through(j):
            j += step
        return legs[j] if 0 <= j < n and _horizontal(legs[j]) else None

    air = _InWind(wind, p.max_airspeed_m_s, legs, sensor_ids, p.sideslip_exponent)
    holds = (LegKind.TAKEOFF, LegKind.LAND)
    air.check(
        [
            leg.kind in holds or (leg.kind is LegKind.HOVER and not flown_through(k))
            for k, leg in enumerate(legs)
        ]
    )
    out = []
    for k, leg in enumerate(legs):
        match leg.kind:
            case LegKind.HOVER:
                if flown_through(k):
                    out.append(0.0)
                else:
                    after_transit = k > 0 and _horizontal(legs[k - 1])
                    out.append(leg.hover_s + (p.hover_settle_s if after_transit else 0.0))
            case LegKind.TAKEOFF:
                out.append(_takeoff_s(leg.vertical_m, p, climb))
            case LegKind.LAND:
                out.append(_landing_s(leg.vertical_m, p, descent))
            case LegKind.DIVE:
                out.append(profile_time_s(leg.vertical_m, descent, p.vertical_accel_m_s2))
            case LegKind.CLIMB:
                out.append(
                    profile_time_s(leg.vertical_m, climb, p.vertical_accel_m_s2) + p.climb_settle_s
                )
            case _:
                vertical = profile_time_s(
                    leg.vertical_m,
                    climb if leg.end[2] > leg.start[2] else descent,
                    p.vertical_accel_m_s2,
                )
                if not _horizontal(leg):
                    out.append(vertical)
                    continue
                here = _unit(leg)
                v_leg = air.cruise_m_s(here, horizontal_speed_m_s, v_e)
                ends = []
                for other in (neighbour(k, -1), neighbour(k, +1)):
                    if other is None:
                        ends.append(0.0)
                        continue
                    there = _unit(other)
                    cos = max(-1.0, min(1.0, here[0] * there[0] + here[1] * there[1]))
                    ends.append(corner_speed_m_s(p, v_leg, math.acos(cos)))
                t = leg_time_s(leg.horizontal_m, v_leg, ends[0], ends[1], p.horizontal_accel_m_s2)
                out.append(max(t, vertical))
    return out


def expected_time_s(
    legs: Sequence[Leg],
    params: AutopilotParams,
    horizontal_speed_m_s: float,
    vertical_speed_m_s: float,
    wind: Wind = STILL_AIR,
    sensor_ids: Sequence[str] = (),
) -> float:
    """One vehicle's legs (a mission as written, turned into legs) as an autopilot flies them,
    in ``wind`` (still air by default)."""
    times = leg_times_s(legs, params, horizontal_speed_m_s, vertical_speed_m_s, wind, sensor_ids)
    return sum(times)


@dataclass(frozen=True)
class DirectionTime:
    """A fleet's longest expected mission in a wind from one direction."""

    from_deg: float
    longest_s: float | None
    """None: some leg or hover cannot be flown in that wind (``refusal`` says which, why)."""
    refusal: str | None = None


@dataclass(frozen=True)
class WindSweep:
    """A fleet's missions flown in still air, in the plan's wind, and in a wind of the same
    speed and gust from each direction in turn (``directions``, by from_deg, the plan's own
    among them)."""

    wind: Wind
    still_air_s: float
    planned_s: float
    """The longest mission in the plan's wind: the largest expected_flight_time_s."""
    directions: tuple[DirectionTime, ...]

    @property
    def refused(self) -> tuple[DirectionTime, ...]:
        """The directions from which some leg or hover cannot be flown."""
        return tuple(d for d in self.directions if d.longest_s is None)

    @property
    def worst(self) -> DirectionTime:
        """The direction that makes the longest mission longest, among those it can be
        flown from (the plan's own is one: it was refused otherwise); the first on a tie."""
        flown = [d for d in self.directions if d.longest_s is not None]
        return max(flown, key=lambda d: d.longest_s or 0.0)


def sweep_directions_deg(own_deg: float, step_deg: float = 10.0) -> tuple[float, ...]:
    """Every ``step_deg`` round the compass from 0, plus ``own_deg``, in order.

    >>> sweep_directions_deg(255.0, 90.0)
    (0.0, 90.0, 180.0, 255.0, 270.0)
    """
    if not 0 < step_deg <= 360:
        raise ValueError(f"step_deg must be in (0, 360], got {step_deg!r}")
    grid = {k * step_deg for k in range(math.ceil(360.0 / step_deg - 1e-9))}
    return tuple(sorted(grid | {own_deg}))


def wind_sweep(
    legs: Sequence[Sequence[Leg]],
    params: AutopilotParams,
    horizontal_speed_m_s: float,
    vertical_speed_m_s: float,
    wind: Wind,
    sensor_ids: Sequence[str] = (),
    step_deg: float = 10.0,
) -> WindSweep:
    """The longest of the vehicles' ``legs`` (one sequence per mission) as ``expected_time_s``
    flies them in still air, in ``wind``, and in ``wind`` turned to blow from each of
    ``sweep_directions_deg(wind.from_deg, step_deg)``. A direction in which a leg or a hover
    cannot be flown is kept with its reason, not raised; ``wind`` itself raises (a plan in
    it is refused before this is asked)."""

    def longest_s(air: Wind) -> float:
        return max(
            (
                expected_time_s(
                    vehicle, params, horizontal_speed_m_s, vertical_speed_m_s, air, sensor_ids
                )
                for vehicle in legs
            ),
            default=0.0,
        )

    planned = longest_s(wind)
    directions = []
    for from_deg in sweep_directions_deg(wind.from_deg, step_deg):
        if from_deg == wind.from_deg:
            directions.append(DirectionTime(from_deg, planned))
            continue
        try:
            directions.append(DirectionTime(from_deg, longest_s(replace(wind, from_deg=from_deg))))
        except ScenarioError as refused:
            directions.append(DirectionTime(from_deg, None, str(refused)))
    return WindSweep(wind, longest_s(STILL_AIR), planned, tuple(directions))
