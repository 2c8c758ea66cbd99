"""A fleet's flight plan in local metres: per vehicle, its ordered legs and what they take.

Every leg is straight: horizontal at the cruise altitude (transit, return), vertical (take-off,
dive, climb, land) or a hover in place with a duration. Times follow the paper's model:
horizontal legs at v_f, vertical legs at v_h, hovers as written.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import StrEnum

from ftpgcs.planning.problem import Fleet

Point = tuple[float, float, float]
"""(east_m, north_m, up_m): metres from the base station, up from the ground at the base."""


class LegKind(StrEnum):
    TAKEOFF = "takeoff"  # vertical, from the base to the cruise altitude
    TRANSIT = "transit"  # horizontal at the cruise altitude
    DIVE = "dive"  # vertical, down to a hover altitude
    HOVER = "hover"  # in place, for hover_s
    CLIMB = "climb"  # vertical, back up to the cruise altitude
    RETURN = "return"  # horizontal, back over the base
    LAND = "land"  # vertical, down to the base
    CORNER = "corner"  # a waypoint passed without stopping, as flown: the chord that cuts it


@dataclass(frozen=True)
class Leg:
    kind: LegKind
    start: Point
    end: Point
    hover_s: float = 0.0
    sensor: int | None = None
    """Index (into Problem.sensors) of the sensor a dive, hover or climb serves."""

    @property
    def horizontal_m(self) -> float:
        return math.hypot(self.end[0] - self.start[0], self.end[1] - self.start[1])

    @property
    def vertical_m(self) -> float:
        return abs(self.end[2] - self.start[2])

    def duration_s(self, fleet: Fleet) -> float:
        """Time in the paper's model; a leg that moves both ways flies both axes at once."""
        if self.kind is LegKind.HOVER:
            return self.hover_s
        return max(
            self.horizontal_m / fleet.horizontal_speed_m_s,
            self.vertical_m / fleet.vertical_speed_m_s,
        )


@dataclass(frozen=True)
class VehiclePlan:
    legs: tuple[Leg, ...]
    predicted_time_s: float
    collected: dict[int, float] = field(default_factory=dict)
    """Data this vehicle gathers from each sensor it serves, by sensor index (the evaluator's)."""

    def hovers(self) -> list[Leg]:
        return [leg for leg in self.legs if leg.kind is LegKind.HOVER]


@dataclass(frozen=True)
class FlightPlan:
    algorithm: str
    vehicles: tuple[VehiclePlan, ...]
    lower_bound_s: float
    """A provable lower bound on the optimal makespan (see bounds.py)."""
    paper_lower_bound_s: float
    """The bound as the paper's Section VI computes it, for comparing with its figures."""
    notes: tuple[str, ...] = ()
    position_error_m: float = 0.0
    """The robustness margin it was planned with: every disk shrunk by this much."""

    @property
    def max_time_s(self) -> float:
        return max(v.predicted_time_s for v in self.vehicles)

    @property
    def min_time_s(self) -> float:
        return min(v.predicted_time_s for v in self.vehicles)


def vehicle_time_s(legs: tuple[Leg, ...] | list[Leg], fleet: Fleet) -> float:
    return sum(leg.duration_s(fleet) for leg in legs)


def sensor_order(legs: Sequence[Leg]) -> list[int]:
    """The sensors ``legs`` serve (dive, hover, climb), in the order they first serve them."""
    return list(dict.fromkeys(leg.sensor for leg in legs if leg.sensor is not None))
