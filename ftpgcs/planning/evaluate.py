"""Fly any fleet's legs in the paper's model: each vehicle's time and each sensor's data.

This is the judge every planner, every mission read back from a file and every test leans
on. It knows nothing of how the legs were made: horizontal motion at v_f, vertical at v_h,
hovers as written, and the rate C(d) integrated along every leg inside every cylinder.
"""

from __future__ import annotations

import threading
import weakref
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from ftpgcs.planning.plan import FlightPlan, Leg, LegKind
from ftpgcs.planning.problem import Problem
from ftpgcs.planning.radio import pair_data

FloatArray = NDArray[np.float64]

# Collected data may fall short of V by rounding only: a relative 1e-9.
DATA_TOLERANCE = 1e-9
_ALT_TOL_M = 1e-6
# Legs whose altitude change is their job: no cruise-altitude rule applies (corners: diagonal).
_UNCHECKED = frozenset({LegKind.CORNER, LegKind.TAKEOFF, LegKind.LAND})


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


@dataclass(frozen=True)
class _Flown:
    """One vehicle's legs flown: what evaluate needs to rebuild its share of an Evaluation."""

    time_s: float
    sensors: NDArray[np.int64]
    """The sensors it gathers from, and how much from each (its row of ``collected``)."""
    amounts: FloatArray
    violations: tuple[str, ...]


class _Memo:
    """A problem's k-d tree, and its vehicles already flown, by (index, legs).

    A vehicle's time, data and violations depend on its own legs alone, and the planners and
    the mission builder ask again and again about fleets that differ in a few vehicles (each
    round of fitting stops, each candidate plan): a vehicle flown before is not flown again.
    """

    _MAX_VEHICLES = 4096  # then forgotten, all at once: a bound on the memory, not a policy

    def __init__(self, problem: Problem) -> None:
        self.tree = problem.sensor_tree
        self.flown: dict[tuple[int, tuple[Leg, ...]], _Flown] = {}
        self.hideable: NDArray[np.bool_] | None = None
        """Over terrain, the sensors the ground may hide from their cylinder (the others'
        pairs need no line of sight sampled)."""
        sight = problem.sight
        if sight is not None:
            ground = np.zeros(problem.n) if problem.ground_m is None else problem.ground_m
            sensors = np.column_stack([problem.xy_m, ground])
            r, h0 = problem.full_disk_radius_m, problem.fleet.min_alt_m
            self.hideable = sight.may_hide(sensors, r, h0)

    def remember(self, key: tuple[int, tuple[Leg, ...]], flown: _Flown) -> None:
        if len(self.flown) >= self._MAX_VEHICLES:
            self.flown.clear()
        self.flown[key] = flown


# By problem (equal problems fly legs alike); a problem no longer used is forgotten with it.
_MEMOS: weakref.WeakKeyDictionary[Problem, _Memo] = weakref.WeakKeyDictionary()
_MEMOS_LOCK = threading.Lock()  # the routing runs in threads


def _memo(problem: Problem) -> _Memo:
    with _MEMOS_LOCK:
        memo = _MEMOS.get(problem)
        if memo is None:
            memo = _MEMOS[problem] = _Memo(problem)
        return memo


def evaluate(problem: Problem, fleet_legs: Sequence[Sequence[Leg]] | FlightPlan) -> Evaluation:
    """Fly every vehicle's legs; ``fleet_legs`` is one leg sequence per vehicle, or a plan."""
    if isinstance(fleet_legs, FlightPlan):
        fleet_legs = [v.legs for v in fleet_legs.vehicles]
    memo = _memo(problem)
    keys = [(k, tuple(legs)) for k, legs in enumerate(fleet_legs)]
    known = [memo.flown.get(key) for key in keys]
    todo = [key for key, one in zip(keys, known, strict=True) if one is None]
    fresh = dict(zip(todo, _fly(problem, memo, todo), strict=True)) if todo else {}
    for key, one in fresh.items():
        memo.remember(key, one)
    flown = [fresh[key] if one is None else one for key, one in zip(keys, known, strict=True)]
    collected = np.zeros((len(fleet_legs), problem.n))
    times: list[float] = []
    violations: list[str] = []
    for k, one in enumerate(flown):
        collected[k, one.sensors] = one.amounts
        times.append(one.time_s)
        violations += one.violations
    return Evaluation(tuple(times), collected, problem.data.copy(), tuple(violations))


