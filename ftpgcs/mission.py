"""Per-vehicle MAVLink missions in WGS84: a plan's legs as mission items, and items back as legs.

Each leg of a vehicle's plan ends at one navigation item: take-off, a waypoint at cruise
altitude, a waypoint straight below for a dive, NAV_LOITER_TIME for a hover, a waypoint
straight above for the climb, a waypoint over the base, and NAV_LAND. Every positional item
carries explicit coordinates (ArduCopter reads lat = lon = 0 as "here", PX4 flies to a
take-off item's lat/lon as written). Items follow MISSION_ITEM_INT: lat/lon as
round(deg * 1e7), altitude in metres above home (frame 3).

Missions are checked as written: the items are turned back into legs, quantised exactly as
the autopilot stores them (1e-7 degree, float32 altitude, whole-second hovers on ArduCopter),
and every hover is refitted so that the mission itself, not the plan in memory, gathers every
sensor's data. A hover the flight legs make unnecessary is left out.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from enum import IntEnum, StrEnum

import numpy as np
from scipy.spatial import cKDTree

from ftpgcs.errors import InputError, PlanningError
from ftpgcs.geodesy import LocalFrame
from ftpgcs.planning.evaluate import Evaluation, evaluate
from ftpgcs.planning.flight_time import AutopilotParams, expected_time_s, params_for
from ftpgcs.planning.hovers import fit_hovers
from ftpgcs.planning.plan import FlightPlan, Leg, LegKind, Point, VehiclePlan
from ftpgcs.planning.problem import Fleet, Problem
from ftpgcs.scenario import Scenario


class Firmware(StrEnum):
    ARDUPILOT = "ardupilot"
    PX4 = "px4"


class MavFrame(IntEnum):
    GLOBAL = 0  # absolute altitude (AMSL): ArduPilot's home item
    MISSION = 2  # no position: DO commands
    GLOBAL_RELATIVE_ALT = 3  # altitude above home
    GLOBAL_INT = 5
    GLOBAL_RELATIVE_ALT_INT = 6


class MavCmd(IntEnum):
    NAV_WAYPOINT = 16
    NAV_LOITER_TIME = 19
    NAV_RETURN_TO_LAUNCH = 20
    NAV_LAND = 21
    NAV_TAKEOFF = 22
    DO_CHANGE_SPEED = 178


class SpeedType(IntEnum):
    AIRSPEED = 0
    GROUND_SPEED = 1
    CLIMB_SPEED = 2
    DESCENT_SPEED = 3


POSITIONAL = frozenset(
    {
        MavCmd.NAV_WAYPOINT,
        MavCmd.NAV_LOITER_TIME,
        MavCmd.NAV_LAND,
        MavCmd.NAV_TAKEOFF,
    }
)

# ArduCopter keeps a loiter time as uint16 seconds.
_ARDUPILOT_MAX_HOVER_S = 65535


@dataclass(frozen=True)
class MissionItem:
    """One MISSION_ITEM_INT: x, y are degrees * 1e7, z metres (frame says from where)."""

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x: int = 0
    y: int = 0
    z: float = 0.0
    mission_type: int = 0

    @property
    def lat_deg(self) -> float:
        return self.x / 1e7

    @property
    def lon_deg(self) -> float:
        return self.y / 1e7

    @property
    def is_home(self) -> bool:
        """ArduPilot's planned home: seq 0 in an absolute frame."""
        return self.seq == 0 and self.frame in (MavFrame.GLOBAL, MavFrame.GLOBAL_INT)


