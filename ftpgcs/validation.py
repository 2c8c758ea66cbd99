"""Every mission checked before it is written or sent: ours and a user's alike.

A file that parses can still be unsafe to fly: an altitude of NaN, a hover of -30 s, a
waypoint at lat = lon = 0 (which autopilots read as "here"), a speed no copter holds, a
mission that never lands. ``validate_mission`` names the first such item and field in
words (an InputError: exit status 2) before a byte goes out.
"""

from __future__ import annotations

import math

from ftpgcs.autopilots import autopilot
from ftpgcs.errors import InputError
from ftpgcs.fence import MAX_POLYGON_VERTICES, Fence
from ftpgcs.items import POSITIONAL, MavCmd, MavFrame, MissionItem, SpeedType
from ftpgcs.mission import ITEM_ROUNDING_M, Mission
from ftpgcs.planning.problem import MAX_SPEED_M_S

NAV_FRAMES = frozenset(
    {
        MavFrame.GLOBAL,
        MavFrame.GLOBAL_RELATIVE_ALT,
        MavFrame.GLOBAL_INT,
        MavFrame.GLOBAL_RELATIVE_ALT_INT,
    }
)
"""Frames a positional item may use: both firmwares take these (no terrain frames)."""


_COMMANDS = frozenset(MavCmd)  # the commands ftpgcs writes, and so can check

LANDING_AT_BASE_M = 10.0
"""How far from home a mission may land and still count as landing at the base."""


def validate_mission(mission: Mission, source: str) -> None:
    """Raise InputError naming ``source``, the item and the field of the first unsafe item."""
    pilot = autopilot(mission.firmware)
    home = (mission.home_lat_deg, mission.home_lon_deg, mission.home_alt_amsl_m)
    if not all(math.isfinite(v) for v in home) or not (
        -90.0 <= home[0] <= 90.0 and -180.0 <= home[1] <= 180.0
    ):
        raise InputError(f"{source}: home {home} is not a position; nothing was sent")
    validate_fence(mission.fence, source)
    items = mission.flight_items
    if not items:
        return  # a copter that stays on the ground: nothing to fly is safe
    for number, item in enumerate(items, start=1):
        problem = _item_problem(item, pilot.max_hover_s) or _below_home_problem(mission, item)
        if problem:
            known = item.command in _COMMANDS
            what = f"item {number} ({MavCmd(item.command).name})" if known else f"item {number}"
            raise InputError(f"{source}: {what}: {problem}; nothing was sent")
    last = items[-1]
    if last.command == MavCmd.NAV_RETURN_TO_LAUNCH:
        return
    if last.command != MavCmd.NAV_LAND:
        raise InputError(
            f"{source}: the mission does not end landed at the base: its last item is "
            f"command {last.command}, not NAV_LAND or NAV_RETURN_TO_LAUNCH; nothing was sent"
        )
    off_m = _distance_m(last.lat_deg, last.lon_deg, mission.home_lat_deg, mission.home_lon_deg)
    if off_m > LANDING_AT_BASE_M:
        raise InputError(
            f"{source}: the mission lands {off_m:,.0f} m from the base (more than "
            f"{LANDING_AT_BASE_M:g} m); nothing was sent"
        )


def _item_problem(item: MissionItem, max_hover_s: float) -> str | None:
    if item.command not in _COMMANDS:
        return f"command {item.command} is not one ftpgcs writes or checks"
    command = MavCmd(item.command)
    if command in POSITIONAL:
        if item.frame not in NAV_FRAMES:
            return f"frame {item.frame} is not a global frame both firmwares accept"
        if not math.isfinite(item.z):
            return f"altitude (z) is {item.z}, not a number"
        lat, lon = item.lat_deg, item.lon_deg
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            return f"position ({lat:g}, {lon:g}) is not a latitude and longitude"
        if lat == 0.0 and lon == 0.0:
            return "position is lat = lon = 0, which autopilots read as 'where I am now'"
    if command == MavCmd.NAV_LOITER_TIME:
        if not math.isfinite(item.param1) or item.param1 < 0:
            return f"hover time (param1) is {item.param1:g} s; it must be a number >= 0"
        if item.param1 > max_hover_s:
            most = f"{max_hover_s:g}"
            return f"hover time (param1) is {item.param1:g} s, more than the firmware's {most} s"
    if command == MavCmd.DO_CHANGE_SPEED:
        if item.param1 not in tuple(SpeedType):
            return f"speed type (param1) is {item.param1:g}; it must be 0, 1, 2 or 3"
        speed = item.param2
        if not math.isfinite(speed) or not 0 < speed <= MAX_SPEED_M_S:
            return f"speed (param2) is {speed:g} m/s; it must be in (0, {MAX_SPEED_M_S:g}]"
    return None