def _fly(
    problem: Problem, memo: _Memo, vehicles: Sequence[tuple[int, tuple[Leg, ...]]]
) -> list[_Flown]:
    """Fly these vehicles (index k, legs), all their legs at once."""
    tree = memo.tree
    fleet = problem.fleet
    r = problem.disk_radius_m
    h, h0 = fleet.cruise_alt_m, fleet.min_alt_m
    xy = problem.xy_m
    m = len(vehicles)
    collected = np.zeros((m, problem.n))
    legs = [leg for _, vehicle_legs in vehicles for leg in vehicle_legs]
    durations = [leg.duration_s(fleet) for leg in legs]
    times: list[float] = []
    at = 0
    for _, vehicle_legs in vehicles:
        total = 0.0
        for duration in durations[at : at + len(vehicle_legs)]:
            total += duration  # in leg order, as the vehicle flies them
        times.append(total)
        at += len(vehicle_legs)
    violations = _violations(problem, tree, vehicles)
    if legs:
        vehicle = np.repeat(np.arange(m), [len(v) for _, v in vehicles])
        start = np.array([leg.start for leg in legs], dtype=float)
        end = np.array([leg.end for leg in legs], dtype=float)
        horizontal = np.array([leg.horizontal_m for leg in legs])
        # Every sensor whose disk the leg may cross: within r of the leg, so within r plus
        # half its length of its midpoint. One query for every leg of the fleet.
        mid = 0.5 * (start[:, :2] + end[:, :2])
        near = tree.query_ball_point(mid, r + 0.5 * horizontal + 1e-6, return_sorted=True)
        counts = np.fromiter((len(x) for x in near), dtype=np.int64, count=len(legs))
        if counts.sum():
            leg = np.repeat(np.arange(len(legs)), counts)
            sensor = np.concatenate([np.asarray(x, dtype=np.int64) for x in near if x])
            seconds = np.asarray(durations)[leg]
            ground = None if problem.ground_m is None else problem.ground_m[sensor]
            got = pair_data(
                start[leg], end[leg], seconds, xy[sensor], problem.radio, r, h0, h, ground
            )
            if memo.hideable is not None and memo.hideable[sensor].any():
                # Again where the ground may be in the way, counting only what is seen.
                rows = np.flatnonzero(memo.hideable[sensor])
                got[rows] = pair_data(
                    start[leg[rows]],
                    end[leg[rows]],
                    seconds[rows],
                    xy[sensor[rows]],
                    problem.radio,
                    r,
                    h0,
                    h,
                    None if ground is None else ground[rows],
                    problem.sight,
                )
            # Pairs come in leg order, so each sensor's sum adds up as the flights go.
            np.add.at(collected, (vehicle[leg], sensor), got)
    out = []
    for row, time_s, (k, _) in zip(collected, times, vehicles, strict=True):
        gathered = np.flatnonzero(row)
        out.append(_Flown(time_s, gathered, row[gathered], violations.get(k, ())))
    return out


def _violations(
    problem: Problem, tree: cKDTree, vehicles: Sequence[tuple[int, tuple[Leg, ...]]]
) -> dict[int, tuple[str, ...]]:
    """Moves the model forbids, in flight order, by vehicle index k (none: no entry)."""
    if problem.draped:
        return _draped_violations(problem, vehicles)
    fleet = problem.fleet
    h_low = fleet.cruise_alt_m - _ALT_TOL_M
    # Which legs leave the cruise altitude, and so must start inside a disk: one query.
    legs_of = dict(vehicles)
    low = [
        (k, j)
        for k, legs in vehicles
        for j, leg in enumerate(legs)
        if leg.kind not in _UNCHECKED and min(leg.start[2], leg.end[2]) < h_low
    ]
    starts = np.array([legs_of[k][j].start[:2] for k, j in low], dtype=float).reshape(-1, 2)
    dist = tree.query(starts)[0].tolist() if len(low) else []
    distance = dict(zip(low, dist, strict=True))
    by_vehicle: dict[int, tuple[str, ...]] = {}
    for k, legs in vehicles:
        violations: list[str] = []
        for j, leg in enumerate(legs):
            if leg.kind is LegKind.CORNER:
                continue  # how a legal corner is flown: diagonal by nature
            if leg.horizontal_m > 1e-6 and leg.vertical_m > 1e-6:
                violations.append(f"{_where(k, j, leg)} is diagonal: it both climbs and moves")
                continue
            if (k, j) not in distance:
                continue
            where = _where(k, j, leg)
            # Below the cruise altitude only straight down inside a cylinder, not under h0.
            if distance[(k, j)] > problem.disk_radius_m + 1e-6:
                violations.append(f"{where} leaves the cruise altitude outside any data area")
            if min(leg.start[2], leg.end[2]) < fleet.min_alt_m - _ALT_TOL_M:
                violations.append(f"{where} goes below the lowest dive altitude h0")
        if violations:
            by_vehicle[k] = tuple(violations)
    return by_vehicle


def _draped_violations(
    problem: Problem, vehicles: Sequence[tuple[int, tuple[Leg, ...]]]
) -> dict[int, tuple[str, ...]]:
    """Over real ground legs climb and descend with it (planning/terrain.py checks their
    clearance); what stays forbidden is a dive below h0 above its own sensor's ground."""
    ground = problem.ground_m
    h0 = problem.fleet.min_alt_m - _ALT_TOL_M
    by_vehicle: dict[int, tuple[str, ...]] = {}
    for k, legs in vehicles:
        violations = [
            f"{_where(k, j, leg)} goes below the lowest dive altitude h0 above its sensor"
            for j, leg in enumerate(legs)
            if leg.kind in (LegKind.DIVE, LegKind.HOVER, LegKind.CLIMB)
            and leg.sensor is not None
            and min(leg.start[2], leg.end[2])
            - (0.0 if ground is None else float(ground[leg.sensor]))
            < h0
        ]
        if violations:
            by_vehicle[k] = tuple(violations)
    return by_vehicle


def _where(k: int, j: int, leg: Leg) -> str:
    return f"vehicle {k + 1} leg {j + 1} ({leg.kind})"
