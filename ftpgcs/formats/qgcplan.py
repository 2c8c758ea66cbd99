"""QGroundControl `.plan` (JSON): the mission with its planned home, cruise and hover speeds.

QGroundControl keeps home apart, in ``plannedHomePosition``, so the items are the mission
without ArduPilot's seq-0 home. MAVSDK's importer refuses a file without ``geoFence`` and
``rallyPoints``, so both are always written: the fence is the mission's own (a scenario's
[limits]), rally points are empty.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path
from typing import Any

from ftpgcs.autopilots import autopilot, by_mav_autopilot
from ftpgcs.errors import InputError
from ftpgcs.fence import Fence, FenceCircle, FencePolygon
from ftpgcs.formats.atomic import write_text
from ftpgcs.formats.json_text import dumps_indented
from ftpgcs.mission import (
    POSITIONAL,
    Firmware,
    MavCmd,
    MavFrame,
    Mission,
    MissionItem,
    deg_e7,
    mission_from_items,
)

VEHICLE_TYPE_QUADROTOR = 2
_ALTITUDE_MODE = {int(MavFrame.GLOBAL_RELATIVE_ALT): 1, int(MavFrame.GLOBAL): 2}
# QGroundControl's own defaults, shown where a mission read back does not say its speeds.
_DEFAULT_SPEED_M_S = 5.0


def _param(value: float) -> float | None:
    return None if math.isnan(value) else float(value)


def _simple_item(item: MissionItem, jump_id: int) -> dict[str, Any]:
    positional = item.command in POSITIONAL
    params = [item.param1, item.param2, item.param3, item.param4]
    if positional:
        params += [item.x / 1e7, item.y / 1e7, float(item.z)]
    else:
        params += [0.0, 0.0, 0.0]
    out: dict[str, Any] = {
        "type": "SimpleItem",
        "autoContinue": bool(item.autocontinue),
        "command": int(item.command),
        "doJumpId": jump_id,
        "frame": int(item.frame),
        "params": [_param(p) for p in params],
    }
    if positional:
        out["Altitude"] = float(item.z)
        out["AltitudeMode"] = _ALTITUDE_MODE.get(int(item.frame), 1)
        out["AMSLAltAboveTerrain"] = None
    return out


def _geofence(fence: Fence) -> dict[str, Any]:
    """QGroundControl's geoFence (version 2): inclusion/exclusion polygons and circles."""
    return {
        "circles": [
            {
                "circle": {"center": [c.lat_deg, c.lon_deg], "radius": c.radius_m},
                "inclusion": c.inclusion,
                "version": 1,
            }
            for c in fence.circles
        ],
        "polygons": [
            {
                "inclusion": p.inclusion,
                "polygon": [[lat, lon] for lat, lon in p.vertices_deg],
                "version": 1,
            }
            for p in fence.polygons
        ],
        "version": 2,
    }


def _read_geofence(doc: dict[str, Any]) -> Fence:
    """The plan's geoFence; a file without one (QGroundControl's older ones) has none."""
    raw = doc.get("geoFence") or {}
    polygons = tuple(
        FencePolygon(
            tuple((float(lat), float(lon)) for lat, lon in p["polygon"]),
            bool(p.get("inclusion", True)),
        )
        for p in raw.get("polygons", [])
    )
    circles = []
    for c in raw.get("circles", []):
        lat, lon = (float(v) for v in c["circle"]["center"])
        circles.append(
            FenceCircle(lat, lon, float(c["circle"]["radius"]), bool(c.get("inclusion", True)))
        )
    return Fence(polygons, tuple(circles))


