"""A scenario's [limits], checked on its missions before anything is written or uploaded.

A plan that breaks one is refused (an InputError: exit 2), saying what breaks it and what
would fix it: a vehicle over its endurance names the fleet size that would do, a point out
of the fence or too far names the sensors that lie beyond.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace

import numpy as np
from shapely.geometry import LineString, Point, Polygon
from shapely.prepared import prep

from ftpgcs.autopilots import autopilot
from ftpgcs.errors import InputError
from ftpgcs.items import POSITIONAL, MavCmd
from ftpgcs.mission import (
    Firmware,
    FleetMissions,
    Mission,
    planning_problem,
    replan_missions,
    scenario_missions,
)
from ftpgcs.planning.flight_time import AutopilotParams, leg_times_s
from ftpgcs.planning.plan import FlightPlan, LegKind, sensor_order
from ftpgcs.planning.pps import BOUNDED_GRID_N, paper_grid, ppsa
from ftpgcs.planning.replan import Flying, Replan, replan
from ftpgcs.planning.route import legs_for
from ftpgcs.planning.solve import plan, plan_campaign
from ftpgcs.planning.sorties import Campaign, base_side_visit, expected_sortie_time, timeline
from ftpgcs.scenario import Scenario

MORE_VEHICLES_TRIED = 12
"""How many larger fleets are planned to say which size would keep to max_flight_time_s."""

Replanner = Callable[[int], FleetMissions]
"""Missions for the same scenario flown by that many vehicles."""


def replanner(scenario: Scenario, firmware: Firmware, algorithm: str) -> Replanner:
    """Plan and build the scenario's missions for another number of vehicles."""

    def missions(vehicles: int) -> FleetMissions:
        sized = replace(scenario, problem=scenario.problem.with_vehicles(vehicles))
        flight_plan = plan(planning_problem(sized, firmware), algorithm)
        return scenario_missions(sized, flight_plan, firmware)

    return missions


def check_limits(scenario: Scenario, missions: FleetMissions, replan: Replanner) -> None:
    """Raise InputError for the first limit the missions break (nothing else happens)."""
    if not scenario.limits.any:
        return  # nothing to break: skip converting every item of every mission
    fence = _fence(scenario)
    for mission in missions.missions:
        breach = next(_breaches(scenario, mission, fence), None)
        if breach is not None:
            raise InputError(breach.text)
    if scenario.limits.max_flight_time_s is not None:
        if not scenario.problem.wind.calm:
            check_round_trips(scenario, missions.params, scenario.limits.max_flight_time_s)
        _check_endurance(scenario, missions, scenario.limits.max_flight_time_s, replan)


CAMPAIGN_ROUNDS = 4
"""How many times a campaign is planned again, each time for a battery shorter by what its
longest mission as written overran: the missions' stops (corners cut, hovers as stored) may
fly a little longer than the planner's sorties."""


def campaign_missions(
    scenario: Scenario, firmware: Firmware, algorithm: str, today: FlightPlan
) -> tuple[Campaign, FleetMissions]:
    """The scenario's campaign of sorties (planning/solve.plan_campaign) and its missions,
    one per copter and sortie (``Mission.sortie``), each within ``[limits]
    max_flight_time_s`` as the firmware flies the mission as written, and every mission
    within the place limits (InputError otherwise, as check_limits). ``today`` is the
    algorithm's plan of the scenario: where it fits the batteries it is the campaign, and its
    missions are today's (sortie None).
    """
    limit_s = scenario.limits.max_flight_time_s
    if limit_s is None:
        raise InputError(
            "a campaign of sorties needs the endurance of one: give [limits] max_flight_time_s"
        )
    problem = planning_problem(scenario, firmware)
    params = autopilot(firmware).params(dict(scenario.autopilot))
    check_round_trips(scenario, params, limit_s)
    time_s = expected_sortie_time(problem, params)
    budget_s = limit_s
    for _ in range(CAMPAIGN_ROUNDS):
        campaign = plan_campaign(problem, time_s, budget_s, algorithm, today)
        missions = scenario_missions(scenario, campaign.plan, firmware)
        over_s = max(missions.expected_time_s) - limit_s
        if over_s <= 0 and campaign.one_sortie:
            # Today's plan fits: today's missions and checks.
            check_limits(scenario, missions, replanner(scenario, firmware, algorithm))
            return campaign, missions
        if over_s <= 0:
            break
        # A mission as written over the battery: planned again for a shorter one (which
        # also turns a plan of one sortie per copter whose missions do not fit into sorties).
        budget_s -= over_s + 1.0
    else:
        raise InputError(
            f"limits.max_flight_time_s: the campaign's sorties as written still fly up to "
            f"{over_s:,.0f} s over the limit of {limit_s:,.0f} s after {CAMPAIGN_ROUNDS} "
            "plans: raise the limit"
        )
    fence = _fence(scenario)
    numbered = tuple(
        replace(mission, vehicle=sortie.vehicle, sortie=sortie.number)
        for mission, sortie in zip(missions.missions, campaign.sorties, strict=True)
    )
    for mission in numbered:
        breach = next(_breaches(scenario, mission, fence), None)
        if breach is not None:
            raise InputError(breach.text.replace(f"vehicle {mission.vehicle}", mission.name, 1))
    # The schedule with the missions' own expected times: what the copters will fly.
    who = [(s.vehicle, s.number) for s in campaign.sorties]
    sorties = timeline(missions.expected_time_s, who, campaign.battery_swap_s)
    return replace(campaign, sorties=sorties), replace(missions, missions=numbered)


