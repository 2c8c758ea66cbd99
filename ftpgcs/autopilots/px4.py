"""PX4 multicopter (PX4 main of 2025-07, as built in ../shared/sitl with SIH).

Mission storage (src/modules/mavlink/mavlink_mission.cpp, checked against SITL read-backs):
a ``mission_item_s`` per item in dataman, floats throughout:

- position: lat/lon as sent, altitude float32; frames read back in their _INT form
  (3 as 6, 0 as 5); DO items keep frame 2 and no position.
- NAV_WAYPOINT: param1 hold, param2 acceptance radius (honoured for the item when > 0),
  param4 yaw in degrees; param3 dropped.
- NAV_LOITER_TIME: params 1-4 kept (time, heading, radius, exit).
- NAV_LAND: param2 (precision landing) and param4 (yaw); NAV_TAKEOFF: param4 (yaw) only.
- Yaw reads back wrapped to [0, 360): -1 comes back as 359.
- No home item: seq 0 is the first real item.

Flying: arm, then MAV_CMD_MISSION_START. Any DO_CHANGE_SPEED type sets its cruise speed, so
missions carry the ground speed only; it climbs and descends at MPC_Z_V_AUTO_UP / _DN.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from types import MappingProxyType
from typing import ClassVar

import numpy as np

from ftpgcs.autopilots.base import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_MISSION_START,
    Autopilot,
    FenceStance,
    Params,
    StartStep,
    StepKind,
    kept,
)
from ftpgcs.items import ABSOLUTE_FRAMES, POSITIONAL, Firmware, MavCmd, MavFrame, MissionItem
from ftpgcs.planning.flight_time import AutopilotParams

# The fastest PX4 (as SIH simulates it) flies through the air: what caps its ground speed into
# a wind. From its own limits, not a flight in wind (SIH in ../shared/sitl has no wind model):
# MPC_XY_VEL_MAX 12 m/s caps any horizontal speed; MPC_TILTMAX_AIR 45 degrees caps the lean,
# and SIH's drag is linear, D = -SIH_KDV v with SIH_KDV 1 N/(m/s) on SIH_MASS 1 kg
# (src/modules/simulation/simulator_sih/sih.cpp and its params), so at 45 degrees it balances
# at m g tan 45 / KDV = 9.81 m/s, below MPC_XY_VEL_MAX. (Its still-air cruise of 9.75 m/s
# commanded 10 agrees.) A real airframe should set [autopilot] max_airspeed_m_s.
PX4_MAX_AIRSPEED_M_S = min(12.0, 1.0 * 9.80665 * math.tan(math.radians(45.0)) / 1.0)

# custom_mode: main mode in bits 16-23, sub mode in 24-31 (px4_custom_mode.h); names as
# QGroundControl shows them.
MAIN_MODES = MappingProxyType(
    {
        1: "MANUAL",
        2: "ALTCTL",
        3: "POSCTL",
        4: "AUTO",
        5: "ACRO",
        6: "OFFBOARD",
        7: "STABILIZED",
        8: "RATTITUDE",
        9: "SIMPLE",
        10: "TERMINATION",
    }
)
AUTO_SUB_MODES = MappingProxyType(
    {
        1: "READY",
        2: "TAKEOFF",
        3: "LOITER",
        4: "MISSION",
        5: "RTL",
        6: "LAND",
        8: "FOLLOW_TARGET",
        9: "PRECLAND",
        10: "VTOL_TAKEOFF",
    }
)
POSCTL_SUB_MODES = MappingProxyType({1: "ORBIT", 2: "SLOW"})

GF_ACTION_RETURN = 3
# GF_ACTION values, as what the vehicle does on a breach (0 is "none": not enforced).
GF_ACTIONS = MappingProxyType(
    {
        1: "nothing: it only warns (GF_ACTION 1)",
        2: "hold where it is (Hold mode)",
        3: "return to launch (Return mode)",
        4: "terminate the flight: motors off, it falls",
        5: "land where it is (Land mode)",
    }
)


def _f32(value: float) -> float:
    return float(np.float32(value))


def _yaw(degrees: float) -> float:
    return degrees if math.isnan(degrees) else _f32(degrees % 360.0)


class Px4(Autopilot):
    firmware: ClassVar[Firmware] = Firmware.PX4
    mav_autopilot: ClassVar[int] = 12  # MAV_AUTOPILOT_PX4
    home_at_seq0: ClassVar[bool] = False
    # Published: MPC_ACC_HOR 3, MPC_Z_V_AUTO_UP 3 / _DN 1.5, MPC_TKO_SPEED 1.5, MPC_LAND_SPEED
    # 0.7 between MPC_LAND_ALT1 10 m and ALT2 5 m, MPC_LAND_CRWL 0.3 below ALT3 1 m, NAV_ACC_RAD
    # 2 m for multicopters (rc.mc_defaults). As flown on SITL with SIH (33 flights): braking
    # averages 1.3 m/s^2 and the last 10 % of the speed takes 10 s (lumped into a = 1.3);
    # cruise 7.89 m/s at 8, 9.75 at 10 (the drag term); any turn of more than about 45 degrees
    # costs a stop, past 90 more; loiters of 1 s or less are flown through; take-off spends
    # about 3 s spooling up on the ground and climbs at 1.5 m/s below 5 m; landing at 1.4 m/s,
    # 4 s from touchdown to landed and disarmed. These describe SIH, not an airframe: a real
    # vehicle should override them in [autopilot]. Flown within -1.8 ... +1.9 % of this model.
    defaults: ClassVar[AutopilotParams] = AutopilotParams(
        horizontal_accel_m_s2=1.3,
        vertical_accel_m_s2=3.0,
        climb_speed_m_s=3.0,
        descent_speed_m_s=1.5,
        takeoff_speed_m_s=1.5,
        land_speed_m_s=0.7,
        land_alt_low_m=10.0,
        land_speed_high_m_s=1.4,
        acceptance_radius_m=2.0,
        position_error_m=2.5,
        cruise_drag_s_m=0.0027,
        corner_speed_90_m_s=0.5,
        corner_exponent=1.0,
        corner_reverse_m_s=2.0,
        pass_hover_max_s=1.0,
        climb_settle_s=1.6,
        takeoff_extra_s=7.5,
        takeoff_slow_alt_m=5.0,
        takeoff_ramp_top_m=10.0,
        land_start_s=0.4,
        land_ramp_bottom_m=5.0,
        land_crawl_alt_m=1.0,
        land_crawl_speed_m_s=0.3,
        land_detect_s=4.0,
        max_airspeed_m_s=PX4_MAX_AIRSPEED_M_S,
    )
    max_hover_s: ClassVar[float] = 3.0e38
    # PX4 flies through a loiter of 1 s or less (passing 0.04-0.64 m from it at 1.3-1.9 m/s
    # on SITL) rather than stopping: a hover that must be a stop is at least this long.
    min_hover_s: ClassVar[float] = 1.5
    hover_step_s: ClassVar[float] = 0.1  # tenths, as hover_s writes them
    altitude_resolution_m: ClassVar[float] = 1e-3
    vertical_speed_items: ClassVar[bool] = False
    # Every pass-by waypoint carries the radius the robustness model assumes, so that the
    # vehicle's own NAV_ACC_RAD (10 m on airframes without the multicopter defaults) cannot
    # make it cut corners wider than the plan allows for.
    waypoint_acceptance_param2: ClassVar[bool] = True
    mission_modes: ClassVar[frozenset[str]] = frozenset({"AUTO.MISSION"})
    return_modes: ClassVar[frozenset[str]] = frozenset({"AUTO.RTL"})
    land_modes: ClassVar[frozenset[str]] = frozenset({"AUTO.LAND", "AUTO.PRECLAND"})
    takeoff_modes: ClassVar[frozenset[str]] = frozenset({"AUTO.TAKEOFF"})
    params_bytewise: ClassVar[bool] = True
    # GF_ACTION (INT32, src/modules/navigator/geofence_params.yaml) is both the switch and
    # what it does on a breach: 0 none, 1 warning, 2 Hold (the default), 3 Return, 4
    # terminate, 5 Land. It enforces an uploaded fence whenever it is not 0.
    fence_switch: ClassVar[str] = "GF_ACTION"
    fence_params: ClassVar[tuple[str, ...]] = ("GF_ACTION",)

    def fence_settings(self, current: Mapping[str, float]) -> dict[str, float]:
        # Return, as on ArduCopter: back to the base station rather than holding outside the
        # field (the default) until the battery runs out or someone takes over.
        return {"GF_ACTION": float(GF_ACTION_RETURN)}

    def fence_stance(self, values: Mapping[str, float | None]) -> FenceStance:
        action = values.get("GF_ACTION")
        if action is None:
            return FenceStance("GF_ACTION did not answer: it may not enforce the fence", None)
        if action == 0:
            return FenceStance("GF_ACTION is 0: it keeps the fence but will not enforce it", None)
        return FenceStance(
            None, GF_ACTIONS.get(int(action), f"GF_ACTION {int(action)} (unknown to us)")
        )

    # Its onboard link (the one SITL gives each instance) streams about 1,200 messages a
    # second at a speed-up of 5: parsing them starved a 2-core machine until SIH missed its
    # sensor deadlines and PX4 failed safe in flight. Ours reads none of these.
    quiet_streams: ClassVar[tuple[tuple[int, float], ...]] = (
        (31, -1),  # ATTITUDE_QUATERNION
        (105, -1),  # HIGHRES_IMU
        (331, -1),  # ODOMETRY
        (141, -1),  # ALTITUDE
        (83, -1),  # ATTITUDE_TARGET
        (87, -1),  # POSITION_TARGET_GLOBAL_INT
        (85, -1),  # POSITION_TARGET_LOCAL_NED
        (230, -1),  # ESTIMATOR_STATUS
        (29, -1),  # SCALED_PRESSURE
        (241, -1),  # VIBRATION
        (12901, -1),  # OPEN_DRONE_ID_LOCATION
        (12904, -1),  # OPEN_DRONE_ID_SYSTEM
        (24, 1_000_000),  # GPS_RAW_INT
        (132, 1_000_000),  # DISTANCE_SENSOR
        (36, 1_000_000),  # SERVO_OUTPUT_RAW
    )

    def stored(self, item: MissionItem) -> MissionItem:
        p1, p2, p3, p4 = (_f32(p) for p in item.params)
        command = item.command
        params: Params
        if command == MavCmd.NAV_WAYPOINT:
            params = (p1, p2, 0.0, _yaw(p4))
        elif command == MavCmd.NAV_LAND:
            params = (0.0, p2, 0.0, _yaw(p4))
        elif command == MavCmd.NAV_TAKEOFF:
            params = (0.0, 0.0, 0.0, _yaw(p4))
        else:
            params = (p1, p2, p3, p4)
        if command not in POSITIONAL:
            return kept(item, MavFrame.MISSION, params)
        absolute = item.frame in ABSOLUTE_FRAMES
        frame = MavFrame.GLOBAL_INT if absolute else MavFrame.GLOBAL_RELATIVE_ALT_INT
        return kept(item, frame, params, (item.x, item.y, _f32(item.z)))

    def hover_s(self, need_s: float) -> float:
        # Tenths of a second read well and cost nothing; param1 is a float32 on the wire,
        # so take the first float32 at or above the need.
        if need_s <= 0:
            return 0.0
        s = math.ceil(need_s * 10.0 - 1e-9) / 10.0
        value = np.float32(s)
        while float(value) < s:
            value = np.nextafter(value, np.float32(np.inf))
        return float(value)

    def mode_name(self, custom_mode: int) -> str:
        main = (custom_mode >> 16) & 0xFF
        sub = (custom_mode >> 24) & 0xFF
        main_name = MAIN_MODES.get(main)
        if main_name is None:
            return f"MODE {custom_mode}"
        subs = {4: AUTO_SUB_MODES, 3: POSCTL_SUB_MODES}.get(main)
        if subs is None or sub == 0:
            return main_name
        return f"{main_name}.{subs.get(sub, str(sub))}"

    def start_steps(self, takeoff_alt_m: float) -> tuple[StartStep, ...]:
        return (
            StartStep(StepKind.ARM, MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), "arm"),
            StartStep(StepKind.MISSION, MAV_CMD_MISSION_START, (0.0, 0.0), "mission start"),
        )
