"""The fleet's routes as a min-max vehicle-routing problem: which copter visits which sensors.

FTPM and ``balanced`` cut one tour into pieces, so a copter's share is a run of that tour,
and a far piece is flown out to and back from across the field. Here the shares are chosen
for the fleet: PyVRP (its iterated local search) routes m vehicles from the base through
every sensor, with

- a visit point per sensor where PPSA hovers, rho_i = r - x_i from the centre;
- travel between visits i and j of max(|c_i c_j| - s (rho_i + rho_j), 0) / v_f: a tour
  enters a disk at its edge but leaves it near the edge only when it passes straight on,
  so it saves less than the radius on each side (counting all of it, "edge to edge",
  predicted 407 s on a Fig. 7 field where 612 s were flown). No one s fits every field, so
  the planner routes with s = 1/2 and with s = 0 (centre to centre) and keeps the better;
- service of the dive, hover and climb, 2 w_i / v_h + hover_i;
- every route also taking off and landing, 2h / v_h.

PyVRP minimises the total, not the longest route, and wants integer durations: the longest
route is bounded by a shift duration (in tenths of a second), found by bisection, and a
solution over it shows as time warp (``is_feasible``). Each partition found on the way is
then flown exactly: every share gets its own tour (tour.py) and PPSA's visits, and the
evaluator sizes the hovers (solve.certify); the caller keeps the shortest.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ftpgcs.planning.pps import PpsSolution
from ftpgcs.planning.problem import Problem
from ftpgcs.planning.route import Stop
from ftpgcs.planning.travel import segments_s, slowdown_matrix, windy
from ftpgcs.planning.tspn import best_touching_points

FloatArray = NDArray[np.float64]

VRP_MAX_N = 300
"""Above this many sensors the bisection's solves cost more than they win over the split of
one good tour; the planner then relies on that (see solve.plan_vrp)."""

ROUTING_SHARES_OF_RADIUS = (0.5, 0.0)
"""The routing models tried (see above): each costs one bisection."""

SMALL_FLEET_SHARES_OF_RADIUS = (0.75, 0.25)
"""More routing models for a fleet of up to SMALL_FLEET copters, where one partition decides
the longest mission: which model's partition flies shortest varies from field to field
(measured on the bench's fields with m = 2-3: up to 5 % between the best and the worst of
s = 0.75, 0.5, 0.25 and 0, each the best on some field; s = 1 never beat them)."""

SMALL_FLEET = 3
"""Up to this many copters the extra models are routed too: each costs a bisection (0.4-1 s
at 50-80 sensors); at m = 5 they shortened no plan of the bench."""

_TENTHS = 10.0  # PyVRP's durations are integers: tenths of a second
_TOLERANCE = 0.01  # bisect until the bounds are this close, relative
_MAX_SOLVES = 10
_KEPT = 3  # partitions handed back: the tightest ones


@dataclass(frozen=True)
class Visits:
    """Per sensor, PPSA's visit as routing sees it; and each flying copter's fixed time."""

    rho_m: FloatArray  # (n,) distance of the visit point from the sensor
    service_s: FloatArray  # (n,) dive, hover and climb
    fixed_s: float  # take-off and landing
    hover_alt_m: FloatArray  # (n,) where PPSA hovers
    hover_s: FloatArray  # (n,) and for how long

    @classmethod
    def of(cls, problem: Problem, pps: PpsSolution) -> Visits:
        fleet = problem.fleet
        r = problem.disk_radius_m
        return cls(
            np.clip(r - pps.depth_m, 0.0, r),
            2.0 * pps.dive_m / fleet.vertical_speed_m_s + pps.hover_s,
            2.0 * fleet.cruise_alt_m / fleet.vertical_speed_m_s,
            fleet.cruise_alt_m - pps.dive_m,
            pps.hover_s,
        )


@dataclass(frozen=True)
class RoutingModel:
    """The routing view of a problem: times in seconds, row and column 0 the base."""

    travel_s: FloatArray  # (n + 1, n + 1)
    service_s: FloatArray  # (n,)
    fixed_s: float  # take-off and landing, once per copter that flies


def routing_model(problem: Problem, visit: Visits, share_of_radius: float = 0.5) -> RoutingModel:
    """Travel between visit points i and j as max(|c_i c_j| - s (rho_i + rho_j), 0) / v_f,
    in a wind times the slowdown from c_i towards c_j (travel.slowdown_matrix)."""
    rho = np.concatenate([[0.0], visit.rho_m])
    xy = np.vstack([np.zeros(2), problem.xy_m])
    gaps = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
    saved = share_of_radius * (rho[:, None] + rho[None, :])
    travel = np.maximum(gaps - saved, 0.0) / problem.fleet.horizontal_speed_m_s
    if windy(problem):  # asymmetric: each gap at its heading's slowdown (travel.py)
        travel = travel * slowdown_matrix(problem, xy)
    np.fill_diagonal(travel, 0.0)
    return RoutingModel(travel, visit.service_s, visit.fixed_s)


def _clients(route: object) -> list[int]:
    """A PyVRP route's clients in visiting order (client indices, 0-based)."""
    return [int(a.idx) for a in route if a.is_client()]  # type: ignore[attr-defined]