def plan_document(mission: Mission) -> dict[str, Any]:
    speed = mission.horizontal_speed_m_s or _DEFAULT_SPEED_M_S
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "ftpgcs",
        "mission": {
            "version": 2,
            "firmwareType": autopilot(mission.firmware).mav_autopilot,
            "vehicleType": VEHICLE_TYPE_QUADROTOR,
            "cruiseSpeed": speed,
            "hoverSpeed": speed,
            "globalPlanAltitudeMode": 1,
            "plannedHomePosition": [
                mission.home_lat_deg,
                mission.home_lon_deg,
                mission.home_alt_amsl_m,
            ],
            "items": [
                _simple_item(item, k) for k, item in enumerate(mission.flight_items, start=1)
            ],
        },
        "geoFence": _geofence(mission.fence),
        "rallyPoints": {"points": [], "version": 2},
    }


def qgc_plan_text(mission: Mission) -> str:
    return dumps_indented(plan_document(mission), 2) + "\n"


def write_qgc_plan(path: Path, mission: Mission) -> None:
    write_text(path, qgc_plan_text(mission))


def _lat_lon_e7(deg: float, limit_deg: float, path: Path, where: str) -> int:
    """A latitude (limit 90) or longitude (limit 180) read from a file, as stored; a value out
    of range (or not a number, or one whose e7 form overflows) is the file's error."""
    if not -limit_deg <= deg <= limit_deg:
        what = "latitude" if limit_deg == 90.0 else "longitude"
        raise InputError(f"{path}: {where}: {what} {deg:g} is out of range")
    return deg_e7(deg)


def read_qgc_plan(path: Path, vehicle: int = 1, firmware: Firmware | None = None) -> Mission:
    """Read a .plan; the firmware comes from its firmwareType (3 ArduPilot, 12 or other PX4)."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(f"{path}: cannot read: {error}") from None
    except json.JSONDecodeError as error:
        raise InputError(f"{path}: not JSON: {error}") from None
    try:
        if doc.get("fileType") != "Plan":
            raise InputError(f"{path}: not a QGroundControl plan (fileType is not 'Plan')")
        mission = doc["mission"]
        if firmware is None:
            known = by_mav_autopilot(mission.get("firmwareType", 12))
            firmware = known.firmware if known else Firmware.PX4
        lat, lon, alt = (float(v) for v in mission["plannedHomePosition"])
        home = MissionItem(
            0,
            MavFrame.GLOBAL,
            MavCmd.NAV_WAYPOINT,
            1,
            1,
            x=_lat_lon_e7(lat, 90.0, path, "plannedHomePosition"),
            y=_lat_lon_e7(lon, 180.0, path, "plannedHomePosition"),
            z=alt,
        )
        items = []
        for k, raw in enumerate(mission["items"], start=1):
            if raw.get("type") != "SimpleItem":
                kind = raw.get("type")
                raise InputError(f"{path}: mission item {k}: only SimpleItem is read, not {kind!r}")
            params = [math.nan if p is None else float(p) for p in raw["params"]]
            if len(params) != 7:
                raise InputError(f"{path}: mission item {k}: params must hold 7 numbers")
            positional = int(raw["command"]) in POSITIONAL
            items.append(
                MissionItem(
                    k,
                    int(raw["frame"]),
                    int(raw["command"]),
                    current=0,
                    autocontinue=int(bool(raw.get("autoContinue", True))),
                    param1=params[0],
                    param2=params[1],
                    param3=params[2],
                    param4=params[3],
                    x=_lat_lon_e7(params[4], 90.0, path, f"mission item {k}") if positional else 0,
                    y=_lat_lon_e7(params[5], 180.0, path, f"mission item {k}") if positional else 0,
                    z=params[6] if positional else 0.0,
                )
            )
        fence = _read_geofence(doc)
    except InputError:
        raise
    except KeyError as error:
        raise InputError(
            f"{path}: malformed plan: no {error.args[0]!r} where one is needed"
        ) from None
    except (TypeError, ValueError, AttributeError) as error:
        raise InputError(f"{path}: malformed plan: {error}") from None
    read = mission_from_items(vehicle, firmware, home, items, home_alt_amsl_m=alt)
    return replace(read, fence=fence)
