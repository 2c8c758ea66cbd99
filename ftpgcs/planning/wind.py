"""The wind a plan is made for, and the ground speed a copter makes along a leg in it.

A copter flies a mission at a commanded *ground* speed v: its position controller leans into
the wind so that the track over the ground is the one drawn. What it cannot do is fly faster
through the air than its lean angle and drag allow, ``max_airspeed_m_s`` (v_air_max, one per
firmware, see ``ftpgcs.autopilots``). The wind triangle, along a leg of unit heading u in a
wind w (the vector the air moves *towards*):

    airspeed vector a = g u - w,    |a| <= v_air_max,

so the copter makes the largest ground speed g <= v with |g u - w| <= v_air_max. Squared,
g^2 - 2 g (u.w) + |w|^2 - v_air_max^2 <= 0, whose roots are

    g = u.w +- sqrt(v_air_max^2 - |w x u|^2).

Where the cross wind |w x u| alone exceeds v_air_max, or the larger root is <= 0 (a head
wind stronger than the copter), the leg cannot be flown: ``ground_speed_m_s`` gives None.
A copter holds a hover iff |w| <= v_air_max (it hovers at airspeed |w|, and a held hover
costs no extra time); climbs and descents are taken as in still air.

The gust: times are computed at the mean wind (a gust is short, and the time lost against one
is won back when it eases), while whether a leg or a hover can be flown at all is judged at
the gust (``Wind.peak_m_s``, blowing from the same direction): a copter that cannot hold its
track or its hover in a gust is blown off it, and the data-collection disk may be lost. So a
plan is kept only if it can be flown through the gust, and its time is that of the mean wind.

>>> w = Wind(10.0, 270.0)  # from the west: the air moves east
>>> [round(c, 9) + 0.0 for c in w.towards_m_s]
[10.0, 0.0]
>>> ground_speed_m_s((1.0, 0.0), 8.0, w.towards_m_s, 12.0)  # downwind: as commanded
8.0
>>> ground_speed_m_s((-1.0, 0.0), 8.0, w.towards_m_s, 12.0)  # upwind: 12 - 10
2.0
>>> ground_speed_m_s((-1.0, 0.0), 8.0, w.towards_m_s, 9.0) is None  # a head wind too strong
True
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ftpgcs.errors import ScenarioError

Vector = tuple[float, float]
"""East, north metres (per second)."""


def _number(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ScenarioError(f"must be a number, got {value!r}", field=f"wind.{name}")
    if not math.isfinite(value):
        raise ScenarioError(f"must be a finite number, got {value!r}", field=f"wind.{name}")
    return float(value)


@dataclass(frozen=True)
class Wind:
    """A steady horizontal wind, as a forecast gives it: its speed and where it blows FROM
    (0 = from the north, 90 = from the east), with an optional gust speed (None: no gusts).
    The default is still air."""

    speed_m_s: float = 0.0
    from_deg: float = 0.0
    gust_m_s: float | None = None

    def __post_init__(self) -> None:
        speed = _number("speed_m_s", self.speed_m_s)
        if speed < 0:
            raise ScenarioError(f"must be >= 0, got {speed:g}", field="wind.speed_m_s")
        direction = _number("from_deg", self.from_deg)
        if not 0.0 <= direction < 360.0:
            raise ScenarioError(
                f"must be in [0, 360) degrees (where the wind blows from, 0 = north), "
                f"got {direction:g}",
                field="wind.from_deg",
            )
        if self.gust_m_s is not None:
            gust = _number("gust_m_s", self.gust_m_s)
            if gust < speed:
                raise ScenarioError(
                    f"must be >= wind.speed_m_s ({speed:g}), got {gust:g}", field="wind.gust_m_s"
                )

    @property
    def calm(self) -> bool:
        """Still air: times, plans and files are those made without a wind."""
        return self.speed_m_s == 0.0

    @property
    def peak_m_s(self) -> float:
        """The strongest wind to hold against: the gust, else the mean."""
        return self.speed_m_s if self.gust_m_s is None else self.gust_m_s

    def _towards(self, speed_m_s: float) -> Vector:
        # A wind FROM the north moves the air south: the vector points away from from_deg.
        bearing = math.radians(self.from_deg)
        return (-speed_m_s * math.sin(bearing), -speed_m_s * math.cos(bearing))

    @property
    def towards_m_s(self) -> Vector:
        """The mean wind as the velocity of the air, east and north metres per second."""
        return self._towards(self.speed_m_s)

    @property
    def peak_towards_m_s(self) -> Vector:
        """The gust (or the mean wind, without one) as the velocity of the air."""
        return self._towards(self.peak_m_s)

    def describe(self) -> str:
        """The wind in words, for messages: 'a 14 m/s wind from 270 deg (gusts 18 m/s)'."""
        gust = "" if self.gust_m_s is None else f" (gusts {self.gust_m_s:g} m/s)"
        speed = f"{self.speed_m_s:g}"
        # Said aloud, 8..., 11 and 18 begin with a vowel: "an 8 m/s wind", "an 11 m/s wind".
        article = "an" if speed.startswith("8") or speed.split(".")[0] in ("11", "18") else "a"
        return f"{article} {speed} m/s wind from {self.from_deg:g} deg{gust}"


STILL_AIR = Wind()


@dataclass(frozen=True)
class Airframe:
    """What of the firmware's flight model the planners need in a wind (its
    ``AutopilotParams``' values of the same names, planning/flight_time.py): the airspeed
    cap and its sideslip gain, and the still-air cruise v_e = v (cruise_factor -
    cruise_drag_s_m v). The default knows no cap: a wind then changes no planner's time."""

    max_airspeed_m_s: float | None = None
    sideslip_exponent: float = 0.0
    cruise_factor: float = 1.0
    cruise_drag_s_m: float = 0.0

    def cruise_m_s(self, commanded_m_s: float) -> float:
        """The still-air cruise v_e at a commanded speed (as flight_time.leg_times_s has it)."""
        return commanded_m_s * (self.cruise_factor - self.cruise_drag_s_m * commanded_m_s)

    def slowdown(self, unit: Vector, commanded_m_s: float, wind: Wind) -> float:
        """How much longer a leg of heading ``unit`` cruises in ``wind`` than in still air:
        v_e / min(v_e, g), g the wind-triangle ground speed (at the mean wind, with the
        sideslip gain), exactly as flight_time.py cruises such a leg. 1.0 in still air or
        without a cap; inf where no g > 0 exists (the leg cannot be flown)."""
        if self.max_airspeed_m_s is None or wind.calm:
            return 1.0
        v_e = self.cruise_m_s(commanded_m_s)
        g = ground_speed_sideslip_m_s(
            unit, commanded_m_s, wind.towards_m_s, self.max_airspeed_m_s, self.sideslip_exponent
        )
        if g is None or g <= 0.0:
            return math.inf
        return v_e / min(v_e, g)


