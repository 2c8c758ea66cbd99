"""TSPN for equal disjoint disks: a visiting order, and where the tour touches each disk.

The paper cites a (1+eps) scheme that nobody runs. We use what practitioners use:

1. an order from the disks' centres: nearest neighbour, then 2-opt and Or-opt moves with
   neighbour lists until no move improves the tour (a local optimum, O(n log n) per pass),
   then an iterated local search: local double-bridge kicks, each repaired by the same
   moves and kept only when the tour got shorter (seeded, so plans stay reproducible);
2. the touching points for that order: each disk's point is moved to the best point of the
   disk given its two neighbours (the chord's point if the neighbours' segment crosses the
   disk, else the best point of the circle), sweeping odd and even positions in turn;
3. 1 (without kicks) and 2 repeated on the touching points while the tour gets shorter.

On fields of up to LEGACY_N disks the search this module used before (positional sweeps,
O(n^2)) runs too, from its own start, and the shorter tour through the disks is kept: its
local optima differ, and on a few small fields they are the better ones for the disks.

What this guarantees: the tour is never longer than the optimised tour of the centres, is a
local optimum for the moves above, and its length is reported next to the provable lower
bound of ``bounds.py`` so the gap is visible. No worst-case ratio is claimed.
"""

from __future__ import annotations

import math
import random
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from math import hypot

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from ftpgcs.planning.progress import report

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

Distance = Callable[[int, int], float]
Improver = Callable[[FloatArray, list[int]], list[int]]

_NEIGHBOURS = 10
_EPS = 1e-9
_KICK_SPAN = 25  # longest stretch a kick moves: kicks stay local, and so does the repair
LEGACY_N = 200  # up to here the O(n^2) legacy search is cheap (0.1 s) and runs as well
_SHORT = 48  # reversals up to this long are cheaper as Python swaps than in numpy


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


def improve_order(xy: FloatArray, tour: list[int], kicks: int = 0, seed: int = 0) -> list[int]:
    """2-opt and Or-opt (segments of 1-3) with neighbour lists, until no move helps.

    The tour lives in an array with each city's position beside it, so that a move costs the
    reversal or shift of the shorter side rather than a rebuilt list; cities whose edges did
    not change are not looked at again ("don't look bits"), so a pass over a tour that is
    already good costs O(n) and the whole search about O(n log n) on planar fields.

    With ``kicks``, that many times more: two short neighbouring stretches of the tour swap
    places (a double bridge, which 2-opt and Or-opt cannot undo in one move), the search runs
    again around them, and the result is kept only if shorter (iterated local search, seeded).
    """
    n = len(tour)
    if n < 4:
        return list(tour)
    search = _LocalSearch(np.asarray(xy, dtype=float), tour)
    search.run()
    if kicks > 0 and n >= 8:
        search.kick(kicks, seed)
    return [int(c) for c in search.order.tolist()]


