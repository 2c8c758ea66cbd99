"""A scenario's [limits], checked on its missions before anything is written or uploaded.

A plan that breaks one is refused (an InputError: exit 2), saying what breaks it and what
would fix it: a vehicle over its endurance names the fleet size that would do, a point out
of the fence or too far names the sensors that lie beyond.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

from shapely.geometry import Point, Polygon

from ftpgcs.errors import InputError
from ftpgcs.items import POSITIONAL, MavCmd
from ftpgcs.mission import Firmware, FleetMissions, planning_problem, scenario_missions
from ftpgcs.planning.solve import plan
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
    limits = scenario.limits
    frame = scenario.frame
    fence = (
        Polygon([(lon, lat) for lat, lon in limits.fence_polygon]) if limits.fence_polygon else None
    )
    for mission in missions.missions:
        for number, item in enumerate(mission.flight_items, start=1):
            if item.command not in POSITIONAL or item.command == MavCmd.NAV_LAND:
                continue
            where = f"vehicle {mission.vehicle} item {number}"
            if limits.max_alt_m is not None and item.z > limits.max_alt_m:
                raise InputError(
                    f"limits.max_alt_m: {where} flies at {item.z:g} m, limit "
                    f"{limits.max_alt_m:g} m: lower fleet.cruise_alt_m"
                )
            east, north, _ = frame.to_local(item.lat_deg, item.lon_deg)
            distance = math.hypot(east, north)
            if limits.max_distance_m is not None and distance > limits.max_distance_m:
                raise InputError(
                    f"limits.max_distance_m: {where} is {distance:,.0f} m from the base, limit "
                    f"{limits.max_distance_m:,.0f} m: {_beyond(scenario, limits.max_distance_m)}"
                )
            if fence is not None and not fence.contains(Point(item.lon_deg, item.lat_deg)):
                raise InputError(
                    f"limits.fence_polygon: {where} at ({item.lat_deg:.7f}, "
                    f"{item.lon_deg:.7f}) is outside the fence: {_outside(scenario, fence)}"
                )
    if limits.max_flight_time_s is not None:
        _check_endurance(scenario, missions, limits.max_flight_time_s, replan)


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
