"""plan.geojson: a flight plan on the map (RFC 7946), for GIS tools and web maps."""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ftpgcs.formats.atomic import write_text
from ftpgcs.formats.tracks import track_points, vehicle_colour
from ftpgcs.planning.plan import FlightPlan, LegKind, Point
from ftpgcs.planning.terrain import drape_plan
from ftpgcs.scenario import Scenario

DISK_VERTICES = 72
"""Corners of the polygon drawn for each data-collection disk (every 5 degrees)."""

# 9 decimals of a degree are 0.1 mm on the ground (7 would be 1 cm): the file gives back the
# plan's points to well under the precision a mission needs, without 15-digit noise.
_DEG_DECIMALS = 9
_ALT_DECIMALS = 3

Feature = dict[str, Any]


def plan_geojson(scenario: Scenario, plan: FlightPlan) -> dict[str, Any]:
    """The plan as a GeoJSON FeatureCollection; positions are [lon, lat] or [lon, lat, alt].

    Features, in drawing order: a "disk" Polygon per sensor, a "track" LineString per vehicle
    (null geometry for a grounded one), a "hover" Point per hover leg (0 s hovers included),
    a "sensor" Point per sensor, and the "base". Altitudes are the base's altitude plus the
    plan's height above the (flat) field; the "ftpgcs" member holds the plan's figures.
    Over [terrain] the plan is drawn draped as its missions fly it, altitudes up from the
    base's, and each sensor's point carries its ground's altitude.
    """
    problem = scenario.problem
    if scenario.terrain is not None:
        plan = drape_plan(plan, problem, scenario.terrain, scenario.limits.max_alt_m)
    m = len(plan.vehicles)
    total = [0.0] * problem.n
    serving: list[list[int]] = [[] for _ in range(problem.n)]
    for k, vehicle in enumerate(plan.vehicles, start=1):
        for i, amount in sorted(vehicle.collected.items()):
            total[i] += amount
            if amount > 0:
                serving[i].append(k)

    features: list[Feature] = []
    features.extend(_disks(scenario))
    for k, vehicle in enumerate(plan.vehicles, start=1):
        points = track_points(vehicle.legs)
        geometry = None
        if len(points) >= 2:
            geometry = {"type": "LineString", "coordinates": _positions(scenario, points)}
        properties = {
            "kind": "track",
            "vehicle": k,
            "predicted_time_s": float(vehicle.predicted_time_s),
            "colour": vehicle_colour(k, m),
        }
        features.append(_feature(geometry, properties))
    for k, vehicle in enumerate(plan.vehicles, start=1):
        hovers = [leg for leg in vehicle.legs if leg.kind is LegKind.HOVER]
        positions = _positions(scenario, [leg.start for leg in hovers])
        for leg, position in zip(hovers, positions, strict=True):
            served = None if leg.sensor is None else problem.sensors[leg.sensor].id
            agl_m = float(leg.start[2] - _ground(scenario, leg.start))
            properties = {
                "kind": "hover",
                "vehicle": k,
                "sensor": served,
                "hover_s": float(leg.hover_s),
                "alt_agl_m": round(agl_m, _ALT_DECIMALS),
            }
            features.append(_feature({"type": "Point", "coordinates": position}, properties))
    lon, lat = _lon_lat(scenario, problem.xy_m[:, 0], problem.xy_m[:, 1])
    for i, sensor in enumerate(problem.sensors):
        properties = {
            "kind": "sensor",
            "id": sensor.id,
            "data": sensor.data,
            "collected": round(total[i], 9),
            "vehicles": serving[i],
        }
        position = [lon[i], lat[i]]
        if scenario.terrain is not None:
            ground = scenario.base.alt_amsl_m + sensor.ground_m
            position.append(round(ground, _ALT_DECIMALS))
            properties["ground_alt_amsl_m"] = round(ground, _ALT_DECIMALS)
        point = {"type": "Point", "coordinates": position}
        features.append(_feature(point, properties))
    base = [scenario.base.lon_deg, scenario.base.lat_deg, scenario.base.alt_amsl_m]
    features.append(_feature({"type": "Point", "coordinates": base}, {"kind": "base"}))

    return {
        "type": "FeatureCollection",
        # A foreign member (RFC 7946, section 6.1): readers that do not know it ignore it.
        "ftpgcs": {
            "scenario": scenario.name,
            "algorithm": plan.algorithm,
            "vehicles": m,
            "max_time_s": float(plan.max_time_s),
            "lower_bound_s": float(plan.lower_bound_s),
            "paper_lower_bound_s": float(plan.paper_lower_bound_s),
            "disk_radius_m": problem.disk_radius_m,
            "cruise_alt_m": problem.fleet.cruise_alt_m,
            "notes": list(plan.notes),
        },
        "features": features,
    }