class _LocalSearch:
    """First-improvement 2-opt and Or-opt on an array tour, driven by a queue of cities."""

    def __init__(self, xy: FloatArray, tour: list[int]) -> None:
        n = len(tour)
        k = min(_NEIGHBOURS, n - 1)
        near_m, near = cKDTree(xy).query(xy, k=k + 1)
        # Row 0 of a query is the city itself, except among duplicates: drop it by name.
        self.neigh: list[list[int]] = []
        self.neigh_m: list[list[float]] = []
        for c, (row, dist) in enumerate(zip(near.tolist(), near_m.tolist(), strict=True)):
            pairs = [(j, d) for j, d in zip(row, dist, strict=True) if j != c][:k]
            self.neigh.append([j for j, _ in pairs])
            self.neigh_m.append([d for _, d in pairs])
        self.px: list[float] = xy[:, 0].tolist()
        self.py: list[float] = xy[:, 1].tolist()
        self.n = n
        self.order = np.array(tour, dtype=np.int64)
        self.pos = np.empty(n, dtype=np.int64)
        self.pos[self.order] = np.arange(n)
        # Scalar reads and writes through memoryviews: several times cheaper than numpy's.
        self.t: memoryview = self.order.data
        self.p: memoryview = self.pos.data
        self.queue = deque(tour)
        self.queued = [True] * n
        self.delta_m = 0.0  # length change since the last reset, for the kicks
        # While kicking: the changes since the kick, as (start, length) reversals or the
        # positions rewritten (their previous cities in _old, in the same order).
        self.journal: list[tuple[int, int] | IntArray] | None = None
        self._old: list[IntArray] = []

    def d(self, a: int, b: int) -> float:
        px, py = self.px, self.py
        return math.hypot(px[a] - px[b], py[a] - py[b])

    def run(self) -> None:
        """Look at queued cities until none has an improving move."""
        queue, queued = self.queue, self.queued
        n = self.n
        looked = 0
        while queue:
            a = queue.popleft()
            queued[a] = False
            while self._two_opt(a) or self._or_opt(a):
                pass
            looked += 1
            if looked % 1024 == 0:
                report("tour", min(looked, n), max(n, looked + len(queue)))

    def kick(self, kicks: int, seed: int) -> None:
        """Iterated local search: double-bridge kicks of nearby stretches, kept if shorter."""
        rng = random.Random(seed)
        n, t, d = self.n, self.t, self.d
        longest = max(1, min(_KICK_SPAN, (n - 2) // 2))
        for done in range(kicks):
            # Every change is journalled, so that a kick that does not pay is undone at the
            # cost of what it changed rather than of a copy of the whole tour.
            self.journal = []
            i = rng.randrange(n)
            l1, l2 = rng.randint(1, longest), rng.randint(1, longest)
            # a [b1..b2] [c1..c2] e  ->  a [c1..c2] [b1..b2] e
            a, b1, b2 = t[i], t[(i + 1) % n], t[(i + l1) % n]
            c1, c2, e = t[(i + l1 + 1) % n], t[(i + l1 + l2) % n], t[(i + l1 + l2 + 1) % n]
            self.delta_m = d(a, c1) + d(c2, b1) + d(b2, e) - d(a, b1) - d(b2, c1) - d(c2, e)
            idx = (i + 1 + np.arange(l1 + l2)) % n
            cities = self.order[idx]
            self._put(idx, np.concatenate([cities[l1:], cities[:l1]]))
            self._touch(a, b1, b2, c1, c2, e)
            self.run()
            if self.delta_m >= -_EPS:
                self._undo()
            if done % 256 == 0:
                report("tour kicks", done, kicks)
        self.journal = None

    def _undo(self) -> None:
        journal = self.journal
        assert journal is not None
        for entry in reversed(journal):
            if isinstance(entry, tuple):
                self._flip(*entry)  # a reversal undoes itself
            else:
                self.order[entry] = self._old.pop()
                self.pos[self.order[entry]] = entry
        journal.clear()
        self._old.clear()

    def _touch(self, *cities: int) -> None:
        queued, queue = self.queued, self.queue
        for c in cities:
            if not queued[c]:
                queued[c] = True
                queue.append(c)

    def _two_opt(self, a: int) -> bool:
        """Replace edges (a, b) and (c, e) by (a, c) and (b, e), b and e on the same side."""
        # Distances are written out inline: this loop is the planner's hottest Python.
        t, p, n, px, py = self.t, self.p, self.n, self.px, self.py
        i = p[a]
        xa, ya = px[a], py[a]
        for step in (1, -1):
            b = t[(i + step) % n]
            xb, yb = px[b], py[b]
            dab = hypot(xa - xb, ya - yb)
            for c, dac in zip(self.neigh[a], self.neigh_m[a], strict=True):
                if dac >= dab - _EPS:
                    break  # neighbours come nearest first: no later one can gain
                j = p[c]
                e = t[(j + step) % n]
                if c == b or e == a:
                    continue
                xe, ye = px[e], py[e]
                delta = dac + hypot(xb - xe, yb - ye) - dab - hypot(px[c] - xe, py[c] - ye)
                if delta < -_EPS:
                    self.delta_m += delta
                    if step == 1:
                        self._reverse(i + 1, j)  # a b..c e -> a c..b e
                    else:
                        self._reverse(j, i - 1)  # e c..b a -> e b..c a
                    self._touch(a, b, c, e)
                    return True
        return False

    def _or_opt(self, a: int) -> bool:
        """Move a segment of 1-3 cities ending at ``a`` between two neighbouring cities.

        For each segment the best insertion next to a neighbour of either end is taken (in
        either orientation), as long as the new edge at that end is shorter than the gain
        of taking the segment out: the usual neighbour-list pruning.
        """
        t, p, n, px, py = self.t, self.p, self.n, self.px, self.py
        i = p[a]
        for length in (1, 2, 3):
            if n < length + 3:
                break
            for start in (i,) if length == 1 else (i, (i - length + 1) % n):
                s1, s2 = t[start], t[(start + length - 1) % n]
                before, after = t[(start - 1) % n], t[(start + length) % n]
                x1, y1, x2, y2 = px[s1], py[s1], px[s2], py[s2]
                xb, yb, xa, ya = px[before], py[before], px[after], py[after]
                gain = hypot(xb - x1, yb - y1) + hypot(x2 - xa, y2 - ya) - hypot(xb - xa, yb - ya)
                if gain <= _EPS:
                    continue
                best = gain - _EPS
                move: tuple[int, bool] | None = None  # (insert after position, reversed)
                ends = ((s1, x2, y2),) if length == 1 else ((s1, x2, y2), (s2, x1, y1))
                for end, xo, yo in ends:  # (xo, yo): the segment's other end
                    for c, dce in zip(self.neigh[end], self.neigh_m[end], strict=True):
                        if dce >= best:
                            break
                        jc = p[c]
                        if (jc - start) % n < length:
                            continue  # c is in the segment
                        xc, yc = px[c], py[c]
                        # c then the segment: end joins c, the other end c's successor.
                        nxt = t[(jc + 1) % n]
                        if nxt != s1:
                            xn, yn = px[nxt], py[nxt]
                            cost = dce + hypot(xo - xn, yo - yn) - hypot(xc - xn, yc - yn)
                            if cost < best:
                                best, move = cost, (jc, end == s2)
                        # The segment then c: end joins c, the other end c's predecessor.
                        prv = t[(jc - 1) % n]
                        if prv != s2:
                            xn, yn = px[prv], py[prv]
                            cost = dce + hypot(xo - xn, yo - yn) - hypot(xc - xn, yc - yn)
                            if cost < best:
                                best, move = cost, ((jc - 1) % n, end == s1)
                if move is not None:
                    at, flip = move
                    touched = (before, after, s1, s2, t[at], t[(at + 1) % n])
                    self.delta_m += best - gain  # best is the insertion cost found
                    self._move(start, length, at, flip)
                    self._touch(*touched)
                    return True
        return False

    def _reverse(self, i: int, j: int) -> None:
        """Reverse positions i..j (cyclic), or the rest of the tour if shorter: same cycle."""
        n = self.n
        i, j = i % n, j % n
        length = (j - i) % n + 1
        if 2 * length > n:
            i, length = (j + 1) % n, n - length
        if length >= 2:
            self._flip(i, length)
            if self.journal is not None:
                self.journal.append((i, length))

    def _flip(self, i: int, length: int) -> None:
        n = self.n
        if length <= _SHORT:
            t, p = self.t, self.p
            j = i + length - 1
            for step in range(length // 2):
                u, v = (i + step) % n, (j - step) % n
                cu, cv = t[u], t[v]
                t[u], t[v] = cv, cu
                p[cv], p[cu] = u, v
            return
        idx = (i + np.arange(length)) % n
        cities = self.order[idx][::-1]
        self.order[idx] = cities
        self.pos[cities] = idx

    def _put(self, idx: IntArray, cities: IntArray) -> None:
        """Write ``cities`` at positions ``idx``, journalled."""
        if self.journal is not None:
            self.journal.append(idx)
            self._old.append(self.order[idx])
        self.order[idx] = cities
        self.pos[cities] = idx

    def _move(self, start: int, length: int, at: int, flip: bool) -> None:
        """Put the segment of ``length`` at ``start`` after position ``at``, maybe reversed.

        Only the stretch between the segment and its new place moves: the cities from the
        segment forward to ``at``, or from ``at``'s successor forward to the segment's end,
        whichever is shorter.
        """
        n = self.n
        forward = (at - start) % n + 1
        backward = (start + length - 1 - (at + 1)) % n + 1
        if forward <= backward:
            idx = (start + np.arange(forward)) % n
            cities = self.order[idx]
            segment, rest = cities[:length], cities[length:]
            new = np.concatenate([rest, segment[::-1] if flip else segment])
        else:
            idx = (at + 1 + np.arange(backward)) % n
            cities = self.order[idx]
            segment, rest = cities[backward - length :], cities[: backward - length]
            new = np.concatenate([segment[::-1] if flip else segment, rest])
        self._put(idx, new)


_ARC_SAMPLES = 9
_GOLDEN_STEPS = 24  # the bracket (a quarter of the arc at most) shrinks to ~1e-5 of itself
_GOLDEN = (math.sqrt(5) - 1) / 2
_SCALAR_ROWS = 24
"""Below this many rows the search runs row by row in plain floats: numpy's per-call cost
dominates small arrays (measured: 5 rows 0.37 ms in numpy, 0.07 ms row by row; even at 20
rows), and a copter's share of a fleet plan is touched a few rows at a time, thousands of
times. Both paths do the same arithmetic and give the same points."""


def _best_on_circle(
    a: FloatArray, b: FloatArray, c: FloatArray, r: float | FloatArray
) -> FloatArray:
    """Per row, the point of circle (c, r) minimising |a - p| + |p - b| (a, b outside)."""
    if len(a) < _SCALAR_ROWS:
        radius = np.broadcast_to(np.asarray(r, dtype=float), (len(a),))
        rows = zip(a.tolist(), b.tolist(), c.tolist(), radius.tolist(), strict=True)
        return np.array([_best_on_circle_row(*row) for row in rows]).reshape(-1, 2)
    ax, ay = a[:, 0] - c[:, 0], a[:, 1] - c[:, 1]
    bx, by = b[:, 0] - c[:, 0], b[:, 1] - c[:, 1]
    ta = np.arctan2(ay, ax)
    span = (np.arctan2(by, bx) - ta + np.pi) % (2 * np.pi) - np.pi  # signed shorter arc

    def cost(theta: FloatArray) -> FloatArray:
        px, py = r * np.cos(theta), r * np.sin(theta)
        return np.asarray(np.hypot(ax - px, ay - py) + np.hypot(bx - px, by - py))

    # Coarse samples over the arc (the cost is unimodal on it), then golden section around
    # the best sample. Arrays are kept per coordinate: this runs millions of times.
    fr = np.linspace(0.0, 1.0, _ARC_SAMPLES)
    costs = np.array([cost(ta + span * f) for f in fr])  # (samples, rows)
    k = np.argmin(costs, axis=0)
    lo = ta + span * fr[np.maximum(k - 1, 0)]
    hi = ta + span * fr[np.minimum(k + 1, _ARC_SAMPLES - 1)]
    g = _GOLDEN
    x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
    f1, f2 = cost(x1), cost(x2)
    for _ in range(_GOLDEN_STEPS):  # one new cost per step: the other inner point is kept
        left = f1 <= f2  # the minimum lies in [lo, x2]
        hi = np.where(left, x2, hi)
        lo = np.where(left, lo, x1)
        x = np.where(left, hi - g * (hi - lo), lo + g * (hi - lo))
        f = cost(x)
        x1, x2 = np.where(left, x, x2), np.where(left, x1, x)
        f1, f2 = np.where(left, f, f2), np.where(left, f1, f)
    theta = 0.5 * (lo + hi)
    return np.stack([c[:, 0] + r * np.cos(theta), c[:, 1] + r * np.sin(theta)], axis=1)


def _best_on_circle_row(
    a: list[float], b: list[float], c: list[float], r: float
) -> tuple[float, float]:
    """_best_on_circle for one row, in plain floats (the same steps)."""
    ax, ay, bx, by = a[0] - c[0], a[1] - c[1], b[0] - c[0], b[1] - c[1]
    ta = math.atan2(ay, ax)
    span = (math.atan2(by, bx) - ta + math.pi) % (2 * math.pi) - math.pi

    def cost(theta: float) -> float:
        px, py = r * math.cos(theta), r * math.sin(theta)
        return math.hypot(ax - px, ay - py) + math.hypot(bx - px, by - py)

    last = _ARC_SAMPLES - 1
    costs = [cost(ta + span * (j / last)) for j in range(_ARC_SAMPLES)]
    k = min(range(_ARC_SAMPLES), key=costs.__getitem__)
    lo, hi = ta + span * (max(k - 1, 0) / last), ta + span * (min(k + 1, last) / last)
    g = _GOLDEN
    x1, x2 = hi - g * (hi - lo), lo + g * (hi - lo)
    f1, f2 = cost(x1), cost(x2)
    for _ in range(_GOLDEN_STEPS):
        if f1 <= f2:  # the minimum lies in [lo, x2]
            hi, x2, f2 = x2, x1, f1
            x1 = hi - g * (hi - lo)
            f1 = cost(x1)
        else:
            lo, x1, f1 = x1, x2, f2
            x2 = lo + g * (hi - lo)
            f2 = cost(x2)
    theta = 0.5 * (lo + hi)
    return c[0] + r * math.cos(theta), c[1] + r * math.sin(theta)


def best_touching_points(
    prev_m: FloatArray, next_m: FloatArray, centres_m: FloatArray, r_m: float | FloatArray
) -> FloatArray:
    """For each disk, the point minimising the distance prev -> point -> next; ``r_m`` is one
    radius for all, or one per row."""
    d = next_m - prev_m
    dd = np.einsum("ij,ij->i", d, d)
    s = np.where(dd > 0, np.einsum("ij,ij->i", centres_m - prev_m, d) / np.maximum(dd, 1e-300), 0)
    foot = prev_m + np.clip(s, 0.0, 1.0)[:, None] * d
    radius = np.broadcast_to(np.asarray(r_m, dtype=float), (len(prev_m),))
    crosses = np.hypot(*(foot - centres_m).T) <= radius
    out = foot.copy()
    rest = ~crosses
    if rest.any():
        out[rest] = _best_on_circle(prev_m[rest], next_m[rest], centres_m[rest], radius[rest])
    return np.asarray(out, dtype=np.float64)


def optimise_touching_points(
    centres_m: FloatArray,
    r_m: float,
    depot_m: FloatArray,
    start_m: FloatArray | None = None,
    end_m: FloatArray | None = None,
) -> FloatArray:
    """Touching points for disks visited in the given row order, by alternating sweeps: a
    tour from ``depot_m`` and back, or with ``end_m`` a path from ``depot_m`` to ``end_m``."""
    n = len(centres_m)
    last = depot_m if end_m is None else end_m
    pts = centres_m.copy() if start_m is None else start_m.copy()

    def length_of(points: FloatArray) -> float:
        path = np.vstack([depot_m, points, last])
        return float(np.sum(np.hypot(*np.diff(path, axis=0).T)))

    length = length_of(pts)
    for _ in range(200):
        for parity in (0, 1):
            idx = np.arange(parity, n, 2)
            if len(idx) == 0:
                continue
            ext = np.vstack([depot_m, pts, last])
            pts[idx] = best_touching_points(ext[idx], ext[idx + 2], centres_m[idx], r_m)
        new = length_of(pts)
        if length - new <= 1e-10 * max(length, 1.0):
            break
        length = new
    return pts


def _legacy_improve_order(xy: FloatArray, tour: list[int]) -> list[int]:
    """The search before ``_LocalSearch``: positional sweeps, Or-opt rebuilding the list (O(n^2)).

    Kept for small fields only, as a second start: its local optima are different, and on a
    few fields better for the disks, so with it ``solve_tspn`` is never longer than it was.
    """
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
        improved = _legacy_two_opt(tour, neigh, d) | _legacy_or_opt(tour, neigh, d)
    return tour


def _legacy_two_opt(tour: list[int], neigh: list[list[int]], dist: Distance) -> bool:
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


def _legacy_or_opt(tour: list[int], neigh: list[list[int]], dist: Distance) -> bool:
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


def default_kicks(n: int) -> int:
    """How many kicks ``solve_tspn`` spends on n disks: 200, then two per disk for the first
    2,000 disks and one per disk after (a kick costs about 0.3 ms here; past a few thousand
    disks the second kick per disk buys 0.1 % of tour length for 3 s)."""
    return 200 + n + min(n, 2000)


def solve_tspn(
    centres_m: FloatArray, r_m: float, depot_m: FloatArray, kicks: int | None = None
) -> TspnTour:
    """A short closed tour from ``depot_m`` touching every disk (centre, radius r_m).

    ``kicks`` (default ``default_kicks(n)``) is the effort of the iterated local search on
    the order of the disks; 0 is plain 2-opt and Or-opt.
    """
    return tspn_candidates(centres_m, r_m, depot_m, kicks)[0]


def tspn_candidates(
    centres_m: FloatArray, r_m: float, depot_m: FloatArray, kicks: int | None = None
) -> list[TspnTour]:
    """The tours ``solve_tspn`` chooses from, shortest first: the iterated local search's,
    and up to LEGACY_N disks the legacy search's (the tour this module drew before).

    A planner that cuts the tour among copters may want both: a shorter tour does not always
    split into shorter missions.
    """
    centres = np.asarray(centres_m, dtype=float).reshape(-1, 2)
    depot = np.asarray(depot_m, dtype=float).reshape(2)
    n = len(centres)
    if n == 1:
        pts = optimise_touching_points(centres, r_m, depot)
        return [TspnTour(np.zeros(1, dtype=np.int64), pts, tour_length(pts, depot))]
    # City 0 is the depot; cities 1..n the disks.
    cities = np.vstack([depot, centres])
    effort = default_kicks(n) if kicks is None else kicks
    plain = improve_order(cities, _nearest_neighbour(cities, cKDTree(cities)))
    kicked = improve_order(cities, plain, effort) if effort else plain
    tours = [_touching_rounds(centres, r_m, depot, cities, kicked, improve_order)]
    if n <= LEGACY_N:
        legacy = _legacy_improve_order(cities, _nearest_neighbour(cities, cKDTree(cities)))
        tours.append(_touching_rounds(centres, r_m, depot, cities, legacy, _legacy_improve_order))
    # Stable: on a tie the iterated local search's tour comes first.
    return sorted(tours, key=lambda tour: tour.length_m)


def _touching_rounds(
    centres: FloatArray,
    r_m: float,
    depot: FloatArray,
    cities: FloatArray,
    tour: list[int],
    improve: Improver,
) -> TspnTour:
    """Touching points for the order, then the order for the points, while the tour shortens."""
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
        tour = improve(points, tour)
    assert best is not None
    tour, pts = best
    return TspnTour(np.array(tour[1:], dtype=np.int64) - 1, pts, best_len)
