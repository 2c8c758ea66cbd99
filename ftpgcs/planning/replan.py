"""Re-planning in flight: the sensors a lost copter leaves, shared among those still flying.

When a copter drops out, the data it carried is lost with it and the sensors it had not
finished are orphans. Each copter still flying is somewhere on its own route with sensors
ahead of it. The new routes start where each copter is, keep what it still had to do, take
on the orphans, and end landed at the base; the objective is the planner's, the longest
remaining time (min-max), then the total.

How, in the spirit of ``vrp.py`` but without a solver (a re-plan must be quick, and its
routes are mostly given):

1. The routing view: PPSA's visit for every sensor still to collect (its depth, dive and
   hover), travel between visit points of max(|c_i c_j| - (rho_i + rho_j) / 2, 0) / v_f
   (vrp.py's s = 1/2 model), from the copter's position and back to the base.
2. Orphans are inserted far ones first, each where it raises the longest remaining route
   least (ties: the least added time); a copter's own route order is kept.
3. Visits are then moved one at a time between and within routes while that lowers the
   longest route, then the total: a copter keeps its route unless moving part of it is
   better.
4. Each route is flown exactly: touching points on the open path from the copter to the
   base, PPSA's visit points on them, legs from the copter's position (``legs_for`` with a
   start), and the hovers sized by the evaluator on the remaining sensors.

A sensor a flying copter has half collected is counted as wholly still to collect: its
hover may be longer than needed, never shorter.

In Problem.wind every gap is timed in it (travel.py: a gap's time times its heading's
slowdown) and so are the routes' times; in still air nothing changes.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from ftpgcs.planning.evaluate import Evaluation
from ftpgcs.planning.ftpsa import EDGE_MARGIN_M
from ftpgcs.planning.hovers import fit_hovers
from ftpgcs.planning.plan import Leg, Point
from ftpgcs.planning.pps import PpsSolution, ppsa
from ftpgcs.planning.problem import Problem
from ftpgcs.planning.route import Stop, legs_for
from ftpgcs.planning.travel import legs_s, slowdown, windy
from ftpgcs.planning.tspn import optimise_touching_points
from ftpgcs.planning.vrp import Visits

FloatArray = NDArray[np.float64]

_PLACE_TO_HOVER_S = 1e-6

MAX_MOVE_PASSES = 20
"""Sweeps of single-visit moves (each sweep tries every visit in every place)."""


@dataclass(frozen=True)
class Flying:
    """A copter still in the mission, as the ground station last heard it."""

    vehicle: int
    at_m: Point
    """Where it is: east, north, up from the base."""
    ahead: tuple[int, ...] = ()
    """Sensors (indices into Problem.sensors) still ahead on its route, in its order."""


@dataclass(frozen=True)
class Replan:
    vehicles: tuple[int, ...]
    """The flying copters, in the order of the tuples below."""
    legs: tuple[tuple[Leg, ...], ...]
    """Each copter's new legs, from where it is to landed at the base; sensor indices are
    the whole problem's."""
    taken: tuple[tuple[int, ...], ...]
    """The orphans each copter took over."""
    time_s: tuple[float, ...]
    """Each copter's remaining time, paper model (in Problem.wind, travel.py)."""
    evaluation: Evaluation
    """The new legs flown over the sensors still to collect (their indices: ``sensors``)."""
    sensors: tuple[int, ...]
    unreachable: tuple[int, ...] = ()
    """Orphans no copter could take on within its endurance."""

    @property
    def max_time_s(self) -> float:
        return max(self.time_s, default=0.0)


def replan(
    problem: Problem,
    flying: Sequence[Flying],
    orphans: Sequence[int],
    endurance_s: Sequence[float] | None = None,
) -> Replan:
    """New routes for ``flying`` through what each still had ahead and the ``orphans``.

    ``endurance_s``: each copter's flight time left (its battery, a scenario's
    max_flight_time_s less what it has flown). An orphan no copter can take on within it is
    left out and named in ``unreachable``; a copter's own sensors are always kept (its plan
    was made within its endurance).
    """
    left_out: list[int] = []
    while True:
        result = _replan(problem, flying, [g for g in orphans if g not in left_out], endurance_s)
        if not isinstance(result, Replan):
            # Planned again without them, so that nothing in the result counts them.
            left_out += result
            continue
        over = [
            k
            for k, t in enumerate(result.time_s)
            if endurance_s is not None and t > endurance_s[k] and result.taken[k]
        ]
        if not over:
            return replace(result, unreachable=tuple(sorted(left_out)))
        # The model let a copter take on more than it can fly: give up its farthest orphan.
        k = over[0]
        left_out.append(max(result.taken[k], key=lambda g: math.hypot(*problem.xy_m[g])))


