"""PPS: how a copter flies, dives and hovers inside one sensor's cylinder (the paper's Algorithm 1).

By the paper's Lemma 1 an optimal visit flies from the entry point b along the radius towards
the disk's centre for a depth x, dives straight down by w, hovers, and comes back the same way.
Its cost as a function of (x, w) only depends on the sensor's data V, not on where b is, so
one table of the grid serves every sensor of a problem.

Grid quantities (x = t*dx along the radius, w = depth of the dive below h):

- T[t, l]      travel time of the round trip: 2x/v_f + 2w/v_h
- D_out[t, l]  data gathered on that round trip, every small piece counted at its outer
               (farther, slower) end: a lower bound on the true data. This is the paper's V_{t,l}.
- D_in[t, l]   the same with every piece counted at its inner (nearer, faster) end: an upper
               bound on the true data.
- C[t, l]      the rate while hovering at the node.

PPSA takes the best node with D_out (an upper bound of that node's true cost, so a plan that
is feasible as written); ``pps_lower_bound`` takes, over every cell, travel to the cell's near
corner and data and rate at its far corner: no visit of any shape can do better.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ftpgcs.errors import PlanningError
from ftpgcs.planning.problem import Problem
from ftpgcs.planning.radio import rate

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class PpsGrid:
    """The node tables of one grid over (x, w) for one problem's r, h, h0, speeds and radio."""

    x_m: FloatArray  # (T,) horizontal depth from the entry point
    w_m: FloatArray  # (L,) dive depth below the cruise altitude
    travel_s: FloatArray  # (T, L)
    data_out: FloatArray  # (T, L)
    data_in: FloatArray  # (T, L)
    rate: FloatArray  # (T, L)

    @classmethod
    def build(cls, problem: Problem, x_m: FloatArray, w_m: FloatArray) -> PpsGrid:
        fleet, radio = problem.fleet, problem.radio
        r, h = problem.disk_radius_m, fleet.cruise_alt_m
        vf, vh = fleet.horizontal_speed_m_s, fleet.vertical_speed_m_s
        rho = r - x_m  # distance from the disk's centre
        alt = h - w_m
        c = rate(np.sqrt(rho[:, None] ** 2 + alt[None, :] ** 2), radio)  # (T, L)
        dx = np.diff(x_m)
        dw = np.diff(w_m)
        c_top = c[:, 0]
        # Horizontal round trip to node t: pieces k < t, at rho_k (outer) or rho_{k+1} (inner).
        h_out = np.concatenate([[0.0], np.cumsum(2.0 * dx / vf * c_top[:-1])])
        h_in = np.concatenate([[0.0], np.cumsum(2.0 * dx / vf * c_top[1:])])
        # Vertical round trip at column t down to node l: pieces j < l, at w_j or w_{j+1}.
        zeros = np.zeros((len(x_m), 1))
        v_out = np.concatenate([zeros, np.cumsum(2.0 * dw / vh * c[:, :-1], axis=1)], axis=1)
        v_in = np.concatenate([zeros, np.cumsum(2.0 * dw / vh * c[:, 1:], axis=1)], axis=1)
        travel = 2.0 * x_m[:, None] / vf + 2.0 * w_m[None, :] / vh
        return cls(x_m, w_m, travel, h_out[:, None] + v_out, h_in[:, None] + v_in, c)


MAX_GRID_CELLS = 40_000_000
BOUNDED_GRID_N = 40
"""The grid parameter n that planners beyond the paper use whatever the number of sensors:
delta = r/240, so by Theorem 2 each visit is within r/(40 v_f) of the best (0.2 s for the
paper's r = 80 m and v_f = 10 m/s), and PPSA costs O(n) rather than O(n^3)."""