def check_round_trips(scenario: Scenario, params: AutopilotParams, limit_s: float) -> None:
    """Refuse (InputError) a sensor that no copter can collect within ``limit_s`` in the
    scenario's wind: its round trip alone from the base (take-off, out to PPSA's visit point,
    the visit's dive, hover and climb, back, landing), timed as the firmware flies it in the
    wind (flight_time.leg_times_s). The worst such sensor is named, with the numbers: no
    fleet size helps it, so the search for one is not run."""
    problem = scenario.problem.with_position_error(params.position_error_m)
    fleet = problem.fleet
    pps = ppsa(problem, paper_grid(problem, min(problem.n, BOUNDED_GRID_N)))
    ids = [s.id for s in problem.sensors]
    worst: tuple[float, int, dict[LegKind, float]] | None = None
    for i in range(problem.n):
        legs = legs_for([base_side_visit(problem, pps, i)], fleet)
        times = leg_times_s(
            legs,
            params,
            fleet.horizontal_speed_m_s,
            fleet.vertical_speed_m_s,
            problem.wind,
            ids,
        )
        total = sum(times)
        if total > limit_s and (worst is None or total > worst[0]):
            by_kind: dict[LegKind, float] = {}
            for leg, t in zip(legs, times, strict=True):
                by_kind[leg.kind] = by_kind.get(leg.kind, 0.0) + t
            worst = (total, i, by_kind)
    if worst is None:
        return
    total, i, by_kind = worst
    out, back = by_kind.get(LegKind.TRANSIT, 0.0), by_kind.get(LegKind.RETURN, 0.0)
    ends = by_kind.get(LegKind.TAKEOFF, 0.0) + by_kind.get(LegKind.LAND, 0.0)
    visit = total - out - back - ends
    air = "still air" if problem.wind.calm else problem.wind.describe()
    raise InputError(
        f"sensor {ids[i]!r}: its round trip from the base alone takes {total:,.0f} s in "
        f"{air} (out {out:,.0f} s, its visit {visit:,.0f} s, back "
        f"{back:,.0f} s, take-off and landing {ends:,.0f} s), over limits.max_flight_time_s = "
        f"{limit_s:,.0f} s: no copter can collect it"
        + ("" if problem.wind.calm else " in this wind")
    )


@dataclass(frozen=True)
class Breach:
    """A point of a mission that breaks a place limit (altitude, distance, fence)."""

    text: str
    """What breaks which limit, in words, with what would fix it."""
    east_m: float
    north_m: float
    """Where the point is."""


def mission_breach(scenario: Scenario, mission: Mission) -> Breach | None:
    """The first of the scenario's place limits that a point of ``mission`` breaks, or None
    when it keeps to them all."""
    return next(_breaches(scenario, mission, _fence(scenario)), None)


def _fence(scenario: Scenario) -> Polygon | None:
    corners = scenario.limits.fence_polygon
    return Polygon([(lon, lat) for lat, lon in corners]) if corners else None