@dataclass(frozen=True)
class Mission:
    """What one vehicle is to fly, as its firmware stores it."""

    vehicle: int  # 1-based, in plan order
    firmware: Firmware
    home_lat_deg: float
    home_lon_deg: float
    home_alt_amsl_m: float
    items: tuple[MissionItem, ...]
    """The items to upload: on ArduPilot items[0] is the home item (seq 0), on PX4 there is none."""
    horizontal_speed_m_s: float | None = None
    vertical_speed_m_s: float | None = None
    """The planned speeds, where known (a file read back may not say)."""

    @property
    def home_item(self) -> MissionItem:
        """Line 0 of a .waypoints file: the planned home, for either firmware."""
        return home_item(self.home_lat_deg, self.home_lon_deg, self.home_alt_amsl_m)

    @property
    def flight_items(self) -> tuple[MissionItem, ...]:
        """The items without ArduPilot's home."""
        return tuple(item for item in self.items if not item.is_home)


def mission_from_items(
    vehicle: int,
    firmware: Firmware,
    home: MissionItem,
    flight_items: Sequence[MissionItem],
    home_alt_amsl_m: float | None = None,
) -> Mission:
    """A mission from a file's items: line 0 is home for either firmware; seq renumbered.

    The speeds are read from the DO_CHANGE_SPEED items, where there are any.
    """
    horizontal = vertical = None
    for item in flight_items:
        if item.command == MavCmd.DO_CHANGE_SPEED and item.param2 > 0:
            if int(item.param1) in (SpeedType.AIRSPEED, SpeedType.GROUND_SPEED):
                horizontal = horizontal or float(item.param2)
            else:
                vertical = vertical or float(item.param2)
    home_alt = float(home.z) if home_alt_amsl_m is None else home_alt_amsl_m
    home_item = replace(home, seq=0, frame=MavFrame.GLOBAL, current=1)
    items = _numbered(flight_items, home_item if firmware is Firmware.ARDUPILOT else None)
    return Mission(
        vehicle, firmware, home.lat_deg, home.lon_deg, home_alt, items, horizontal, vertical
    )


def home_item(lat_deg: float, lon_deg: float, alt_amsl_m: float) -> MissionItem:
    """The planned home: seq 0, absolute altitude, current."""
    return MissionItem(
        0,
        MavFrame.GLOBAL,
        MavCmd.NAV_WAYPOINT,
        current=1,
        x=deg_e7(lat_deg),
        y=deg_e7(lon_deg),
        z=alt_amsl_m,
    )


def deg_e7(deg: float) -> int:
    """Degrees as MISSION_ITEM_INT stores them: round, not truncate (int() is off by one).

    >>> deg_e7(-35.36326249), deg_e7(149.16523751)
    (-353632625, 1491652375)
    """
    return round(deg * 1e7)


def float32(value: float) -> float:
    return float(np.float32(value))


def hover_rounding(firmware: Firmware) -> Callable[[float], float]:
    """How a firmware stores a hover time, rounded up so the hover is never shorter."""
    if firmware is Firmware.ARDUPILOT:
        return lambda s: float(math.ceil(s - 1e-9)) if s > 0 else 0.0

    def px4(s: float) -> float:
        # Tenths of a second read well and cost nothing; param1 is a float32 on the wire,
        # so take the first float32 at or above the need.
        s = math.ceil(s * 10.0 - 1e-9) / 10.0
        value = np.float32(s)
        while float(value) < s:
            value = np.nextafter(value, np.float32(np.inf))
        return float(value)

    return px4


# --- plan -> items ---------------------------------------------------------------------------


def _position(frame: LocalFrame, point: Point) -> tuple[int, int]:
    lat, lon, _ = frame.to_geodetic(point[0], point[1], 0.0)
    return deg_e7(float(lat)), deg_e7(float(lon))