NO_AIRFRAME = Airframe()


def ground_speed_m_s(
    unit: Vector, commanded_m_s: float, wind_m_s: Vector, max_airspeed_m_s: float
) -> float | None:
    """The ground speed along heading ``unit`` (a unit vector) of a copter commanded to
    ``commanded_m_s`` over the ground, in the air velocity ``wind_m_s``, flying at most
    ``max_airspeed_m_s`` through the air: the largest g <= commanded with |g u - w| <= the
    cap. None: no g > 0 exists (a head or cross wind stronger than the copter), or the wind
    pushes it faster than commanded even at the cap (it cannot keep to its track's speed).

    >>> ground_speed_m_s((0.0, 1.0), 10.0, (6.0, 0.0), 10.0)  # a cross wind: sqrt(100 - 36)
    8.0
    >>> ground_speed_m_s((0.0, 1.0), 10.0, (0.0, 0.0), 12.0)  # still air, as commanded
    10.0
    """
    along = unit[0] * wind_m_s[0] + unit[1] * wind_m_s[1]
    across = unit[0] * wind_m_s[1] - unit[1] * wind_m_s[0]
    room = max_airspeed_m_s * max_airspeed_m_s - across * across
    if room < 0:
        return None
    root = math.sqrt(room)
    fastest, slowest = along + root, along - root
    if fastest <= 0 or slowest > commanded_m_s:
        return None
    return min(commanded_m_s, fastest)


