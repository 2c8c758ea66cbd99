"""The air a simulated copter flies in: its ground speed along a leg, and its drift past its limit.

The copter's position controller leans into the wind to keep to its track at the commanded
ground speed; what it cannot do is fly faster through the air than ``max_airspeed_m_s``. The
ground speed along a leg is the planner's wind triangle (``ftpgcs.planning.wind``: one model
of it, so that the simulated flight and the expected time are of the same copter), sideslip
included. Past the limit (a wind stronger than the copter) a hover is not held: the copter,
leaning into the wind at full airspeed, is blown downwind at the difference, and so is it on
a leg the triangle says cannot be flown. Calm air changes nothing: a copter without ``Air``
or in a calm one flies as in still air, to the bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ftpgcs.planning.wind import ground_speed_sideslip_m_s

Vec2 = tuple[float, float]


@dataclass(frozen=True)
class Air:
    """A steady uniform wind (``wind_m_s``: the velocity of the air, east and north m/s) and
    the copter's limit in it (``max_airspeed_m_s``, with the firmware's sideslip exponent)."""

    wind_m_s: Vec2
    max_airspeed_m_s: float
    sideslip_exponent: float = 0.0

    def __post_init__(self) -> None:
        if not all(math.isfinite(c) for c in self.wind_m_s):
            raise ValueError(f"Air.wind_m_s: must be finite, got {self.wind_m_s}")
        if not (math.isfinite(self.max_airspeed_m_s) and self.max_airspeed_m_s > 0):
            raise ValueError(f"Air.max_airspeed_m_s: must be > 0, got {self.max_airspeed_m_s}")

    @property
    def speed_m_s(self) -> float:
        return math.hypot(*self.wind_m_s)

    @property
    def calm(self) -> bool:
        return self.wind_m_s == (0.0, 0.0)

    @property
    def drift_m_s(self) -> Vec2 | None:
        """The copter's ground velocity where it cannot hold its position: downwind at the
        wind's excess over its airspeed limit; None while it holds (|w| <= the limit)."""
        speed = self.speed_m_s
        if speed <= self.max_airspeed_m_s:
            return None
        share = 1.0 - self.max_airspeed_m_s / speed
        return (self.wind_m_s[0] * share, self.wind_m_s[1] * share)

    def ground_speed_m_s(self, unit_xy: Vec2, commanded_m_s: float) -> float | None:
        """The ground speed along the horizontal heading ``unit_xy`` (a unit vector) at the
        commanded speed; None where the leg cannot be flown in this wind."""
        return ground_speed_sideslip_m_s(
            unit_xy, commanded_m_s, self.wind_m_s, self.max_airspeed_m_s, self.sideslip_exponent
        )
