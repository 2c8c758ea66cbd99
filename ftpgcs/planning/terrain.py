"""Legs over real ground: a flat-model plan draped over a terrain grid, and its clearance.

Planners work in the paper's flat model, where every altitude is up from the ground. Over a
terrain grid (local metres, heights up from the base's ground, made by ftpgcs/terrain.py from
a DEM) each plan is draped: between data-collection disks the copter cruises at h above the
ground under it; over a sensor's disk it flies level at h above that sensor's own ground, so
the cylinder it flies through is the one the planner saw; dives go to their depth above the
sensor's ground. Every straight leg is then sampled at the grid's resolution and, where it
would come closer to the ground than the clearance plus the model's error (or, with a
ceiling, fly higher above it), a waypoint goes in at the worst point (h above the ground
there, or just clear of it over a disk) and both halves are checked again: one waypoint per
dip, none where the straight leg already clears.

>>> import numpy as np
>>> flat = Terrain(-100.0, -100.0, 10.0, np.zeros((21, 21)))
>>> float(flat.ground_m(np.array([3.0]), np.array([-7.0]))[0])
0.0
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ftpgcs.errors import ScenarioError
from ftpgcs.planning.plan import FlightPlan, Leg, LegKind, Point, VehiclePlan
from ftpgcs.planning.problem import Problem

FloatArray = NDArray[np.float64]

_SAME_M = 1e-6
_INSIDE_M = 0.01
_MAX_INSERTED = 10_000  # per leg: a bound on a pathological grid, not a policy


@dataclass(frozen=True, eq=False)
class Terrain:
    """Ground heights on a regular grid in local metres, up from the base's ground.

    ``heights_m[j, i]`` is the ground at east ``east0_m + i * step_m``, north
    ``north0_m + j * step_m``; NaN where the DEM has no data. Between nodes the ground is
    bilinear; outside the grid it is unknown (NaN).
    """

    east0_m: float
    north0_m: float
    step_m: float
    heights_m: FloatArray
    clearance_m: float = 20.0
    """The least height above the ground anywhere along a flown path, outside take-off and
    landing."""
    dem_error_m: float = 3.0
    """The model's vertical error, added to every clearance."""
    source: str = "the DEM"
    """The file it came from, for messages."""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.step_m) and self.step_m > 0):
            raise ScenarioError(f"must be > 0, got {self.step_m!r}", field="terrain step")
        for name in ("clearance_m", "dem_error_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ScenarioError(f"must be >= 0, got {value!r}", field=f"terrain.{name}")
        heights = np.asarray(self.heights_m, dtype=float)
        if heights.ndim != 2 or min(heights.shape) < 2:
            raise ScenarioError("needs a grid of at least 2 x 2 heights", field="terrain.dem")
        object.__setattr__(self, "heights_m", heights)

    @property
    def margin_m(self) -> float:
        """The clearance every flown point keeps: clearance_m plus dem_error_m."""
        return self.clearance_m + self.dem_error_m

    def ground_m(self, east_m: ArrayLike, north_m: ArrayLike) -> FloatArray:
        """The ground under each point (bilinear between nodes), NaN where it is unknown."""
        e = np.asarray(east_m, dtype=float)
        n = np.asarray(north_m, dtype=float)
        fx = (e - self.east0_m) / self.step_m
        fy = (n - self.north0_m) / self.step_m
        rows, cols = self.heights_m.shape
        inside = (fx >= 0) & (fy >= 0) & (fx <= cols - 1) & (fy <= rows - 1)
        i = np.clip(np.floor(np.where(inside, fx, 0.0)).astype(int), 0, cols - 2)
        j = np.clip(np.floor(np.where(inside, fy, 0.0)).astype(int), 0, rows - 2)
        tx = np.where(inside, fx, 0.0) - i
        ty = np.where(inside, fy, 0.0) - j
        z = self.heights_m
        low = z[j, i] * (1 - tx) + z[j, i + 1] * tx
        high = z[j + 1, i] * (1 - tx) + z[j + 1, i + 1] * tx
        out = low * (1 - ty) + high * ty
        return np.asarray(np.where(inside, out, np.nan), dtype=float)

    def height_m(self, east_m: float, north_m: float) -> float:
        """``ground_m`` of one point, in plain floats: the drape asks for thousands one at a
        time, where NumPy's per-call cost would be most of the work."""
        fx = (east_m - self.east0_m) / self.step_m
        fy = (north_m - self.north0_m) / self.step_m
        rows, cols = self.heights_m.shape
        if not (0 <= fx <= cols - 1 and 0 <= fy <= rows - 1):
            return math.nan
        i, j = min(int(fx), cols - 2), min(int(fy), rows - 2)
        tx, ty = fx - i, fy - j
        z = self.heights_m
        low = z[j, i] * (1 - tx) + z[j, i + 1] * tx
        high = z[j + 1, i] * (1 - tx) + z[j + 1, i + 1] * tx
        return float(low * (1 - ty) + high * ty)

    def visible(self, copter_m: FloatArray, sensor_m: FloatArray) -> NDArray[np.bool_]:
        """Per row of (k, 3) points, whether the copter sees the sensor: the straight line
        between them is above the ground at every sample, a grid step apart. Within a step
        of the sensor the grid cannot tell the ground it stands on from a blocker: not
        sampled. Ground the grid does not cover blocks nothing (legs over it are refused)."""
        a = np.asarray(copter_m, dtype=float).reshape(-1, 3)
        b = np.asarray(sensor_m, dtype=float).reshape(-1, 3)
        seen = np.ones(len(a), dtype=bool)
        if not len(a):
            return seen
        span = np.hypot(b[:, 0] - a[:, 0], b[:, 1] - a[:, 1])
        count = max(1, math.ceil(float(span.max()) / self.step_m))
        # Fractions from the copter (0) towards the sensor (1), the same for every row.
        t = np.arange(count)[None, :] / count
        far = (1.0 - t) * span[:, None] >= self.step_m
        at = a[:, None, :] + t[..., None] * (b - a)[:, None, :]
        ground = self.ground_m(at[..., 0], at[..., 1])
        blocked = far & (ground > at[..., 2] + 1e-6)  # NaN compares False: not blocked
        seen &= ~blocked.any(axis=1)
        return seen

    def may_hide(self, sensor_m: FloatArray, r_m: float, h0_m: float) -> NDArray[np.bool_]:
        """Per (n, 3) sensor, whether some copter in its cylinder (within ``r_m``, from
        ``h0_m`` up above its ground) could have the ground between them. A line from a
        copter z above the sensor's ground, d away, is z * x / d up at x from the sensor,
        never under h0 * x / r, and it is sampled from a step away. The ground sampled at x
        is bilinear between nodes at most a diagonal step nearer: a sensor whose every
        node in reach is under h0 * max(x - that step, a step) / r is hidden from nowhere,
        and its pairs skip the sampling."""
        s = np.asarray(sensor_m, dtype=float).reshape(-1, 3)
        reach = math.ceil(r_m / self.step_m) + 1
        offsets = np.arange(-reach, reach + 1) * self.step_m
        dx, dy = np.meshgrid(offsets, offsets)
        dx, dy = dx.ravel(), dy.ravel()
        # Nodes of the grid near each sensor: its own nodes, so no interpolation hides a peak.
        i0 = np.round((s[:, 0] - self.east0_m) / self.step_m)
        j0 = np.round((s[:, 1] - self.north0_m) / self.step_m)
        east = self.east0_m + i0[:, None] * self.step_m + dx[None, :]
        north = self.north0_m + j0[:, None] * self.step_m + dy[None, :]
        x = np.hypot(east - s[:, 0:1], north - s[:, 1:2])
        ground = self.ground_m(east, north) - s[:, 2:3]
        diagonal = math.sqrt(2.0) * self.step_m
        near = x <= r_m + diagonal
        floor = h0_m * np.clip(x - diagonal, self.step_m, r_m) / r_m
        return np.asarray((near & (ground > floor)).any(axis=1))

    def profile(self, start: Point, end: Point) -> tuple[FloatArray, FloatArray]:
        """Fractions along a straight leg sampled at the grid's resolution (ends included),
        and the ground under each."""
        length = math.hypot(end[0] - start[0], end[1] - start[1])
        count = max(2, math.ceil(length / self.step_m) + 1)
        t = np.linspace(0.0, 1.0, count)
        east = start[0] + t * (end[0] - start[0])
        north = start[1] + t * (end[1] - start[1])
        return t, self.ground_m(east, north)


@dataclass(frozen=True)
class Clearance:
    """A leg's least height above the ground, and where (local metres) it is."""

    vehicle: int  # 1-based
    leg: int  # 1-based, in flight order
    kind: LegKind
    clearance_m: float
    """NaN: some of the leg is over ground the DEM does not cover."""
    east_m: float
    north_m: float


def leg_clearances(terrain: Terrain, fleet_legs: Sequence[Sequence[Leg]]) -> list[Clearance]:
    """Every leg's least clearance (take-off and landing, which must meet the ground, left
    out), sampled at the grid's resolution."""
    which = [
        (k, j, leg)
        for k, legs in enumerate(fleet_legs, start=1)
        for j, leg in enumerate(legs, start=1)
        if leg.kind not in (LegKind.TAKEOFF, LegKind.LAND)
    ]
    if not which:
        return []
    first, counts, at, gap = _samples(
        terrain, [leg.start for _, _, leg in which], [leg.end for _, _, leg in which]
    )
    # NaN (ground unknown) is the worst of all: it sorts below every number here.
    key = np.where(np.isnan(gap), -np.inf, gap)
    out = []
    for n, (k, j, leg) in enumerate(which):
        lo, hi = first[n], first[n] + counts[n]
        worst = lo + int(np.argmin(key[lo:hi]))
        out.append(
            Clearance(k, j, leg.kind, float(gap[worst]), float(at[worst, 0]), float(at[worst, 1]))
        )
    return out


def drape_plan(
    plan: FlightPlan, problem: Problem, terrain: Terrain, ceiling_m: float | None = None
) -> FlightPlan:
    """``plan`` (made in ``problem.flat()``) flown over ``terrain``: every altitude up from
    the base's ground, every leg clear of it by ``terrain.margin_m`` and, with ``ceiling_m``
    (``[limits] max_alt_m``), never higher than that above it (a straight climb to a hilltop
    would otherwise pass high over the slope below it).

    ``problem`` is the draped field (its sensors on their own ``ground_m``). A sensor whose
    cylinder the plan's visit cannot reach without breaking the clearance is a ScenarioError
    naming it; ground the DEM does not cover under a leg is one naming the vehicle and leg.
    """
    vehicles = []
    for k, vehicle in enumerate(plan.vehicles, start=1):
        flat = _visits_in_sight(vehicle.legs, problem, terrain)
        legs = _Drape(problem, terrain, k, ceiling_m).legs(flat)
        vehicles.append(VehiclePlan(tuple(legs), vehicle.predicted_time_s, vehicle.collected))
    return replace(plan, vehicles=tuple(vehicles))


_SIGHT_STEPS = 10  # a hidden stop moves towards its sensor a tenth of the way at a time


def _visits_in_sight(legs: Sequence[Leg], problem: Problem, terrain: Terrain) -> list[Leg]:
    """The flat plan's legs with every stop (hover, dive, climb) that the ground hides from
    its sensor moved towards the sensor until the copter there sees it (straight above it,
    it always does): planners place stops at their disk's edge, which may lie behind a ridge.
    Every leg that starts or ends at a moved stop follows it."""
    ground = np.zeros(problem.n) if problem.ground_m is None else problem.ground_m
    stops: dict[tuple[float, float], tuple[int, float]] = {}  # (east, north) -> sensor, z
    for leg in legs:
        if leg.sensor is None or leg.kind not in (LegKind.HOVER, LegKind.DIVE, LegKind.CLIMB):
            continue
        east, north, z = leg.end if leg.kind is not LegKind.CLIMB else leg.start
        stops.setdefault((east, north), (leg.sensor, z))
    if not stops:
        return list(legs)
    # All stops looked at in one go; only the hidden ones (few) are walked inwards.
    at = np.array([(e, n, ground[i] + z) for (e, n), (i, z) in stops.items()])
    owner = np.array([i for i, _ in stops.values()])
    sensor = np.column_stack([problem.xy_m[owner], ground[owner]])
    hidden = np.flatnonzero(~terrain.visible(at, sensor))
    moved: dict[tuple[float, float], tuple[float, float]] = {}
    for k in hidden.tolist():
        for step in range(1, _SIGHT_STEPS + 1):
            f = 1.0 - step / _SIGHT_STEPS
            there = sensor[k] + f * (at[k] - sensor[k])
            there[2] = at[k, 2]
            if terrain.visible(there[None, :], sensor[k : k + 1])[0]:
                break
        moved[(float(at[k, 0]), float(at[k, 1]))] = (float(there[0]), float(there[1]))
    if not moved:
        return list(legs)

    def follow(p: Point) -> Point:
        to = moved.get((p[0], p[1]))
        return p if to is None else (to[0], to[1], p[2])

    return [replace(leg, start=follow(leg.start), end=follow(leg.end)) for leg in legs]


class _Drape:
    """One vehicle's legs draped: points lifted, disks flown level, dips lifted out."""

    def __init__(
        self, problem: Problem, terrain: Terrain, vehicle: int, ceiling_m: float | None
    ) -> None:
        self.problem = problem
        self.ceiling_m = math.inf if ceiling_m is None else ceiling_m
        self.terrain = terrain
        self.vehicle = vehicle
        self.h = problem.fleet.cruise_alt_m
        self.r = problem.full_disk_radius_m
        ground = problem.ground_m
        self.sensor_ground = np.zeros(problem.n) if ground is None else ground
        self.leg = 0

    def legs(self, flat: Sequence[Leg]) -> list[Leg]:
        # First every leg's own points (a transit's ends and disk crossings), then every
        # straight piece of the vehicle checked against the ground at once: the pieces that
        # dip too low (or fly too high) are split, the others (most) are kept as they are.
        drafted: list[tuple[int, Leg, list[Point]]] = []
        end: Point | None = None
        crossed = [
            leg
            for leg in flat
            if leg.kind not in (LegKind.HOVER, LegKind.TAKEOFF, LegKind.LAND)
            and leg.horizontal_m > _SAME_M
        ]
        cuts = iter(self.transit_cuts(crossed))
        for self.leg, leg in enumerate(flat, start=1):
            start = leg.start if end is None else end
            if leg.kind is LegKind.HOVER:
                points = [start, start]
            elif leg.kind in (LegKind.TAKEOFF, LegKind.LAND):
                up = leg.end[2] > 0  # a take-off's top; a landing ends on the ground
                points = [start, self.point(leg.end, self.disk_of(*leg.end[:2])) if up else leg.end]
            elif leg.horizontal_m <= _SAME_M:  # a dive or a climb, at its sensor's stop
                owner = self.disk_of(*leg.end[:2]) if leg.sensor is None else leg.sensor
                points = [start, self.point(leg.end, owner)]
            else:
                points = [start, *(self.point(*cut) for cut in next(cuts))]
            drafted.append((self.leg, leg, points))
            end = points[-1]
        pieces = [
            (number, p, q)
            for number, leg, points in drafted
            if leg.kind is LegKind.TRANSIT or leg.kind is LegKind.RETURN
            for p, q in itertools.pairwise(points)
        ]
        first, counts, _, gap = _samples(
            self.terrain, [p for _, p, _ in pieces], [q for _, _, q in pieces]
        )
        margin = self.terrain.margin_m - 1e-9
        lifted: dict[tuple[Point, Point], list[Point]] = {}
        for n, (number, p, q) in enumerate(pieces):
            piece = gap[first[n] : first[n] + counts[n]]
            if not (piece.min() >= margin and piece.max() <= self.ceiling_m):
                self.leg = number
                lifted[(p, q)] = self.clear(p, q)[1:-1]
        out: list[Leg] = []
        for _, leg, points in drafted:
            if leg.kind is not LegKind.TRANSIT and leg.kind is not LegKind.RETURN:
                out.append(Leg(leg.kind, points[0], points[1], leg.hover_s, leg.sensor))
                continue
            path = [points[0]]
            for p, q in itertools.pairwise(points):
                path += [*lifted.get((p, q), ()), q]
            kinds = [LegKind.TRANSIT] * (len(path) - 2) + [leg.kind]
            out += [
                Leg(kind, p, q, 0.0, None)
                for kind, (p, q) in zip(kinds, itertools.pairwise(path), strict=True)
                if math.dist(p, q) > _SAME_M
            ]
        return out

    def ground(self, east_m: float, north_m: float) -> float:
        g = self.terrain.height_m(east_m, north_m)
        if math.isnan(g):
            raise ScenarioError(
                f"vehicle {self.vehicle} leg {self.leg} flies over ({east_m:.0f} m east, "
                f"{north_m:.0f} m north), where {self.terrain.source} has no height",
                field="terrain.dem",
            )
        return g

    def disk_of(self, east_m: float, north_m: float) -> int | None:
        d, i = self.problem.sensor_tree.query([east_m, north_m])
        return int(i) if d <= self.r + 1e-6 else None

    def point(self, flat: Point, owner: int | None) -> Point:
        """A point of the flat plan over the ground: h above the ground, or, in the disk of
        sensor ``owner``, its own height above that sensor's ground (h at cruise, a dive's
        depth below it)."""
        east, north, z = flat
        ground = self.ground(east, north)
        if owner is None:
            return (east, north, ground + self.h)
        base = float(self.sensor_ground[owner])
        # A centimetre inside the cylinder: missions store altitudes as float32, which over
        # a hill rounds a point at its very top (or bottom) out of it by some micrometres.
        fleet = self.problem.fleet
        inside = min(max(z, fleet.min_alt_m + _INSIDE_M), self.h - _INSIDE_M)
        alt = max(base + inside, ground + self.terrain.margin_m)
        if alt - base > self.h + 1e-6:
            raise ScenarioError(
                f"its data-collection cylinder (up to {self.h:g} m above its ground) cannot be "
                f"reached at ({east:.0f} m east, {north:.0f} m north) without coming closer "
                f"than {self.terrain.margin_m:g} m to the ground (terrain.clearance_m + "
                "terrain.dem_error_m)",
                sensor=self.problem.sensors[owner].id,
            )
        return (east, north, alt)

    def transit_cuts(self, legs: Sequence[Leg]) -> list[list[tuple[Point, int | None]]]:
        """Each horizontal leg's points after its start, in the flat model: where it enters
        and leaves each disk it crosses, and its end, each with the sensor whose disk it is
        in (None: outside every disk). All legs at once: a k-d query per leg cost most of
        the drape on large fields."""
        crossings = _disk_crossings(self.problem, self.r, legs)
        spots: list[tuple[float, float]] = []
        per_leg: list[list[tuple[float, float]]] = []
        for leg, found in zip(legs, crossings, strict=True):
            a, b = leg.start, leg.end
            # The same arithmetic as one leg at a time, so the points are the same to the bit.
            t = np.array(sorted({0.0, 1.0, *found})[1:])
            east = a[0] + t * (b[0] - a[0])
            north = a[1] + t * (b[1] - a[1])
            here = list(zip(east.tolist(), north.tolist(), strict=True))
            per_leg.append(here)
            spots += here
        d, i = self.problem.sensor_tree.query(np.array(spots).reshape(-1, 2))
        owners = [int(k) if dk <= self.r + 1e-6 else None for dk, k in zip(d, i, strict=True)]
        out = []
        taken = 0
        for here in per_leg:
            mine = owners[taken : taken + len(here)]
            taken += len(here)
            out.append([((e, n, self.h), owner) for (e, n), owner in zip(here, mine, strict=True)])
        return out

    def clear(self, p: Point, q: Point) -> list[Point]:
        """p, the waypoints the straight piece p -> q needs to keep its clearance, and q."""
        margin = self.terrain.margin_m
        pieces = [(p, q)]
        out: list[Point] = [p]
        inserted = 0
        while pieces:
            a, b = pieces.pop()
            t, ground = self.terrain.profile(a, b)
            if np.isnan(ground).any():
                at = _along(a, b, float(t[int(np.argmax(np.isnan(ground)))]))
                self.ground(at[0], at[1])  # raises, naming the place
            gap = a[2] + t * (b[2] - a[2]) - ground
            inner = gap[1:-1]
            low = len(inner) > 0 and inner.min() < margin - 1e-9
            # Too high only where a point at h above the ground would help: above the ceiling.
            high = len(inner) > 0 and inner.max() > self.ceiling_m + 1e-9
            if not (low or high) or inserted >= _MAX_INSERTED:
                out.append(b)
                continue
            worst = int(np.argmin(inner) if low else np.argmax(inner)) + 1
            inserted += 1
            east, north, _ = _along(a, b, float(t[worst]))
            owner = self.disk_of(east, north)
            lift = margin if owner is not None and low else self.h
            mid: Point = (east, north, float(ground[worst]) + lift)
            pieces += [(mid, b), (a, mid)]  # popped a -> mid first: out stays in order
        return out


def _disk_crossings(problem: Problem, r_m: float, legs: Sequence[Leg]) -> list[list[float]]:
    """Per leg, the fractions along it where it enters or leaves a sensor's disk (radius
    ``r_m``). The sensors near each leg come from one k-d query for all legs: balls along
    every leg, centred at most ``r_m`` apart, that together hold every point within
    ``r_m`` of it."""
    out: list[list[float]] = [[] for _ in legs]
    if not legs:
        return out
    a = np.array([leg.start[:2] for leg in legs], dtype=float)
    b = np.array([leg.end[:2] for leg in legs], dtype=float)
    lengths = [math.hypot(g.end[0] - g.start[0], g.end[1] - g.start[1]) for g in legs]
    length = np.array(lengths)
    pieces = np.maximum(1, np.ceil(length / r_m)).astype(np.int64)
    row = np.repeat(np.arange(len(legs)), pieces)
    first = np.cumsum(pieces) - pieces
    t = (np.arange(int(pieces.sum())) - first[row] + 0.5) / pieces[row]
    centres = a[row] + t[:, None] * (b[row] - a[row])
    # A point within r of a piece is within r plus half the piece of its middle.
    radii = r_m + 0.5 * length[row] / pieces[row] + 1e-6
    near = problem.sensor_tree.query_ball_point(centres, radii, return_sorted=False)
    pairs = {(int(k), i) for k, found in zip(row.tolist(), near, strict=True) for i in found}
    r2 = r_m**2
    for k, i in sorted(pairs):
        (ax, ay, _), (bx, by, _), span = legs[k].start, legs[k].end, lengths[k]
        dx, dy = (bx - ax) / span, (by - ay) / span
        cx, cy = problem.xy_m[i]
        along = (cx - ax) * dx + (cy - ay) * dy
        off2 = (cx - ax) ** 2 + (cy - ay) ** 2 - along**2
        if off2 >= r2:
            continue
        half = math.sqrt(r2 - off2)
        out[k] += [f for f in ((along - half) / span, (along + half) / span) if 0 < f < 1]
    return out


def _samples(
    terrain: Terrain, starts: Sequence[Point], ends: Sequence[Point]
) -> tuple[NDArray[np.int64], NDArray[np.int64], FloatArray, FloatArray]:
    """Straight pieces sampled at the grid's resolution, all in one array: each piece's first
    sample and count, every sample's point (east, north, up) and its height above the ground
    (one lookup of the ground under them all: a lookup per piece cost most of the drape)."""
    a = np.array(starts, dtype=float).reshape(-1, 3)
    b = np.array(ends, dtype=float).reshape(-1, 3)
    length = np.hypot(b[:, 0] - a[:, 0], b[:, 1] - a[:, 1])
    counts = np.maximum(2, np.ceil(length / terrain.step_m).astype(np.int64) + 1)
    first = np.concatenate([[0], np.cumsum(counts)[:-1]]).astype(np.int64)
    row = np.repeat(np.arange(len(a)), counts)
    t = (np.arange(int(counts.sum())) - first[row]) / (counts[row] - 1)
    at = a[row] + t[:, None] * (b[row] - a[row])
    gap = at[:, 2] - terrain.ground_m(at[:, 0], at[:, 1])
    return first, counts, at, np.asarray(gap, dtype=float)


def _along(a: Point, b: Point, t: float) -> Point:
    return (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2]))


def draped_problem(problem: Problem, terrain: Terrain | None) -> Problem:
    """The planning problem for a field over ``terrain``: the flat model, with dives kept
    clear of the ground (h0 at least the clearance plus the DEM's error)."""
    flat = problem.flat()
    if terrain is None:
        return flat
    low = max(flat.fleet.min_alt_m, terrain.margin_m)
    if low >= flat.fleet.cruise_alt_m:
        raise ScenarioError(
            f"must be above terrain.clearance_m + terrain.dem_error_m ({terrain.margin_m:g} m): "
            f"a copter cruising at {flat.fleet.cruise_alt_m:g} m above the ground would break "
            "the clearance",
            field="fleet.cruise_alt_m",
        )
    if low == flat.fleet.min_alt_m:
        return flat
    return replace(flat, fleet=replace(flat.fleet, min_alt_m=low))