def _below_home_problem(mission: Mission, item: MissionItem) -> str | None:
    """An item below home: refused on a field without terrain (the ground there is home's);
    over the mission's terrain, refused only where it would not keep the clearance above
    the ground under it. (Every leg's clearance, above home too, is checked where the
    missions are built and by ``ftpgcs check``.)"""
    if item.command not in POSITIONAL or item.frame in (MavFrame.GLOBAL, MavFrame.GLOBAL_INT):
        return None
    if not item.z < 0:
        return None
    ground = mission.ground
    # Take-off and landing meet the ground at the base, at home's own altitude.
    if ground is None or item.command in (MavCmd.NAV_TAKEOFF, MavCmd.NAV_LAND):
        return f"altitude (z) is {item.z:g} m below home"
    terrain = ground.terrain
    under_m = ground.above_home_m(item.lat_deg, item.lon_deg, mission.home_alt_amsl_m)
    if math.isnan(under_m):
        return (
            f"altitude (z) is {item.z:g} m below home, over ground {terrain.source} does not cover"
        )
    if item.z - under_m < terrain.margin_m - ITEM_ROUNDING_M:
        return (
            f"altitude (z) is {item.z:g} m below home, {item.z - under_m:.1f} m above the ground "
            f"under it ({terrain.source}): under the {terrain.margin_m:g} m it must keep "
            "(terrain.clearance_m + terrain.dem_error_m)"
        )
    return None


def _distance_m(lat1: float, lon1: float, lat2: float, lon2: float) -> float:
    """Near enough for "is it at the base": an equirectangular distance on a 6371 km sphere."""
    mean = math.radians(0.5 * (lat1 + lat2))
    dx = math.radians(lon2 - lon1) * math.cos(mean)
    dy = math.radians(lat2 - lat1)
    return 6_371_000.0 * math.hypot(dx, dy)


def validate_fence(fence: Fence, source: str) -> None:
    """Raise InputError naming ``source`` and the shape that no autopilot would take."""
    for k, polygon in enumerate(fence.polygons, start=1):
        where = f"{source}: fence polygon {k}"
        n = len(polygon.vertices_deg)
        if not 3 <= n <= MAX_POLYGON_VERTICES:
            raise InputError(
                f"{where}: {n} vertices, a fence polygon needs 3 to {MAX_POLYGON_VERTICES}; "
                "nothing was sent"
            )
        for j, (lat, lon) in enumerate(polygon.vertices_deg, start=1):
            problem = _position_problem(lat, lon)
            if problem:
                raise InputError(f"{where}: vertex {j}: {problem}; nothing was sent")
    for k, circle in enumerate(fence.circles, start=1):
        where = f"{source}: fence circle {k}"
        problem = _position_problem(circle.lat_deg, circle.lon_deg)
        if problem:
            raise InputError(f"{where}: centre: {problem}; nothing was sent")
        if not (math.isfinite(circle.radius_m) and circle.radius_m > 0):
            raise InputError(
                f"{where}: radius {circle.radius_m} m is not a positive number; nothing was sent"
            )


def _position_problem(lat: float, lon: float) -> str | None:
    if not (math.isfinite(lat) and math.isfinite(lon)):
        return f"({lat}, {lon}) is not a position"
    if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
        return f"({lat}, {lon}) is out of range"
    if lat == 0.0 and lon == 0.0:
        return "lat = lon = 0, which autopilots read as 'here'"
    return None
