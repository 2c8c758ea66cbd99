"""One home per autopilot: ``autopilot(Firmware.PX4)`` answers every firmware question."""

from __future__ import annotations

from ftpgcs.autopilots.ardupilot import ArduCopter
from ftpgcs.autopilots.base import Autopilot, FenceStance, StartStep, StepKind
from ftpgcs.autopilots.px4 import Px4
from ftpgcs.items import Firmware

_BY_FIRMWARE: dict[Firmware, Autopilot] = {Firmware.ARDUPILOT: ArduCopter(), Firmware.PX4: Px4()}
_BY_MAV_AUTOPILOT = {a.mav_autopilot: a for a in _BY_FIRMWARE.values()}


def autopilot(firmware: Firmware | str) -> Autopilot:
    """The autopilot of a firmware name ('ardupilot', 'px4')."""
    return _BY_FIRMWARE[Firmware(firmware)]


def by_mav_autopilot(mav_autopilot: int) -> Autopilot | None:
    """The autopilot a HEARTBEAT's ``autopilot`` field names, if it is one we know."""
    return _BY_MAV_AUTOPILOT.get(mav_autopilot)


def mode_name(mav_autopilot: int, custom_mode: int) -> str:
    """The flight mode's name as the autopilot's own ground stations show it.

    >>> mode_name(3, 3), mode_name(3, 6)
    ('AUTO', 'RTL')
    >>> mode_name(12, (4 << 16) | (4 << 24)), mode_name(12, 3 << 16)
    ('AUTO.MISSION', 'POSCTL')
    >>> mode_name(3, 99), mode_name(0, 7)
    ('MODE 99', 'MODE 7')
    """
    known = by_mav_autopilot(mav_autopilot)
    return known.mode_name(custom_mode) if known else f"MODE {custom_mode}"


__all__ = [
    "ArduCopter",
    "Autopilot",
    "FenceStance",
    "Firmware",
    "Px4",
    "StartStep",
    "StepKind",
    "autopilot",
    "by_mav_autopilot",
    "mode_name",
]