def _highest_above_ground(
    scenario: Scenario, start: tuple[float, float, float] | None, end: tuple[float, float, float]
) -> tuple[float, float, float] | None:
    """Over [terrain], where max_alt_m means above the ground under the copter: the highest
    the leg to ``end`` flies above it (sampled on the DEM), and where; None on a flat field,
    where it is above the base."""
    terrain = scenario.terrain
    if terrain is None:
        return None
    a = end if start is None else start
    t, ground = terrain.profile(a, end)
    above = a[2] + t * (end[2] - a[2]) - ground
    k = int(np.nanargmax(above)) if np.isfinite(above).any() else 0
    return (
        float(above[k]),
        a[0] + float(t[k]) * (end[0] - a[0]),
        a[1] + float(t[k]) * (end[1] - a[1]),
    )


def _breaches(scenario: Scenario, mission: Mission, fence: Polygon | None) -> Iterator[Breach]:
    """Every point of ``mission`` that breaks a place limit, and every leg between two of
    its points that leaves the fence (a concave fence can be crossed between points inside
    it). Legs are taken as straight in latitude and longitude: over a field's few km that is
    the autopilot's track to well under a metre."""
    limits = scenario.limits
    frame = scenario.frame
    inside = prep(fence) if fence is not None else None
    previous: tuple[Point, int] | None = None
    flown_from: tuple[float, float, float] | None = None
    for number, item in enumerate(mission.flight_items, start=1):
        if item.command not in POSITIONAL:
            continue
        here = Point(item.lon_deg, item.lat_deg)
        leg_from, previous = previous, (here, number)
        where = f"vehicle {mission.vehicle} item {number}"
        east, north, _ = frame.to_local(item.lat_deg, item.lon_deg)
        distance = math.hypot(east, north)
        text = None
        above = _highest_above_ground(scenario, flown_from, (east, north, float(item.z)))
        flown_from = (east, north, float(item.z))
        if item.command == MavCmd.NAV_LAND:
            pass  # at the base, which the scenario checks is inside every limit
        elif limits.max_alt_m is not None and above is not None and above[0] > limits.max_alt_m:
            text = (
                f"limits.max_alt_m: {where} flies {above[0]:.1f} m above the ground under it "
                f"(at {above[1]:.0f} m east, {above[2]:.0f} m north), limit "
                f"{limits.max_alt_m:g} m above the ground: lower fleet.cruise_alt_m"
            )
        elif limits.max_alt_m is not None and above is None and item.z > limits.max_alt_m:
            text = (
                f"limits.max_alt_m: {where} flies at {item.z:g} m, limit "
                f"{limits.max_alt_m:g} m: lower fleet.cruise_alt_m"
            )
        elif limits.max_distance_m is not None and distance > limits.max_distance_m:
            text = (
                f"limits.max_distance_m: {where} is {distance:,.0f} m from the base, limit "
                f"{limits.max_distance_m:,.0f} m: {_beyond(scenario, limits.max_distance_m)}"
            )
        elif fence is not None and not fence.contains(here):
            text = (
                f"limits.fence_polygon: {where} at ({item.lat_deg:.7f}, "
                f"{item.lon_deg:.7f}) is outside the fence: {_outside(scenario, fence)}"
            )
            previous = None  # the legs to and from it are out with it
        if text is not None:
            yield Breach(text, east, north)
            continue
        if inside is None or fence is None or leg_from is None:
            continue
        leg = LineString([leg_from[0], here])
        if leg.length > 0.0 and not inside.contains(leg):
            out = leg.difference(fence).representative_point()
            out_east, out_north, _ = frame.to_local(out.y, out.x)
            yield Breach(
                f"limits.fence_polygon: vehicle {mission.vehicle}'s leg from item {leg_from[1]} "
                f"to item {number} leaves the fence near ({out.y:.7f}, {out.x:.7f}): widen "
                "the fence there, or plan the sensors on either side of it separately",
                out_east,
                out_north,
            )


def _check_endurance(
    scenario: Scenario, missions: FleetMissions, limit_s: float, replan: Replanner
) -> None:
    times = missions.expected_time_s
    worst = max(range(len(times)), key=lambda k: times[k])
    if times[worst] <= limit_s:
        return
    m = len(times)
    fix = f"no fleet of up to {m + MORE_VEHICLES_TRIED} vehicles would do"
    for more in range(m + 1, m + MORE_VEHICLES_TRIED + 1):
        if max(replan(more).expected_time_s) <= limit_s:
            fix = f"{more} vehicles would do"
            break
    raise InputError(
        f"limits.max_flight_time_s: vehicle {worst + 1} needs {times[worst]:,.0f} s, limit "
        f"{limit_s:,.0f} s: {fix}"
    )