def geojson_text(scenario: Scenario, plan: FlightPlan) -> str:
    """plan.geojson's text as ``ftpgcs plan`` writes it: plan_geojson on one line."""
    return json.dumps(plan_geojson(scenario, plan), allow_nan=False) + "\n"


def write_geojson(path: str | os.PathLike[str], scenario: Scenario, plan: FlightPlan) -> None:
    """Write plan_geojson to ``path``, one feature a line; on failure nothing is left behind."""
    doc = plan_geojson(scenario, plan)
    features = doc.pop("features")
    head = json.dumps(doc, allow_nan=False)[:-1]  # without its closing brace
    lines = [json.dumps(feature, allow_nan=False) for feature in features]
    write_text(Path(path), head + ', "features": [\n' + ",\n".join(lines) + "\n]}\n")


def _ground(scenario: Scenario, point: Point) -> float:
    """The ground under a point, up from the base's (0 on a flat field)."""
    if scenario.terrain is None:
        return 0.0
    return float(scenario.terrain.ground_m(np.array([point[0]]), np.array([point[1]]))[0])


def _feature(geometry: dict[str, Any] | None, properties: dict[str, Any]) -> Feature:
    return {"type": "Feature", "geometry": geometry, "properties": properties}


def _lon_lat(scenario: Scenario, east_m: ArrayLike, north_m: ArrayLike) -> tuple[Any, Any]:
    """Rounded lon and lat lists of points on the field, in one vectorised conversion."""
    lat, lon = scenario.frame.on_field(
        np.asarray(east_m, dtype=float), np.asarray(north_m, dtype=float)
    )
    return (
        np.round(lon, _DEG_DECIMALS).tolist(),
        np.round(lat, _DEG_DECIMALS).tolist(),
    )


def _positions(scenario: Scenario, points: list[Point]) -> list[list[float]]:
    """[lon, lat, alt_amsl_m] of local points.

    The field is flat at the base's altitude (the planner's model), so the altitude is the
    base's plus up_m, not the ellipsoid height of the point up_m above the tangent plane.
    """
    if not points:
        return []
    array = np.array(points, dtype=float).reshape(-1, 3)
    lon, lat = _lon_lat(scenario, array[:, 0], array[:, 1])
    alt = np.round(scenario.base.alt_amsl_m + array[:, 2], _ALT_DECIMALS).tolist()
    return [list(p) for p in zip(lon, lat, alt, strict=True)]


def _disks(scenario: Scenario) -> list[Feature]:
    problem = scenario.problem
    r = problem.disk_radius_m
    # Counter-clockwise in east/north is counter-clockwise in lon/lat, as RFC 7946 asks of an
    # outer ring; the first corner is repeated exactly to close it.
    angle = np.arange(DISK_VERTICES) * (2 * math.pi / DISK_VERTICES)
    east = problem.xy_m[:, :1] + r * np.cos(angle)
    north = problem.xy_m[:, 1:] + r * np.sin(angle)
    lat_deg, lon_deg = scenario.frame.on_field(east, north)
    # (n, corners, 2) [lon, lat] pairs, rounded as _lon_lat rounds: made into lists in one go.
    rings = np.stack(
        [np.round(lon_deg, _DEG_DECIMALS), np.round(lat_deg, _DEG_DECIMALS)], axis=-1
    ).tolist()
    features = []
    for ring, sensor in zip(rings, problem.sensors, strict=True):
        ring.append(list(ring[0]))
        properties = {"kind": "disk", "id": sensor.id, "radius_m": r}
        features.append(_feature({"type": "Polygon", "coordinates": [ring]}, properties))
    return features
