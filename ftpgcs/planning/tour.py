"""A shorter TSPN tour than tspn.py's alone: LKH's order of the centres, then its touching points.

tspn.py's 2-opt and Or-opt moves on the centres stop at a local optimum; on Fig. 7 fields
with 80 sensors that optimum was up to 9 % longer than LKH's (measured: elkai, 3 runs). LKH
works on a full distance matrix, so it is asked only below LKH_MAX_N cities; above, and
whenever it does not help, tspn.py's tour stands: ``shortest_tspn`` returns the better of the
two, so it is never longer than ``solve_tspn``. A copter's share of a fleet plan (a few dozen
disks, toured many times over while the planner searches) gets LKH's alone (``lkh_tspn``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ftpgcs.planning.tspn import (
    FloatArray,
    TspnTour,
    improve_order,
    optimise_touching_points,
    solve_tspn,
    tspn_candidates,
)

LKH_MAX_N = 400
"""Above this many disks LKH's O(n^2) matrix and its run time outweigh what it finds."""

_LKH_RUNS = 3
_CENTIMETRES = 100.0  # LKH wants integer lengths


def _lkh_order(points_m: FloatArray) -> list[int]:
    """LKH's closed tour of the points (row 0 first), as row indices."""
    import elkai  # imported here: only tours of a few hundred cities need it

    gaps = np.hypot(*(points_m[:, None, :] - points_m[None, :, :]).transpose(2, 0, 1))
    matrix = np.rint(gaps * _CENTIMETRES).astype(np.int64).tolist()
    cities = list(elkai.DistanceMatrix(matrix).solve_tsp(runs=_LKH_RUNS))
    if len(cities) > 1 and cities[-1] == cities[0]:
        cities = cities[:-1]
    start = cities.index(0)
    return cities[start:] + cities[:start]


def _length(points_m: FloatArray, depot_m: FloatArray) -> float:
    path = np.vstack([depot_m, points_m, depot_m])
    return float(np.sum(np.hypot(*np.diff(path, axis=0).T)))


def lkh_tspn(centres_m: FloatArray, r_m: float, depot_m: FloatArray) -> TspnTour:
    """LKH's order of the centres, then of the touching points while that helps; tspn.py's
    tour where LKH is not asked (fewer than 4 or more than LKH_MAX_N disks)."""
    n = len(centres_m)
    if n < 4 or n > LKH_MAX_N:
        return solve_tspn(centres_m, r_m, depot_m)
    best: TspnTour | None = None
    cities = np.vstack([depot_m, centres_m])
    for _ in range(3):
        order = np.array(_lkh_order(cities)[1:], dtype=np.int64) - 1
        points = optimise_touching_points(centres_m[order], r_m, depot_m, cities[order + 1])
        length = _length(points, depot_m)
        if best is not None and length >= best.length_m - 1e-9 * best.length_m:
            break
        best = TspnTour(order, points, length)
        # Order again, now on where the tour really touches each disk.
        cities = np.vstack([depot_m, np.empty_like(centres_m)])
        cities[order + 1] = points
    assert best is not None
    return best


def candidate_tours(centres_m: FloatArray, r_m: float, depot_m: FloatArray) -> list[TspnTour]:
    """Every good tour at hand, shortest first: tspn.py's candidates and LKH's. A planner
    that splits a tour among copters tries each: a shorter tour does not always split into
    shorter missions (measured: up to 15 % longer on single fields at m = 5)."""
    tours = tspn_candidates(centres_m, r_m, depot_m)
    if 4 <= len(centres_m) <= LKH_MAX_N:
        tours.append(lkh_tspn(centres_m, r_m, depot_m))
    return sorted(tours, key=lambda tour: tour.length_m)


def shortest_tspn(centres_m: FloatArray, r_m: float, depot_m: FloatArray) -> TspnTour:
    """The shortest of ``candidate_tours``: never longer than ``solve_tspn``."""
    return candidate_tours(centres_m, r_m, depot_m)[0]


def retoured(points_m: FloatArray) -> Callable[[FloatArray, float, FloatArray], TspnTour]:
    """A TSPN solver for disks given in visiting order with a point each (a route as it is):
    2-opt and Or-opt on those points, then the touching points again. A route one visit away
    from a good tour needs no more; the search edits routes thousands of times."""

    def solve(centres_m: FloatArray, r_m: float, depot_m: FloatArray) -> TspnTour:
        cities = np.vstack([depot_m, points_m])
        order = improve_order(cities, list(range(len(cities))))
        at = order.index(0)
        rows = np.array(order[at + 1 :] + order[:at], dtype=np.int64) - 1
        points = optimise_touching_points(centres_m[rows], r_m, depot_m, points_m[rows])
        return TspnTour(rows, points, _length(points, depot_m))

    return solve
