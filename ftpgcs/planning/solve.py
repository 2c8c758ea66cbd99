"""The planners by name, and the check every plan passes before anyone sees it."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from ftpgcs.errors import PlanningError
from ftpgcs.planning.bounds import lower_bound_s, paper_lower_bound_s
from ftpgcs.planning.evaluate import evaluate
from ftpgcs.planning.ftpm import split_tour
from ftpgcs.planning.ftpsa import ftpsa_tour
from ftpgcs.planning.plan import FlightPlan, Leg, LegKind, VehiclePlan
from ftpgcs.planning.pps import FloatArray, pps_lower_bound, ppsa
from ftpgcs.planning.problem import Problem
from ftpgcs.planning.radio import hover_rate
from ftpgcs.planning.route import Stop, legs_for

Planner = Callable[[Problem], FlightPlan]


def plan_ftpsa(problem: Problem) -> FlightPlan:
    """The paper's Algorithm 2: one copter flies every visit (the fleet size is ignored)."""
    single = problem.with_vehicles(1)
    pps = ppsa(single)
    tour = ftpsa_tour(single, pps)
    return certify(single, "ftpsa", [list(tour.stops)], paper_lower_bound_s(single, pps.time_s))


def plan_ftpm(problem: Problem) -> FlightPlan:
    """The paper's Algorithm 3: FTPSA's tour cut into m pieces of equal virtual length."""
    return plan_ftpm_fleets(problem, [problem.fleet.vehicles])[problem.fleet.vehicles]


def plan_ftpm_fleets(problem: Problem, fleet_sizes: Sequence[int]) -> dict[int, FlightPlan]:
    """FTPM for several fleet sizes at once: PPSA and the FTPSA tour do not depend on m."""
    pps = ppsa(problem)
    tour = ftpsa_tour(problem, pps)
    visit_bounds = pps_lower_bound(problem)
    plans = {}
    for m in fleet_sizes:
        sized = problem.with_vehicles(m)
        routes = split_tour(tour, sized.fleet, m)
        paper_bound = paper_lower_bound_s(sized, pps.time_s)
        plans[m] = certify(sized, "ftpm", routes, paper_bound, visit_bounds)
    return plans


ALGORITHMS: dict[str, Planner] = {"ftpm": plan_ftpm, "ftpsa": plan_ftpsa}


def plan(problem: Problem, algorithm: str = "ftpm") -> FlightPlan:
    """Plan the fleet's flights with the named algorithm."""
    try:
        planner = ALGORITHMS[algorithm]
    except KeyError:
        from ftpgcs.errors import InputError

        known = ", ".join(sorted(ALGORITHMS))
        raise InputError(f"unknown algorithm {algorithm!r} (known: {known})") from None
    return planner(problem)


def certify(
    problem: Problem,
    algorithm: str,
    routes: Sequence[Sequence[Stop]],
    paper_bound_s: float,
    visit_bounds_s: FloatArray | None = None,
) -> FlightPlan:
    """Turn routes into legs, fly them in the evaluator, and make sure every byte is in.

    The planners count in-flight data low, so a shortfall should not happen; where the model
    is stretched (a base under a disk) the hover that serves the sensor is lengthened to
    cover it, and the plan says so in its notes. A sensor nobody hovers at is an error.
    """
    fleet = problem.fleet
    legs = [list(legs_for(route, fleet)) for route in routes]
    notes: list[str] = []
    result = evaluate(problem, legs)
    for i in result.short:
        missing = float(result.required[i] - result.total[i])
        best: tuple[float, int, int] | None = None
        for k, vehicle_legs in enumerate(legs):
            for j, leg in enumerate(vehicle_legs):
                if leg.kind is LegKind.HOVER and leg.sensor == i:
                    c = hover_rate(leg.start, problem.xy_m[i], problem.radio)
                    if best is None or c > best[0]:
                        best = (c, k, j)
        if best is None:
            raise PlanningError(
                f"{algorithm}: sensor {problem.sensors[i].id!r} is {missing:.6g} short and no "
                "vehicle hovers there"
            )
        c, k, j = best
        leg = legs[k][j]
        legs[k][j] = replace(leg, hover_s=leg.hover_s + missing / c * (1 + 1e-6))
        notes.append(
            f"hover at sensor {problem.sensors[i].id!r} lengthened by {missing / c:.3g} s "
            "to cover a shortfall of the in-flight estimate"
        )
    if notes:
        result = evaluate(problem, legs)
        if result.short:
            ids = ", ".join(problem.sensors[i].id for i in result.short)
            raise PlanningError(f"{algorithm}: data still missing after repair: {ids}")
    vehicles = tuple(
        VehiclePlan(
            tuple(vehicle_legs),
            result.vehicle_time_s[k],
            {int(i): float(result.collected[k, i]) for i in np.flatnonzero(result.collected[k])},
        )
        for k, vehicle_legs in enumerate(legs)
    )
    return FlightPlan(
        algorithm,
        vehicles,
        lower_bound_s(problem, visit_bounds_s),
        paper_bound_s,
        tuple(notes),
    )


def legs_of(plan: FlightPlan) -> list[tuple[Leg, ...]]:
    return [v.legs for v in plan.vehicles]