def partitions(model: RoutingModel, vehicles: int, seed: int = 0) -> list[list[list[int]]]:
    """Shares of the sensors for ``vehicles`` copters, from the loosest feasible bound on the
    longest route to the tightest the bisection reached (tightest last)."""
    import pyvrp  # imported here: only fields of up to VRP_MAX_N sensors need it
    from pyvrp.stop import MaxIterations

    n = len(model.service_s)
    travel = np.rint(model.travel_s * _TENTHS).astype(np.int64)
    service = np.rint(model.service_s * _TENTHS).astype(np.int64)
    locations = [pyvrp.Location(0, 0) for _ in range(n + 1)]  # matrices carry the geometry
    clients = [pyvrp.Client(location=i + 1, service_duration=int(service[i])) for i in range(n)]
    matrices: list[Any] = [travel]  # PyVRP's stubs spell the matrix type their own way
    data = pyvrp.ProblemData(
        locations, clients, [pyvrp.Depot(location=0)], [pyvrp.VehicleType()], matrices, matrices
    )
    iterations = max(100, 2 * n)
    previous: pyvrp.Solution | None = None

    def routes_within(limit_s: float) -> list[list[int]] | None:
        nonlocal previous
        shift = max(int((limit_s - model.fixed_s) * _TENTHS), 0)
        fleet = [pyvrp.VehicleType(num_available=vehicles, shift_duration=shift)]
        sized = data.replace(vehicle_types=fleet)
        start = None
        if previous is not None:
            start = pyvrp.Solution(sized, [_clients(r) for r in previous.routes()])
        result = pyvrp.solve(
            sized,
            MaxIterations(iterations),
            seed=seed,
            collect_stats=False,
            initial_solution=start,
        )
        best = result.best
        if not best.is_feasible():
            return None
        previous = best
        return [_clients(route) for route in best.routes()]

    out_and_back = model.travel_s[0, 1:] + model.travel_s[1:, 0] + model.service_s
    low = model.fixed_s + float(np.max(out_and_back))
    low = max(low, model.fixed_s + float(model.service_s.sum()) / vehicles)
    high = 1.25 * low
    found: list[list[list[int]]] = []
    solves = 0
    while not found and solves < _MAX_SOLVES:
        routes = routes_within(high)
        solves += 1
        if routes is None:
            low, high = high, 1.5 * high
        else:
            found.append(routes)
    while found and high - low > _TOLERANCE * high and solves < _MAX_SOLVES:
        middle = 0.5 * (low + high)
        routes = routes_within(middle)
        solves += 1
        if routes is None:
            low = middle
        else:
            found.append(routes)
            high = middle
    return found[-_KEPT:]


ShareCost = Callable[[Sequence[int]], tuple[float, list[Stop]]]
"""A share of the sensors -> (its copter's exact mission time, the route it flies)."""

