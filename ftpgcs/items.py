"""MAVLink mission items as values: the one MissionItem type every layer passes around.

Items follow MISSION_ITEM_INT: lat/lon as round(deg * 1e7), altitude in metres (the frame
says from where), params as float32 on the wire. How a firmware keeps an item, and what it
reads back, is the business of ``ftpgcs.autopilots``.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum, StrEnum
from typing import Any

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


class MissionType(IntEnum):
    """MAV_MISSION_TYPE: which of a vehicle's stores a transfer reads or writes."""

    MISSION = 0
    FENCE = 1
    RALLY = 2


class FenceCmd(IntEnum):
    """The fence items of MAV_MISSION_TYPE_FENCE (never part of a flown mission)."""

    POLYGON_VERTEX_INCLUSION = 5001  # param1: vertices in its polygon
    POLYGON_VERTEX_EXCLUSION = 5002
    CIRCLE_INCLUSION = 5003  # param1: radius in metres
    CIRCLE_EXCLUSION = 5004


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


WIRE_FIELDS = (
    "seq",
    "frame",
    "command",
    "current",
    "autocontinue",
    "param1",
    "param2",
    "param3",
    "param4",
    "x",
    "y",
    "z",
    "mission_type",
)
"""MISSION_ITEM_INT's fields in its own order, which pymavlink's encoder and MAVSDK's
MissionRaw item share (after the target ids)."""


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

    def wire(self) -> tuple[Any, ...]:
        """The fields in MISSION_ITEM_INT's order (``WIRE_FIELDS``)."""
        return tuple(getattr(self, name) for name in WIRE_FIELDS)

    @classmethod
    def from_wire(cls, message: Any) -> MissionItem:
        """From anything with MISSION_ITEM_INT's field names: a pymavlink MISSION_ITEM_INT,
        MAVSDK's MissionRaw item. (A float MISSION_ITEM says degrees: see its caller.)"""

        def number(name: str) -> float:
            return float(getattr(message, name, 0))

        def whole(name: str) -> int:
            return int(getattr(message, name, 0))

        return cls(
            whole("seq"),
            whole("frame"),
            whole("command"),
            whole("current"),
            whole("autocontinue"),
            number("param1"),
            number("param2"),
            number("param3"),
            number("param4"),
            whole("x"),
            whole("y"),
            number("z"),
            whole("mission_type"),
        )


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