def _items_for(
    vehicle: VehiclePlan, frame: LocalFrame, fleet: Fleet, firmware: Firmware
) -> list[MissionItem]:
    """Unnumbered items (seq filled in later) for one vehicle's legs."""
    items: list[MissionItem] = []
    if not vehicle.legs:
        return items
    rel = MavFrame.GLOBAL_RELATIVE_ALT
    speeds = [(SpeedType.GROUND_SPEED, fleet.horizontal_speed_m_s)]
    if firmware is Firmware.ARDUPILOT:
        # ArduCopter honours climb and descent types in missions; PX4 reads any type as its
        # cruise speed, so it only gets the ground speed (vertical speeds are parameters).
        speeds += [
            (SpeedType.CLIMB_SPEED, fleet.vertical_speed_m_s),
            (SpeedType.DESCENT_SPEED, fleet.vertical_speed_m_s),
        ]
    for kind, speed in speeds:
        items.append(
            MissionItem(
                0, MavFrame.MISSION, MavCmd.DO_CHANGE_SPEED, param1=kind, param2=speed, param3=-1.0
            )
        )
    for leg in vehicle.legs:
        x, y = _position(frame, leg.end)
        z = float32(leg.end[2])
        match leg.kind:
            case LegKind.TAKEOFF:
                items.append(MissionItem(0, rel, MavCmd.NAV_TAKEOFF, x=x, y=y, z=z))
            case LegKind.HOVER:
                last = items[-1]
                at_cruise = z == float32(fleet.cruise_alt_m)
                if at_cruise and last.command == MavCmd.NAV_WAYPOINT and (last.x, last.y) == (x, y):
                    # A hover at cruise altitude: the loiter item itself flies there. (A dive
                    # keeps its waypoint straight below, then the loiter there.)
                    items.pop()
                items.append(
                    MissionItem(0, rel, MavCmd.NAV_LOITER_TIME, param1=leg.hover_s, x=x, y=y, z=z)
                )
            case LegKind.LAND:
                items.append(MissionItem(0, rel, MavCmd.NAV_LAND, x=x, y=y, z=0.0))
            case _:
                items.append(MissionItem(0, rel, MavCmd.NAV_WAYPOINT, x=x, y=y, z=z))
    for item in items:
        if item.command in POSITIONAL and item.x == 0 and item.y == 0:
            raise PlanningError(
                "a mission item would sit at lat = lon = 0, which ArduCopter reads as 'here'"
            )
    return items


def _numbered(items: Sequence[MissionItem], home: MissionItem | None) -> tuple[MissionItem, ...]:
    out = [] if home is None else [replace(home, seq=0)]
    out += [replace(item, seq=len(out) + k, current=0) for k, item in enumerate(items)]
    return tuple(out)


@dataclass(frozen=True)
class FleetMissions:
    missions: tuple[Mission, ...]
    evaluation: Evaluation
    """The missions as written, flown in the model: times and data per sensor."""
    expected_time_s: tuple[float, ...]
    """The missions as the firmware flies them: braking at stops, its take-off and landing."""

    @property
    def mission_time_s(self) -> tuple[float, ...]:
        return self.evaluation.vehicle_time_s


