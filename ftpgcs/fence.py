"""A geofence as a value: the areas a vehicle must stay in (or out of), in WGS84.

A scenario's ``[limits]`` give one: ``fence_polygon`` becomes an inclusion polygon and
``max_distance_m`` an inclusion circle around the base. It travels with each vehicle's
mission: written into the QGroundControl ``.plan`` (``geoFence``), read back from one, and
uploaded as MAV_MISSION_TYPE_FENCE items, which both ArduPilot and PX4 store apart from the
mission and enforce (when their fence is enabled) on their own, even with the link lost.

Fence items (MAV_CMD_NAV_FENCE_*): a polygon is one item per vertex, each saying in param1
how many vertices its polygon has; a circle is one item, param1 its radius in metres. Both
firmwares read back only command, position and param1 (ArduPilot keeps nothing else), so
that is what verification compares.
"""

from __future__ import annotations

from dataclasses import dataclass

from ftpgcs.items import FenceCmd, MavFrame, MissionItem, MissionType, deg_e7, float32

MAX_POLYGON_VERTICES = 255
"""ArduPilot keeps a polygon's vertex count in a byte."""


@dataclass(frozen=True)
class FencePolygon:
    vertices_deg: tuple[tuple[float, float], ...]
    """(lat, lon) corners, not closed (the last is not the first again)."""
    inclusion: bool = True


@dataclass(frozen=True)
class FenceCircle:
    lat_deg: float
    lon_deg: float
    radius_m: float
    inclusion: bool = True


@dataclass(frozen=True)
class Fence:
    polygons: tuple[FencePolygon, ...] = ()
    circles: tuple[FenceCircle, ...] = ()

    def __bool__(self) -> bool:
        return bool(self.polygons or self.circles)

    def items(self) -> tuple[MissionItem, ...]:
        """The fence as MAV_MISSION_TYPE_FENCE items, numbered from 0: polygons, then circles."""
        out: list[MissionItem] = []

        def add(command: FenceCmd, param1: float, lat_deg: float, lon_deg: float) -> None:
            out.append(
                MissionItem(
                    len(out),
                    MavFrame.GLOBAL,
                    command,
                    param1=float32(param1),
                    x=deg_e7(lat_deg),
                    y=deg_e7(lon_deg),
                    mission_type=MissionType.FENCE,
                )
            )

        for polygon in self.polygons:
            command = (
                FenceCmd.POLYGON_VERTEX_INCLUSION
                if polygon.inclusion
                else FenceCmd.POLYGON_VERTEX_EXCLUSION
            )
            for lat, lon in polygon.vertices_deg:
                add(command, len(polygon.vertices_deg), lat, lon)
        for circle in self.circles:
            command = FenceCmd.CIRCLE_INCLUSION if circle.inclusion else FenceCmd.CIRCLE_EXCLUSION
            add(command, circle.radius_m, circle.lat_deg, circle.lon_deg)
        return tuple(out)


def fence_from_limits(
    fence_polygon: tuple[tuple[float, float], ...],
    max_distance_m: float | None,
    base_lat_deg: float,
    base_lon_deg: float,
) -> Fence:
    """The fence a scenario's [limits] describe (empty when they give none)."""
    polygons = (FencePolygon(tuple(fence_polygon)),) if fence_polygon else ()
    circles = (
        (FenceCircle(base_lat_deg, base_lon_deg, max_distance_m),)
        if max_distance_m is not None
        else ()
    )
    return Fence(polygons, circles)