def _replan(
    problem: Problem,
    flying: Sequence[Flying],
    orphans: Sequence[int],
    endurance_s: Sequence[float] | None,
) -> Replan | list[int]:
    """The re-plan, or the orphans that fit in no copter's endurance."""
    if not flying:
        raise ValueError("a re-plan needs at least one copter still flying")
    ahead = [list(f.ahead) for f in flying]
    owned = [i for route in ahead for i in route]
    if len(set(owned)) != len(owned) or set(owned) & set(orphans):
        raise ValueError("a sensor is ahead of two copters, or both ahead and an orphan")
    sensors = tuple(sorted({*owned, *orphans}))
    if not sensors:  # nothing left to collect: everyone goes home
        home = tuple(legs_for([], problem.fleet, f.at_m) for f in flying)
        times = tuple(legs_s(problem, legs) for legs in home)
        nothing = Evaluation(times, np.zeros((len(flying), 0)), np.zeros(0), ())
        return Replan(
            tuple(f.vehicle for f in flying), home, tuple(() for _ in flying), times, nothing, ()
        )
    local = {g: k for k, g in enumerate(sensors)}
    sub = replace(
        problem,
        fleet=replace(problem.fleet, vehicles=len(flying)),
        sensors=tuple(problem.sensors[g] for g in sensors),
    )
    pps = ppsa(sub)
    visits = Visits.of(sub, pps)
    model = _Model(sub, visits, [f.at_m for f in flying])
    routes = [[local[g] for g in route] for route in ahead]
    limits = [math.inf] * len(flying) if endurance_s is None else list(endurance_s)
    unplaced = []
    for g in sorted(orphans, key=lambda g: -math.hypot(*problem.xy_m[g])):
        if not _insert(model, routes, local[g], limits):
            unplaced.append(g)
    if unplaced:
        return unplaced
    _move(model, routes, limits)

    stops = [_stops(sub, pps, route, f.at_m) for route, f in zip(routes, flying, strict=True)]
    legs = [legs_for(s, sub.fleet, f.at_m) for s, f in zip(stops, flying, strict=True)]
    # 0 s hovers stay, as places the mission builder may need once the corners are cut.
    fitted = fit_hovers(sub, legs, keep_unneeded=True)
    result = fitted.result
    back = [
        tuple(
            replace(leg, sensor=sensors[leg.sensor]) if leg.sensor is not None else leg
            for leg in vehicle_legs
        )
        for vehicle_legs in fitted.legs
    ]
    orphan_set = set(orphans)
    taken = tuple(tuple(sensors[i] for i in route if sensors[i] in orphan_set) for route in routes)
    times = result.vehicle_time_s
    if windy(sub):
        times = tuple(legs_s(sub, vehicle_legs) for vehicle_legs in fitted.legs)
    return Replan(
        tuple(f.vehicle for f in flying),
        tuple(back),
        taken,
        times,
        result,
        sensors,
    )


_BASE = -1  # a route's end, in a node's place


class _Model:
    """Route times in the routing view: start k -> visits -> base, plus service.

    Moves are priced by their change alone (the two or three gaps they touch), so a sweep
    over every visit and place costs O(n (n + m)), not a route's time per try.
    """

    def __init__(self, problem: Problem, visits: Visits, starts: Sequence[Point]) -> None:
        fleet = problem.fleet
        self.problem, self.windy = problem, windy(problem)
        self.v_f = fleet.horizontal_speed_m_s
        self.xy = problem.xy_m
        self.rho = visits.rho_m
        self.service = visits.service_s
        self.starts = np.array([(p[0], p[1]) for p in starts], dtype=float).reshape(-1, 2)
        h = fleet.cruise_alt_m
        # Up or down to the cruise altitude first, and down to land at the end.
        self.fixed = [(abs(h - p[2]) + h) / fleet.vertical_speed_m_s for p in starts]

    def _where(self, k: int, node: int | None) -> tuple[float, float, float]:
        """x, y, rho of a sensor, of the base (``_BASE``), or of copter k's start (None)."""
        if node is None:
            return float(self.starts[k][0]), float(self.starts[k][1]), 0.0
        if node == _BASE:
            return 0.0, 0.0, 0.0
        return float(self.xy[node][0]), float(self.xy[node][1]), float(self.rho[node])

    def gap_s(self, k: int, a: int | None, b: int | None) -> float:
        ax, ay, ra = self._where(k, a)
        bx, by, rb = self._where(k, b)
        still = max(math.hypot(ax - bx, ay - by) - 0.5 * (ra + rb), 0.0) / self.v_f
        if not self.windy:
            return still
        return still * slowdown(self.problem, bx - ax, by - ay)

    def time_s(self, k: int, route: Sequence[int]) -> float:
        nodes: list[int | None] = [None, *route, _BASE]
        travel = sum(self.gap_s(k, a, b) for a, b in itertools.pairwise(nodes))
        return self.fixed[k] + travel + float(sum(self.service[i] for i in route))

    def insert_s(self, k: int, route: Sequence[int], at: int, i: int) -> float:
        """What putting ``i`` before ``route[at]`` adds to copter k's time."""
        prev = route[at - 1] if at > 0 else None
        nxt = route[at] if at < len(route) else _BASE
        return (
            self.gap_s(k, prev, i)
            + self.gap_s(k, i, nxt)
            - self.gap_s(k, prev, nxt)
            + float(self.service[i])
        )


