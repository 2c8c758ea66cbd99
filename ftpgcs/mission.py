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
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from ftpgcs.autopilots import Autopilot, autopilot
from ftpgcs.errors import InputError, PlanningError
from ftpgcs.fence import Fence, fence_from_limits
from ftpgcs.geodesy import LocalFrame
from ftpgcs.items import (
    POSITIONAL,
    Firmware,
    MavCmd,
    MavFrame,
    MissionItem,
    SpeedType,
    deg_e7,
    float32,
    home_item,
)
from ftpgcs.planning.corners import cut_corners
from ftpgcs.planning.evaluate import Evaluation, evaluate
from ftpgcs.planning.flight_time import (
    AutopilotParams,
    WindSweep,
    airframe_of,
    expected_time_s,
    wind_sweep,
)
from ftpgcs.planning.flown import fit_stops
from ftpgcs.planning.plan import FlightPlan, Leg, LegKind, Point, VehiclePlan
from ftpgcs.planning.problem import Fleet, FlightRules, Problem
from ftpgcs.planning.replan import Replan
from ftpgcs.planning.terrain import (
    Clearance,
    Terrain,
    drape_plan,
    draped_problem,
    leg_clearances,
)
from ftpgcs.scenario import Scenario

__all__ = [
    "ITEM_ROUNDING_M",
    "POSITIONAL",
    "Firmware",
    "FleetMissions",
    "Ground",
    "MavCmd",
    "MavFrame",
    "Mission",
    "MissionItem",
    "SpeedType",
    "TerrainClearance",
    "build_missions",
    "deg_e7",
    "float32",
    "fly_missions",
    "home_item",
    "mission_clearances",
    "mission_from_items",
    "mission_legs",
    "planning_problem",
    "replan_missions",
    "robust_check",
    "scenario_missions",
    "with_wind_sweep",
]


ITEM_ROUNDING_M = 0.01
"""How far a stored item may be from the point it was made from: items keep 1e-7 degree
and float32 metres, a centimetre at most. Clearances of items as stored are judged with it."""


@dataclass(frozen=True, eq=False)
class Ground:
    """The terrain under a field, for judging a mission's altitudes (relative to home)."""

    terrain: Terrain
    frame: LocalFrame
    """The base's frame the terrain grid is in: its heights are up from the base's altitude."""

    def above_home_m(self, lat_deg: float, lon_deg: float, home_alt_amsl_m: float) -> float:
        """The ground at a position, in metres above a home at ``home_alt_amsl_m``; NaN
        where the DEM does not cover it."""
        east, north, _ = self.frame.to_local(lat_deg, lon_deg)
        base_m = self.terrain.height_m(float(east), float(north))
        return base_m + self.frame.alt_amsl_m - home_alt_amsl_m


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
    fence: Fence = field(default_factory=Fence)
    """Uploaded with the mission (as MAV_MISSION_TYPE_FENCE) where not empty."""
    sortie: int | None = None
    """Its place among the vehicle's sorties in a campaign (1-based); None: its only flight."""
    ground: Ground | None = None
    """The terrain the mission was made for, where known: validation then judges an item
    below home by its height above the ground under it, not by its sign."""

    @property
    def name(self) -> str:
        """Its files' stem: vehicle-K, or vehicle-K-sortie-J in a campaign."""
        stem = f"vehicle-{self.vehicle}"
        return stem if self.sortie is None else f"{stem}-sortie-{self.sortie}"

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
            if item.param1 in (SpeedType.AIRSPEED, SpeedType.GROUND_SPEED):  # may be nan
                horizontal = horizontal or float(item.param2)
            else:
                vertical = vertical or float(item.param2)
    home_alt = float(home.z) if home_alt_amsl_m is None else home_alt_amsl_m
    home_item = replace(home, seq=0, frame=MavFrame.GLOBAL, current=1)
    items = _numbered(flight_items, home_item if autopilot(firmware).home_at_seq0 else None)
    return Mission(
        vehicle, firmware, home.lat_deg, home.lon_deg, home_alt, items, horizontal, vertical
    )


# --- plan -> items ---------------------------------------------------------------------------