def build_missions(
    plan: FlightPlan,
    problem: Problem,
    frame: LocalFrame,
    firmware: Firmware = Firmware.ARDUPILOT,
    autopilot: AutopilotParams | None = None,
) -> FleetMissions:
    """Every vehicle's mission for ``firmware``, with hovers fitted to the items as stored.

    ``autopilot`` (default: the firmware's published defaults) gives the expected times.
    """
    fleet = problem.fleet
    params = autopilot or params_for(firmware)
    # Hovers are sized for the fastest vertical speed the firmware will really fly: PX4
    # climbs at its own MPC_Z_V_AUTO_UP whatever the plan says, and a faster climb gathers
    # less on the way. Slower flight (acceleration, braking) only ever gathers more.
    fastest_vertical_m_s = max(
        v
        for v in (fleet.vertical_speed_m_s, params.climb_speed_m_s, params.descent_speed_m_s)
        if v is not None
    )
    sizing = problem.with_speeds(fleet.horizontal_speed_m_s, fastest_vertical_m_s)
    drafts = []
    for k, vehicle in enumerate(plan.vehicles, start=1):
        items = _items_for(vehicle, frame, fleet, firmware)
        drafts.append(_mission(k, firmware, frame, items, fleet))
    flights = [mission_legs(m, frame, problem) for m in drafts]
    fitted = fit_hovers(sizing, [f.legs for f in flights], hover_rounding(firmware))
    missions = []
    for k, (draft, flight) in enumerate(zip(drafts, flights, strict=True)):
        new_p1 = {
            flight.item_of_leg[j]: hover_s for (vk, j), hover_s in fitted.hover_s.items() if vk == k
        }
        items = []
        for index, item in enumerate(draft.items):
            if item.is_home:
                continue
            if item.command == MavCmd.NAV_LOITER_TIME:
                hover_s = new_p1.get(index, 0.0)
                if hover_s <= 0.0:
                    # No hover item where the data is already in; the point stays on the path
                    # (as a waypoint) unless the previous waypoint already marks it.
                    last = items[-1] if items else None
                    if last is None or (last.x, last.y, last.z) != (item.x, item.y, item.z):
                        items.append(replace(item, command=MavCmd.NAV_WAYPOINT, param1=0.0))
                    continue
                if firmware is Firmware.ARDUPILOT and hover_s > _ARDUPILOT_MAX_HOVER_S:
                    raise PlanningError(
                        f"vehicle {k + 1}: a hover of {hover_s:.0f} s exceeds ArduCopter's "
                        f"{_ARDUPILOT_MAX_HOVER_S} s"
                    )
                item = replace(item, param1=hover_s)
            items.append(item)
        missions.append(_mission(k + 1, firmware, frame, items, fleet))
    final = [mission_legs(m, frame, problem).legs for m in missions]
    if evaluate(sizing, final).short:
        raise PlanningError(
            f"the {firmware} missions as written miss data (sized for the "
            f"firmware's {fastest_vertical_m_s:g} m/s vertical speed)"
        )
    result = evaluate(problem, final)
    if result.short:
        ids = ", ".join(problem.sensors[i].id for i in result.short)
        raise PlanningError(f"the {firmware} missions as written miss data of: {ids}")
    expected = tuple(
        expected_time_s(legs, params, fleet.horizontal_speed_m_s, fleet.vertical_speed_m_s)
        for legs in final
    )
    return FleetMissions(tuple(missions), result, expected)


def scenario_missions(scenario: Scenario, plan: FlightPlan, firmware: Firmware) -> FleetMissions:
    """``build_missions`` for a scenario, with its [autopilot] overrides of the defaults."""
    autopilot = params_for(firmware, dict(scenario.autopilot))
    return build_missions(plan, scenario.problem, scenario.frame, firmware, autopilot)


def _mission(
    vehicle: int, firmware: Firmware, frame: LocalFrame, items: Sequence[MissionItem], fleet: Fleet
) -> Mission:
    # Uploaded, so its altitude is what the float32 field will hold.
    home = home_item(frame.lat_deg, frame.lon_deg, float32(frame.alt_amsl_m))
    numbered = _numbered(items, home if firmware is Firmware.ARDUPILOT else None)
    return Mission(
        vehicle,
        firmware,
        frame.lat_deg,
        frame.lon_deg,
        frame.alt_amsl_m,
        numbered,
        fleet.horizontal_speed_m_s,
        fleet.vertical_speed_m_s,
    )


# --- items -> legs ---------------------------------------------------------------------------


@dataclass(frozen=True)
class MissionFlight:
    """A mission as the model flies it: legs, and for each leg the index of its item."""

    legs: list[Leg]
    item_of_leg: list[int]
    horizontal_speed_m_s: float
    vertical_speed_m_s: float


_SAME_M = 1e-3


