"""ArduCopter (ArduPilot master of 2025-07, as built in ../shared/sitl).

Mission storage (libraries/AP_Mission/AP_Mission.cpp, checked against SITL read-backs): each
item is packed into 15 bytes, so a copter keeps far less than MISSION_ITEM_INT carries:

- position: lat/lon as sent; the altitude as int32 centimetres, ``(int)(z * 100.0f)`` in
  float32 (truncated: 17.2399 m comes back as 17.23 m); frame 0/5 or 3/6 read back as 0 or 3.
- NAV_WAYPOINT: only param1 (hold) as uint16 whole seconds; params 2-4 dropped (ArduCopter
  ignores a per-item acceptance radius: WPNAV_RADIUS decides for every waypoint).
- NAV_LOITER_TIME: param1 as uint16 seconds; param3 read back as -1 or 1 (direction),
  param4 as 0 or 1 (crosstrack exit).
- NAV_LAND: param1 as uint16; param4 read back as -1 or 1. NAV_TAKEOFF: param1 as uint16.
- DO_CHANGE_SPEED: type (uint8), speed and throttle (float); param4 dropped; no position.
- seq 0 is home: it keeps its own there, whatever is sent. autocontinue always reads back 1.

Flying: GUIDED, arm, take off, AUTO (AUTO alone from the ground would need a throttle-up);
DO_CHANGE_SPEED types 2 and 3 set the climb and descent speeds.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import ClassVar

import numpy as np

from ftpgcs.autopilots.base import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_TAKEOFF,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    Autopilot,
    FenceStance,
    Params,
    StartStep,
    StepKind,
    kept,
)
from ftpgcs.items import (
    ABSOLUTE_FRAMES,
    POSITIONAL,
    Firmware,
    MavCmd,
    MavFrame,
    MissionItem,
)
from ftpgcs.planning.flight_time import AutopilotParams

# The fastest ArduCopter flies through the air, which caps its ground speed into a wind. In
# AUTO its lean is limited to ANGLE_MAX (3000 cdeg: AC_ATTITUDE_CONTROL_ANGLE_MAX_DEFAULT is
# 30 degrees, AC_AttitudeControl.cpp); holding height at lean theta its thrust pushes it
# horizontally at g tan(theta). Measured, not derived: flown into SIM_WIND on ArduCopter SITL
# (master 90700977, default frame, ANGLE_MAX 3000; tests/data/sitl_flights/wind/), the copter
# tops out at 10.3 m/s of airspeed head-on (10.27-10.42 over the speed-limited legs, at 8 and
# 12 m/s commanded; tilt 30.0 deg). SIM_Frame.cpp's momentum drag is why a quadratic-only
# estimate (15.08 sqrt(tan 30) = 11.46 m/s) is too high. Crosswind legs fly up to 2 m/s faster
# than this isotropic cap allows (per-axis drag): the model is pessimistic there, never
# optimistic by more than 0.05 m/s.
ARDUCOPTER_MAX_AIRSPEED_M_S = 10.3

# custom_mode numbers (ArduCopter/mode.h).
MODES = MappingProxyType(
    {
        0: "STABILIZE",
        1: "ACRO",
        2: "ALT_HOLD",
        3: "AUTO",
        4: "GUIDED",
        5: "LOITER",
        6: "RTL",
        7: "CIRCLE",
        9: "LAND",
        11: "DRIFT",
        13: "SPORT",
        14: "FLIP",
        15: "AUTOTUNE",
        16: "POSHOLD",
        17: "BRAKE",
        18: "THROW",
        19: "AVOID_ADSB",
        20: "GUIDED_NOGPS",
        21: "SMART_RTL",
        22: "FLOWHOLD",
        23: "FOLLOW",
        24: "ZIGZAG",
        25: "SYSTEMID",
        26: "AUTOROTATE",
        27: "AUTO_RTL",
        28: "TURTLE",
    }
)
MODE_NUMBER = MappingProxyType({name: number for number, name in MODES.items()})

_UINT16_MAX = 65535

FENCE_TYPE_POLYGON = 4
FENCE_ACTION_RTL_OR_LAND = 1
# FENCE_ACTION values for Copter (AC_Fence.cpp), as what the vehicle does on a breach.
FENCE_ACTIONS = MappingProxyType(
    {
        0: "nothing: it only reports the breach (FENCE_ACTION 0)",
        1: "return to launch (land where it is if it cannot)",
        2: "land where it is",
        3: "retrace its path home (SmartRTL), else return to launch, else land",
        4: "brake and hold where it is, else land",
        5: "retrace its path home (SmartRTL), else land",
    }
)


def _uint16(value: float) -> float:
    """A float param kept as uint16, as C converts it (truncation; clamped here, not wrapped)."""
    if not np.isfinite(value) or value <= 0:
        return 0.0
    return float(min(int(value), _UINT16_MAX))


def _f32(value: float) -> float:
    return float(np.float32(value))


def _altitude(z: float) -> float:
    """The altitude kept as int32 centimetres and read back as float32 metres."""
    cm = np.trunc(np.float32(z) * np.float32(100.0))
    return float(np.float32(np.float32(cm) * np.float32(0.01)))


class ArduCopter(Autopilot):
    firmware: ClassVar[Firmware] = Firmware.ARDUPILOT
    mav_autopilot: ClassVar[int] = 3  # MAV_AUTOPILOT_ARDUPILOTMEGA
    home_at_seq0: ClassVar[bool] = True
    # Published: WPNAV_ACCEL 250 cm/s^2, WPNAV_ACCEL_Z 100, WPNAV_SPEED_DN 150 cm/s, LAND_SPEED
    # 50 cm/s below LAND_ALT_LOW 1000 cm, WPNAV_RADIUS 200 cm (AC_WPNav.cpp). As flown on SITL
    # (33 flights, 8-10 m/s, 30-60 m): the S-curve paths act like a 1.57 m/s^2 trapezoid;
    # corners are rounded (a 90 degree turn passed at 3.0 m/s, cut by 1.1-1.8 m); climbs and
    # dives follow the mission's DO_CHANGE_SPEED types 2 and 3, but NAV_LAND descends at
    # WPNAV_SPEED_DN whatever the mission says, down to LAND_ALT_LOW; it waits 1.8 s before the
    # descent and takes 1.75 s from touchdown to disarmed; a hover's timer starts 0.9 s later
    # than the model's arrival after a transit. Flown within -0.5 ... +0.6 % of this model.
    defaults: ClassVar[AutopilotParams] = AutopilotParams(
        horizontal_accel_m_s2=1.57,
        vertical_accel_m_s2=1.0,
        climb_speed_m_s=None,
        descent_speed_m_s=None,
        takeoff_speed_m_s=None,
        land_speed_m_s=0.5,
        land_alt_low_m=10.0,
        land_speed_high_m_s=1.5,
        acceptance_radius_m=2.0,
        position_error_m=2.5,
        corner_speed_90_m_s=3.09,
        corner_exponent=0.39,
        hover_settle_s=0.9,
        climb_settle_s=0.4,
        takeoff_extra_s=0.2,
        land_start_s=1.8,
        land_detect_s=1.75,
        max_airspeed_m_s=ARDUCOPTER_MAX_AIRSPEED_M_S,
        # SITL's drag is per body axis: the cap grows with sideslip (fitted on the kept wind
        # flights, tests/data/sitl_flights/wind/, within 0.12 m/s on 60 speed-limited legs).
        sideslip_exponent=0.17,
    )
    max_hover_s: ClassVar[float] = float(_UINT16_MAX)
    min_hover_s: ClassVar[float] = 1.0  # whole seconds
    hover_step_s: ClassVar[float] = 1.0  # whole seconds
    altitude_resolution_m: ClassVar[float] = 0.01
    vertical_speed_items: ClassVar[bool] = True
    waypoint_acceptance_param2: ClassVar[bool] = False
    mission_modes: ClassVar[frozenset[str]] = frozenset({"AUTO"})
    return_modes: ClassVar[frozenset[str]] = frozenset({"RTL", "SMART_RTL", "AUTO_RTL"})
    land_modes: ClassVar[frozenset[str]] = frozenset({"LAND"})
    takeoff_modes: ClassVar[frozenset[str]] = frozenset({"THROW"})
    start_modes: ClassVar[frozenset[str]] = frozenset({"GUIDED"})
    params_bytewise: ClassVar[bool] = False
    # libraries/AC_Fence/AC_Fence.cpp. FENCE_ENABLE is 0 by default: an uploaded polygon or
    # circle is kept but not enforced until it is 1. FENCE_TYPE is a bitmask (1 max altitude,
    # 2 the circle FENCE_RADIUS around home, 4 the uploaded inclusion/exclusion polygons and
    # circles, 8 min altitude): only bit 4 makes the uploaded fence count.
    fence_switch: ClassVar[str] = "FENCE_ENABLE"
    fence_params: ClassVar[tuple[str, ...]] = ("FENCE_ENABLE", "FENCE_TYPE", "FENCE_ACTION")

    def fence_settings(self, current: Mapping[str, float]) -> dict[str, float]:
        # FENCE_ACTION 1, "RTL or Land": a copter that leaves the field comes back to the base
        # station, where its pilot stands, at RTL_ALT, and lands where it is only when it
        # cannot navigate home (no position): what a pilot expects, and ArduCopter's own
        # default. "Always land" would put it down outside the field, possibly out of reach.
        return {
            "FENCE_TYPE": float(int(current["FENCE_TYPE"]) | FENCE_TYPE_POLYGON),
            "FENCE_ACTION": float(FENCE_ACTION_RTL_OR_LAND),
            "FENCE_ENABLE": 1.0,
        }

    def fence_stance(self, values: Mapping[str, float | None]) -> FenceStance:
        enable, kinds, action = (values.get(name) for name in self.fence_params)
        if enable is None:
            return FenceStance("FENCE_ENABLE did not answer: it may not enforce the fence", None)
        if enable == 0:
            why = "FENCE_ENABLE is 0: it keeps the fence but will not enforce it"
            return FenceStance(why, None)
        if kinds is not None and not int(kinds) & FENCE_TYPE_POLYGON:
            return FenceStance(
                f"FENCE_TYPE is {int(kinds)}, without the polygon bit ({FENCE_TYPE_POLYGON}): "
                "it keeps the fence but will not enforce it",
                None,
            )
        if action is None:
            return FenceStance(None, None)
        return FenceStance(
            None, FENCE_ACTIONS.get(int(action), f"FENCE_ACTION {int(action)} (unknown to us)")
        )

    def stored(self, item: MissionItem) -> MissionItem:
        p1, p2, p3, p4 = item.params
        command = item.command
        params: Params
        if command == MavCmd.NAV_WAYPOINT or command == MavCmd.NAV_TAKEOFF:
            params = (_uint16(p1), 0.0, 0.0, 0.0)
        elif command == MavCmd.NAV_LOITER_TIME:
            params = (_uint16(p1), 0.0, -1.0 if p3 < 0 else 1.0, 1.0 if p4 > 0 else 0.0)
        elif command == MavCmd.NAV_LAND:
            params = (_uint16(p1), 0.0, 0.0, -1.0 if p4 < 0 else 1.0)
        elif command == MavCmd.DO_CHANGE_SPEED:
            speed_type = float(int(p1) & 0xFF) if np.isfinite(p1) else 0.0
            params = (speed_type, _f32(p2), _f32(p3), 0.0)
        else:
            params = (_f32(p1), _f32(p2), _f32(p3), _f32(p4))
        if command not in POSITIONAL:
            return kept(item, MavFrame.GLOBAL, params, autocontinue=1)
        absolute = item.frame in ABSOLUTE_FRAMES
        frame = MavFrame.GLOBAL if absolute else MavFrame.GLOBAL_RELATIVE_ALT
        return kept(item, frame, params, (item.x, item.y, _altitude(item.z)), autocontinue=1)

    def hover_s(self, need_s: float) -> float:
        # Whole seconds, rounded up so that the hover is never shorter than needed.
        return float(np.ceil(need_s - 1e-9)) if need_s > 0 else 0.0

    def mode_name(self, custom_mode: int) -> str:
        return MODES.get(custom_mode, f"MODE {custom_mode}")

    def start_steps(self, takeoff_alt_m: float) -> tuple[StartStep, ...]:
        def mode(name: str, kind: StepKind = StepKind.MODE) -> StartStep:
            flag = float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
            return StartStep(kind, MAV_CMD_DO_SET_MODE, (flag, float(MODE_NUMBER[name])), name)

        return (
            mode("GUIDED"),
            StartStep(StepKind.ARM, MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), "arm"),
            StartStep(
                StepKind.TAKEOFF, MAV_CMD_NAV_TAKEOFF, (0, 0, 0, 0, 0, 0, takeoff_alt_m), "take-off"
            ),
            mode("AUTO", StepKind.MISSION),
        )
