"""Lower bounds on the best possible makespan: what no plan for m copters can beat.

``lower_bound_s`` is provable (in the paper's model, given its Lemma 1):

- Sum bound. Contract every disk (and the base) to a node; the parts of all tours outside
  the disks connect every node, so they are at least the minimum spanning tree with edge
  weight = gap between two disks (or the base and a disk). Inside each cylinder the visits
  take at least the PPS lower bound for its data (visits are sub-additive). Every copter
  also climbs from and descends to the base. So the longest of m missions is at least
  2h/v_h + (MST/v_f + sum of PPS bounds) / m.
- Reach bound. Some copter flies to the farthest disk and back: 2h/v_h + 2 gap/v_f.
- Pair bound (pigeonhole). Every sensor's disk is entered by some copter, so of any m + 1
  sensors two are entered by the same copter, whose flight is then at least the shortest
  round trip from the base through both disks: 2h/v_h + (gap(b, i) + gap(i, j) +
  gap(j, b)) / v_f, gap being the distance less the radii it may save. Any set of m + 1
  sensors gives a bound (the least such trip among its pairs); ``pair_bound_s`` searches
  for a set that spreads far from the base and from each other. Where the fleet is large
  enough that the reach bound seemed to bind, this one often sits above it: on the bench's
  Fig. 7 fields with 5 copters at 1.07 x the reach bound (median), so "within 1 % of the
  farthest disk's round trip" is there out of reach for any plan.

``paper_lower_bound_s`` is the Section VI formula, (MST of the disk centres / v_f + sum of
PPSA times - r/v_f) / m, kept to compare with the paper's figures. It is not a valid bound
in general: the MST of the centres exceeds the TSPN optimum when disks sit close together.
It carries no take-off and landing, like the paper's model.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import minimum_spanning_tree
from scipy.spatial import Delaunay, QhullError

from ftpgcs.planning.pps import pps_lower_bound
from ftpgcs.planning.problem import Problem

FloatArray = NDArray[np.float64]

# scipy's MST reads a zero weight as "no edge"; touching disks have a zero gap.
_NUDGE = 1e-9


def _candidate_edges(xy: FloatArray) -> NDArray[np.int64]:
    """Edges that contain a Euclidean MST: Delaunay's, or all pairs for tiny or degenerate sets."""
    n = len(xy)
    if n >= 4:
        try:
            simplices = Delaunay(xy).simplices
            e = np.vstack([simplices[:, [0, 1]], simplices[:, [1, 2]], simplices[:, [0, 2]]])
            return np.unique(np.sort(e, axis=1), axis=0)
        except QhullError:
            pass  # collinear points: fall back to all pairs
    i, j = np.triu_indices(n, k=1)
    return np.stack([i, j], axis=1)


def mst_length(xy: FloatArray, offset: float | None = None, shift_m: float = 0.0) -> float:
    """MST over points with weight max(0, |p_i - p_j| - shift) (+ offsets of a depot row 0).

    With ``offset`` given, row 0 is a depot joined to every other row with weight
    max(0, |p_0 - p_i| - offset) as well.
    """
    n = len(xy)
    if n < 2:
        return 0.0
    start = 1 if offset is not None else 0
    e = _candidate_edges(xy[start:]) + start
    w = np.maximum(np.hypot(*(xy[e[:, 0]] - xy[e[:, 1]]).T) - shift_m, 0.0)
    rows, cols, weights = [e[:, 0]], [e[:, 1]], [w]
    if offset is not None:
        others = np.arange(1, n)
        rows.append(np.zeros(n - 1, dtype=np.int64))
        cols.append(others)
        weights.append(np.maximum(np.hypot(*(xy[others] - xy[0]).T) - offset, 0.0))
    graph = coo_matrix(
        (np.concatenate(weights) + _NUDGE, (np.concatenate(rows), np.concatenate(cols))),
        shape=(n, n),
    ).tocsr()
    tree = minimum_spanning_tree(graph)
    return max(float(tree.sum()) - _NUDGE * (n - 1), 0.0)