def _positions(frame: LocalFrame, points: Sequence[Point]) -> list[tuple[int, int]]:
    """The stored (lat, lon) of each point on the field, in one conversion: a conversion per
    point cost a second on a fleet of 1,000 sensors' legs."""
    if not points:
        return []
    east_north = np.array([p[:2] for p in points], dtype=float)
    lat, lon = frame.on_field(east_north[:, 0], east_north[:, 1])
    return [(deg_e7(a), deg_e7(b)) for a, b in zip(lat.tolist(), lon.tolist(), strict=True)]


def _items_for(
    vehicle: VehiclePlan, frame: LocalFrame, fleet: Fleet, pilot: Autopilot, acceptance_m: float
) -> list[MissionItem]:
    """Unnumbered items (seq filled in later) for one vehicle's legs."""
    items: list[MissionItem] = []
    if not vehicle.legs:
        return items
    rel = MavFrame.GLOBAL_RELATIVE_ALT
    items += pilot.speed_items(fleet.horizontal_speed_m_s, fleet.vertical_speed_m_s)
    waypoint_p2 = pilot.waypoint_param2(acceptance_m)
    positions = _positions(frame, [leg.end for leg in vehicle.legs])
    for leg, (x, y) in zip(vehicle.legs, positions, strict=True):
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
                items.append(
                    MissionItem(0, rel, MavCmd.NAV_WAYPOINT, param2=waypoint_p2, x=x, y=y, z=z)
                )
    for item in items:
        if item.command in POSITIONAL and item.x == 0 and item.y == 0:
            raise PlanningError(
                "a mission item would sit at lat = lon = 0, which ArduCopter reads as 'here'"
            )
    return items


def _numbered(items: Sequence[MissionItem], home: MissionItem | None) -> tuple[MissionItem, ...]:
    out = [] if home is None else [replace(home, seq=0)]
    first = len(out)
    # Items already in their place are kept as they are (a copy each was a tenth of a second
    # on a 100-copter fleet).
    out += [
        item if item.seq == first + k and item.current == 0 else _renumbered(item, first + k)
        for k, item in enumerate(items)
    ]
    return tuple(out)


def _renumbered(item: MissionItem, seq: int) -> MissionItem:
    """``replace(item, seq=seq, current=0)`` without its per-call cost, which was a second
    on a 100-copter fleet over terrain (its missions have some 100,000 items)."""
    return MissionItem(
        seq,
        item.frame,
        item.command,
        0,
        item.autocontinue,
        item.param1,
        item.param2,
        item.param3,
        item.param4,
        item.x,
        item.y,
        item.z,
        item.mission_type,
    )


@dataclass(frozen=True)
class TerrainClearance:
    """The missions' least height above the ground over a DEM (take-off and landing, which
    must meet it, aside), where it is, and what they must keep."""

    source: str
    """The DEM's file, as the scenario names it."""
    least_m: float
    clearance_m: float
    dem_error_m: float
    vehicle: int  # 1-based
    leg: int  # 1-based, in the mission's flight order
    lat_deg: float
    lon_deg: float

    @property
    def required_m(self) -> float:
        """clearance_m plus dem_error_m: what every flown point keeps."""
        return self.clearance_m + self.dem_error_m


@dataclass(frozen=True)
class FleetMissions:
    missions: tuple[Mission, ...]
    evaluation: Evaluation
    """The missions as written, flown in the paper's model: times and data per sensor."""
    expected_time_s: tuple[float, ...]
    """The missions as the firmware flies them: corners, stops, its take-off and landing."""
    robust: Evaluation
    """The missions flown in the robustness model: disks shrunk by the position error, every
    pass-by waypoint cut by the acceptance radius. Every sensor is collected in it."""
    params: AutopilotParams
    """The firmware's parameters these missions were built and checked with."""
    legs: tuple[tuple[Leg, ...], ...]
    """Each mission as written, as the legs its expected time is flown on."""
    wind_sweep: WindSweep | None = None
    """The longest expected mission in still air, in the plan's wind and from every direction
    at that speed (``with_wind_sweep``); None: not asked for, or still air."""
    terrain: TerrainClearance | None = None
    """Over a DEM (``scenario_missions``), the missions' least clearance; None: flat."""

    @property
    def mission_time_s(self) -> tuple[float, ...]:
        return self.evaluation.vehicle_time_s


