"""A vehicle's route as stops (waypoints and sensor visits), and the legs that fly it."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from ftpgcs.planning.plan import Leg, LegKind, Point
from ftpgcs.planning.problem import Fleet

_SAME_M = 1e-6


@dataclass(frozen=True)
class Stop:
    """A point at the cruise altitude to pass over; with a sensor, a visit that serves it.

    A visit dives straight down to ``hover_alt_m`` (no dive when it equals the cruise
    altitude), hovers ``hover_s`` (none when 0), and climbs back.
    """

    east_m: float
    north_m: float
    sensor: int | None = None
    hover_alt_m: float | None = None
    hover_s: float = 0.0


def legs_for(stops: Sequence[Stop], fleet: Fleet, start: Point | None = None) -> tuple[Leg, ...]:
    """Take off at the base, fly the stops in order at cruise altitude, return, land.

    A route with no stops is a vehicle that stays on the ground: no legs at all. With
    ``start``, the vehicle is already in the air there (a re-plan in flight): it goes
    straight up or down to the cruise altitude and on, and always returns and lands.
    """
    h = fleet.cruise_alt_m
    legs: list[Leg] = []
    if start is None:
        if not stops:
            return ()
        legs.append(Leg(LegKind.TAKEOFF, (0.0, 0.0, 0.0), (0.0, 0.0, h)))
    elif abs(start[2] - h) > _SAME_M:
        legs.append(Leg(LegKind.CLIMB, start, (start[0], start[1], h)))
    here: Point = (0.0, 0.0, h) if start is None else (start[0], start[1], h)
    for stop in stops:
        top: Point = (stop.east_m, stop.north_m, h)
        if math.dist(here, top) > _SAME_M:
            legs.append(Leg(LegKind.TRANSIT, here, top))
        here = top
        if stop.sensor is None:
            continue
        alt = h if stop.hover_alt_m is None else stop.hover_alt_m
        low: Point = (stop.east_m, stop.north_m, alt)
        dives = h - alt > _SAME_M
        if dives:
            legs.append(Leg(LegKind.DIVE, top, low, sensor=stop.sensor))
        if stop.hover_s > 0.0:
            at = low if dives else top
            legs.append(Leg(LegKind.HOVER, at, at, hover_s=stop.hover_s, sensor=stop.sensor))
        if dives:
            legs.append(Leg(LegKind.CLIMB, low, top, sensor=stop.sensor))
    home: Point = (0.0, 0.0, h)
    if math.dist(here, home) > _SAME_M:
        legs.append(Leg(LegKind.RETURN, here, home))
    legs.append(Leg(LegKind.LAND, home, (0.0, 0.0, 0.0)))
    return tuple(legs)


def stops_of(legs: Sequence[Leg], least_hover_s: float = 0.0) -> list[Stop]:
    """The stops ``legs_for`` made ``legs`` from (a route flown from the base): each transit's
    end a stop, a dive or hover there its visit. A visit keeps a hover of at least
    ``least_hover_s``, so that a fit of the hovers has a leg to size (0: as the legs say)."""
    stops: list[Stop] = []
    for leg in legs:
        if leg.kind is LegKind.TRANSIT:
            stops.append(Stop(leg.end[0], leg.end[1]))
        elif leg.kind in (LegKind.DIVE, LegKind.HOVER) and leg.sensor is not None:
            if not stops or (stops[-1].east_m, stops[-1].north_m) != leg.start[:2]:
                stops.append(Stop(leg.start[0], leg.start[1]))  # a visit right over the base
            last = stops[-1]
            alt = leg.end[2] if leg.kind is LegKind.DIVE else leg.start[2]
            hover = max(leg.hover_s, last.hover_s, least_hover_s)
            stops[-1] = Stop(last.east_m, last.north_m, leg.sensor, alt, hover)
    return stops
