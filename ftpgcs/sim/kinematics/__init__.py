"""How a simulated copter flies its mission items: a pure, time-stepped integrator (no I/O).

This is the independent check of the planner's time predictions, so it shares no code with
``ftpgcs.planning`` or ``ftpgcs.mission``: its own item type, its own WGS84 tangent plane, its
own speed profiles, written from the autopilots' documented behaviour. Its modules import
nothing of ftpgcs outside this package but the wind triangle (``air`` flies the planner's
``ftpgcs.planning.wind``: one model of a copter in wind, not two that could disagree).

- ``params``: the firmware flavours and the parameters the flight uses;
- ``air``: the wind it flies in (the ground speed along a leg, the drift past its limit);
- ``items``, ``tangent``: the stored mission items, and the plane their positions are read in;
- ``profile``, ``motion``: the speed profile along a straight segment, and the body that flies
  segments one after another (limits, braking, the landing steps);
- ``tasks``: what each command and mission item makes the copter fly;
- ``copter``: the state machine that follows the mission item by item, with its timers, and
  reports ``states``' events.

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
- In a wind (``Copter.set_air``): each horizontal leg cruises at the smaller of its speed and
  the ground speed the wind triangle allows along it; accelerations, climbs and descents are
  as in still air, hovers are held. Past the copter's limit it drifts downwind at the excess
  wherever it hovers, climbs or cannot fly its leg, and reports DRIFTING once.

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

from .air import Air
from .copter import Copter, fly_mission
from .items import Cmd, Item
from .motion import Motion
from .params import Flavour, FlightParams
from .profile import profile_step
from .states import Behaviour, Event, EventKind, LandedState
from .tangent import Tangent, Vec

__all__ = [
    "Air",
    "Behaviour",
    "Cmd",
    "Copter",
    "Event",
    "EventKind",
    "Flavour",
    "FlightParams",
    "Item",
    "LandedState",
    "Motion",
    "Tangent",
    "Vec",
    "fly_mission",
    "profile_step",
]
