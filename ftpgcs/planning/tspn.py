"""TSPN for equal disjoint disks: a visiting order, and where the tour touches each disk.

The paper cites a (1+eps) scheme that nobody runs. We use what practitioners use:

1. an order from the disks' centres: nearest neighbour, then 2-opt and Or-opt moves with
   neighbour lists until no move improves the tour (a local optimum, O(n log n) per pass);
2. the touching points for that order: each disk's point is moved to the best point of the
   disk given its two neighbours (the chord's point if the neighbours' segment crosses the
   disk, else the best point of the circle), sweeping odd and even positions in turn;
3. 1 and 2 repeated on the touching points while the tour gets shorter.

What this guarantees: the tour is never longer than the optimised tour of the centres, is a
local optimum for the moves above, and its length is reported next to the provable lower
bound of ``bounds.py`` so the gap is visible. No worst-case ratio is claimed.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

Distance = Callable[[int, int], float]

_NEIGHBOURS = 10
_EPS = 1e-9


@dataclass(frozen=True)
class TspnTour:
    """A closed tour from the depot through every disk, in visiting order."""

    order: IntArray  # disk indices, in visiting order (the depot is before the first)
    points_m: FloatArray  # (n, 2): where the tour touches disk order[k]
    length_m: float  # depot -> points -> depot


def tour_length(points: FloatArray, depot: FloatArray) -> float:
    path = np.vstack([depot, points, depot])
    return float(np.sum(np.hypot(*np.diff(path, axis=0).T)))


def _nearest_neighbour(xy: FloatArray, tree: cKDTree) -> list[int]:
    n = len(xy)
    left = np.ones(n, dtype=bool)
    tour = [0]
    left[0] = False
    for _ in range(n - 1):
        here = xy[tour[-1]]
        k = min(n, 16)
        while True:
            _, idx = tree.query(here, k=k)
            free = [int(j) for j in np.atleast_1d(idx) if j < n and left[j]]
            if free or k >= n:
                break
            k = min(n, 4 * k)
        nxt = free[0] if free else int(np.flatnonzero(left)[0])
        tour.append(nxt)
        left[nxt] = False
    return tour


def improve_order(xy: FloatArray, tour: list[int]) -> list[int]:
    """2-opt and Or-opt (segments of 1-3) with neighbour lists, until no move helps."""
    n = len(tour)
    if n < 4:
        return list(tour)
    k = min(_NEIGHBOURS, n - 1)
    _, neigh = cKDTree(xy).query(xy, k=k + 1)
    neigh = neigh[:, 1:].tolist()
    px, py = xy[:, 0].tolist(), xy[:, 1].tolist()

    def d(a: int, b: int) -> float:
        return math.hypot(px[a] - px[b], py[a] - py[b])

    tour = list(tour)
    improved = True
    while improved:
        improved = _two_opt(tour, neigh, d) | _or_opt(tour, neigh, d)
    return tour


def _two_opt(tour: list[int], neigh: list[list[int]], dist: Distance) -> bool:
    n = len(tour)
    pos = [0] * n
    for i, c in enumerate(tour):
        pos[c] = i
    any_move = False
    moved = True
    while moved:
        moved = False
        for i in range(n):
            a, b = tour[i], tour[(i + 1) % n]
            dab = dist(a, b)
            for c in neigh[a]:
                dac = dist(a, c)
                if dac >= dab - _EPS:
                    break
                j = pos[c]
                e = tour[(j + 1) % n]
                if c == b or e == a:
                    continue
                delta = dac + dist(b, e) - dab - dist(c, e)
                if delta < -_EPS:
                    # Reverse b..c (positions i+1..j, cyclically), the shorter side.
                    lo, hi = (i + 1) % n, j
                    length = (hi - lo) % n + 1
                    for step in range(length // 2):
                        u, v = (lo + step) % n, (hi - step) % n
                        tour[u], tour[v] = tour[v], tour[u]
                        pos[tour[u]], pos[tour[v]] = u, v
                    moved = any_move = True
                    break
    return any_move


def _or_opt(tour: list[int], neigh: list[list[int]], dist: Distance) -> bool:
    any_move = False
    moved = True
    while moved:
        moved = False
        n = len(tour)
        for seg_len in (1, 2, 3):
            if n < seg_len + 3:
                continue
            pos = {c: k for k, c in enumerate(tour)}
            for i in range(n):
                seg = [tour[(i + s) % n] for s in range(seg_len)]
                p, q = tour[(i - 1) % n], tour[(i + seg_len) % n]
                first, last = seg[0], seg[-1]
                gain = dist(p, first) + dist(last, q) - dist(p, q)
                if gain <= _EPS:
                    continue
                best: tuple[float, int, bool] | None = None
                segset = set(seg)
                for end in (first, last):
                    for c in neigh[end]:
                        if c in segset:
                            continue
                        c_next = tour[(pos[c] + 1) % n]
                        if c_next in segset:
                            continue
                        dcc = dist(c, c_next)
                        keep = dist(c, first) + dist(last, c_next) - dcc
                        flip = dist(c, last) + dist(first, c_next) - dcc
                        for cost, rev in ((keep, False), (flip, True)):
                            if cost < gain - _EPS and (best is None or cost < best[0]):
                                best = (cost, c, rev)
                if best is not None:
                    _, c, rev = best
                    rest = [x for x in tour if x not in segset]
                    at = rest.index(c) + 1
                    tour[:] = rest[:at] + (seg[::-1] if rev else seg) + rest[at:]
                    moved = any_move = True
                    break
            if moved:
                break
    return any_move


def _best_on_circle(a: FloatArray, b: FloatArray, c: FloatArray, r: float) -> FloatArray:
    """Per row, the point of circle (c, r) minimising |a - p| + |p - b| (a, b outside)."""
    ta = np.arctan2(a[:, 1] - c[:, 1], a[:, 0] - c[:, 0])
    tb = np.arctan2(b[:, 1] - c[:, 1], b[:, 0] - c[:, 0])
    span = (tb - ta + np.pi) % (2 * np.pi) - np.pi  # signed shorter arc from ta to tb

    def cost(theta: FloatArray) -> FloatArray:
        p = c + r * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
        return np.asarray(np.hypot(*(a - p).T) + np.hypot(*(b - p).T))

    # Coarse samples over the arc, then golden section around the best sample.
    samples = 17
    fr = np.linspace(0.0, 1.0, samples)
    thetas = ta[:, None] + span[:, None] * fr[None, :]
    costs = np.stack([cost(thetas[:, k]) for k in range(samples)], axis=1)
    k = np.argmin(costs, axis=1)
    lo = ta + span * fr[np.maximum(k - 1, 0)]
    hi = ta + span * fr[np.minimum(k + 1, samples - 1)]
    g = (math.sqrt(5) - 1) / 2
    for _ in range(40):
        m1 = hi - g * (hi - lo)
        m2 = lo + g * (hi - lo)
        left = cost(m1) <= cost(m2)
        hi = np.where(left, m2, hi)
        lo = np.where(left, lo, m1)
    theta = 0.5 * (lo + hi)
    return np.asarray(c + r * np.stack([np.cos(theta), np.sin(theta)], axis=-1))


def best_touching_points(
    prev_m: FloatArray, next_m: FloatArray, centres_m: FloatArray, r_m: float
) -> FloatArray:
    """For each disk, the point minimising the distance prev -> point -> next."""
    d = next_m - prev_m
    dd = np.einsum("ij,ij->i", d, d)
    s = np.where(dd > 0, np.einsum("ij,ij->i", centres_m - prev_m, d) / np.maximum(dd, 1e-300), 0)
    foot = prev_m + np.clip(s, 0.0, 1.0)[:, None] * d
    crosses = np.hypot(*(foot - centres_m).T) <= r_m
    out = foot.copy()
    rest = ~crosses
    if rest.any():
        out[rest] = _best_on_circle(prev_m[rest], next_m[rest], centres_m[rest], r_m)
    return out


def optimise_touching_points(
    centres_m: FloatArray, r_m: float, depot_m: FloatArray, start_m: FloatArray | None = None
) -> FloatArray:
    """Touching points for disks visited in the given row order, by alternating sweeps."""
    n = len(centres_m)
    pts = centres_m.copy() if start_m is None else start_m.copy()
    length = tour_length(pts, depot_m)
    for _ in range(200):
        for parity in (0, 1):
            idx = np.arange(parity, n, 2)
            if len(idx) == 0:
                continue
            ext = np.vstack([depot_m, pts, depot_m])
            pts[idx] = best_touching_points(ext[idx], ext[idx + 2], centres_m[idx], r_m)
        new = tour_length(pts, depot_m)
        if length - new <= 1e-10 * max(length, 1.0):
            break
        length = new
    return pts


def solve_tspn(centres_m: FloatArray, r_m: float, depot_m: FloatArray) -> TspnTour:
    """A short closed tour from ``depot_m`` touching every disk (centre, radius r_m)."""
    centres = np.asarray(centres_m, dtype=float).reshape(-1, 2)
    depot = np.asarray(depot_m, dtype=float).reshape(2)
    n = len(centres)
    if n == 1:
        pts = optimise_touching_points(centres, r_m, depot)
        return TspnTour(np.zeros(1, dtype=np.int64), pts, tour_length(pts, depot))
    # City 0 is the depot; cities 1..n the disks.
    cities = np.vstack([depot, centres])
    tour = improve_order(cities, _nearest_neighbour(cities, cKDTree(cities)))
    points = cities.copy()
    best_len = math.inf
    best: tuple[list[int], FloatArray] | None = None
    for _ in range(6):
        at = tour.index(0)
        tour = tour[at:] + tour[:at]
        order = np.array(tour[1:], dtype=np.int64) - 1
        pts = optimise_touching_points(centres[order], r_m, depot, points[order + 1])
        length = tour_length(pts, depot)
        if length >= best_len - 1e-9 * max(best_len, 1.0):
            break
        best_len, best = length, (tour, pts)
        points[order + 1] = pts
        tour = improve_order(points, tour)
    assert best is not None
    tour, pts = best
    return TspnTour(np.array(tour[1:], dtype=np.int64) - 1, pts, best_len)
