"""The planners by name, and the check every plan passes before anyone sees it."""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import replace

import numpy as np

from ftpgcs.errors import InputError
from ftpgcs.planning.balanced import balanced_split
from ftpgcs.planning.bounds import lower_bound_s, paper_lower_bound_s
from ftpgcs.planning.depths import settle_depths
from ftpgcs.planning.flown import deepen_stops, flown_times_s
from ftpgcs.planning.ftpm import split_tour
from ftpgcs.planning.ftpsa import Tspn, ftpsa_tour
from ftpgcs.planning.hovers import fit_hovers
from ftpgcs.planning.plan import FlightPlan, VehiclePlan
from ftpgcs.planning.pps import (
    BOUNDED_GRID_N,
    FloatArray,
    PpsSolution,
    paper_grid,
    pps_lower_bound,
    ppsa,
)
from ftpgcs.planning.problem import Problem
from ftpgcs.planning.route import Stop, legs_for, stops_of
from ftpgcs.planning.sorties import (
    CAMPAIGN_SUFFIX,
    Campaign,
    SortieTime,
    base_side_visit,
    cut_route,
    relocate,
    schedule,
    timeline,
)
from ftpgcs.planning.tour import candidate_tours, lkh_tspn, retoured
from ftpgcs.planning.travel import legs_s, oriented, windy
from ftpgcs.planning.tspn import tspn_candidates
from ftpgcs.planning.vrp import (
    ROUTING_SHARES_OF_RADIUS,
    SMALL_FLEET,
    SMALL_FLEET_SHARES_OF_RADIUS,
    VRP_MAX_N,
    Reroute,
    RoutingModel,
    ShareCost,
    Visits,
    partitions,
    rebalance,
    routing_model,
)
from ftpgcs.planning.wind import STILL_AIR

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
    PPSA runs on a grid that stops growing past BOUNDED_GRID_N sensors (pps.py). Up to
    tspn.LEGACY_N sensors both of tspn.py's tours are split and the better plan kept.
    """
    pps = ppsa(problem, paper_grid(problem, min(problem.n, BOUNDED_GRID_N)))
    visit_bounds = pps_lower_bound(problem)
    paper_bound = paper_lower_bound_s(problem, pps.time_s)
    m = problem.fleet.vehicles
    best: FlightPlan | None = None
    # Each of tspn.py's tours: a shorter one does not always split into shorter missions.
    for candidate in tspn_candidates(problem.xy_m, problem.disk_radius_m, np.zeros(2)):
        tour = ftpsa_tour(problem, pps, lambda *_, tour=candidate: tour)
        routes = balanced_split(tour, problem, m)
        balanced = certify(problem, "balanced", routes, paper_bound, visit_bounds)
        routes = split_tour(tour, problem.fleet, m)
        ftpm = certify(problem, "ftpm", routes, paper_bound, visit_bounds)
        if ftpm.max_time_s < balanced.max_time_s:
            note = "balanced: FTPM's split of the same tour was shorter and is kept"
            balanced = replace(ftpm, algorithm="balanced", notes=(*ftpm.notes, note))
        if best is None or balanced.max_time_s < best.max_time_s:
            best = balanced
    assert best is not None
    return best


LARGE_FIELD_MOVES_PER_COPTER = 3
"""Above VRP_MAX_N sensors the moves off the longest route are capped at this many per
copter: each costs two tours of a share, and the first moves win the most (measured at
n = 1,000, m = 20: 40 moves -2.5 %, 80 moves -6.3 %, unbounded -6.5 %)."""

REBALANCE_MAX_N = 2000
"""Above this the moves are not tried at all: at n = 10,000 with m = 100, 114 moves took
16 s (a tour of a 100-sensor share each) and won 1.2 %."""

DEEPEN_WORTH_S = 3.0
"""A stop shorter than this costs more (braking, the hover, accelerating) than moving the
visit deeper until the legs gather its data (flown.deepen_stops)."""

CALM_HOVER_S = 1e-3
"""The least hover a visit of the still-air plan keeps when it is flown again in a wind: a
hover leg for the fit to size (it needs what it needed in still air: data does not depend on
the wind)."""

FTPM_CHECK_MAX_N = 150
"""Up to this many sensors plan_vrp also plans FTPM itself (its grid grows as n^2) and keeps
it when it is shorter; above, FTPM's split of plan_vrp's own tour stands in for it."""


TOUR_SPLITS_MIN_M = 5
"""From this many copters on (up to FTPM_CHECK_MAX_N sensors) no single tour is split: on the
bench's 21 fields with m >= 5 a split tour was never among the four best candidates (the
routing's partitions and the moves on them were), and the tours and their splits cost 0.3-0.4 s
of a 1.2-2.5 s plan."""


def _share(pps: PpsSolution, sensors: Sequence[int]) -> PpsSolution:
    """PPSA's result for some of the sensors: each visit depends only on its sensor's data."""
    idx = np.asarray(sensors, dtype=np.int64)
    return PpsSolution(
        pps.depth_m[idx], pps.dive_m[idx], pps.hover_s[idx], pps.time_s[idx], pps.flight_data[idx]
    )


def _fly_share(
    problem: Problem, pps: PpsSolution, sensors: Sequence[int], tspn: Tspn
) -> tuple[float, list[Stop]]:
    """One copter's route through some of the sensors, FTPSA-style (``tspn``'s tour of the
    share, PPSA's visits on it), and its exact time with the hovers the evaluator sizes: its
    copter alone on the field of its own sensors."""
    if not sensors:
        return 0.0, []
    single = replace(problem.fleet, vehicles=1)
    sub = replace(problem, fleet=single, sensors=tuple(problem.sensors[i] for i in sensors))
    tour = ftpsa_tour(sub, _share(pps, sensors), tspn)
    stops = oriented(sub, tour.stops)
    fitted = fit_hovers(sub, [legs_for(stops, sub.fleet)], keep_unneeded=True)
    route = [replace(stop, sensor=sensors[stop.sensor or 0]) for stop in stops]
    if windy(sub):
        return legs_s(sub, fitted.legs[0]), route
    return fitted.result.vehicle_time_s[0], route


def _share_cost(problem: Problem, pps: PpsSolution) -> ShareCost:
    """A share toured afresh by LKH (tour.lkh_tspn), remembered: the search asks again."""
    known: dict[frozenset[int], tuple[float, list[Stop]]] = {}

    def cost(sensors: Sequence[int]) -> tuple[float, list[Stop]]:
        key = frozenset(sensors)
        if key not in known:
            known[key] = _fly_share(problem, pps, sensors, lkh_tspn)
        return known[key]

    return cost


def _retoured(problem: Problem, pps: PpsSolution) -> Reroute:
    """A route toured again from its order as edited (tour.retoured)."""

    def flown(stops: Sequence[Stop]) -> tuple[float, list[Stop]]:
        visits = [s for s in stops if s.sensor is not None]
        points = np.array([(s.east_m, s.north_m) for s in visits]).reshape(-1, 2)
        sensors = [s.sensor for s in visits if s.sensor is not None]
        return _fly_share(problem, pps, sensors, retoured(points))

    return flown


def _partitions_of(models: Sequence[RoutingModel], vehicles: int) -> list[list[list[list[int]]]]:
    """Each routing model's partitions (vrp.partitions), in the models' order. The models are
    routed side by side on the machine's cores: PyVRP's search runs mostly outside the GIL
    (two solves of 80 sensors in threads took 0.6 of their time one after the other), and
    each model's search is seeded and its own, so the result does not depend on the threads."""
    workers = min(len(models), os.cpu_count() or 1)
    if workers <= 1:
        return [partitions(model, vehicles) for model in models]
    with ThreadPoolExecutor(workers) as pool:
        return list(pool.map(lambda model: partitions(model, vehicles), models))