def paper_grid(problem: Problem, grid_n: int | None = None) -> PpsGrid:
    """Algorithm 1's grid: delta = r/(6n) along the radius, eta = delta*v_h/v_f down the dive.

    The last dive step is the remainder h - h0 - (tau-1)*eta, so the deepest node sits at h0.
    The pseudo-code's rate and time at l = tau use h - tau*eta, which lies below h0; we follow
    the geometry of Fig. 3 (node tau is at h0) instead.
    """
    fleet = problem.fleet
    n = problem.n if grid_n is None else grid_n
    r = problem.disk_radius_m
    delta = r / (6 * n)
    eta = delta / fleet.horizontal_speed_m_s * fleet.vertical_speed_m_s
    span = fleet.cruise_alt_m - fleet.min_alt_m
    tau = math.ceil(span / eta - 1e-9)
    cells = (6 * n + 1) * (tau + 1)
    if cells > MAX_GRID_CELLS:
        # The paper's grid grows as n^2 per sensor; past this it would take minutes and
        # gigabytes. Say so rather than exhaust the machine.
        raise PlanningError(
            f"PPSA's paper grid for n = {n} has {cells:,} nodes (more than "
            f"{MAX_GRID_CELLS:,}): the paper-faithful planners suit a few hundred sensors; "
            "use --algorithm balanced, whose grid does not grow with n"
        )
    x: FloatArray = np.arange(6 * n + 1, dtype=np.float64) * delta
    x[-1] = r
    w: FloatArray = np.minimum(np.arange(tau + 1) * eta, span).astype(np.float64)
    return PpsGrid.build(problem, x, w)


def uniform_grid(problem: Problem, cells_x: int, cells_w: int) -> PpsGrid:
    """A grid with a fixed number of cells, whatever the number of sensors."""
    fleet = problem.fleet
    x = np.linspace(0.0, problem.disk_radius_m, cells_x + 1)
    w = np.linspace(0.0, fleet.cruise_alt_m - fleet.min_alt_m, cells_w + 1)
    return PpsGrid.build(problem, x, w)


@dataclass(frozen=True)
class PpsSolution:
    """Per sensor: where and how long to hover, and the visit's cost in the PPS model."""

    depth_m: FloatArray  # x: horizontal distance from the entry point towards the centre
    dive_m: FloatArray  # w: depth of the dive below the cruise altitude
    hover_s: FloatArray
    time_s: FloatArray  # E_phi^i = 2x/v_f + 2w/v_h + hover_s
    flight_data: FloatArray  # data the round trip gathers (PPSA's V_{t,l})


def ppsa(problem: Problem, grid: PpsGrid | None = None) -> PpsSolution:
    """Algorithm 1 for every sensor: the best grid node with in-flight data counted low.

    A node whose round trip alone gathers V (the pseudo-code's E = M) is not a candidate:
    PPSA always hovers, and t = l = 0 (hover at the entry point) is always available.
    """
    g = paper_grid(problem) if grid is None else grid
    inv_rate = 1.0 / g.rate
    base = g.travel_s - g.data_out * inv_rate  # E = base + V / C where data_out < V
    best, time = _argmin_per_value(problem.data, _Gated(base.ravel(), inv_rate.ravel(), g))
    t, l = np.unravel_index(best, g.rate.shape)
    flight = g.data_out[t, l]
    hover = (problem.data - flight) * inv_rate[t, l]
    return PpsSolution(g.x_m[t], g.w_m[l], hover, time, flight)


def pps_lower_bound(problem: Problem, grid: PpsGrid | None = None) -> FloatArray:
    """Per sensor, a time no visit of its cylinder that gathers all its data can beat.

    Over every cell [x_t, x_t+1] x [w_l, w_l+1]: travel to the near corner, plus the hover
    still needed with the data and the rate of the far corner (both only grow inward and
    downward). It rests on the paper's Lemma 1 (an optimal visit is a radial round trip with
    one dive); it is valid for any grid, and tight to about 2*dx/v_f + 2*dw/v_h.
    """
    g = uniform_grid(problem, 400, 400) if grid is None else grid
    near = g.travel_s[:-1, :-1]
    far_data = g.data_in[1:, 1:]
    far_inv_rate = 1.0 / g.rate[1:, 1:]
    hinge = _Hinge(near.ravel(), far_data.ravel(), far_inv_rate.ravel())
    return _argmin_per_value(problem.data, hinge)[1]


def pps_upper_bound(problem: Problem, grid: PpsGrid) -> FloatArray:
    """Per sensor, the best true cost over the grid's nodes, hover or not: a brute-force search.

    Each node's plan is feasible with its in-flight data counted low, so its cost is at least
    the optimum; with a fine grid this is the "fine search" that Theorem 2 compares PPSA with.
    """
    inv_rate = 1.0 / grid.rate
    hinge = _Hinge(grid.travel_s.ravel(), grid.data_out.ravel(), inv_rate.ravel())
    return _argmin_per_value(problem.data, hinge)[1]


