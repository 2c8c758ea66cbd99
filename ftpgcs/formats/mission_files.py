"""A vehicle's mission from a file, whichever of our two formats it is, by its suffix."""

from __future__ import annotations

from pathlib import Path

from ftpgcs.errors import InputError
from ftpgcs.formats.qgcplan import read_qgc_plan
from ftpgcs.formats.waypoints import read_waypoints
from ftpgcs.mission import Firmware, Mission


def read_mission_file(path: Path, vehicle: int, firmware: Firmware | None = None) -> Mission:
    """``.plan`` files say their firmware themselves unless ``firmware`` is given; a
    ``.waypoints`` file cannot, so it is read as ArduPilot's unless told otherwise."""
    if path.suffix == ".plan":
        return read_qgc_plan(path, vehicle, firmware)
    if path.suffix == ".waypoints":
        return read_waypoints(path, firmware or Firmware.ARDUPILOT, vehicle)
    raise InputError(f"{path}: expected a .waypoints or .plan file")
