"""What a simulated autopilot reports about itself, built from its state at one instant.

HEARTBEAT (in each firmware's base_mode and custom_mode), MISSION_CURRENT (streamed with its
total and mission_state, as real autopilots do; MAVSDK sends it only on a change, with both
0), GLOBAL_POSITION_INT and HOME_POSITION (MAVSDK's TelemetryServer stamps time_boot_ms with
the wall clock and scales the home altitude wrongly, so both are built here, in simulated
time), and the sample that TelemetryServer publishes. Plain functions of the copter and the
mode: no I/O; the vehicle sends what they build.
"""

from __future__ import annotations

import math
from typing import Any

from ftpgcs.sim.kinematics import Behaviour, Copter, Flavour
from ftpgcs.sim.mavsdk_link import MAV_TYPE_QUADROTOR, TelemetrySample
from ftpgcs.sim.modes import (
    COPTER_GUIDED_BIT,
    MAV_MODE_FLAG_AUTO_ENABLED,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    MAV_MODE_FLAG_GUIDED_ENABLED,
    MAV_MODE_FLAG_MANUAL_INPUT_ENABLED,
    MAV_MODE_FLAG_SAFETY_ARMED,
    MAV_MODE_FLAG_STABILIZE_ENABLED,
    CopterMode,
    Px4Mode,
    px4_custom_mode,
    px4_main_mode,
)

# MAVLink numbers (common.xml).
MAV_AUTOPILOT = {Flavour.ARDUPILOT: 3, Flavour.PX4: 12}
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4

MISSION_STATE_NO_MISSION = 1
MISSION_STATE_NOT_STARTED = 2
MISSION_STATE_ACTIVE = 3
MISSION_STATE_PAUSED = 4
MISSION_STATE_COMPLETE = 5

BATTERY_ENDURANCE_S = 1500.0
"""Armed seconds a full battery lasts (about 25 min of flight)."""


def heartbeat_fields(copter: Copter, firmware: Flavour, mode: int) -> dict[str, Any]:
    """HEARTBEAT as the firmware sends it in ``mode`` (its own numbering, see sim/modes.py)."""
    c = copter
    base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    if c.armed:
        base |= MAV_MODE_FLAG_SAFETY_ARMED
    if firmware is Flavour.ARDUPILOT:
        # ArduCopter's GCS_MAVLINK_Copter::base_mode()
        base |= MAV_MODE_FLAG_STABILIZE_ENABLED | MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if mode in COPTER_GUIDED_BIT:
            base |= MAV_MODE_FLAG_GUIDED_ENABLED
        custom = mode
        status = MAV_STATE_STANDBY if c.on_ground else MAV_STATE_ACTIVE
    else:
        px4_mode = Px4Mode(mode)
        main = px4_main_mode(px4_mode)
        if main in (4, 6):  # AUTO.*, OFFBOARD
            base |= (
                MAV_MODE_FLAG_AUTO_ENABLED
                | MAV_MODE_FLAG_GUIDED_ENABLED
                | MAV_MODE_FLAG_STABILIZE_ENABLED
            )
        elif px4_mode is Px4Mode.POSCTL:
            base |= (
                MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
                | MAV_MODE_FLAG_GUIDED_ENABLED
                | MAV_MODE_FLAG_STABILIZE_ENABLED
            )
        else:
            base |= MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | MAV_MODE_FLAG_STABILIZE_ENABLED
        custom = px4_custom_mode(px4_mode)
        status = MAV_STATE_ACTIVE if c.armed else MAV_STATE_STANDBY
    return {
        "type": MAV_TYPE_QUADROTOR,
        "autopilot": MAV_AUTOPILOT[firmware],
        "base_mode": base,
        "custom_mode": custom,
        "system_status": status,
        "mavlink_version": 3,
    }


def mission_current_fields(
    copter: Copter, firmware: Flavour, mode: int, any_reached: bool
) -> dict[str, Any]:
    """MISSION_CURRENT; ``any_reached``: an item was reached since the upload (paused, then)."""
    c = copter
    n = len(c.mission)
    in_mission_mode = (
        mode == CopterMode.AUTO if firmware is Flavour.ARDUPILOT else mode == Px4Mode.MISSION
    )
    if n == 0:
        state = MISSION_STATE_NO_MISSION
    elif c.mission_finished:
        state = MISSION_STATE_COMPLETE
    elif c.behaviour is Behaviour.MISSION:
        state = MISSION_STATE_ACTIVE
    elif any_reached:
        state = MISSION_STATE_PAUSED
    else:
        state = MISSION_STATE_NOT_STARTED
    return {
        "seq": c.current_seq,
        "total": n,
        "mission_state": state,
        "mission_mode": 1 if in_mission_mode else 2,
    }