def plan_vrp(problem: Problem) -> FlightPlan:
    """The default: the best of several fleet plans, each judged as flown (README: "The
    default planner").

    Candidates, every one certified (hovers sized by the evaluator):

    - each good single tour (tour.candidate_tours) split for the least longest mission
      (balanced.py) and as FTPM splits it, unless the fleet has TOUR_SPLITS_MIN_M copters or
      more and FTPM itself is checked;
    - for m > 1 and up to VRP_MAX_N sensors, every partition of a min-max routing of the
      sensors (vrp.partitions, two routing models, four for up to vrp.SMALL_FLEET copters),
      each copter on the shortest tour of its own share;
    - the best so far (and, for up to vrp.SMALL_FLEET copters, each routing model's best)
      with visits moved off its longest route while that helps, judged exactly
      (vrp.rebalance; capped above VRP_MAX_N, skipped above REBALANCE_MAX_N);
    - the best so far with short stops turned into deeper visits (flown.deepen_stops);
    - the best so far with every dive's depth chosen for its legs as drawn
      (depths.settle_depths);
    - FTPM itself, up to FTPM_CHECK_MAX_N sensors;
    - in a wind (travel.windy), the plan this makes in still air, its routes flown the
      shorter way round.

    They are ranked by their longest mission as ``problem.flight`` flies them (flown.py) in
    ``problem.wind`` (travel.py), then by the total: never longer that way than FTPM's plan
    (or, on large fields, than FTPM's split of the same tour), nor, in a wind, than the
    still-air plan.
    """
    pps = ppsa(problem, paper_grid(problem, BOUNDED_GRID_N))
    visit_bounds = pps_lower_bound(problem)
    paper_bound = paper_lower_bound_s(problem, pps.time_s)
    m = problem.fleet.vehicles

    def fly(routes: Sequence[Sequence[Stop]]) -> FlightPlan:
        return certify(problem, "vrp", routes, paper_bound, visit_bounds)

    def rank(p: FlightPlan) -> tuple[float, float]:
        flown = flown_times_s(problem, [v.legs for v in p.vehicles])
        return max(flown), sum(flown)

    cost = _share_cost(problem, pps)
    visits = Visits.of(problem, pps)
    ranked: list[tuple[tuple[float, float], list[list[Stop]], FlightPlan]] = []

    def consider(routes: Sequence[Sequence[Stop]]) -> None:
        padded = [list(r) for r in routes] + [[] for _ in range(m - len(routes))]
        plan = fly(padded)
        ranked.append((rank(plan), padded, plan))

    def split_tours() -> None:
        for candidate in candidate_tours(problem.xy_m, problem.disk_radius_m, np.zeros(2)):
            tour = ftpsa_tour(problem, pps, lambda *_, tour=candidate: tour)
            splits = [balanced_split(tour, problem, m)]
            if m > 1:
                splits.append(split_tour(tour, problem.fleet, m))
            if problem.n > VRP_MAX_N and len(splits) > 1:
                # On large fields judging each as flown costs seconds: the split that is
                # shorter as drawn goes on (as plan_balanced chooses).
                drawn = [fly(routes).max_time_s for routes in splits]
                splits = [splits[int(np.argmin(drawn))]]
            for routes in splits:
                consider(routes)

    # A large fleet's plan comes from the routing, and FTPM itself is checked below: only
    # fields too large for that check need the split tours as its stand-in.
    routed = m >= TOUR_SPLITS_MIN_M and problem.n <= FTPM_CHECK_MAX_N
    if not routed:
        split_tours()
    model_bests: list[tuple[tuple[float, float], list[list[Stop]], FlightPlan]] = []
    if m > 1 and problem.n <= VRP_MAX_N:
        models: tuple[float, ...] = ROUTING_SHARES_OF_RADIUS
        if m <= SMALL_FLEET:
            models = (*models, *SMALL_FLEET_SHARES_OF_RADIUS)
        # Each from scratch: a search started from the best plan so far found the same
        # partitions again (tried: 9 of the bench's 24 fields with m <= 3 got longer).
        routings = [routing_model(problem, visits, share) for share in models]
        for found in _partitions_of(routings, m):
            before = len(ranked)
            for shares in found:
                consider([cost(share)[1] for share in shares])
            if len(ranked) > before and m <= SMALL_FLEET:
                model_bests.append(min(ranked[before:], key=lambda c: c[0]))
    if not ranked:  # the routing found nothing within its solves
        split_tours()
    if m > 1 and problem.n <= REBALANCE_MAX_N:
        best = min(ranked, key=lambda c: c[0])
        # With four routing models the best plan is not always the best start for the moves
        # (tried: the best alone ended longer than before on 2 of the bench's 24 fields with
        # m <= 3): each model's best is moved too.
        for _, routes, plan in [best, *(c for c in model_bests if c is not best)]:
            visited = [s.sensor for r in routes for s in r]
            if len(set(visited)) != len(visited):  # a hover shared between copters
                continue
            times = [v.predicted_time_s for v in plan.vehicles]
            moves = None if problem.n <= VRP_MAX_N else LARGE_FIELD_MOVES_PER_COPTER * m
            moved, _ = rebalance(problem, visits, routes, times, _retoured(problem, pps), moves)
            consider(moved)
            if problem.n <= VRP_MAX_N:  # and each share toured afresh, as the routing's are
                consider([cost([s.sensor for s in r if s.sensor is not None])[1] for r in moved])
    if windy(problem):
        # The still-air plan, each route flown the shorter way round in the wind: routing
        # on the wind's asymmetric times does not always find it again (on one 12-sensor
        # field of bench wind's generator it was 14 % shorter in the wind), and it must not
        # be lost.
        calm = plan_vrp(replace(problem, wind=STILL_AIR))
        consider([stops_of(v.legs, CALM_HOVER_S) for v in calm.vehicles])
    _, routes, _ = min(ranked, key=lambda c: c[0])
    consider(deepen_stops(problem, routes, DEEPEN_WORTH_S))
    _, routes, _ = min(ranked, key=lambda c: c[0])
    settled = settle_depths(problem, routes)
    if settled != routes:
        consider(settled)
    if problem.n <= FTPM_CHECK_MAX_N:
        ftpm = plan_ftpm(problem)
        note = "vrp: FTPM's plan was the shortest and is kept"
        ftpm = replace(ftpm, algorithm="vrp", notes=(*ftpm.notes, note))
        ranked.append((rank(ftpm), [], ftpm))
    return min(ranked, key=lambda c: c[0])[2]


