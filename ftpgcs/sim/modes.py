"""The flight modes of the two firmwares a simulated vehicle plays, in their own numbering.

ArduCopter numbers its modes itself (ArduCopter/mode.h) and some of them carry HEARTBEAT's
guided bit; PX4 packs a main and a sub mode into custom_mode (px4_custom_mode.h), and MAVSDK's
ActionServer has its own FlightMode numbers for them, which ``Px4Mode`` follows. HEARTBEAT's
base_mode flags, which say a little of the mode to any ground station, are here too.
"""

from __future__ import annotations

from enum import IntEnum

# HEARTBEAT's base_mode flags (MAV_MODE_FLAG, common.xml); DO_SET_MODE's param1 is one too.
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_AUTO_ENABLED = 4
MAV_MODE_FLAG_GUIDED_ENABLED = 8
MAV_MODE_FLAG_STABILIZE_ENABLED = 16
MAV_MODE_FLAG_MANUAL_INPUT_ENABLED = 64
MAV_MODE_FLAG_SAFETY_ARMED = 128


class CopterMode(IntEnum):
    """ArduCopter's custom_mode numbers (ArduCopter/mode.h)."""

    STABILIZE = 0
    ALT_HOLD = 2
    AUTO = 3
    GUIDED = 4
    LOITER = 5
    RTL = 6
    LAND = 9
    POSHOLD = 16
    BRAKE = 17


COPTER_GUIDED_BIT = frozenset(
    {
        CopterMode.AUTO,
        CopterMode.GUIDED,
        CopterMode.LOITER,
        CopterMode.RTL,
        CopterMode.POSHOLD,
        CopterMode.BRAKE,
    }
)
COPTER_ARMABLE = frozenset(
    {
        CopterMode.STABILIZE,
        CopterMode.ALT_HOLD,
        CopterMode.GUIDED,
        CopterMode.LOITER,
        CopterMode.POSHOLD,
    }
)
COPTER_TAKEOFF = frozenset(
    {CopterMode.GUIDED, CopterMode.LOITER, CopterMode.ALT_HOLD, CopterMode.POSHOLD}
)


class Px4Mode(IntEnum):
    """PX4 flight modes as MAVSDK's ActionServer numbers them (FlightMode)."""

    READY = 1
    TAKEOFF = 2
    HOLD = 3
    MISSION = 4
    RETURN_TO_LAUNCH = 5
    LAND = 6
    OFFBOARD = 7
    MANUAL = 9
    ALTCTL = 10
    POSCTL = 11
    ACRO = 12
    STABILIZED = 13


# PX4's custom_mode: main mode in bits 16-23, sub mode in bits 24-31 (px4_custom_mode.h).
PX4_CUSTOM = {
    Px4Mode.MANUAL: (1, 0),
    Px4Mode.ALTCTL: (2, 0),
    Px4Mode.POSCTL: (3, 0),
    Px4Mode.READY: (4, 1),
    Px4Mode.TAKEOFF: (4, 2),
    Px4Mode.HOLD: (4, 3),
    Px4Mode.MISSION: (4, 4),
    Px4Mode.RETURN_TO_LAUNCH: (4, 5),
    Px4Mode.LAND: (4, 6),
    Px4Mode.ACRO: (5, 0),
    Px4Mode.OFFBOARD: (6, 0),
    Px4Mode.STABILIZED: (7, 0),
}
PX4_TAKEOFF_ALT_M = 2.5  # MIS_TAKEOFF_ALT, for a take-off command without an altitude


def px4_custom_mode(mode: Px4Mode) -> int:
    """PX4's HEARTBEAT custom_mode.

    >>> hex(px4_custom_mode(Px4Mode.MISSION))
    '0x4040000'
    """
    main, sub = PX4_CUSTOM[mode]
    return (sub << 24) | (main << 16)


def px4_main_mode(mode: Px4Mode) -> int:
    """PX4's main mode (bits 16-23 of custom_mode) for one of its flight modes."""
    return PX4_CUSTOM[mode][0]