def position_fields(copter: Copter, home_amsl_m: float) -> dict[str, Any]:
    """GLOBAL_POSITION_INT in simulated time; ``home_amsl_m``: the boot position's altitude."""
    c = copter
    lat, lon = c.tangent.to_global(c.position_m[0], c.position_m[1])
    ve, vn, vu = c.velocity_m_s
    return {
        "time_boot_ms": int(c.time_s * 1000.0) & 0xFFFFFFFF,
        "lat": round(lat * 1e7),
        "lon": round(lon * 1e7),
        "alt": round((home_amsl_m + c.position_m[2]) * 1000.0),
        "relative_alt": round(c.altitude_m * 1000.0),
        "vx": round(vn * 100.0),
        "vy": round(ve * 100.0),
        "vz": round(-vu * 100.0),
        "hdg": round(c.heading_deg * 100.0) % 36000,
    }


def home_position_fields(copter: Copter, home_amsl_m: float) -> dict[str, Any]:
    """HOME_POSITION: where the copter last armed (or booted)."""
    c = copter
    home_lat, home_lon = c.tangent.to_global(c.home_m[0], c.home_m[1])
    return {
        "latitude": round(home_lat * 1e7),
        "longitude": round(home_lon * 1e7),
        "altitude": round((home_amsl_m + c.home_m[2]) * 1000.0),
        "x": 0.0,
        "y": 0.0,
        "z": 0.0,
        "q": [1.0, 0.0, 0.0, 0.0],
        "approach_x": 0.0,
        "approach_y": 0.0,
        "approach_z": 0.0,
        "time_usec": int(c.time_s * 1e6),
    }


def telemetry_sample(copter: Copter, home_amsl_m: float, battery_used_s: float) -> TelemetrySample:
    """Battery, landed state and GPS; the battery drains with the armed time, linearly."""
    c = copter
    remaining = max(0.0, 1.0 - battery_used_s / BATTERY_ENDURANCE_S)
    voltage = 13.6 + 3.2 * remaining  # a 4S pack
    lat, lon = c.tangent.to_global(c.position_m[0], c.position_m[1])
    return TelemetrySample(
        voltage_v=voltage,
        remaining=remaining,
        landed_state=int(c.landed_state),
        time_us=int(c.time_s * 1e6),
        lat_deg=lat,
        lon_deg=lon,
        alt_amsl_m=home_amsl_m + c.position_m[2],
        speed_m_s=math.hypot(c.velocity_m_s[0], c.velocity_m_s[1]),
        heading_deg=c.heading_deg,
    )


WIND_MSG_ID = 168
"""ArduPilot's WIND (ardupilotmega.xml)."""
WIND_COV_MSG_ID = 231
"""PX4's WIND_COV (common.xml)."""
WIND_NOISE_M_S = 0.3
"""The simulated estimator's error, one standard deviation per horizontal component."""


def wind_message_id(firmware: Flavour) -> int:
    """The wind estimate the firmware sends: ArduPilot's WIND, PX4's WIND_COV."""
    return WIND_MSG_ID if firmware is Flavour.ARDUPILOT else WIND_COV_MSG_ID


def wind_fields(
    copter: Copter, firmware: Flavour, home_alt_m: float, noise_m_s: tuple[float, float]
) -> tuple[str, dict[str, Any]]:
    """The wind estimate, as the firmware words it: the copter's air (still air without one)
    with ``noise_m_s`` (east, north) added, in the air only (on the ground no estimator runs:
    ArduPilot sends 0 m/s from -180, PX4 NaN, and a ground station takes both as none).

    WIND: ``direction`` where the air comes from, ArduPilot's atan2 of the reversed vector
    (-180..180, 0 = from the north), ``speed`` its length. WIND_COV: ``wind_x`` north and
    ``wind_y`` east, the velocity of the air (where it blows towards), NED.
    """
    air = copter.air
    estimating = copter.airborne and copter.armed
    east, north = air.wind_m_s if air is not None else (0.0, 0.0)
    east, north = east + noise_m_s[0], north + noise_m_s[1]
    if firmware is Flavour.ARDUPILOT:
        if not estimating:
            return "WIND", {"direction": -180.0, "speed": 0.0, "speed_z": 0.0}
        direction = math.degrees(math.atan2(-east, -north))
        return "WIND", {"direction": direction, "speed": math.hypot(east, north), "speed_z": 0.0}
    # NaN is "unknown" in WIND_COV; MAVSDK's JSON refuses json.dumps' NaN and reads a null
    # float as NaN, so unknown is sent as None.
    if not estimating:
        unknown = dict.fromkeys(
            ("wind_x", "wind_y", "wind_z", "var_horiz", "var_vert", "wind_alt"), None
        )
        accuracy = {"horiz_accuracy": None, "vert_accuracy": None}
        return "WIND_COV", {"time_usec": round(copter.time_s * 1e6), **unknown, **accuracy}
    return "WIND_COV", {
        "time_usec": round(copter.time_s * 1e6),
        "wind_x": north,
        "wind_y": east,
        "wind_z": 0.0,
        "var_horiz": WIND_NOISE_M_S,
        "var_vert": None,
        "wind_alt": home_alt_m + copter.position_m[2],
        "horiz_accuracy": WIND_NOISE_M_S,
        "vert_accuracy": None,
    }