def planning_problem(scenario: Scenario, firmware: Firmware) -> Problem:
    """The problem to plan a scenario in: its disks shrunk by the firmware's position error
    (or the scenario's ``[autopilot] position_error_m``); over terrain, the flat model the
    plan is draped from (see planning/terrain.py)."""
    pilot = autopilot(firmware)
    problem = draped_problem(scenario.problem, scenario.terrain)
    return flown_problem(problem, pilot, pilot.params(dict(scenario.autopilot)))


def flown_problem(problem: Problem, pilot: Autopilot, params: AutopilotParams) -> Problem:
    """``problem`` as this autopilot flies it: disks shrunk by the position error, and the
    rules (acceptance radius, shortest stop, hover step) planners judge candidates by."""
    rules = FlightRules(
        params.acceptance_radius_m, pilot.min_hover_s, pilot.hover_step_s, airframe_of(params)
    )
    return problem.with_position_error(params.position_error_m).with_flight(rules)


def robust_check(
    missions: Sequence[Mission], frame: LocalFrame, problem: Problem, params: AutopilotParams
) -> Evaluation:
    """Missions flown in the robustness model (see ``FleetMissions.robust``)."""
    robust = problem.with_position_error(params.position_error_m)
    flights = [mission_legs(m, frame, problem) for m in missions]
    legs = [cut_corners(f.legs, params.acceptance_radius_m)[0] for f in flights]
    return evaluate(_flown_problem(robust, flights), legs)