def _beyond(scenario: Scenario, limit_m: float) -> str:
    problem = scenario.problem
    far = [s.id for s in problem.sensors if math.hypot(s.east_m, s.north_m) > limit_m]
    if far:
        return f"sensors beyond it: {', '.join(far[:10])}{' ...' if len(far) > 10 else ''}"
    return "the route to a sensor within it passes beyond it; raise the limit"


def _outside(scenario: Scenario, fence: Polygon) -> str:
    frame = scenario.frame
    out = []
    for s in scenario.problem.sensors:
        lat, lon = frame.on_field(s.east_m, s.north_m)
        if not fence.contains(Point(float(lon), float(lat))):
            out.append(s.id)
    if out:
        return f"sensors outside it: {', '.join(out[:10])}{' ...' if len(out) > 10 else ''}"
    return "a route between sensors inside it leaves it; widen the fence"


# --- Re-planning in flight within the limits ---------------------------------------------------

ENDURANCE = "beyond every copter's endurance (limits.max_flight_time_s)"


@dataclass(frozen=True)
class LimitedReplan:
    """A re-plan whose missions keep to the scenario's limits, and what it gave up for that."""

    result: Replan
    missions: FleetMissions
    """The new missions, in ``result.vehicles`` order."""
    refused: tuple[tuple[int, str], ...]
    """Orphans (sensor indices) no copter can collect within the limits, and which limit."""


def replan_within_limits(
    scenario: Scenario,
    firmware: Firmware,
    flying: Sequence[Flying],
    orphans: Sequence[int],
    flown_s: Sequence[float],
) -> LimitedReplan:
    """Re-plan ``orphans`` onto ``flying`` (each having flown ``flown_s``) so that no new
    mission breaks a limit: a mission that flies out of the fence, too far or too high, or
    that its copter cannot finish within what is left of ``max_flight_time_s`` as the
    firmware flies it, gives up the orphan it took that is nearest the breach (the farthest
    from the base, for endurance), and the re-plan is made again without it. A copter's own
    sensors are never given up: its plan was checked against the limits before it flew.
    """
    problem = planning_problem(scenario, firmware)
    limit = scenario.limits.max_flight_time_s
    endurance = None if limit is None else [max(0.0, limit - t) for t in flown_s]
    fence = _fence(scenario)
    refused: dict[int, str] = {}
    # The re-plan counts time in the paper's model, which the firmware's flight exceeds (by
    # its braking and turns): each copter's endurance is scaled by the ratio seen, at most
    # twice, before an orphan is given up for it.
    scale = [1.0] * len(flying)
    rescaled = [0] * len(flying)
    while True:
        model_endurance = (
            None if endurance is None else [e * f for e, f in zip(endurance, scale, strict=True)]
        )
        pending = [g for g in orphans if g not in refused]
        result = replan(problem, flying, pending, model_endurance)
        for g in result.unreachable:
            refused.setdefault(g, ENDURANCE)
        missions = replan_missions(scenario, firmware, result, [f.at_m for f in flying])
        dropped = False
        for k, mission in enumerate(missions.missions):
            taken = set(result.taken[k])
            if not taken:
                continue
            route = sensor_order(result.legs[k])
            blamed = False
            for breach in _breaches(scenario, mission, fence):
                # Blamed on the sensor of its route nearest the point: a copter's own were
                # checked before it flew (and its own route is never given up).
                spot = np.array([breach.east_m, breach.north_m])
                nearest = min(route, key=lambda g: float(np.hypot(*(problem.xy_m[g] - spot))))
                if nearest in taken and nearest not in refused:
                    refused[nearest] = f"its visit would break {breach.text.split(':', 1)[0]}"
                    blamed = True
            expected_s = missions.expected_time_s[k]
            if not blamed and endurance is not None and expected_s > endurance[k]:
                if rescaled[k] < 2:
                    rescaled[k] += 1
                    scale[k] = min(scale[k], result.time_s[k] / expected_s)
                else:
                    far = max(taken, key=lambda g: float(np.hypot(*problem.xy_m[g])))
                    refused[far] = ENDURANCE
                blamed = True
            dropped = dropped or blamed
        if not dropped:
            unreachable = tuple(sorted(refused))
            return LimitedReplan(
                replace(result, unreachable=unreachable),
                missions,
                tuple((g, refused[g]) for g in unreachable),
            )
