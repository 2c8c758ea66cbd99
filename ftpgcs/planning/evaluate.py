"""Fly any fleet's legs in the paper's model: each vehicle's time and each sensor's data.

This is the judge every planner, every mission read back from a file and every test leans
on. It knows nothing of how the legs were made: horizontal motion at v_f, vertical at v_h,
hovers as written, and the rate C(d) integrated along every leg inside every cylinder.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from ftpgcs.planning.plan import FlightPlan, Leg, LegKind
from ftpgcs.planning.problem import Problem
from ftpgcs.planning.radio import leg_data

FloatArray = NDArray[np.float64]

# Collected data may fall short of V by rounding only: a relative 1e-9.
DATA_TOLERANCE = 1e-9
_ALT_TOL_M = 1e-6


def collected_mask(total: ArrayLike, required: ArrayLike) -> NDArray[np.bool_]:
    """Which sensors' data is all in: THE test of "collected", for plans, missions, files and
    flown tracks alike (a relative DATA_TOLERANCE allows for float rounding only)."""
    got = np.asarray(total, dtype=float)
    need = np.asarray(required, dtype=float)
    return np.asarray(got >= need * (1.0 - DATA_TOLERANCE))


@dataclass(frozen=True)
class Evaluation:
    vehicle_time_s: tuple[float, ...]
    collected: FloatArray  # (m, n): data vehicle k gathers from sensor i
    required: FloatArray  # (n,): V_i
    violations: tuple[str, ...]
    """Moves the model forbids: diagonal legs, or leaving the cruise altitude outside a cylinder."""

    @property
    def total(self) -> FloatArray:
        return np.asarray(self.collected.sum(axis=0))

    @property
    def fraction(self) -> FloatArray:
        return np.asarray(np.minimum(self.total / self.required, 1.0))

    @property
    def short(self) -> list[int]:
        """Indices of sensors whose data is not all collected."""
        return [int(i) for i in np.flatnonzero(~collected_mask(self.total, self.required))]

    @property
    def all_collected(self) -> bool:
        return not self.short

    @property
    def max_time_s(self) -> float:
        return max(self.vehicle_time_s)

    @property
    def min_time_s(self) -> float:
        return min(self.vehicle_time_s)


def evaluate(problem: Problem, fleet_legs: Sequence[Sequence[Leg]] | FlightPlan) -> Evaluation:
    """Fly every vehicle's legs; ``fleet_legs`` is one leg sequence per vehicle, or a plan."""
    if isinstance(fleet_legs, FlightPlan):
        fleet_legs = [v.legs for v in fleet_legs.vehicles]
    fleet = problem.fleet
    r = problem.disk_radius_m
    h, h0 = fleet.cruise_alt_m, fleet.min_alt_m
    xy = problem.xy_m
    tree = cKDTree(xy)
    collected = np.zeros((len(fleet_legs), problem.n))
    times: list[float] = []
    violations: list[str] = []
    for k, legs in enumerate(fleet_legs):
        total = 0.0
        for j, leg in enumerate(legs):
            duration = leg.duration_s(fleet)
            total += duration
            _check_leg(problem, tree, leg, k, j, violations)
            start = np.asarray(leg.start)
            end = np.asarray(leg.end)
            mid = 0.5 * (start[:2] + end[:2])
            reach = r + 0.5 * leg.horizontal_m + 1e-6
            near = tree.query_ball_point(mid, reach)
            if near:
                idx = np.asarray(near, dtype=np.int64)
                got = leg_data(start, end, duration, xy[idx], problem.radio, r, h0, h)
                collected[k, idx] += got
        times.append(total)
    return Evaluation(tuple(times), collected, problem.data.copy(), tuple(violations))


def _check_leg(
    problem: Problem, tree: cKDTree, leg: Leg, k: int, j: int, violations: list[str]
) -> None:
    fleet = problem.fleet
    if leg.kind is LegKind.CORNER:
        return  # how a legal corner is flown: diagonal by nature
    where = f"vehicle {k + 1} leg {j + 1} ({leg.kind})"
    if leg.horizontal_m > 1e-6 and leg.vertical_m > 1e-6:
        violations.append(f"{where} is diagonal: it both climbs and moves")
        return
    if leg.kind in (LegKind.TAKEOFF, LegKind.LAND):
        return
    low = min(leg.start[2], leg.end[2])
    if low < fleet.cruise_alt_m - _ALT_TOL_M:
        # Below the cruise altitude only straight down inside a cylinder, not under h0.
        dist, _ = tree.query(leg.start[:2])
        if dist > problem.disk_radius_m + 1e-6:
            violations.append(f"{where} leaves the cruise altitude outside any data area")
        if low < fleet.min_alt_m - _ALT_TOL_M:
            violations.append(f"{where} goes below the lowest dive altitude h0")
