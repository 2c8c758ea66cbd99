"""MAVLink mission items as values: the one MissionItem type every layer passes around.

Items follow MISSION_ITEM_INT: lat/lon as round(deg * 1e7), altitude in metres (the frame
says from where), params as float32 on the wire. How a firmware keeps an item, and what it
reads back, is the business of ``ftpgcs.autopilots``.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum, StrEnum

import numpy as np


class Firmware(StrEnum):
    ARDUPILOT = "ardupilot"
    PX4 = "px4"


class MavFrame(IntEnum):
    GLOBAL = 0  # absolute altitude (AMSL): ArduPilot's home item
    MISSION = 2  # no position: DO commands
    GLOBAL_RELATIVE_ALT = 3  # altitude above home
    GLOBAL_INT = 5
    GLOBAL_RELATIVE_ALT_INT = 6


ABSOLUTE_FRAMES = frozenset({MavFrame.GLOBAL, MavFrame.GLOBAL_INT})
RELATIVE_FRAMES = frozenset({MavFrame.GLOBAL_RELATIVE_ALT, MavFrame.GLOBAL_RELATIVE_ALT_INT})


class MavCmd(IntEnum):
    NAV_WAYPOINT = 16
    NAV_LOITER_TIME = 19
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    DO_CHANGE_SPEED = 178


class SpeedType(IntEnum):
    AIRSPEED = 0
    GROUND_SPEED = 1
    CLIMB_SPEED = 2
    DESCENT_SPEED = 3


POSITIONAL = frozenset(
    {
        MavCmd.NAV_WAYPOINT,
        MavCmd.NAV_LOITER_TIME,
        MavCmd.NAV_LAND,
        MavCmd.NAV_TAKEOFF,
    }
)


@dataclass(frozen=True)
class MissionItem:
    """One MISSION_ITEM_INT: x, y are degrees * 1e7, z metres (frame says from where)."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = 0

    @property
    def lat_deg(self) -> float:
        return self.x / 1e7

    @property
    def lon_deg(self) -> float:
        return self.y / 1e7

    @property
    def is_home(self) -> bool:
        """ArduPilot's planned home: seq 0 in an absolute frame."""
        return self.seq == 0 and self.frame in ABSOLUTE_FRAMES

    @property
    def params(self) -> tuple[float, float, float, float]:
        return (self.param1, self.param2, self.param3, self.param4)


def home_item(lat_deg: float, lon_deg: float, alt_amsl_m: float) -> MissionItem:
    """The planned home: seq 0, absolute altitude, current."""
    return MissionItem(
        0,
        MavFrame.GLOBAL,
        MavCmd.NAV_WAYPOINT,
        current=1,
        x=deg_e7(lat_deg),
        y=deg_e7(lon_deg),
        z=alt_amsl_m,
    )


def deg_e7(deg: float) -> int:
    """Degrees as MISSION_ITEM_INT stores them: round, not truncate (int() is off by one).

    >>> deg_e7(-35.36326249), deg_e7(149.16523751)
    (-353632625, 1491652375)
    """
    return round(deg * 1e7)


def float32(value: float) -> float:
    """The value a float field of a MAVLink message carries."""
    return float(np.float32(value))