Reroute = Callable[[Sequence[Stop]], tuple[float, list[Stop]]]
"""A route as edited -> (its copter's exact mission time, the route it will fly): the route
as drawn, or toured afresh (hovers sized by the evaluator either way)."""

_MAX_MOVES_PER_SENSOR = 2
_WORTH_MOVING_S = 0.1  # a move must shorten the longest route by this much


def rebalance(
    problem: Problem,
    visit: Visits,
    routes: list[list[Stop]],
    times_s: list[float],
    reroute: Reroute,
    max_moves: int | None = None,
) -> tuple[list[list[Stop]], list[float]]:
    """Move visits off the longest route while that shortens it, judged exactly.

    The routing model is only an estimate, and its errors pile up on some routes. Here each
    candidate move (one visit from the longest route to another) is priced on the routes as
    drawn: what leaving out the visit saves, and the cheapest place to insert it elsewhere.
    The best move is then made (the visit dropped from one route, put at its best point of
    the other's cheapest gap) and both routes flown exactly (``reroute``, which may tour them
    afresh); it stands only if the longer of the two is shorter than the longest was, else it
    is not tried again.
    Every accepted move lowers the longest mission or, on ties, how many are longest.
    """
    centres = problem.xy_m
    routes = [list(r) for r in routes]
    times = list(times_s)
    tried: set[tuple[int, int]] = set()
    budget = _MAX_MOVES_PER_SENSOR * problem.n if max_moves is None else max_moves
    for _ in range(budget):
        worst = int(np.argmax(times))
        move = _best_move(problem, worst, routes, times, visit, tried)
        if move is None:
            break
        sensor, target = move
        tried.add(move)
        t_worst, r_worst = reroute([s for s in routes[worst] if s.sensor != sensor])
        t_target, r_target = reroute(_inserted(routes[target], sensor, centres[sensor], visit))
        if max(t_worst, t_target) < times[worst] - _WORTH_MOVING_S:
            routes[worst], routes[target] = r_worst, r_target
            times[worst], times[target] = t_worst, t_target
    return routes, times


def _inserted(route: list[Stop], sensor: int, centre: FloatArray, visit: Visits) -> list[Stop]:
    """The route with PPSA's visit of ``sensor`` at the best point of its cheapest gap."""
    path = _path(route)
    a, b = path[:-1], path[1:]
    c = np.broadcast_to(centre, a.shape)
    touch = best_touching_points(a, b, c, float(visit.rho_m[sensor]))
    gap = int(np.argmin(_norm(touch - a) + _norm(b - touch) - _norm(b - a)))
    stop = Stop(
        float(touch[gap, 0]),
        float(touch[gap, 1]),
        sensor=sensor,
        hover_alt_m=float(visit.hover_alt_m[sensor]),
        hover_s=max(float(visit.hover_s[sensor]), 1e-3),  # a hover leg for the fit to size
    )
    return [*route[:gap], stop, *route[gap:]]


def _best_move(
    problem: Problem,
    worst: int,
    routes: list[list[Stop]],
    times: list[float],
    visit: Visits,
    tried: set[tuple[int, int]],
) -> tuple[int, int] | None:
    """(sensor, route) of the move off route ``worst`` that looks best on the drawn routes
    (in a wind, each gap at its heading's time: travel.segments_s)."""
    route = [s for s in routes[worst] if s.sensor is not None]
    if not route:
        return None
    vf, centres = problem.fleet.horizontal_speed_m_s, problem.xy_m
    path = _path(route)
    sensors = np.array([s.sensor for s in route], dtype=np.int64)
    visit_s = visit.service_s[sensors]
    if windy(problem):
        seg_s = segments_s(problem, path[:-1], path[1:])
        skip_s = segments_s(problem, path[:-2], path[2:])
        shorter = times[worst] - (seg_s[:-1] + seg_s[1:] - skip_s) - visit_s
    else:
        seg = np.hypot(*np.diff(path, axis=0).T)
        skip = np.hypot(*(path[2:] - path[:-2]).T)
        shorter = times[worst] - (seg[:-1] + seg[1:] - skip) / vf - visit_s  # (v,)
    added = _insertions_s(
        problem, routes, worst, centres[sensors], visit.rho_m[sensors], visit.fixed_s
    )
    longest = np.maximum(shorter[:, None], np.asarray(times)[None, :] + added + visit_s[:, None])
    for sensor, target in tried:
        longest[sensors == sensor, target] = np.inf
    best = np.unravel_index(int(np.argmin(longest)), longest.shape)
    if not longest[best] < times[worst] - _WORTH_MOVING_S:
        return None
    return int(sensors[best[0]]), int(best[1])


