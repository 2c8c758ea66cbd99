"""The firmware flavours the simulated copter copies and the autopilot parameters its flight uses.

The defaults are each firmware's documented parameters, except where SITL flew otherwise
(``FlightParams.for_flavour`` says where and why).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from enum import StrEnum


class Flavour(StrEnum):
    """Whose flight behaviour to copy (the values equal ``ftpgcs.mission.Firmware``'s)."""

    ARDUPILOT = "ardupilot"
    PX4 = "px4"


@dataclass(frozen=True)
class FlightParams:
    """The autopilot parameters the flight depends on (SI units; see ``for_flavour``)."""

    speed_xy_m_s: float
    speed_up_m_s: float
    speed_down_m_s: float
    accel_xy_m_s2: float
    accel_up_m_s2: float
    accel_down_m_s2: float
    acceptance_radius_m: float
    acceptance_alt_m: float
    reach_on_radius: bool
    """True (PX4): reached on entering the acceptance radius; False (ArduCopter): on stopping."""
    takeoff_speed_m_s: float | None
    """None: climb at the climb speed (ArduCopter); PX4 uses MPC_TKO_SPEED."""
    takeoff_flies_to_position: bool
    land_speed_m_s: float
    land_alt_high_m: float
    """Above this, descend at the descent speed (LAND_ALT_LOW, MPC_LAND_ALT1)."""
    land_alt_low_m: float
    """Below this, descend at ``land_speed_m_s``; linear in between (MPC_LAND_ALT2)."""
    land_uses_mission_descent_speed: bool
    """ArduCopter lands at its current descent speed (DO_CHANGE_SPEED type 3 included);
    PX4's MPC_Z_V_AUTO_DN is a parameter that a mission does not change."""
    land_detect_s: float
    disarm_after_land_s: float
    whole_second_holds: bool
    any_speed_type_is_cruise: bool
    max_speed_xy_m_s: float | None
    home_is_item_zero: bool
    """ArduPilot: item 0 is the home position, never flown; a mission starts at item 1."""
    zero_position_is_here: bool
    """ArduCopter reads lat = lon = 0 as "here" and alt = 0 as "keep the altitude"."""
    mission_start_resets_speeds: bool
    """ArduCopter re-initialises its waypoint speeds to the parameters on entering AUTO."""
    rtl_alt_m: float
    rtl_loiter_s: float
    preflight_disarm_s: float | None = None
    """Armed on the ground this long without taking off: disarm (both autopilots do it after
    10 s). Off by default: at a high speed-up a ground station's wall-clock retries would
    lose to it."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or value is None:
                continue
            if not math.isfinite(value) or value < 0:
                raise ValueError(
                    f"FlightParams.{f.name}: must be a finite number >= 0, got {value}"
                )
        for name in (
            "speed_xy_m_s",
            "speed_up_m_s",
            "speed_down_m_s",
            "accel_xy_m_s2",
            "accel_up_m_s2",
            "accel_down_m_s2",
            "land_speed_m_s",
        ):
            if getattr(self, name) <= 0:
                raise ValueError(f"FlightParams.{name}: must be > 0, got {getattr(self, name)}")
        if self.land_alt_low_m > self.land_alt_high_m:
            raise ValueError(
                "FlightParams.land_alt_low_m: must not exceed land_alt_high_m "
                f"({self.land_alt_low_m} > {self.land_alt_high_m})"
            )

    @classmethod
    def for_flavour(cls, flavour: Flavour | str) -> FlightParams:
        """The firmware's default parameters.

        ArduCopter: WPNAV_SPEED 1000 cm/s, WPNAV_SPEED_UP 250, WPNAV_SPEED_DN 150, WPNAV_ACCEL
        250 cm/s^2, WPNAV_ACCEL_Z 100 cm/s^2, WPNAV_RADIUS 200 cm, LAND_SPEED 50 cm/s below
        LAND_ALT_LOW 1000 cm, RTL_ALT 1500 cm, RTL_LOIT_TIME 5 s; landing detected after 1 s
        (LAND_DETECTOR_TRIGGER_SEC), disarmed once the motors spool down (0.5 s).
        PX4: MPC_XY_CRUISE 5 m/s, MPC_Z_V_AUTO_UP 3, MPC_Z_V_AUTO_DN 1.5, MPC_TKO_SPEED 1.5,
        MPC_ACC_HOR 3 m/s^2, MPC_ACC_UP_MAX 4, MPC_ACC_DOWN_MAX 3, NAV_ACC_RAD 2 m,
        NAV_MC_ALT_RAD 0.8 m, MPC_LAND_SPEED 0.7 below MPC_LAND_ALT2 5 m, MPC_LAND_ALT1 10 m,
        MPC_XY_VEL_MAX 12, RTL_RETURN_ALT 60 m.

        Where SITL flies otherwise than those parameters say, the values are what it flew (32
        flights of ArduCopter and PX4 SITL, tests/data/sitl_flights): ArduCopter's NAV_LAND
        descends at WPNAV_SPEED_DN whatever the mission's descent speed; PX4 SIH brakes and
        accelerates at about 1.3 m/s^2, not MPC_ACC_HOR's 3. With these the sim flies those
        missions within about 5 % of SITL (it stops at every waypoint where the real ones
        round the corner, and has no spool-up or settling times).
        """
        if Flavour(flavour) is Flavour.ARDUPILOT:
            return cls(
                speed_xy_m_s=10.0,
                speed_up_m_s=2.5,
                speed_down_m_s=1.5,
                accel_xy_m_s2=2.5,
                accel_up_m_s2=1.0,
                accel_down_m_s2=1.0,
                acceptance_radius_m=2.0,
                acceptance_alt_m=0.0,
                reach_on_radius=False,
                takeoff_speed_m_s=None,
                takeoff_flies_to_position=False,
                land_speed_m_s=0.5,
                land_alt_high_m=10.0,
                land_alt_low_m=10.0,
                land_uses_mission_descent_speed=False,
                land_detect_s=1.0,
                disarm_after_land_s=0.5,
                whole_second_holds=True,
                any_speed_type_is_cruise=False,
                max_speed_xy_m_s=None,
                home_is_item_zero=True,
                zero_position_is_here=True,
                mission_start_resets_speeds=True,
                rtl_alt_m=15.0,
                rtl_loiter_s=5.0,
            )
        return cls(
            speed_xy_m_s=5.0,
            speed_up_m_s=3.0,
            speed_down_m_s=1.5,
            accel_xy_m_s2=1.3,
            accel_up_m_s2=4.0,
            accel_down_m_s2=3.0,
            acceptance_radius_m=2.0,
            acceptance_alt_m=0.8,
            reach_on_radius=True,
            takeoff_speed_m_s=1.5,
            takeoff_flies_to_position=True,
            land_speed_m_s=0.7,
            land_alt_high_m=10.0,
            land_alt_low_m=5.0,
            land_uses_mission_descent_speed=False,
            land_detect_s=1.5,
            disarm_after_land_s=2.0,
            whole_second_holds=False,
            any_speed_type_is_cruise=True,
            max_speed_xy_m_s=12.0,
            home_is_item_zero=False,
            zero_position_is_here=False,
            mission_start_resets_speeds=False,
            rtl_alt_m=60.0,
            rtl_loiter_s=0.0,
        )