# Each sensor's search above is a minimum over the grid's cells of a cost that depends only
# on its data V. Done sensor by sensor it costs n x cells (10,000 sensors x 160,000 cells is
# minutes). Sensors sorted by V are taken in groups; for a group's range [lo, hi] of V, a
# cell can only win if its least cost over the range is at most an upper bound of the best
# cost over the range, and only those few cells are searched. Float addition and
# multiplication are monotone, so the pruning is exact: the same minimum, the same cell
# (the first one in grid order among equals), bit for bit, as the search over every cell.

_GROUPS = 8  # ranges of V to start with; a range whose search costs too much is halved
_SPLIT = 4  # halve a range when its search costs more than this many passes over the grid
_BLOCK = 1 << 21  # most (sensor, cell) costs held at once


class _Hinge:
    """cost(V) = a + max(V - b, 0) * c per cell: a travel, then the hover for what is left."""

    def __init__(self, a: FloatArray, b: FloatArray, c: FloatArray) -> None:
        self.a, self.b, self.c = a, b, c
        self.size = len(a)

    def costs(self, v: FloatArray, cells: NDArray[np.intp]) -> FloatArray:
        """(k, cells) costs for the (k, 1) data ``v``."""
        return np.asarray(self.a[cells] + np.maximum(v - self.b[cells], 0.0) * self.c[cells])

    def least(self, lo: float, hi: float) -> FloatArray:
        """Per cell, its least cost over V in [lo, hi] (costs grow with V)."""
        return np.asarray(self.a + np.maximum(lo - self.b, 0.0) * self.c)

    def best_at_most(self, lo: float, hi: float) -> float:
        """An upper bound of the best cost for any V in [lo, hi]."""
        return float(np.min(self.a + np.maximum(hi - self.b, 0.0) * self.c))


class _Gated:
    """PPSA's cost(V) = base + V * c, for cells whose round trip gathers less than V."""

    def __init__(self, base: FloatArray, c: FloatArray, grid: PpsGrid) -> None:
        self.base, self.c, self.gate = base, c, grid.data_out.ravel()
        self.size = len(base)

    def costs(self, v: FloatArray, cells: NDArray[np.intp]) -> FloatArray:
        cost = self.base[cells] + v * self.c[cells]
        return np.asarray(np.where(self.gate[cells] < v, cost, np.inf))

    def least(self, lo: float, hi: float) -> FloatArray:
        # A cell opens once V passes its gate; from there its cost grows with V.
        cost = self.base + np.maximum(lo, self.gate) * self.c
        return np.asarray(np.where(self.gate < hi, cost, np.inf))

    def best_at_most(self, lo: float, hi: float) -> float:
        # Cells open at lo stay open up to hi, where they cost the most.
        return float(np.min(np.where(self.gate < lo, self.base + hi * self.c, np.inf)))


def _argmin_per_value(
    values: FloatArray, family: _Hinge | _Gated
) -> tuple[NDArray[np.intp], FloatArray]:
    """Per value, the first cell of least cost and that cost, searching few cells per value."""
    n = len(values)
    order = np.argsort(values, kind="stable")
    best = np.zeros(n, dtype=np.intp)
    cost = np.zeros(n)
    todo = np.array_split(order, min(_GROUPS, n))
    while todo:
        chunk = todo.pop()
        v = values[chunk]
        lo, hi = float(v[0]), float(v[-1])
        cells = np.flatnonzero(family.least(lo, hi) <= family.best_at_most(lo, hi))
        if len(chunk) > 1 and len(chunk) * len(cells) > _SPLIT * family.size:
            # A wide range of V on a flat cost leaves many candidates: narrow it.
            todo += np.array_split(chunk, 2)
            continue
        step = max(1, _BLOCK // max(len(cells), 1))
        for at in range(0, len(chunk), step):
            rows = chunk[at : at + step]
            c = family.costs(values[rows][:, None], cells)
            k = np.argmin(c, axis=1)
            best[rows] = cells[k]
            cost[rows] = c[np.arange(len(rows)), k]
    return best, cost
