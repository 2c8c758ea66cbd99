"""The planners by name, and the check every plan passes before anyone sees it."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from ftpgcs.errors import InputError
from ftpgcs.planning.balanced import balanced_split
from ftpgcs.planning.bounds import lower_bound_s, paper_lower_bound_s
from ftpgcs.planning.ftpm import split_tour
from ftpgcs.planning.ftpsa import ftpsa_tour
from ftpgcs.planning.hovers import fit_hovers
from ftpgcs.planning.plan import FlightPlan, VehiclePlan
from ftpgcs.planning.pps import BOUNDED_GRID_N, FloatArray, paper_grid, pps_lower_bound, ppsa
from ftpgcs.planning.problem import Problem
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


def plan_balanced(problem: Problem) -> FlightPlan:
    """FTPSA's tour split for the shortest longest mission (balanced.py); never worse than
    FTPM on the same tour: where FTPM's split (which may share a hover) is shorter, it is kept.
    PPSA runs on a grid that stops growing past BOUNDED_GRID_N sensors (pps.py).
    """
    pps = ppsa(problem, paper_grid(problem, min(problem.n, BOUNDED_GRID_N)))
    tour = ftpsa_tour(problem, pps)
    visit_bounds = pps_lower_bound(problem)
    paper_bound = paper_lower_bound_s(problem, pps.time_s)
    m = problem.fleet.vehicles
    balanced = certify(
        problem, "balanced", balanced_split(tour, problem, m), paper_bound, visit_bounds
    )
    ftpm = certify(problem, "ftpm", split_tour(tour, problem.fleet, m), paper_bound, visit_bounds)
    if ftpm.max_time_s < balanced.max_time_s:
        note = "balanced: FTPM's split of the same tour was shorter and is kept"
        return replace(ftpm, algorithm="balanced", notes=(*ftpm.notes, note))
    return balanced


ALGORITHMS: dict[str, Planner] = {
    "ftpm": plan_ftpm,
    "ftpsa": plan_ftpsa,
    "balanced": plan_balanced,
}


def plan(problem: Problem, algorithm: str = "ftpm") -> FlightPlan:
    """Plan the fleet's flights with the named algorithm."""
    try:
        planner = ALGORITHMS[algorithm]
    except KeyError:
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
    """Turn routes into legs, set the hovers by formula (14), and fly them in the evaluator.

    A hover the flight legs make unnecessary stays in the plan at 0 s: the mission builder
    may need it once coordinates are rounded to what an autopilot stores.

    The hovers come out no longer than the planner's, which counted in-flight data low.
    Where the model is stretched (a base under a disk) a hover may have to grow; the plan
    says so in its notes. A sensor left short with nobody hovering there is an error.
    """
    fleet = problem.fleet
    legs = [list(legs_for(route, fleet)) for route in routes]
    fitted = fit_hovers(problem, legs, keep_unneeded=True)
    result = fitted.result
    notes = tuple(
        f"hover at sensor {problem.sensors[i].id!r} is longer than {algorithm} planned: "
        "its in-flight estimate was high"
        for i in fitted.lengthened
    )
    vehicles = tuple(
        VehiclePlan(
            tuple(vehicle_legs),
            result.vehicle_time_s[k],
            {int(i): float(result.collected[k, i]) for i in np.flatnonzero(result.collected[k])},
        )
        for k, vehicle_legs in enumerate(fitted.legs)
    )
    return FlightPlan(
        algorithm,
        vehicles,
        lower_bound_s(problem, visit_bounds_s),
        paper_bound_s,
        notes,
        problem.position_error_m,
    )