ALGORITHMS: dict[str, Planner] = {
    "ftpm": plan_ftpm,
    "ftpsa": plan_ftpsa,
    "balanced": plan_balanced,
    "vrp": plan_vrp,
}

DEFAULT_ALGORITHM = "vrp"
"""What `ftpgcs plan` and `ftpgcs demo` use unless told otherwise."""


def plan(problem: Problem, algorithm: str = DEFAULT_ALGORITHM) -> FlightPlan:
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

    In a wind (travel.windy) every route is flown the way round that is shorter in it, and
    each vehicle's time is its legs' time in the wind (travel.legs_s): the plans a planner
    keeps are compared in the wind. In still air nothing of this changes a bit.
    """
    fleet = problem.fleet
    if windy(problem):
        routes = [oriented(problem, route) for route in routes]
    legs = [list(legs_for(route, fleet)) for route in routes]
    fitted = fit_hovers(problem, legs, keep_unneeded=True)
    result = fitted.result
    times = result.vehicle_time_s
    if windy(problem):
        times = tuple(legs_s(problem, vehicle_legs) for vehicle_legs in fitted.legs)
    notes = tuple(
        f"hover at sensor {problem.sensors[i].id!r} is longer than {algorithm} planned: "
        "its in-flight estimate was high"
        for i in fitted.lengthened
    )
    vehicles = tuple(
        VehiclePlan(
            tuple(vehicle_legs),
            times[k],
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


RELOCATE_MOVES_PER_SORTIE = 4
"""The most visits moved between sorties, per sortie of the campaign: each move costs a
few dozen sortie times as flown."""

CAMPAIGN_BISECTIONS = 12
"""Steps of the bisection for the tour's balanced sorties: to 1/4096 of the battery."""