def build_missions(
    plan: FlightPlan,
    problem: Problem,
    frame: LocalFrame,
    firmware: Firmware = Firmware.ARDUPILOT,
    params: AutopilotParams | None = None,
    starts: Sequence[Point] | None = None,
) -> FleetMissions:
    """Every vehicle's mission for ``firmware``, with hovers fitted to the items as stored and
    as flown in the robustness model. With ``starts``, each vehicle is already in the air
    there (a re-plan in flight: its legs begin there, with no take-off).

    ``params`` (default: the firmware's published defaults) give the robustness model
    (position error, acceptance radius) and the expected times. Each hover point is first
    taken as passed by (its corner cut); the hovers the data still needs then become stops,
    and the fit is repeated on that geometry until no new stop is needed. Hovers are sized
    for the fastest vertical speed the firmware will really fly: PX4 climbs at its own
    MPC_Z_V_AUTO_UP whatever the plan says, and a faster climb gathers less on the way.
    Slower flight (acceleration, braking) only ever gathers more.
    """
    fleet = problem.fleet
    pilot = autopilot(firmware)
    params = params or pilot.defaults
    if plan.position_error_m < params.position_error_m - 1e-9:
        raise PlanningError(
            f"the plan allows for {plan.position_error_m:g} m of position error, the "
            f"{firmware} missions for {params.position_error_m:g} m: plan in "
            "problem.with_position_error(...) (mission.planning_problem for a scenario)"
        )
    fastest_vertical_m_s = max(
        v
        for v in (fleet.vertical_speed_m_s, params.climb_speed_m_s, params.descent_speed_m_s)
        if v is not None
    )
    robust = problem.with_position_error(params.position_error_m)
    sizing = robust.with_speeds(fleet.horizontal_speed_m_s, fastest_vertical_m_s)
    drafts = []
    for k, vehicle in enumerate(plan.vehicles, start=1):
        items = _items_for(vehicle, frame, fleet, pilot, params.acceptance_radius_m)
        drafts.append(_mission(k, firmware, frame, items, fleet))
    begin = list(starts) if starts is not None else [None] * len(drafts)
    flights = [mission_legs(m, frame, problem, b) for m, b in zip(drafts, begin, strict=True)]
    fit = fit_stops(sizing, [f.legs for f in flights], params.acceptance_radius_m, pilot.hover_s)
    stops, hover_s = fit.stops, fit.hover_s
    missions = []
    for k, (draft, flight) in enumerate(zip(drafts, flights, strict=True)):
        # A stop keeps its loiter even where the data is in by the time it gets there.
        new_p1 = {
            flight.item_of_leg[j]: max(hover_s.get((k, j), 0.0), pilot.min_hover_s)
            for j in stops[k]
        }
        items = []
        for index, item in enumerate(draft.items):
            if item.is_home:
                continue
            if item.command == MavCmd.NAV_LOITER_TIME:
                if index not in new_p1:
                    # No hover where the data is already in; the point stays on the path (as
                    # a waypoint) unless the previous waypoint already marks it.
                    last = items[-1] if items else None
                    if last is None or (last.x, last.y, last.z) != (item.x, item.y, item.z):
                        waypoint = replace(
                            item,
                            command=MavCmd.NAV_WAYPOINT,
                            param1=0.0,
                            param2=pilot.waypoint_param2(params.acceptance_radius_m),
                        )
                        items.append(waypoint)
                    continue
                seconds = new_p1[index]
                if seconds > pilot.max_hover_s:
                    raise PlanningError(
                        f"vehicle {k + 1}: a hover of {seconds:.0f} s exceeds {firmware}'s "
                        f"{pilot.max_hover_s:.0f} s"
                    )
                item = replace(item, param1=seconds)
            items.append(item)
        missions.append(_mission(k + 1, firmware, frame, items, fleet))
    final = [mission_legs(m, frame, problem, b).legs for m, b in zip(missions, begin, strict=True)]
    flown = [cut_corners(legs, params.acceptance_radius_m)[0] for legs in final]
    if evaluate(sizing, flown).short:
        raise PlanningError(
            f"the {firmware} missions as written miss data in the robustness model (sized for "
            f"the firmware's {fastest_vertical_m_s:g} m/s vertical speed)"
        )
    robust_result = evaluate(robust, flown)
    if robust_result.short:
        ids = ", ".join(problem.sensors[i].id for i in robust_result.short)
        raise PlanningError(f"the {firmware} missions as written miss data of: {ids}")
    result = evaluate(problem.with_position_error(0.0), final)
    sensor_ids = [s.id for s in problem.sensors]
    expected = tuple(
        expected_time_s(
            legs,
            params,
            fleet.horizontal_speed_m_s,
            fleet.vertical_speed_m_s,
            problem.wind,
            sensor_ids,
        )
        for legs in final
    )
    return FleetMissions(
        tuple(missions), result, expected, robust_result, params, tuple(map(tuple, final))
    )


def with_wind_sweep(missions: FleetMissions, problem: Problem) -> FleetMissions:
    """``missions`` (built for ``problem``) with their ``wind_sweep``: what the longest would
    take in still air and in the problem's wind from each direction. Unchanged in a calm."""
    if problem.wind.calm:
        return missions
    fleet = problem.fleet
    sweep = wind_sweep(
        missions.legs,
        missions.params,
        fleet.horizontal_speed_m_s,
        fleet.vertical_speed_m_s,
        problem.wind,
        [s.id for s in problem.sensors],
    )
    return replace(missions, wind_sweep=sweep)


def scenario_missions(scenario: Scenario, plan: FlightPlan, firmware: Firmware) -> FleetMissions:
    """``build_missions`` for a scenario, with its [autopilot] overrides of the defaults;
    over terrain, ``plan`` (made in ``planning_problem``) draped over it first, and every
    mission's legs as stored checked for their clearance."""
    params = autopilot(firmware).params(dict(scenario.autopilot))
    terrain = scenario.terrain
    if terrain is not None:
        plan = drape_plan(plan, scenario.problem, terrain, scenario.limits.max_alt_m)
    built = build_missions(plan, scenario.problem, scenario.frame, firmware, params)
    if terrain is not None:
        lows = leg_clearances(terrain, built.legs)
        for low in lows:
            if not low.clearance_m >= terrain.margin_m - ITEM_ROUNDING_M:
                lat, lon = scenario.frame.on_field(low.east_m, low.north_m)
                raise PlanningError(
                    f"vehicle {low.vehicle} leg {low.leg} ({low.kind}) comes within "
                    f"{low.clearance_m:.1f} m of the ground at ({lat:.6f}, {lon:.6f}), under "
                    f"the {terrain.margin_m:g} m it must keep"
                )
        # Written files and uploads are validated against the ground they were made for.
        ground = Ground(terrain, scenario.frame)
        built = replace(
            built,
            missions=tuple(replace(m, ground=ground) for m in built.missions),
            terrain=_least_clearance(terrain, lows, scenario.frame),
        )
    limits = scenario.limits
    fence = fence_from_limits(
        limits.fence_polygon, limits.max_distance_m, scenario.frame.lat_deg, scenario.frame.lon_deg
    )
    if not fence:
        return built
    # Every vehicle carries the whole fence: it is where the fleet may fly, not a share.
    return replace(built, missions=tuple(replace(m, fence=fence) for m in built.missions))