def mission_legs(mission: Mission, frame: LocalFrame, problem: Problem) -> MissionFlight:
    """Fly the items from the ground at home, as a copter in AUTO would, as model legs.

    NAV_TAKEOFF climbs straight up and then, like PX4, goes to the item's position if it is
    elsewhere; a waypoint, loiter or land item first flies to its position; DO_CHANGE_SPEED
    sets the speeds (only one setting per mission: the model has one v_f and one v_h).
    """
    r = problem.disk_radius_m
    tree = cKDTree(problem.xy_m)
    legs: list[Leg] = []
    owner: list[int] = []
    vf, vh = problem.fleet.horizontal_speed_m_s, problem.fleet.vertical_speed_m_s
    seen_speed: dict[int, float] = {}
    here: Point = (0.0, 0.0, 0.0)
    flying = False

    def sensor_at(p: Point) -> int | None:
        dist, i = tree.query(p[:2])
        return int(i) if dist <= r + 1e-6 else None

    def go(index: int, target: Point, climb_kind: LegKind | None = None) -> None:
        nonlocal here
        dh = math.hypot(target[0] - here[0], target[1] - here[1])
        dz = target[2] - here[2]
        if dh <= _SAME_M and abs(dz) <= _SAME_M:
            here = target
            return
        if climb_kind is not None:
            kind = climb_kind
        elif dh <= _SAME_M:
            kind = LegKind.DIVE if dz < 0 else LegKind.CLIMB
        elif math.hypot(target[0], target[1]) <= _SAME_M:
            kind = LegKind.RETURN
        else:
            kind = LegKind.TRANSIT
        sensor = sensor_at(target) if kind in (LegKind.DIVE, LegKind.CLIMB) else None
        legs.append(Leg(kind, here, target, sensor=sensor))
        owner.append(index)
        here = target

    for index, item in enumerate(mission.items):
        if item.is_home:
            continue
        command = item.command
        if command == MavCmd.DO_CHANGE_SPEED:
            kind, speed = int(item.param1), float(item.param2)
            if speed <= 0:
                continue  # -1: no change
            if flying and seen_speed.get(kind, speed) != speed:
                raise InputError(
                    f"vehicle {mission.vehicle} item {item.seq}: the speed changes in flight; "
                    "the model flies one horizontal and one vertical speed"
                )
            seen_speed[kind] = speed
            if kind in (SpeedType.AIRSPEED, SpeedType.GROUND_SPEED):
                vf = speed
            else:
                vh = speed  # climb and descent: the model has one vertical speed
            continue
        if command not in POSITIONAL and command != MavCmd.NAV_RETURN_TO_LAUNCH:
            raise InputError(
                f"vehicle {mission.vehicle} item {item.seq}: command {command} is not one "
                "ftpgcs can fly in its model"
            )
        if command == MavCmd.NAV_RETURN_TO_LAUNCH:
            go(index, (0.0, 0.0, here[2]))
            go(index, (0.0, 0.0, 0.0), LegKind.LAND)
            flying = False
            continue
        east, north, _ = frame.to_local(item.lat_deg, item.lon_deg)
        up = float(item.z)
        if item.frame in (MavFrame.GLOBAL, MavFrame.GLOBAL_INT):
            up -= mission.home_alt_amsl_m
        target: Point = (float(east), float(north), up)
        if command == MavCmd.NAV_TAKEOFF:
            go(index, (here[0], here[1], up), LegKind.TAKEOFF)
            go(index, target)
            flying = True
        elif command == MavCmd.NAV_LAND:
            go(index, (target[0], target[1], here[2]))
            go(index, (target[0], target[1], 0.0), LegKind.LAND)
            flying = False
        else:
            go(index, target)
            if command == MavCmd.NAV_LOITER_TIME:
                sensor = sensor_at(target)
                legs.append(Leg(LegKind.HOVER, target, target, float(item.param1), sensor))
                owner.append(index)
    return MissionFlight(legs, owner, vf, vh)


def fly_missions(missions: Sequence[Mission], frame: LocalFrame, problem: Problem) -> Evaluation:
    """Evaluate missions (e.g. read back from files) with the speeds they set."""
    flights = [mission_legs(m, frame, problem) for m in missions]
    speeds = {(f.horizontal_speed_m_s, f.vertical_speed_m_s) for f in flights if f.legs}
    if len(speeds) > 1:
        raise InputError("the missions fly at different speeds; the model has one v_f and v_h")
    flown = problem
    if speeds:
        vf, vh = speeds.pop()
        flown = problem.with_speeds(vf, vh)
    return evaluate(flown, [f.legs for f in flights])