def _path(route: Sequence[Stop]) -> FloatArray:
    return np.array([(0.0, 0.0)] + [(s.east_m, s.north_m) for s in route] + [(0.0, 0.0)])


_NEAREST_GAPS = 2
"""A visit's insertion into a route is priced at the route's gaps (legs) that pass nearest
the visit: the cheapest is almost always among them, and pricing every gap of every route
is quadratic in the field."""


def _insertions_s(
    problem: Problem,
    routes: list[list[Stop]],
    worst: int,
    centres: FloatArray,
    rho_m: FloatArray,
    fixed_s: float,
) -> FloatArray:
    """(v, m): travel route k gains by also passing within rho_m[i] of centres[i], at its
    cheapest gap near the visit; an empty route flies out and back (and takes off); inf for
    ``worst``."""
    v = len(centres)
    vf, wind = problem.fleet.horizontal_speed_m_s, windy(problem)
    out = np.full((v, len(routes)), np.inf)
    starts, ends, owners = [], [], []
    for k, route in enumerate(routes):
        if k == worst:
            continue
        if not route:
            reach = np.maximum(np.hypot(*centres.T) - rho_m, 0.0)
            if wind:  # out and back along the same line, at each way's time
                far = centres * (reach / np.maximum(np.hypot(*centres.T), 1e-9))[:, None]
                base = np.zeros_like(far)
                out[:, k] = (
                    fixed_s + segments_s(problem, base, far) + segments_s(problem, far, base)
                )
            else:
                out[:, k] = fixed_s + 2.0 * reach / vf
            continue
        path = _path(route)
        a, b = path[:-1], path[1:]
        near = np.argsort(_segment_distance(centres, a, b), axis=1)[:, :_NEAREST_GAPS]
        if near.shape[1] < _NEAREST_GAPS:  # a one-gap route: price that gap twice
            near = np.repeat(near, _NEAREST_GAPS, axis=1)[:, :_NEAREST_GAPS]
        starts.append(a[near])
        ends.append(b[near])
        owners.append(k)
    if not owners:
        return out
    # All (visit, route, gap) triples in one call, with each visit's own radius.
    a = np.stack(starts, axis=1).reshape(-1, 2)  # rows: visit, route, gap
    b = np.stack(ends, axis=1).reshape(-1, 2)
    per = len(owners) * _NEAREST_GAPS
    c = np.repeat(centres, per, axis=0)
    touch = best_touching_points(a, b, c, np.repeat(rho_m, per))
    if wind:
        gain = segments_s(problem, a, touch) + segments_s(problem, touch, b)
        gain = gain - segments_s(problem, a, b)
    else:
        gain = (_norm(touch - a) + _norm(b - touch) - _norm(b - a)) / vf
    out[:, owners] = gain.reshape(v, len(owners), _NEAREST_GAPS).min(axis=2)
    return out


def _norm(d: FloatArray) -> FloatArray:
    return np.asarray(np.sqrt(np.sum(d * d, axis=-1)))


def _segment_distance(points: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    """(p, e): the distance from each point to each segment a[e] b[e]."""
    d = b - a
    dd = np.maximum(np.sum(d * d, axis=1), 1e-12)
    rel = points[:, None, :] - a[None, :, :]
    s = np.clip(np.sum(rel * d[None], axis=2) / dd[None], 0.0, 1.0)
    foot = a[None] + s[..., None] * d[None]
    return _norm(points[:, None, :] - foot)