def _least_clearance(
    terrain: Terrain, lows: Sequence[Clearance], frame: LocalFrame
) -> TerrainClearance | None:
    """The lowest of the legs' clearances (all known: a leg over ground the DEM does not
    cover has been refused); None without a leg to judge (only take-offs and landings)."""
    if not lows:
        return None
    low = min(lows, key=lambda c: c.clearance_m)
    lat, lon = frame.on_field(low.east_m, low.north_m)
    return TerrainClearance(
        terrain.source,
        low.clearance_m,
        terrain.clearance_m,
        terrain.dem_error_m,
        low.vehicle,
        low.leg,
        lat,
        lon,
    )


def replan_missions(
    scenario: Scenario, firmware: Firmware, result: Replan, starts: Sequence[Point]
) -> FleetMissions:
    """The missions that fly a re-plan (planned in ``planning_problem``), each from where its
    copter is (``starts``, in ``result.vehicles`` order), checked as any mission is: as
    stored, and flown in the robustness model over the sensors still to collect."""
    if scenario.terrain is not None:
        # Its legs would fly the flat model's altitudes: never sent over real ground.
        raise PlanningError("in-flight re-plans over [terrain] are not made yet")
    problem = planning_problem(scenario, firmware)
    local = {g: k for k, g in enumerate(result.sensors)}
    remaining = replace(
        problem,
        fleet=replace(problem.fleet, vehicles=len(result.vehicles)),
        sensors=tuple(problem.sensors[g] for g in result.sensors),
    )
    fleet_plan = FlightPlan(
        "replan",
        tuple(
            VehiclePlan(
                tuple(
                    replace(leg, sensor=local[leg.sensor]) if leg.sensor is not None else leg
                    for leg in legs
                ),
                time_s,
            )
            for legs, time_s in zip(result.legs, result.time_s, strict=True)
        ),
        0.0,
        0.0,
        position_error_m=problem.position_error_m,
    )
    params = autopilot(firmware).params(dict(scenario.autopilot))
    built = build_missions(fleet_plan, remaining, scenario.frame, firmware, params, starts)
    numbered = tuple(
        replace(m, vehicle=v) for m, v in zip(built.missions, result.vehicles, strict=True)
    )
    return replace(built, missions=numbered)


def _mission(
    vehicle: int, firmware: Firmware, frame: LocalFrame, items: Sequence[MissionItem], fleet: Fleet
) -> Mission:
    # Uploaded, so its altitude is what the float32 field will hold.
    home = home_item(frame.lat_deg, frame.lon_deg, float32(frame.alt_amsl_m))
    numbered = _numbered(items, home if autopilot(firmware).home_at_seq0 else None)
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