def plan_campaign(
    problem: Problem,
    time_s: SortieTime,
    endurance_s: float,
    algorithm: str = DEFAULT_ALGORITHM,
    today: FlightPlan | None = None,
) -> Campaign:
    """The fleet's campaign of sorties with the earliest end (the last landing, swaps of
    ``problem.fleet.battery_swap_s`` between a copter's sorties), every sortie within
    ``endurance_s`` as ``time_s`` flies it (sorties.py).

    When every mission of ``today``'s plan (the named algorithm's, planned here unless
    given) keeps to the endurance, that plan is the campaign, to the bit: one sortie per
    copter. Otherwise the best of, each certified (hovers sized by the evaluator) and timed
    again as flown:

    - "routes split": today's routes, each cut into sorties that fit a battery
      (sorties.cut_route), each copter flying the pieces of its own route;
    - "tour cut": one tour of the whole field (ftpsa.py) cut into the fewest sorties that
      fit, handed to the copters longest first (sorties.schedule);
    - "tour balanced": the same tour cut into at most copters x sorties-per-copter pieces
      of the least longest time as flown (a bisection on the battery the cut is given);
    - "routed for M copters": the algorithm's plan for M = copters x sorties-per-copter
      copters, each route cut where it is still too long, scheduled longest first;
    - the best so far with each sortie toured afresh (LKH) where that flies shorter, then
      with visits moved off the copter that lands last (sorties.relocate).
    """
    fleet = problem.fleet
    m = fleet.vehicles
    swap_s = fleet.battery_swap_s or 0.0
    today = plan(problem, algorithm) if today is None else today
    times = [time_s(v.legs) for v in today.vehicles]
    if max(times) <= endurance_s:
        who = [(k + 1, 1) for k in range(m)]
        sorties = timeline(times, who, swap_s)
        return Campaign(today, sorties, swap_s, endurance_s, "one sortie per copter")
    pps = ppsa(problem, paper_grid(problem, BOUNDED_GRID_N))
    visit_bounds = pps_lower_bound(problem)
    paper_bound = paper_lower_bound_s(problem, pps.time_s)
    best: Campaign | None = None
    tried: list[tuple[str, float]] = []

    def nearest(stop: Stop) -> Stop:
        if stop.sensor is None:
            return stop
        return base_side_visit(problem, pps, stop.sensor, CALM_HOVER_S)

    def consider(method: str, routes: list[list[Stop]], owners: list[int] | None) -> None:
        nonlocal best
        certified = certify(problem, "vrp", routes, paper_bound, visit_bounds)
        flown = [time_s(v.legs) for v in certified.vehicles]
        if max(flown) > endurance_s:  # the evaluator's hovers made a sortie too long
            return
        if owners is not None and (
            fleet.max_sorties is None or max(owners.count(k) for k in owners) <= fleet.max_sorties
        ):
            counts: dict[int, int] = {}
            who = []
            for k in owners:
                counts[k] = counts.get(k, 0) + 1
                who.append((k, counts[k]))
        else:
            who = schedule(flown, m, swap_s, fleet.max_sorties)
        # In the copters' order, each one's sorties in number order: the files' order.
        order = sorted(range(len(routes)), key=lambda k: who[k])
        campaign_plan = replace(
            certified,
            algorithm=f"{today.algorithm}{CAMPAIGN_SUFFIX}",
            vehicles=tuple(certified.vehicles[k] for k in order),
            notes=(*certified.notes, f"sorties: {method}"),
        )
        sorties = timeline([flown[k] for k in order], [who[k] for k in order], swap_s)
        found = Campaign(campaign_plan, sorties, swap_s, endurance_s, method)
        tried.append((method, found.end_s))
        if best is None or found.end_s < best.end_s:
            best = found

    # Today's routes, split: the obvious campaign (and the baseline the others must beat).
    split: list[list[Stop]] = []
    owners: list[int] = []
    for k, vehicle in enumerate(today.vehicles, start=1):
        route = stops_of(vehicle.legs, CALM_HOVER_S)
        for piece in cut_route(route, problem, time_s, endurance_s, nearest):
            split.append(piece)
            owners.append(k)
    consider("routes split", split, owners)
    tour = ftpsa_tour(problem.with_vehicles(1), pps)
    stops = list(tour.stops)
    pieces = cut_route(stops, problem, time_s, endurance_s, nearest)
    consider("tour cut", pieces, None)
    per_copter = -(-len(pieces) // m)
    # The same tour in copters x sorties-per-copter pieces of the least longest time as
    # flown: a bisection on the battery the greedy cut is given.
    balanced, low, high = pieces, 0.0, endurance_s
    for _ in range(CAMPAIGN_BISECTIONS):
        middle = 0.5 * (low + high)
        try:
            cut = cut_route(stops, problem, time_s, middle, nearest)
        except InputError:  # a visit alone is longer than that
            cut = None
        if cut is not None and len(cut) <= m * per_copter:
            balanced, high = cut, middle
        else:
            low = middle
    if balanced is not pieces:
        consider("tour balanced", balanced, None)
    # The algorithm's plan for as many copters as there are sorties to fly, each copter then
    # flying that many of its routes: the routing balances the sorties themselves.
    wide = plan(problem.with_vehicles(m * per_copter), algorithm)
    routes = []
    for vehicle in wide.vehicles:
        route = stops_of(vehicle.legs, CALM_HOVER_S)
        routes.extend(cut_route(route, problem, time_s, endurance_s, nearest))
    consider(f"routed for {m * per_copter} copters", routes, None)
    assert best is not None, "the split of today's routes always fits"
    # The best so far with each sortie toured afresh (LKH, as the routing's shares are),
    # where that flies shorter: a piece of a longer route is rarely the best tour of its own.
    kept = best
    share = _share_cost(problem, pps)
    toured = []
    for vehicle in kept.plan.vehicles:
        route = stops_of(vehicle.legs, CALM_HOVER_S)
        own = [stop.sensor for stop in route if stop.sensor is not None]
        fresh = share(own)[1] if len(own) == len(set(own)) else route
        fresh_s = time_s(legs_for(fresh, fleet))
        if fresh_s < time_s(legs_for(route, fleet)) and fresh_s <= endurance_s:
            route = fresh
        toured.append(route)
    consider(f"{kept.method}, re-toured", toured, None)
    # The best so far with visits moved off the copter that lands last (sorties.relocate).
    kept = best
    owners = [s.vehicle for s in kept.sorties]
    routes = [stops_of(v.legs, CALM_HOVER_S) for v in kept.plan.vehicles]
    moves = RELOCATE_MOVES_PER_SORTIE * len(routes)
    moved = relocate(problem, routes, owners, time_s, endurance_s, swap_s, moves)
    if moved != routes:
        consider(f"{kept.method}, visits moved", moved, owners)
    return replace(best, tried=tuple(tried))


def campaign_end_bound_s(problem: Problem, work_s: float, endurance_s: float) -> float:
    """A lower bound on any campaign's end from ``work_s``, a lower bound on one copter's
    time to fly the whole field alone (flying every sortie back to back is such a flight):
    at least S = ceil(work / endurance) sorties in all, so at least S - m swaps, and the
    copters' ends sum to at least the work and those swaps."""
    m = problem.fleet.vehicles
    swap_s = problem.fleet.battery_swap_s or 0.0
    sorties = max(math.ceil(work_s / endurance_s), 1)
    return (work_s + swap_s * max(sorties - m, 0)) / m
