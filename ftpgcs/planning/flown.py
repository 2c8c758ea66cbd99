"""A fleet's legs as a real copter flies them: corners cut, and the hovers it needs as stops.

The robustness model (corners.py) has the copter cut every waypoint it passes without
stopping. A hover point whose data the flight legs gather is passed by, so its corner is
cut and some of that data is lost; the sensors left short then need a real stop there. This
fits that: every hover point is first taken as passed by, the hovers the data still needs
become stops, and the fit repeats on the new geometry until no new stop is needed (a stop
only ever adds data, so it ends). mission.build_missions runs it on the missions' own legs;
the default planner runs it to rank its candidate plans as they will fly.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

from ftpgcs.planning.corners import cut_corners
from ftpgcs.planning.hovers import FittedHovers, fit_hovers
from ftpgcs.planning.plan import Leg, LegKind
from ftpgcs.planning.problem import Problem
from ftpgcs.planning.route import Stop, legs_for
from ftpgcs.planning.travel import leg_s

MAX_FIT_ROUNDS = 6


@dataclass(frozen=True)
class FlownFit:
    stops: tuple[frozenset[int], ...]
    """Per vehicle, the indices of its hover legs that are real stops."""
    hover_s: dict[tuple[int, int], float]
    """Hover each stop needs, by (vehicle, hover leg index); rounded by ``round_up``."""
    fitted: FittedHovers
    """The last fit, on the cut legs."""


def fit_stops(
    problem: Problem,
    fleet_legs: Sequence[Sequence[Leg]],
    acceptance_radius_m: float,
    round_up: Callable[[float], float] = float,
) -> FlownFit:
    """Which hover points must be stops, and for how long, with every other corner cut."""
    hovers = [{j for j, leg in enumerate(legs) if leg.kind is LegKind.HOVER} for legs in fleet_legs]
    stops: list[set[int]] = [set() for _ in fleet_legs]
    hover_s: dict[tuple[int, int], float] = {}
    fitted: FittedHovers | None = None
    for _ in range(MAX_FIT_ROUNDS):
        cut = [
            cut_corners(legs, acceptance_radius_m, hovers[k] - stops[k])
            for k, legs in enumerate(fleet_legs)
        ]
        fitted = fit_hovers(problem, [legs for legs, _ in cut], round_up, keep_unneeded=True)
        hover_s = {(k, cut[k][1][j]): s for (k, j), s in fitted.hover_s.items()}
        grown = False
        for (k, j), s in hover_s.items():
            if s > 0 and j not in stops[k]:
                stops[k].add(j)
                grown = True
        if not grown:
            break
    assert fitted is not None
    return FlownFit(tuple(frozenset(s) for s in stops), hover_s, fitted)


def flown_times_s(problem: Problem, fleet_legs: Sequence[Sequence[Leg]]) -> list[float]:
    """Each vehicle's time in the paper's model as ``problem.flight`` flies it: its legs (in
    ``problem.wind``, travel.leg_s), every stop held as the autopilot holds it, every other
    hover point flown through."""
    rules = problem.flight
    fit = fit_stops(problem, fleet_legs, rules.acceptance_radius_m)
    times = []
    for k, legs in enumerate(fleet_legs):
        total = 0.0
        for j, leg in enumerate(legs):
            if leg.kind is LegKind.HOVER:
                if j in fit.stops[k]:
                    total += rules.stop_s(fit.hover_s.get((k, j), 0.0))
                continue
            total += leg_s(problem, leg)
        times.append(total)
    return times


DEEPEN_STEP_M = 2.0
_DEEPEN_ROUNDS = 6


def deepen_stops(
    problem: Problem, routes: Sequence[Sequence[Stop]], worth_s: float
) -> list[list[Stop]]:
    """The routes with every visit that would be a short stop moved deeper into its disk.

    A stop costs the copter its braking and acceleration besides the hover, so a visit that
    must be a stop (fit_stops) for less than ``worth_s`` of hovering is moved DEEPEN_STEP_M
    towards its sensor, where the legs through it gather more; repeated while some such stop
    is left (a stop may need no hover at all: passing by gathered too little, stopping there
    enough).
    The caller compares the result with the routes given: deeper legs are longer.
    """
    fleet = problem.fleet
    out = [list(r) for r in routes]
    for _ in range(_DEEPEN_ROUNDS):
        legs = [legs_for(r, fleet) for r in out]
        fit = fit_stops(problem, legs, problem.flight.acceptance_radius_m)
        moved = False
        for k, route in enumerate(out):
            short = {
                legs[k][j].sensor for j in fit.stops[k] if fit.hover_s.get((k, j), 0.0) < worth_s
            }
            for s, stop in enumerate(route):
                if stop.sensor is None or stop.sensor not in short:
                    continue
                cx, cy = problem.xy_m[stop.sensor]
                dx, dy = stop.east_m - cx, stop.north_m - cy
                rho = math.hypot(dx, dy)
                if rho <= 1e-6:
                    continue
                scale = max(rho - DEEPEN_STEP_M, 0.0) / rho
                route[s] = replace(stop, east_m=cx + dx * scale, north_m=cy + dy * scale)
                moved = True
        if not moved:
            break
    return out