def airspeed_cap_m_s(
    air_along_m_s: float, air_across_m_s: float, max_airspeed_m_s: float, sideslip_exponent: float
) -> float:
    """The airspeed limit for an air velocity at sideslip b to the track (its components along
    and across it): ``max_airspeed_m_s`` (cos^4 b + sin^4 b)^-exponent.

    Why: ArduCopter SITL's drag is per body axis and the copter faces along its track, so it
    flies faster through the air when the air comes at it from the side (fitted on SITL's legs
    in wind, exponent 0.17: 11.6 m/s at b = 45 deg for 10.3 head-on). Exponent 0: one limit
    whatever the sideslip.

    >>> airspeed_cap_m_s(5.0, 0.0, 10.3, 0.17), airspeed_cap_m_s(0.0, 5.0, 10.3, 0.17)
    (10.3, 10.3)
    >>> round(airspeed_cap_m_s(1.0, 1.0, 10.3, 0.17), 2)
    11.59
    """
    square = air_along_m_s * air_along_m_s + air_across_m_s * air_across_m_s
    if sideslip_exponent == 0.0 or square == 0.0:
        return max_airspeed_m_s
    # cos^4 + sin^4 = 1 - 2 cos^2 sin^2, from the components without an angle.
    mixed = 2.0 * air_along_m_s * air_along_m_s * air_across_m_s * air_across_m_s / square**2
    return max_airspeed_m_s * float((1.0 - mixed) ** -sideslip_exponent)


def ground_speed_sideslip_m_s(
    unit: Vector,
    commanded_m_s: float,
    wind_m_s: Vector,
    max_airspeed_m_s: float,
    sideslip_exponent: float,
) -> float | None:
    """``ground_speed_m_s`` with the airspeed limit growing with sideslip
    (``airspeed_cap_m_s``): the largest g <= commanded with |g u - w| <= cap(b(g)).

    The isotropic answer flies within it (the cap is never below ``max_airspeed_m_s``), so the
    search starts there and bisects up to the commanded speed. None where the isotropic
    triangle has no answer: whether a leg can be flown at all is judged without the sideslip
    gain (the conservative side, at the gust).

    >>> ground_speed_sideslip_m_s((0.0, 1.0), 8.0, (10.0, 0.0), 10.3, 0.0) == ground_speed_m_s(
    ...     (0.0, 1.0), 8.0, (10.0, 0.0), 10.3)
    True
    >>> round(ground_speed_sideslip_m_s((0.0, 1.0), 8.0, (10.0, 0.0), 10.3, 0.17), 2)
    4.1
    """
    low = ground_speed_m_s(unit, commanded_m_s, wind_m_s, max_airspeed_m_s)
    if low is None or sideslip_exponent == 0.0 or low >= commanded_m_s:
        return low
    along = unit[0] * wind_m_s[0] + unit[1] * wind_m_s[1]
    across = unit[0] * wind_m_s[1] - unit[1] * wind_m_s[0]

    def flies(g: float) -> bool:
        # The air velocity seen along and across the track: g u - w.
        a_along, a_across = g - along, -across
        cap = airspeed_cap_m_s(a_along, a_across, max_airspeed_m_s, sideslip_exponent)
        return math.hypot(a_along, a_across) <= cap

    if flies(commanded_m_s):
        return commanded_m_s
    high = commanded_m_s
    for _ in range(50):  # to ~1e-15 of the commanded speed
        middle = 0.5 * (low + high)
        low, high = (middle, high) if flies(middle) else (low, middle)
    return low


def holds_hover(wind_m_s: float, max_airspeed_m_s: float) -> bool:
    """Whether a copter holds its position in a wind of this speed (at airspeed = wind)."""
    return wind_m_s <= max_airspeed_m_s
