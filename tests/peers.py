"""Independent implementations that read our files: pymavlink's loader and MAVSDK's importers.

MAVSDK's MissionRaw needs a System; offline, a raw:// connection fed one HEARTBEAT gives one
without a socket. A generic autopilot (MAV_AUTOPILOT 0) makes its WPL importer read one item
per line, without the extra home item it adds for an ArduPilot target.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from mavsdk import ComponentType, Configuration, Mavsdk, log_subscribe
from mavsdk.plugins.mission_raw import MissionRaw
from pymavlink import mavwp
from pymavlink.dialects.v20 import common as mavlink2

MAV_AUTOPILOT_GENERIC = 0
MAV_AUTOPILOT_ARDUPILOTMEGA = 3


@dataclass(frozen=True)
class PeerItem:
    """An item as a peer parsed it, in MISSION_ITEM_INT terms."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    params: tuple[float, float, float, float]
    x: int
    y: int
    z: float


@contextmanager
def offline_mission_raw(autopilot: int = MAV_AUTOPILOT_GENERIC) -> Iterator[MissionRaw]:
    log_subscribe(lambda *args: True)  # MAVSDK logs to the console otherwise
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        m.add_any_connection("raw://")
        m.subscribe_raw_bytes_to_be_sent(lambda data: None)
        mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        m.pass_received_raw_bytes(mav.heartbeat_encode(2, autopilot, 0, 0, 4).pack(mav))
        system = m.first_autopilot(2.0)
        assert system is not None
        yield MissionRaw(system)
    finally:
        m.destroy()


def _from_mavsdk(items: list) -> list[PeerItem]:  # type: ignore[type-arg]
    return [
        PeerItem(
            i.seq,
            i.frame,
            i.command,
            i.current,
            i.autocontinue,
            (i.param1, i.param2, i.param3, i.param4),
            i.x,
            i.y,
            i.z,
        )
        for i in items
    ]


def mavsdk_waypoints(path: Path, autopilot: int = MAV_AUTOPILOT_GENERIC) -> list[PeerItem]:
    with offline_mission_raw(autopilot) as mr:
        return _from_mavsdk(mr.import_mission_planner_mission(str(path)).mission_items)


def mavsdk_qgc_plan(path: Path, autopilot: int = MAV_AUTOPILOT_GENERIC) -> list[PeerItem]:
    with offline_mission_raw(autopilot) as mr:
        return _from_mavsdk(mr.import_qgroundcontrol_mission(str(path)).mission_items)


def pymavlink_waypoints(path: Path) -> list[PeerItem]:
    """pymavlink's MAVWPLoader (float MISSION_ITEMs; lat/lon converted to 1e7 for comparing)."""
    loader = mavwp.MAVWPLoader()
    loader.load(str(path))
    out = []
    for k in range(loader.count()):
        w = loader.wp(k)
        out.append(
            PeerItem(
                w.seq,
                w.frame,
                w.command,
                w.current,
                w.autocontinue,
                (w.param1, w.param2, w.param3, w.param4),
                round(w.x * 1e7),
                round(w.y * 1e7),
                w.z,
            )
        )
    return out