def mission_legs(
    mission: Mission, frame: LocalFrame, problem: Problem, start: Point | None = None
) -> MissionFlight:
    """Fly the items from the ground at home (or from ``start``, in the air: a mission
    uploaded in flight), as a copter in AUTO would, as model legs.

    Each item is taken as the firmware keeps it (its altitude step, whole-second holds on
    ArduCopter). NAV_TAKEOFF climbs straight up and then, like PX4, goes to the item's
    position if it is elsewhere; a waypoint, loiter or land item first flies to its position,
    and a waypoint's hold time or a loiter's time is a hover there; DO_CHANGE_SPEED sets the
    speeds as the firmware reads them (only one setting per mission: the model has one v_f
    and one v_h).
    """
    pilot = autopilot(mission.firmware)
    r = problem.disk_radius_m
    tree = problem.sensor_tree
    rows: list[tuple[LegKind, Point, Point, float]] = []  # the legs, without their sensor
    owner: list[int] = []
    vf, vh = problem.fleet.horizontal_speed_m_s, problem.fleet.vertical_speed_m_s
    seen_speed: dict[int, float] = {}
    here: Point = (0.0, 0.0, 0.0) if start is None else start
    flying = start is not None and start[2] > 0.0

    # Legs that serve the sensor under them: looked up in one query once the items are
    # flown (a query per leg was most of the time here on big fleets).
    served_at: list[int] = []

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
        if kind in (LegKind.DIVE, LegKind.CLIMB):
            served_at.append(len(rows))
        rows.append((kind, here, target, 0.0))
        owner.append(index)
        here = target

    # Every position converted in one go (the same numbers as one at a time, sooner).
    positional = [
        index
        for index, item in enumerate(mission.items)
        if not item.is_home and item.command in POSITIONAL
    ]
    on_field = frame.field_points_to_local(
        [(mission.items[i].lat_deg, mission.items[i].lon_deg) for i in positional]
    )
    local = dict(zip(positional, on_field, strict=True))
    for index, item in enumerate(mission.items):
        if item.is_home:
            continue
        stored = pilot.stored(item)
        if (stored.x, stored.y) != (item.x, item.y):
            stored = replace(stored, x=item.x, y=item.y)
        item = stored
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
            if (
                kind in (SpeedType.AIRSPEED, SpeedType.GROUND_SPEED)
                or not pilot.vertical_speed_items
            ):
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
        known = local.get(index)
        east, north, _ = known if known else frame.to_local(item.lat_deg, item.lon_deg)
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
            if command == MavCmd.NAV_LOITER_TIME or item.param1 > 0:
                served_at.append(len(rows))
                rows.append((LegKind.HOVER, target, target, float(item.param1)))
                owner.append(index)
    sensors: list[int | None] = [None] * len(rows)
    if served_at:
        ends = np.array([rows[j][2][:2] for j in served_at], dtype=float)
        dist, nearest = tree.query(ends)
        for j, d, i in zip(served_at, dist.tolist(), nearest.tolist(), strict=True):
            if d <= r + 1e-6:
                sensors[j] = int(i)
    legs = [Leg(*row, sensor) for row, sensor in zip(rows, sensors, strict=True)]
    return MissionFlight(legs, owner, vf, vh)


def mission_clearances(
    missions: Sequence[Mission], frame: LocalFrame, problem: Problem, terrain: Terrain
) -> list[tuple[Clearance, int]]:
    """Every leg's least clearance over ``terrain`` as the missions fly it (take-off and
    landing aside), each with the ``seq`` of the item the leg flies to."""
    flights = [mission_legs(m, frame, problem) for m in missions]
    return [
        (
            low,
            missions[low.vehicle - 1].items[flights[low.vehicle - 1].item_of_leg[low.leg - 1]].seq,
        )
        for low in leg_clearances(terrain, [f.legs for f in flights])
    ]


def fly_missions(missions: Sequence[Mission], frame: LocalFrame, problem: Problem) -> Evaluation:
    """Evaluate missions (e.g. read back from files) with the speeds they set."""
    flights = [mission_legs(m, frame, problem) for m in missions]
    return evaluate(_flown_problem(problem, flights), [f.legs for f in flights])


def _flown_problem(problem: Problem, flights: Sequence[MissionFlight]) -> Problem:
    """``problem`` at the speeds the missions set."""
    speeds = {(f.horizontal_speed_m_s, f.vertical_speed_m_s) for f in flights if f.legs}
    if len(speeds) > 1:
        raise InputError("the missions fly at different speeds; the model has one v_f and v_h")
    if speeds:
        vf, vh = speeds.pop()
        return problem.with_speeds(vf, vh)
    return problem