def lower_bound_s(problem: Problem, pps_bounds_s: FloatArray | None = None) -> float:
    """A provable lower bound on the optimal makespan (the longest mission), climbs included."""
    fleet = problem.fleet
    r = problem.disk_radius_m
    vf, vh, h = fleet.horizontal_speed_m_s, fleet.vertical_speed_m_s, fleet.cruise_alt_m
    xy = problem.xy_m
    in_pps = pps_lower_bound(problem) if pps_bounds_s is None else pps_bounds_s
    # A disk over the base is partly served by the take-off climb, which the PPS bound does
    # not see: count nothing for it rather than risk overstating.
    over_base = np.hypot(xy[:, 0], xy[:, 1]) < r
    in_pps = np.where(over_base, 0.0, in_pps)
    points = np.vstack([np.zeros(2), xy])
    gap_tree = mst_length(points, offset=r, shift_m=2 * r)
    vertical = 2.0 * h / vh
    total = vertical + (gap_tree / vf + float(in_pps.sum())) / fleet.vehicles
    return max(total, reach_bound_s(problem), pair_bound_s(problem))


PAIR_CANDIDATES = 400
"""The pair bound picks its sensors among this many farthest from the base (at least 4 per
copter): far sensors make long trips, and the search stays O(candidates^2)."""

_PAIR_STARTS = 8
_PAIR_SWAPS = 200


def pair_bound_s(problem: Problem) -> float:
    """The pigeonhole bound of the module docstring (0 when there are no more sensors than
    copters): greedy, each of a few far starts adding the sensor whose least trip to those
    chosen is longest, then swaps out of the tightest pair while that raises the least trip."""
    fleet = problem.fleet
    m, n = fleet.vehicles, problem.n
    if n <= m:
        return 0.0
    r = problem.disk_radius_m
    out = _gaps_from_base_m(problem)
    keep = np.argsort(-out, kind="stable")[: min(n, max(PAIR_CANDIDATES, 4 * (m + 1)))]
    xy, out = problem.xy_m[keep], out[keep]
    between = np.maximum(np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1)) - 2 * r, 0)
    trip = out[:, None] + between + out[None, :]
    np.fill_diagonal(trip, np.inf)
    best = 0.0
    for start in range(min(_PAIR_STARTS, len(keep))):
        chosen = [start]
        least = trip[:, start].copy()  # each candidate's least trip to the chosen
        while len(chosen) < m + 1:
            least[chosen] = -np.inf
            pick = int(np.argmax(least))
            chosen.append(pick)
            least = np.minimum(least, trip[:, pick])
        value = float(trip[np.ix_(chosen, chosen)].min())
        for _ in range(_PAIR_SWAPS):
            # Drop one of the tightest pair for the candidate farthest (in trips) from the rest.
            sub = trip[np.ix_(chosen, chosen)]
            a, b = np.unravel_index(int(np.argmin(sub)), sub.shape)
            improved = False
            for drop in (int(a), int(b)):
                rest = chosen[:drop] + chosen[drop + 1 :]
                rest_least = float(trip[np.ix_(rest, rest)].min()) if len(rest) > 1 else np.inf
                gain = trip[:, rest].min(axis=1)
                gain[rest] = -np.inf
                pick = int(np.argmax(gain))
                new = min(float(gain[pick]), rest_least)
                if new > value * (1 + 1e-12):
                    chosen, value, improved = [*rest, pick], new, True
                    break
            if not improved:
                break
        best = max(best, value)
    return 2.0 * fleet.cruise_alt_m / fleet.vertical_speed_m_s + best / fleet.horizontal_speed_m_s


def reach_bound_s(problem: Problem) -> float:
    """The reach bound alone: some copter flies to the farthest disk and back, climbs
    included. Where a plan's longest mission meets it, no fleet of any size does better."""
    fleet = problem.fleet
    vertical = 2.0 * fleet.cruise_alt_m / fleet.vertical_speed_m_s
    return vertical + 2.0 * float(np.max(_gaps_from_base_m(problem))) / fleet.horizontal_speed_m_s


def _gaps_from_base_m(problem: Problem) -> FloatArray:
    """Per sensor, how far the base is from its disk (0 for a disk over the base)."""
    return np.asarray(np.maximum(np.hypot(*problem.xy_m.T) - problem.disk_radius_m, 0.0))


def paper_lower_bound_s(problem: Problem, ppsa_times_s: FloatArray) -> float:
    """Section VI's bound: (MST of centres / v_f + sum of PPSA times - r/v_f) / m."""
    fleet = problem.fleet
    centres = mst_length(problem.xy_m)
    total = (
        centres / fleet.horizontal_speed_m_s
        + float(np.sum(ppsa_times_s))
        - problem.disk_radius_m / fleet.horizontal_speed_m_s
    )
    return total / fleet.vehicles
