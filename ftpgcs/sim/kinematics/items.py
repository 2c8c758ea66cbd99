"""Mission items as the simulated autopilot stores them, and the commands it flies.

Its own item type, not ``ftpgcs.mission``'s: the simulator checks the planner and shares no
code with it.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum


class Cmd(IntEnum):
    """The MAV_CMD values the simulated copter flies."""

    NAV_WAYPOINT = 16
    NAV_LOITER_TIME = 19
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    DO_CHANGE_SPEED = 178


NAV_COMMANDS = frozenset(
    {Cmd.NAV_WAYPOINT, Cmd.NAV_LOITER_TIME, Cmd.NAV_RETURN_TO_LAUNCH, Cmd.NAV_LAND, Cmd.NAV_TAKEOFF}
)
"""The commands that move the copter (the rest complete at once)."""
ABSOLUTE_FRAMES = frozenset({0, 5})  # MAV_FRAME_GLOBAL, GLOBAL_INT: altitude AMSL


@dataclass(frozen=True)
class Item:
    """One stored mission item, in MISSION_ITEM_INT terms (x, y: degrees * 1e7)."""

    seq: int
    command: int
    frame: int = 3
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    current: int = 0
    """1 on the item the ground station marked current in its upload (PX4 starts there)."""
