"""A vehicle's mission from a file, whichever of our two formats it is, by its suffix."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from ftpgcs.errors import InputError
from ftpgcs.formats.qgcplan import read_qgc_plan
from ftpgcs.formats.waypoints import read_waypoints
from ftpgcs.mission import Firmware, Ground, Mission
from ftpgcs.validation import validate_mission


def read_mission_file(
    path: Path, vehicle: int, firmware: Firmware | None = None, ground: Ground | None = None
) -> Mission:
    """``.plan`` files say their firmware themselves unless ``firmware`` is given; a
    ``.waypoints`` file cannot, so it is read as ArduPilot's unless told otherwise. The
    mission is validated (validation.py): a file unsafe to fly is an InputError; with
    ``ground`` (a scenario's [terrain]), items below home are judged by it."""
    if path.suffix == ".plan":
        mission = read_qgc_plan(path, vehicle, firmware)
    elif path.suffix == ".waypoints":
        mission = read_waypoints(path, firmware or Firmware.ARDUPILOT, vehicle)
    else:
        raise InputError(f"{path}: expected a .waypoints or .plan file")
    if ground is not None:
        mission = replace(mission, ground=ground)
    validate_mission(mission, str(path))
    return mission
