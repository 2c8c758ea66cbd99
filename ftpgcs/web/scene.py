"""The map's fixed part: base, sensors, planned routes and a metre grid, in WGS84, from a plan.

Everything is placed with the plan's own ``LocalFrame`` (the geodesy the missions use), so a
route on the page is where the vehicle was sent. The result is plain JSON for the page.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ftpgcs.formats.tracks import vehicle_colour
from ftpgcs.geodesy import LocalFrame
from ftpgcs.telemetry.planned import PlannedFleet, PlannedVehicle

Xy = tuple[float, float]
LatLon = list[float]

_DEG_DECIMALS = 7
"""1 cm on the ground: finer than the page can draw, and it keeps the JSON short."""
GRID_STEPS_M = (10.0, 20.0, 50.0, 100.0, 200.0, 500.0, 1000.0, 2000.0, 5000.0, 10000.0)
GRID_LINES = 12
"""About this many grid lines across the field's longer side."""


def lat_lon(frame: LocalFrame, points_m: Sequence[Xy]) -> list[LatLon]:
    """[lat, lon] of local (east, north) points on the field, rounded for the page."""
    if not points_m:
        return []
    array = np.asarray(points_m, dtype=float).reshape(-1, 2)
    lat, lon = frame.on_field(array[:, 0], array[:, 1])
    return np.round(np.stack([lat, lon], axis=-1), _DEG_DECIMALS).tolist()  # type: ignore[no-any-return]


def route_m(planned: PlannedVehicle) -> list[Xy]:
    """A mission's route as flown over the ground: from the base through each positional
    item in order (vertical moves, which stay over one point, leave one point)."""
    points: list[Xy] = [(0.0, 0.0)]
    for seq in sorted(planned.targets):
        east, north, _ = planned.targets[seq]
        if math.hypot(east - points[-1][0], north - points[-1][1]) > 0.01:
            points.append((east, north))
    return points


def grid_step_m(extent_m: float) -> float:
    """The grid's spacing for a field ``extent_m`` across: a round number of metres.

    >>> grid_step_m(900.0), grid_step_m(12_000.0)
    (100.0, 1000.0)
    """
    for step in GRID_STEPS_M:
        if extent_m / step <= GRID_LINES:
            return step
    return GRID_STEPS_M[-1]


def grid(frame: LocalFrame, points_m: Sequence[Xy]) -> dict[str, Any]:
    """Lines of constant east and constant north every ``step_m`` over the field, in WGS84."""
    xy = np.asarray(points_m, dtype=float).reshape(-1, 2)
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    step = grid_step_m(float(max(hi - lo)) or 100.0)
    lo = np.floor(lo / step - 1) * step
    hi = np.ceil(hi / step + 1) * step
    lines = []
    for east in np.arange(lo[0], hi[0] + step / 2, step):
        lines.append(lat_lon(frame, [(float(east), float(lo[1])), (float(east), float(hi[1]))]))
    for north in np.arange(lo[1], hi[1] + step / 2, step):
        lines.append(lat_lon(frame, [(float(lo[0]), float(north)), (float(hi[0]), float(north))]))
    return {"step_m": step, "lines": lines}


def vehicle_scene(plan: PlannedFleet, planned: PlannedVehicle, sysid: int) -> dict[str, Any]:
    """One vehicle's fixed part: its colour, its planned route, its sensors."""
    m = len(plan.vehicles)
    ids = [s.id for s in plan.problem.sensors]
    return {
        "vehicle": planned.vehicle,
        "sysid": sysid,
        "colour": vehicle_colour(planned.vehicle, m),
        "route": lat_lon(plan.frame, route_m(planned)),
        "items_total": len(planned.flight_items),
        "expected_s": planned.expected_time_s,
        "planned_s": planned.planned_time_s,
        "sensors": [ids[i] for i in planned.sensors],
    }


def scene(
    plan: PlannedFleet,
    sysids: Sequence[int] | None = None,
    *,
    title: str = "",
) -> dict[str, Any]:
    """The page's fixed part of ``plan`` (vehicle K flies as ``sysids[K-1]``, default K)."""
    problem = plan.problem
    frame = plan.frame
    xy = [(float(e), float(n)) for e, n in problem.xy_m]
    sysids = list(sysids) if sysids is not None else [v.vehicle for v in plan.vehicles]
    full_r = problem.full_disk_radius_m
    sensors = [
        [s.id, ll[0], ll[1], float(s.data)]
        for s, ll in zip(problem.sensors, lat_lon(frame, xy), strict=True)
    ]
    return {
        "title": title or plan.scenario.name,
        "base": [frame.lat_deg, frame.lon_deg],
        "radius_m": full_r,
        # The disk the plan was made for: shrunk by the robustness margin it was planned with.
        "robust_radius_m": full_r - plan.plan.position_error_m,
        "sensors": sensors,
        "vehicles": [
            vehicle_scene(plan, planned, sysid)
            for planned, sysid in zip(plan.vehicles, sysids, strict=True)
        ],
        "grid": grid(frame, [(0.0, 0.0), *xy]),
    }


__all__ = ["grid", "grid_step_m", "lat_lon", "route_m", "scene", "vehicle_scene"]