def _others_max(times: Sequence[float], skip: set[int]) -> float:
    return max((t for k, t in enumerate(times) if k not in skip), default=0.0)


def _insert(model: _Model, routes: list[list[int]], i: int, limits: Sequence[float]) -> bool:
    """Put ``i`` where the longest route grows least, within the copters' limits; False when
    it fits nowhere."""
    times = [model.time_s(k, r) for k, r in enumerate(routes)]
    best: tuple[float, float, int, int] | None = None
    for k, route in enumerate(routes):
        others = _others_max(times, {k})
        for at in range(len(route) + 1):
            added = model.insert_s(k, route, at, i)
            if times[k] + added > limits[k]:
                continue
            key = (max(times[k] + added, others), added, k, at)
            if best is None or key < best:
                best = key
    if best is None:
        return False
    _, _, k, at = best
    routes[k].insert(at, i)
    return True


def _move(model: _Model, routes: list[list[int]], limits: Sequence[float]) -> None:
    """Single-visit moves, the best for each visit in turn, while the longest route (then
    the total) falls."""
    times = [model.time_s(k, r) for k, r in enumerate(routes)]
    for _ in range(MAX_MOVE_PASSES):
        improved = False
        for i in [i for route in routes for i in route]:
            k = next(k for k, r in enumerate(routes) if i in r)
            at = routes[k].index(i)
            without = routes[k][:at] + routes[k][at + 1 :]
            removed_s = -model.insert_s(k, without, at, i)
            score = (max(times), sum(times))
            best: tuple[tuple[float, float], int, int, float, float] | None = None
            for j, route in enumerate(routes):
                base = without if j == k else route
                for pos in range(len(base) + 1):
                    if j == k and pos == at:
                        continue
                    added = model.insert_s(j, base, pos, i)
                    if j != k and times[j] + added > max(limits[j], times[j]):
                        continue  # it would take that copter past its endurance
                    if j == k:
                        new_k, new_j = times[k] + removed_s + added, 0.0
                        longest = max(new_k, _others_max(times, {k}))
                        total = score[1] + removed_s + added
                    else:
                        new_k, new_j = times[k] + removed_s, times[j] + added
                        longest = max(new_k, new_j, _others_max(times, {k, j}))
                        total = score[1] + removed_s + added
                    value = (longest, total)
                    if best is None or value < best[0]:
                        best = (value, j, pos, new_k, new_j)
            if best is None:
                continue
            value, j, pos, new_k, new_j = best
            better = value[0] < score[0] - 1e-9 or (
                value[0] <= score[0] + 1e-9 and value[1] < score[1] - 1e-9
            )
            if not better:
                continue
            routes[k] = without
            routes[j].insert(pos, i)
            times[k] = new_k
            if j != k:
                times[j] = new_j
            improved = True
        if not improved:
            return


def _stops(problem: Problem, pps: PpsSolution, route: Sequence[int], start: Point) -> list[Stop]:
    """PPSA's visits on the open path from ``start`` through ``route`` to the base."""
    if not route:
        return []
    r = problem.disk_radius_m
    centres = problem.xy_m[list(route)]
    entry = optimise_touching_points(
        centres, r, np.array(start[:2], dtype=float), end_m=np.zeros(2)
    )
    h = problem.fleet.cruise_alt_m
    margin = min(EDGE_MARGIN_M, r / 4)
    stops = []
    for row, i in enumerate(route):
        outward = entry[row] - centres[row]
        norm = math.hypot(*outward)
        direction = outward / norm if norm > 0 else np.zeros(2)
        # As ftpsa_tour: PPSA's node sits r - x from the centre, never nearer the edge than
        # the margin (a point at the centre, where the path crosses it, stays there).
        q = centres[row] + min(r - pps.depth_m[i], r - margin, norm) * direction
        stops.append(
            Stop(
                float(q[0]),
                float(q[1]),
                sensor=i,
                hover_alt_m=float(h - pps.dive_m[i]),
                # Every visit gets a hover leg, however short, for the evaluator to size or
                # drop: from mid-air, the legs need not cross a disk the way PPSA assumed
                # (a copter that starts inside one).
                hover_s=max(float(pps.hover_s[i]), _PLACE_TO_HOVER_S),
            )
        )
    return stops
