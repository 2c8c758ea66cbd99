"""How a simulated copter flies its mission items: a pure, time-stepped integrator (no I/O).

This is the independent check of the planner's time predictions, so it shares no code with
``ftpgcs.planning`` or ``ftpgcs.mission``: its own item type, its own WGS84 tangent plane, its
own speed profiles, written from the autopilots' documented behaviour.

Flight model, the same for both firmware flavours, with their defaults in ``FlightParams``:

- Every leg is a straight line flown with a time-optimal trapezoidal speed profile that
  starts and ends at rest: accelerate at ``a``, cruise at ``v``, brake at ``a`` (a triangle
  when the leg is too short). A real copter stops where its path turns, and every stop of
  ours is such a corner or the end of a vertical leg. Along a line with horizontal and
  vertical parts, the speed and acceleration are the largest whose horizontal and vertical
  components fit the limits. Jerk is not modelled: a 100 m leg at 10 m/s with 2.5 m/s^2
  takes 10 + 4 = 14 s.
- NAV_TAKEOFF climbs straight up (at the climb speed on ArduCopter, at MPC_TKO_SPEED on PX4);
  PX4 then flies to the item's lat/lon if it is further than the acceptance radius.
- NAV_WAYPOINT and NAV_LOITER_TIME fly to the point, then hold p1 seconds (ArduCopter keeps p1
  as whole seconds, uint16, so 7.9 becomes 7). An item is reached when the vehicle stops
  (ArduCopter: its S-curve finishes inside WPNAV_RADIUS, which with a full stop is at the
  point) or, on PX4, when it enters NAV_ACC_RAD (and NAV_MC_ALT_RAD vertically); the hold
  starts there, and the item completes (MISSION_ITEM_REACHED) when the hold ends, like both
  autopilots. The next leg starts once the vehicle has stopped.
- NAV_LAND flies to the point at the current altitude, then descends: ArduCopter at its
  descent speed above LAND_ALT_LOW (10 m) and LAND_SPEED (0.5 m/s) below (its land
  controller is capped by the position controller's current descent speed: WPNAV_SPEED_DN,
  or what a DO_CHANGE_SPEED type 3 set); PX4 at
  MPC_Z_V_AUTO_DN above MPC_LAND_ALT1 (10 m), MPC_LAND_SPEED (0.7 m/s) below MPC_LAND_ALT2
  (5 m), and linearly in between (in one-metre steps). Touch-down is at ground level (home's
  altitude: the field is flat), the landing is detected ``land_detect_s`` later (the item is
  reached then), and the motors disarm ``disarm_after_land_s`` after that.
- DO_CHANGE_SPEED: ArduCopter takes type 0/1 as horizontal, 2 as climb, 3 as descent speed;
  PX4 (multicopter) takes any type as its cruise speed, capped at MPC_XY_VEL_MAX. -1: no
  change. It completes at once.
- NAV_RETURN_TO_LAUNCH: climb to the return altitude if lower, fly home, hover
  ``rtl_loiter_s``, land.

Altitudes: frames 3, 6 (and terrain frames 10, 11, on a flat field) are relative to home;
frames 0 and 5 are absolute and have home's AMSL altitude taken off. Positions are east,
north, up metres from the origin of a ``Tangent`` plane (the vehicle's boot position).

>>> copter = Copter(FlightParams.for_flavour(Flavour.ARDUPILOT))
>>> copter.arm()
True
>>> copter.takeoff(10.0)
True
>>> events = copter.advance(30.0)
>>> round(copter.position_m[2], 3), copter.landed_state is LandedState.IN_AIR
(10.0, True)
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from enum import IntEnum, StrEnum

Vec = tuple[float, float, float]


class Flavour(StrEnum):
    """Whose flight behaviour to copy (the values equal ``ftpgcs.mission.Firmware``'s)."""

    ARDUPILOT = "ardupilot"
    PX4 = "px4"


class Cmd(IntEnum):
    """The MAV_CMD values the simulated copter flies."""

    NAV_WAYPOINT = 16
    NAV_LOITER_TIME = 19
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    DO_CHANGE_SPEED = 178


_NAV = frozenset(
    {Cmd.NAV_WAYPOINT, Cmd.NAV_LOITER_TIME, Cmd.NAV_RETURN_TO_LAUNCH, Cmd.NAV_LAND, Cmd.NAV_TAKEOFF}
)
_ABSOLUTE_FRAMES = frozenset({0, 5})  # MAV_FRAME_GLOBAL, GLOBAL_INT: altitude AMSL


class LandedState(IntEnum):
    """MAV_LANDED_STATE, as EXTENDED_SYS_STATE reports it."""

    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class Behaviour(StrEnum):
    """What the copter is doing; the vehicle maps flight modes onto these."""

    IDLE = "idle"  # on the ground, or hovering where it stopped
    TAKEOFF = "takeoff"  # a take-off command (not the mission's), then hover
    MISSION = "mission"
    LAND = "land"
    RTL = "rtl"


class EventKind(StrEnum):
    SKIPPED = "skipped"
    """ArduPilot's home item (seq 0) passed over when a mission starts: no MISSION_ITEM_REACHED."""
    ARRIVED = "arrived"
    """At a waypoint with a hold time: ArduCopter sends MISSION_ITEM_REACHED here too."""
    REACHED = "reached"
    """The current mission item is complete (MISSION_ITEM_REACHED, then the next is current)."""
    MISSION_COMPLETE = "mission_complete"
    TAKEOFF_COMPLETE = "takeoff_complete"
    """A take-off command (not a mission item) reached its altitude."""
    TOUCHDOWN = "touchdown"
    LANDED = "landed"
    DISARMED = "disarmed"


@dataclass(frozen=True)
class Event:
    kind: EventKind
    time_s: float
    seq: int | None = None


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


# --- geodesy: a local tangent plane of its own ------------------------------------------------

_WGS84_A = 6378137.0
_WGS84_F = 1.0 / 298.257223563
_WGS84_E2 = _WGS84_F * (2.0 - _WGS84_F)


@dataclass(frozen=True)
class Tangent:
    """East/north metres on the plane tangent to WGS84 at an origin, at the origin's height.

    Points go to Earth-centred coordinates and are rotated into the origin's east/north/up;
    the small drop of the surface below the plane (0.08 m at 1 km) is left out, since heights
    come from the items' altitudes. Horizontal distances over a few km agree with the
    ellipsoid's to well under a millimetre.

    >>> plane = Tangent(-35.363262, 149.165237, 584.0)
    >>> east, north = plane.to_local(-35.363262 + 0.01, 149.165237 + 0.01)
    >>> round(east, 2), round(north, 2)
    (909.02, 1109.53)
    >>> lat, lon = plane.to_global(east, north)
    >>> round(lat, 9), round(lon, 9)
    (-35.353262, 149.175237)
    """

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float

    def _ecef(self, lat_deg: float, lon_deg: float) -> Vec:
        lat, lon = math.radians(lat_deg), math.radians(lon_deg)
        n = _WGS84_A / math.sqrt(1.0 - _WGS84_E2 * math.sin(lat) ** 2)
        h = self.alt_amsl_m
        return (
            (n + h) * math.cos(lat) * math.cos(lon),
            (n + h) * math.cos(lat) * math.sin(lon),
            (n * (1.0 - _WGS84_E2) + h) * math.sin(lat),
        )

    def to_local(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        x0, y0, z0 = self._ecef(self.lat_deg, self.lon_deg)
        x, y, z = self._ecef(lat_deg, lon_deg)
        dx, dy, dz = x - x0, y - y0, z - z0
        lat0, lon0 = math.radians(self.lat_deg), math.radians(self.lon_deg)
        east = -math.sin(lon0) * dx + math.cos(lon0) * dy
        north = (
            -math.sin(lat0) * math.cos(lon0) * dx
            - math.sin(lat0) * math.sin(lon0) * dy
            + math.cos(lat0) * dz
        )
        return east, north

    def to_global(self, east_m: float, north_m: float) -> tuple[float, float]:
        """The inverse of ``to_local``, by Newton's method from a flat-earth guess."""
        lat, lon = self.lat_deg, self.lon_deg
        for _ in range(8):
            e, n = self.to_local(lat, lon)
            phi = math.radians(lat)
            w = math.sqrt(1.0 - _WGS84_E2 * math.sin(phi) ** 2)
            m_radius = _WGS84_A * (1.0 - _WGS84_E2) / w**3 + self.alt_amsl_m
            n_radius = _WGS84_A / w + self.alt_amsl_m
            d_lat = (north_m - n) / m_radius
            d_lon = (east_m - e) / (n_radius * math.cos(phi))
            lat += math.degrees(d_lat)
            lon += math.degrees(d_lon)
            if abs(d_lat) < 1e-15 and abs(d_lon) < 1e-15:
                break
        return lat, (lon + 180.0) % 360.0 - 180.0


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


# --- one straight segment, exactly --------------------------------------------------------------

_EPS_D = 1e-9
_EPS_V = 1e-9
_EPS_T = 1e-12


def _time_to_cover(x: float, v: float, acc: float) -> float:
    """The first t >= 0 with v t + acc t^2 / 2 = x, or inf if the motion stops first."""
    if x <= 0.0:
        return 0.0
    disc = v * v + 2.0 * acc * x
    if disc < 0.0:
        return math.inf
    denominator = v + math.sqrt(disc)
    return 2.0 * x / denominator if denominator > 0.0 else math.inf


def profile_step(
    remaining_m: float,
    speed_m_s: float,
    max_speed_m_s: float,
    accel_m_s2: float,
    end_speed_m_s: float,
    dt_s: float,
    mark_m: float = 0.0,
) -> tuple[float, float, float]:
    """Advance along a straight segment on its time-optimal trapezoidal profile.

    Starting ``remaining_m`` from the end at ``speed_m_s``, with at most ``max_speed_m_s`` and
    ``accel_m_s2``, arriving at ``end_speed_m_s``: move for ``dt_s`` seconds, or less if the
    end (or the point ``mark_m`` before it) comes first. Returns (metres moved, new speed,
    seconds used). Exact: the profile re-planned from any point on it is the same profile.

    >>> profile_step(100.0, 0.0, 10.0, 2.5, 0.0, 60.0)
    (100.0, 0.0, 14.0)
    """
    moved = used = 0.0
    v = speed_m_s
    a = accel_m_s2
    vmax = max(max_speed_m_s, 1e-6)
    for _ in range(16):  # a handful of phases at most
        left = dt_s - used
        rem = remaining_m - moved
        if left <= _EPS_T or rem <= _EPS_D:
            break
        stop_at = rem - mark_m if rem > mark_m + _EPS_D else rem
        if v > end_speed_m_s and (v * v - end_speed_m_s**2) / (2.0 * a) >= rem - _EPS_D:
            acc = -(v * v - end_speed_m_s**2) / (2.0 * rem)  # brake exactly onto the end
            t_phase = (v - end_speed_m_s) / -acc
        elif v > vmax + _EPS_V:
            acc, t_phase = -a, (v - vmax) / a
        elif v < vmax - _EPS_V:
            acc = a
            peak = math.sqrt(a * rem + 0.5 * (v * v + end_speed_m_s**2))
            t_phase = (min(peak, vmax) - v) / a
        else:
            v, acc = vmax, 0.0
            t_phase = (rem - (vmax * vmax - end_speed_m_s**2) / (2.0 * a)) / vmax
        t_phase = max(t_phase, 0.0)
        t_cover = _time_to_cover(stop_at, v, acc)
        tau = min(left, t_phase, t_cover)
        if tau == t_cover:
            moved += stop_at
            v = max(v + acc * tau, 0.0)
            used += tau
            break
        moved += v * tau + 0.5 * acc * tau * tau
        v = max(v + acc * tau, 0.0)
        used += tau
    if remaining_m - moved <= _EPS_D:
        moved = remaining_m
    return moved, v, used


# --- the copter --------------------------------------------------------------------------------


class _Kind(StrEnum):
    MOVE = "move"  # fly a straight line to the target, stopping there
    CLIMB = "climb"  # a take-off climb (own speed limit)
    ZONE = "zone"  # a landing step: own speed limit, arriving at end_speed
    LAND = "land"  # expands into ZONE steps down to the ground when it starts
    WAIT = "wait"  # hover for seconds
    BRAKE = "brake"  # stop along the current velocity


@dataclass
class _Segment:
    kind: _Kind
    target: Vec = (0.0, 0.0, 0.0)
    max_speed_m_s: float | None = None
    end_speed_m_s: float = 0.0
    seconds: float = 0.0
    marks_arrival: bool = False
    # Set when the segment starts:
    start: Vec = (0.0, 0.0, 0.0)
    unit: Vec = (0.0, 0.0, 0.0)
    length_m: float = 0.0
    done_m: float = 0.0
    speed_m_s: float = 0.0


@dataclass
class _Task:
    """What the copter works through: segments in order, then a hold, then it is complete."""

    behaviour: Behaviour
    segments: deque[_Segment] = field(default_factory=deque)
    seq: int | None = None
    hold_s: float = 0.0
    arrived_s: float | None = None
    arrival_event: bool = False
    lands: bool = False
    instant: bool = False


def _sub(a: Vec, b: Vec) -> Vec:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _norm(a: Vec) -> float:
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


class Copter:
    """One copter's flight: call the commands, then ``advance(dt)`` to fly and get events.

    Time is injected: ``advance`` moves the copter's clock (``time_s``) on by ``dt`` and returns
    what happened, each event with its exact time. Commands act at the current time.
    """

    def __init__(
        self,
        params: FlightParams,
        tangent: Tangent | None = None,
        position_m: Vec = (0.0, 0.0, 0.0),
    ) -> None:
        self.params = params
        self.tangent = tangent or Tangent(0.0, 0.0, 0.0)
        self.time_s = 0.0
        self.position_m: Vec = (position_m[0], position_m[1], 0.0)
        self.velocity_m_s: Vec = (0.0, 0.0, 0.0)
        self.heading_deg = 0.0
        self.home_m: Vec = self.position_m
        self.armed = False
        self.landed_state = LandedState.ON_GROUND
        self.behaviour = Behaviour.IDLE
        self.mission: tuple[Item, ...] = ()
        self.current_seq = 0
        self.mission_finished = False
        self.flown_s = 0.0
        """Time in the air: from lift-off to touch-down, summed over flights."""
        self.speed_xy_m_s = params.speed_xy_m_s
        self.speed_up_m_s = params.speed_up_m_s
        self.speed_down_m_s = params.speed_down_m_s
        self._task: _Task | None = None
        self._active: _Segment | None = None
        self._wait_until: float | None = None
        self._touchdown_s: float | None = None
        self._disarm_at: float | None = None
        self._idle_since: float | None = None

    # -- state ------------------------------------------------------------------------------

    @property
    def on_ground(self) -> bool:
        """Landed (and the landing detected), or never took off."""
        return self.landed_state is LandedState.ON_GROUND

    @property
    def airborne(self) -> bool:
        return not self.on_ground and self._touchdown_s is None

    @property
    def altitude_m(self) -> float:
        """Height above home."""
        return self.position_m[2] - self.home_m[2]

    def _reset_speeds(self) -> None:
        p = self.params
        self.speed_xy_m_s = p.speed_xy_m_s
        self.speed_up_m_s = p.speed_up_m_s
        self.speed_down_m_s = p.speed_down_m_s

    # -- commands ---------------------------------------------------------------------------

    def set_mission(self, items: Sequence[Item]) -> None:
        """A new mission replaces the old one; item 0 becomes current (as after an upload)."""
        self.mission = tuple(items)
        self.current_seq = 0
        self.mission_finished = False
        if self.behaviour is Behaviour.MISSION:
            if self.mission:
                self._start_item()
            else:
                self.hold()

    def set_current(self, seq: int) -> bool:
        """The ground station chose the current item (MISSION_SET_CURRENT)."""
        if not 0 <= seq < len(self.mission):
            return False
        self.current_seq = seq
        self.mission_finished = False
        if self.behaviour is Behaviour.MISSION:
            self._start_item()
        return True

    def arm(self) -> bool:
        if self.armed:
            return True
        if not self.on_ground:
            return False
        self.armed = True
        self.home_m = self.position_m  # both autopilots set home where they arm
        self._idle_since = self.time_s
        return True

    def disarm(self, force: bool = False) -> bool:
        """Disarm on the ground; ``force`` in the air too (the copter drops where it is)."""
        if not self.armed:
            return True
        if not self.on_ground and not force:
            return False
        self._disarm(crash=not self.on_ground)
        return True

    def _disarm(self, crash: bool = False) -> None:
        self.armed = False
        self._disarm_at = self._idle_since = None
        if crash:
            x, y, _ = self.position_m
            self.position_m = (x, y, self.home_m[2])
        self.velocity_m_s = (0.0, 0.0, 0.0)
        self.landed_state = LandedState.ON_GROUND
        self._touchdown_s = None
        self._task = None
        self._active = None
        self._wait_until = None
        if self.behaviour is not Behaviour.MISSION:
            self.behaviour = Behaviour.IDLE

    def takeoff(self, alt_m: float) -> bool:
        """Climb straight up to ``alt_m`` above home, then hover (a take-off command)."""
        if not self.armed or not self.on_ground or not alt_m > 0:
            return False
        self.behaviour = Behaviour.TAKEOFF
        x, y, _ = self.position_m
        task = _Task(Behaviour.TAKEOFF)
        task.segments.append(_Segment(_Kind.CLIMB, (x, y, self.home_m[2] + alt_m)))
        self._begin(task)
        return True

    def start_mission(self) -> bool:
        """Fly the mission from the current item (AUTO, or MISSION_START)."""
        if not self.mission:
            return False
        if self.behaviour is not Behaviour.MISSION and self.params.mission_start_resets_speeds:
            self._reset_speeds()
        self.behaviour = Behaviour.MISSION
        if self.mission_finished:
            self._task = None
            return True
        self._start_item()
        return True

    def hold(self) -> None:
        """Stop and hover where it is (GUIDED, LOITER, BRAKE, PX4 Hold); on the ground: idle."""
        self.behaviour = Behaviour.IDLE
        if not self.airborne:
            if self.on_ground:
                self._task = None
                self._active = None
            return
        task = _Task(Behaviour.IDLE)
        task.segments.append(_Segment(_Kind.BRAKE))
        self._begin(task)
        self.landed_state = LandedState.IN_AIR

    def land(self) -> None:
        """Stop, then land where it is (LAND mode, MAV_CMD_NAV_LAND as a command)."""
        self.behaviour = Behaviour.LAND
        if not self.airborne:
            if self.on_ground:
                self._task = None
            return
        task = _Task(Behaviour.LAND, lands=True)
        task.segments.extend([_Segment(_Kind.BRAKE), _Segment(_Kind.LAND)])
        self._begin(task)

    def rtl(self) -> None:
        """Return to launch: climb to the return altitude if lower, fly home, hover, land."""
        self.behaviour = Behaviour.RTL
        if not self.airborne:
            if self.on_ground:
                self._task = None
            return
        self._begin(self._rtl_task(Behaviour.RTL, None))

    def change_speed(self, speed_type: int, speed_m_s: float) -> None:
        """DO_CHANGE_SPEED: type 0 air, 1 ground, 2 climb, 3 descent; speed <= 0: no change."""
        if not math.isfinite(speed_m_s) or speed_m_s <= 0:
            return
        p = self.params
        if p.any_speed_type_is_cruise or speed_type in (0, 1):
            limit = p.max_speed_xy_m_s
            self.speed_xy_m_s = min(speed_m_s, limit) if limit is not None else speed_m_s
        elif speed_type == 2:
            self.speed_up_m_s = speed_m_s
        elif speed_type == 3:
            self.speed_down_m_s = speed_m_s

    # -- mission items ----------------------------------------------------------------------

    def _target(self, item: Item) -> Vec:
        p = self.params
        here = self.position_m
        if p.zero_position_is_here and item.x == 0 and item.y == 0:
            east, north = here[0], here[1]
        else:
            east, north = self.tangent.to_local(item.x / 1e7, item.y / 1e7)
        if item.frame in _ABSOLUTE_FRAMES:
            up = float(item.z) - self.tangent.alt_amsl_m
        else:
            up = float(item.z) + self.home_m[2]
        if p.zero_position_is_here and item.z == 0 and item.command != Cmd.NAV_LAND:
            up = here[2]
        return (east, north, up)

    def _hold_seconds(self, p1: float) -> float:
        if not math.isfinite(p1) or p1 <= 0:
            return 0.0
        # ArduCopter keeps the time as uint16 whole seconds (a C cast: truncation).
        return float(min(int(p1), 65535)) if self.params.whole_second_holds else p1

    def _start_item(self, keep_motion: bool = False) -> None:
        """Begin the current item; it may be complete at once (``instant``)."""
        if self.current_seq >= len(self.mission):
            self._task = None
            return
        item = self.mission[self.current_seq]
        seq = self.current_seq
        p = self.params
        task = _Task(Behaviour.MISSION, seq=seq)
        command = item.command
        here = self.position_m
        if p.home_is_item_zero and seq == 0:
            task.instant = True  # home: reported as SKIPPED
        elif command == Cmd.DO_CHANGE_SPEED:
            self.change_speed(int(item.param1), float(item.param2))
            task.instant = True
        elif command not in _NAV:
            task.instant = True  # nothing to fly: move on
        elif not self.armed or (
            self.on_ground and command in (Cmd.NAV_LAND, Cmd.NAV_RETURN_TO_LAUNCH)
        ):
            task.instant = True
        elif command == Cmd.NAV_RETURN_TO_LAUNCH:
            task = self._rtl_task(Behaviour.MISSION, seq)
        else:
            target = self._target(item)
            if command == Cmd.NAV_TAKEOFF:
                climb_to = max(target[2], here[2])
                task.segments.append(_Segment(_Kind.CLIMB, (here[0], here[1], climb_to)))
                far = math.hypot(target[0] - here[0], target[1] - here[1])
                if p.takeoff_flies_to_position and far > p.acceptance_radius_m:
                    task.segments.append(_Segment(_Kind.MOVE, (target[0], target[1], climb_to)))
                task.segments[-1].marks_arrival = True
            elif command == Cmd.NAV_LAND:
                task.lands = True
                if math.hypot(target[0] - here[0], target[1] - here[1]) > 0.01:
                    task.segments.append(_Segment(_Kind.MOVE, (target[0], target[1], here[2])))
                task.segments.append(_Segment(_Kind.LAND))
            else:
                if self.on_ground:  # PX4 takes off by itself for a mission without NAV_TAKEOFF
                    task.segments.append(_Segment(_Kind.CLIMB, (here[0], here[1], target[2])))
                task.segments.append(_Segment(_Kind.MOVE, target, marks_arrival=True))
                task.hold_s = self._hold_seconds(float(item.param1))
                task.arrival_event = (
                    command == Cmd.NAV_WAYPOINT and task.hold_s > 0 and not p.reach_on_radius
                )
        self._begin(task, keep_motion)

    def _rtl_task(self, behaviour: Behaviour, seq: int | None) -> _Task:
        p = self.params
        here = self.position_m
        home = self.home_m
        task = _Task(behaviour, seq=seq, lands=True)
        task.segments.append(_Segment(_Kind.BRAKE))
        alt = max(here[2], home[2] + p.rtl_alt_m)
        task.segments.append(_Segment(_Kind.MOVE, (here[0], here[1], alt)))
        task.segments.append(_Segment(_Kind.MOVE, (home[0], home[1], alt)))
        if p.rtl_loiter_s > 0:
            task.segments.append(_Segment(_Kind.WAIT, seconds=p.rtl_loiter_s))
        task.segments.append(_Segment(_Kind.LAND))
        return task

    def _begin(self, task: _Task, keep_motion: bool = False) -> None:
        self._task = task
        if not keep_motion or (self._active is not None and self._active.kind is _Kind.WAIT):
            self._active = None
            self._wait_until = None
        elif self._active is not None:
            self._active.marks_arrival = False  # its item is complete; it only brakes now
        if self.on_ground and self.armed and task.segments and not task.instant:
            self.landed_state = LandedState.TAKEOFF  # lift-off
            self._idle_since = None

    # -- segments ---------------------------------------------------------------------------

    def _limits(self, seg: _Segment) -> tuple[float, float]:
        """Speed and acceleration along the segment's line, from the component limits."""
        p = self.params
        ux, uy, uz = seg.unit
        uh = math.hypot(ux, uy)
        up_speed = self.speed_up_m_s
        if seg.kind is _Kind.CLIMB and p.takeoff_speed_m_s is not None:
            up_speed = p.takeoff_speed_m_s
        speeds: list[float] = []
        accels: list[float] = []
        if uh > 1e-12:
            speeds.append(self.speed_xy_m_s / uh)
            accels.append(p.accel_xy_m_s2 / uh)
        if uz > 1e-12:
            speeds.append(up_speed / uz)
            accels.append(p.accel_up_m_s2 / uz)
        elif uz < -1e-12:
            speeds.append(self.speed_down_m_s / -uz)
            accels.append(p.accel_down_m_s2 / -uz)
        speed = seg.max_speed_m_s if seg.max_speed_m_s is not None else min(speeds, default=1.0)
        return speed, min(accels, default=p.accel_xy_m_s2)

    def _activate(self, seg: _Segment) -> list[_Segment]:
        """Set the segment up from here; returns segments to run before it (a brake), if any."""
        here = self.position_m
        vel = self.velocity_m_s
        speed = _norm(vel)
        seg.start = here
        seg.done_m = 0.0
        if seg.kind is _Kind.WAIT:
            if speed > 1e-9:
                return [_Segment(_Kind.BRAKE), seg]
            self._wait_until = self.time_s + seg.seconds
            return []
        if seg.kind is _Kind.LAND:
            if speed > 1e-9:
                return [_Segment(_Kind.BRAKE), seg]
            return self._land_steps()
        if seg.kind is _Kind.BRAKE:
            if speed <= 1e-9:
                self.velocity_m_s = (0.0, 0.0, 0.0)
                seg.target, seg.length_m = here, 0.0
                return []
            unit: Vec = (vel[0] / speed, vel[1] / speed, vel[2] / speed)
            seg.unit = unit
            _, accel = self._limits(seg)
            dist = speed * speed / (2.0 * accel)
            seg.target = (
                here[0] + unit[0] * dist,
                here[1] + unit[1] * dist,
                here[2] + unit[2] * dist,
            )
            seg.length_m = dist
            seg.speed_m_s = seg.max_speed_m_s = speed
            return []
        delta = _sub(seg.target, here)
        length = _norm(delta)
        seg.length_m = length
        if length <= 1e-9:
            seg.unit = (0.0, 0.0, 0.0)
            seg.speed_m_s = 0.0
            if speed > 1e-9:
                return [_Segment(_Kind.BRAKE), seg]
            return []
        unit = (delta[0] / length, delta[1] / length, delta[2] / length)
        seg.unit = unit
        along = vel[0] * unit[0] + vel[1] * unit[1] + vel[2] * unit[2]
        perp = _norm((vel[0] - along * unit[0], vel[1] - along * unit[1], vel[2] - along * unit[2]))
        if speed > 1e-9 and (along < 0 or perp > 1e-6 * max(1.0, speed)):
            return [_Segment(_Kind.BRAKE), seg]  # not along the new line: stop first
        seg.speed_m_s = max(along, 0.0)
        return []

    def _land_steps(self) -> list[_Segment]:
        """The descent to the ground, in steps of the firmware's speed schedule."""
        p = self.params
        x, y, z = self.position_m
        ground = self.home_m[2]  # a flat field
        high = self.speed_down_m_s if p.land_uses_mission_descent_speed else p.speed_down_m_s
        low = min(p.land_speed_m_s, high)
        # (bottom of the step, its speed limit), as height above the ground, from the top.
        steps: list[tuple[float, float]] = [(p.land_alt_high_m, high)]
        span = p.land_alt_high_m - p.land_alt_low_m
        count = math.ceil(span - 1e-9) if span > 0 else 0
        for k in range(count):  # PX4's linear blend, one metre at a time
            bottom = p.land_alt_high_m - (k + 1) * span / count
            middle = bottom + 0.5 * span / count
            steps.append((bottom, low + (high - low) * (middle - p.land_alt_low_m) / span))
        steps.append((0.0, low))
        h = z - ground
        out: list[_Segment] = []
        for k, (bottom, limit) in enumerate(steps):
            if h <= bottom + 1e-9:
                continue
            end = low if k + 1 == len(steps) else min(steps[k + 1][1], limit)
            out.append(_Segment(_Kind.ZONE, (x, y, ground + bottom), limit, end))
            h = bottom
        if not out:
            out.append(_Segment(_Kind.ZONE, (x, y, ground), low, low))
        self.landed_state = LandedState.LANDING
        return out

    # -- time -------------------------------------------------------------------------------

    def advance(self, dt_s: float) -> list[Event]:
        """Fly for ``dt_s`` seconds; returns the events on the way, in order."""
        if not math.isfinite(dt_s) or dt_s < 0:
            raise ValueError(f"advance: dt_s must be a finite number >= 0, got {dt_s}")
        end = self.time_s + dt_s
        events: list[Event] = []
        for _ in range(1_000_000):
            self._logic(events)
            if self.time_s >= end - _EPS_T:
                break
            self._move_until(min(end, self._next_timer()), events)
        else:  # pragma: no cover - a bug, not a state
            raise RuntimeError("Copter.advance: no progress")
        self.time_s = max(self.time_s, end)
        return events

    def _next_timer(self) -> float:
        """The next moment a timer (hold, wait, land detection, disarm) runs out."""
        times = []
        if self._wait_until is not None:
            times.append(self._wait_until)
        task = self._task
        if task is not None and task.arrived_s is not None:
            times.append(task.arrived_s + task.hold_s)
        if self._touchdown_s is not None:
            times.append(self._touchdown_s + self.params.land_detect_s)
        if self._disarm_at is not None:
            times.append(self._disarm_at)
        if self._idle_since is not None and self.params.preflight_disarm_s is not None:
            times.append(self._idle_since + self.params.preflight_disarm_s)
        return min((x for x in times if x > self.time_s + _EPS_T), default=math.inf)

    def _move_until(self, horizon: float, events: list[Event]) -> None:
        seg = self._active
        dt = max(horizon - self.time_s, 0.0)
        if seg is None or seg.kind is _Kind.WAIT:
            self.velocity_m_s = (0.0, 0.0, 0.0)
            self._tick(dt)
            return
        task = self._task
        pending = (
            self.params.reach_on_radius
            and seg.marks_arrival
            and task is not None
            and task.arrived_s is None
        )
        mark = self._arrival_mark(seg) if pending else 0.0
        remaining = seg.length_m - seg.done_m
        if pending and task is not None and remaining <= mark + 1e-9:
            task.arrived_s = self.time_s  # already inside the acceptance radius
            return
        speed, accel = self._limits(seg)
        moved, v, used = profile_step(
            remaining, seg.speed_m_s, speed, accel, seg.end_speed_m_s, dt, mark
        )
        seg.done_m += moved
        seg.speed_m_s = v
        ux, uy, uz = seg.unit
        sx, sy, sz = seg.start
        s = seg.done_m
        self.position_m = (sx + ux * s, sy + uy * s, sz + uz * s)
        self.velocity_m_s = (ux * v, uy * v, uz * v)
        if math.hypot(ux, uy) > 1e-6 and v > 0.05:
            self.heading_deg = math.degrees(math.atan2(ux, uy)) % 360.0
        self._tick(used)
        remaining = seg.length_m - seg.done_m
        if pending and task is not None and remaining <= mark + 1e-7:
            task.arrived_s = self.time_s
        if remaining <= _EPS_D:
            self.position_m = seg.target
            end = seg.end_speed_m_s
            self.velocity_m_s = (ux * end, uy * end, uz * end)
            self._active = None
            if seg.kind is _Kind.ZONE and seg.target[2] <= self.home_m[2] + 1e-9:
                self.velocity_m_s = (0.0, 0.0, 0.0)
                self._touchdown_s = self.time_s
                events.append(Event(EventKind.TOUCHDOWN, self.time_s))
            elif seg.marks_arrival and task is not None and task.arrived_s is None:
                task.arrived_s = self.time_s

    def _tick(self, dt: float) -> None:
        if self.armed and self.airborne:
            self.flown_s += dt
        self.time_s += dt

    def _arrival_mark(self, seg: _Segment) -> float:
        """How far before its end the segment enters the acceptance radius (and altitude)."""
        ux, uy, uz = seg.unit
        uh = math.hypot(ux, uy)
        p = self.params
        marks = []
        if uh > 1e-12:
            marks.append(p.acceptance_radius_m / uh)
        if abs(uz) > 1e-12:
            marks.append(p.acceptance_alt_m / abs(uz))
        return min(marks, default=0.0)

    # -- logic at one instant ---------------------------------------------------------------

    def _logic(self, events: list[Event]) -> None:
        for _ in range(100_000):
            if not self._step_logic(events):
                return
        raise RuntimeError("Copter: the mission logic does not settle")  # pragma: no cover

    def _step_logic(self, events: list[Event]) -> bool:
        """Make one state change that is due now; False when none is."""
        t = self.time_s
        p = self.params
        due = t + _EPS_T
        if self._disarm_at is not None and self._disarm_at <= due:
            self._disarm()
            events.append(Event(EventKind.DISARMED, t))
            return True
        if (
            self._idle_since is not None
            and p.preflight_disarm_s is not None
            and self.armed
            and self.on_ground
            and self._idle_since + p.preflight_disarm_s <= due
            and (self._task is None or (not self._task.segments and self._active is None))
        ):
            self._disarm()
            events.append(Event(EventKind.DISARMED, t))
            return True
        if self._touchdown_s is not None and self._touchdown_s + p.land_detect_s <= due:
            return self._landed(events)
        task = self._task
        if task is None:
            return False
        if task.instant:
            return self._complete(events)
        seg = self._active
        if seg is not None:
            if seg.kind is _Kind.WAIT:
                if self._wait_until is None or self._wait_until <= due:
                    self._active = self._wait_until = None
                    return True
                return False
            # PX4 moves on at the acceptance radius, while it still brakes into the point.
            if (
                task.behaviour is Behaviour.MISSION
                and seg.marks_arrival
                and not task.segments
                and task.arrived_s is not None
                and task.arrived_s + task.hold_s <= due
            ):
                if self.landed_state is LandedState.TAKEOFF:
                    self.landed_state = LandedState.IN_AIR
                return self._complete(events, keep_motion=True)
            return False
        if task.segments:
            seg = task.segments.popleft()
            first = self._activate(seg)
            if first:
                task.segments.extendleft(reversed(first))
                return True
            if seg.kind is _Kind.WAIT:
                self._active = seg
                return True
            if seg.length_m <= 1e-9 and seg.kind is not _Kind.ZONE:
                if seg.marks_arrival and task.arrived_s is None:
                    task.arrived_s = t
                return True
            self._active = seg
            return True
        # Stopped at the end of the path.
        if self._touchdown_s is not None or (task.lands and task.arrived_s is None):
            return False  # the landing is not detected yet
        if task.arrived_s is None:
            task.arrived_s = t
        if task.arrival_event:
            task.arrival_event = False
            events.append(Event(EventKind.ARRIVED, task.arrived_s, task.seq))
            return True
        if task.arrived_s + task.hold_s > due:
            return False
        if self.landed_state is LandedState.TAKEOFF and self.airborne:
            self.landed_state = LandedState.IN_AIR
        if task.behaviour is Behaviour.MISSION:
            return self._complete(events)
        self._task = None
        if task.behaviour is Behaviour.TAKEOFF:
            self.behaviour = Behaviour.IDLE
            events.append(Event(EventKind.TAKEOFF_COMPLETE, t))
        return True

    def _landed(self, events: list[Event]) -> bool:
        t = self.time_s
        self._touchdown_s = None
        self.landed_state = LandedState.ON_GROUND
        self.velocity_m_s = (0.0, 0.0, 0.0)
        events.append(Event(EventKind.LANDED, t))
        task = self._task
        if task is not None and task.lands:
            task.segments.clear()
            self._active = None
            task.arrived_s = t
        if self.armed:
            self._idle_since = t
            if not self._takeoff_follows():
                self._disarm_at = t + self.params.disarm_after_land_s
        return True

    def _takeoff_follows(self) -> bool:
        """Whether the mission goes on with another flight after this landing."""
        if self.behaviour is not Behaviour.MISSION:
            return False
        for item in self.mission[self.current_seq + 1 :]:
            if item.command in _NAV:
                return bool(item.command == Cmd.NAV_TAKEOFF)
        return False

    def _complete(self, events: list[Event], keep_motion: bool = False) -> bool:
        """The current mission item is done: report it and start the next."""
        seq = self.current_seq
        skipped = self.params.home_is_item_zero and seq == 0
        events.append(Event(EventKind.SKIPPED if skipped else EventKind.REACHED, self.time_s, seq))
        self._task = None
        self.current_seq = seq + 1
        if self.current_seq >= len(self.mission):
            self.current_seq = len(self.mission)
            self.mission_finished = True
            events.append(Event(EventKind.MISSION_COMPLETE, self.time_s))
            if not keep_motion:
                self._active = None
            elif self._active is not None:
                # Let the last leg run out; then hover (mission end in the air: hold).
                self._task = _Task(Behaviour.IDLE)
            return True
        if self.behaviour is Behaviour.MISSION:
            self._start_item(keep_motion)
        return True


def fly_mission(
    params: FlightParams,
    tangent: Tangent,
    items: Sequence[Item],
    takeoff_alt_m: float | None = None,
    max_s: float = 86_400.0,
    step_s: float = 1.0,
) -> tuple[Copter, list[Event]]:
    """Arm and fly ``items`` to the end, as our ground station starts a mission.

    ``takeoff_alt_m``: a take-off command first (ArduPilot: GUIDED, arm, take off, AUTO);
    None: the mission's own NAV_TAKEOFF lifts off (PX4: arm, MISSION_START). Returns the
    copter (on the ground and disarmed, if the mission ends with a landing) and every event.
    """
    copter = Copter(params, tangent)
    copter.set_mission(items)
    copter.arm()
    if takeoff_alt_m is not None:
        copter.takeoff(takeoff_alt_m)
    copter.start_mission()
    events: list[Event] = []
    while copter.time_s < max_s:
        events += copter.advance(step_s)
        if copter.mission_finished and not copter.armed:
            break
    return copter, events
