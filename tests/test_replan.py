"""Re-planning in flight (planning/replan.py): the copters still flying take over a lost one's
sensors from where they are, and between them collect every sensor still to collect."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from ftpgcs.items import Firmware, MavCmd
from ftpgcs.limits import ENDURANCE, replan_within_limits
from ftpgcs.mission import planning_problem, replan_missions
from ftpgcs.planning.evaluate import collected_mask, evaluate
from ftpgcs.planning.plan import FlightPlan, Leg, LegKind, sensor_order
from ftpgcs.planning.problem import Problem
from ftpgcs.planning.replan import Flying, replan
from ftpgcs.planning.solve import plan
from ftpgcs.scenario import Scenario, load_scenario
from ftpgcs.validation import validate_mission

FIELD = Path(__file__).resolve().parents[1] / "missions" / "fig7-n30-m5.toml"


@pytest.fixture(scope="module")
def planned() -> tuple[Problem, FlightPlan, list[list[int]]]:
    problem = load_scenario(FIELD).problem
    flight = plan(problem, "vrp")
    return problem, flight, [sensor_order(v.legs) for v in flight.vehicles]


def _collected_by_the_new_legs(
    problem: Problem, legs: tuple[tuple[Leg, ...], ...], sensors: list[int]
) -> None:
    # Judged afresh by the evaluator on the whole field, not by the re-plan's own numbers.
    flown = evaluate(problem, [list(v) for v in legs])
    got = collected_mask(flown.total, flown.required)
    missing = [problem.sensors[i].id for i in sensors if not got[i]]
    assert missing == []


def test_a_copter_lost_at_the_start_leaves_its_sensors_to_the_others(
    planned: tuple[Problem, FlightPlan, list[list[int]]],
) -> None:
    problem, _, routes = planned
    h = problem.fleet.cruise_alt_m
    flying = [Flying(k + 1, (0.0, 0.0, h), tuple(r)) for k, r in enumerate(routes) if k != 1]
    result = replan(problem, flying, routes[1])
    assert result.vehicles == (1, 3, 4, 5)
    assert sorted(i for taken in result.taken for i in taken) == sorted(routes[1])
    _collected_by_the_new_legs(problem, result.legs, list(range(problem.n)))
    for legs in result.legs:
        assert legs[0].start == (0.0, 0.0, h)
        assert legs[-1].kind is LegKind.LAND and legs[-1].end == (0.0, 0.0, 0.0)
    # No worse than planning the four of them afresh from the base, by more than a little:
    # their own routes are kept unless moving a visit pays.
    fresh = plan(problem.with_vehicles(4), "vrp")
    assert result.max_time_s <= 1.05 * fresh.max_time_s


def test_copters_half_way_round_finish_their_own_and_the_lost_ones_sensors(
    planned: tuple[Problem, FlightPlan, list[list[int]]],
) -> None:
    problem, _, routes = planned
    h = problem.fleet.cruise_alt_m
    flying, still = [], list(routes[1])
    for k, route in enumerate(routes):
        if k == 1:
            continue
        half = len(route) // 2
        x, y = problem.xy_m[route[half]]
        flying.append(Flying(k + 1, (float(x), float(y), h), tuple(route[half:])))
        still += route[half:]
    result = replan(problem, flying, routes[1])
    assert sorted(result.sensors) == sorted(still)
    _collected_by_the_new_legs(problem, result.legs, still)
    done_already = {i for k, r in enumerate(routes) if k != 1 for i in r[: len(r) // 2]}
    visited = {leg.sensor for legs in result.legs for leg in legs if leg.sensor is not None}
    assert not visited & done_already  # nobody goes back for what is in already
    for f, legs in zip(flying, result.legs, strict=True):
        assert legs[0].start == f.at_m  # on from where it is (a 0 s hover where it is at one)


def test_a_copter_below_the_cruise_altitude_climbs_first_and_one_with_nothing_goes_home(
    planned: tuple[Problem, FlightPlan, list[list[int]]],
) -> None:
    problem, _, routes = planned
    h = problem.fleet.cruise_alt_m
    x, y = problem.xy_m[routes[0][0]]
    diving = Flying(1, (float(x), float(y), 20.0), tuple(routes[0]))
    idle = Flying(3, (300.0, -200.0, h), ())
    result = replan(problem, [diving, idle], [])
    first = result.legs[0][0]
    assert first.kind is LegKind.CLIMB and first.start == (float(x), float(y), 20.0)
    assert first.end == (float(x), float(y), h)
    kinds = [leg.kind for leg in result.legs[1]]
    assert kinds == [LegKind.RETURN, LegKind.LAND]
    assert result.time_s[1] == pytest.approx(np.hypot(300.0, 200.0) / 10.0 + h / 2.0)


def test_nothing_left_to_collect_sends_everyone_home() -> None:
    problem = load_scenario(FIELD).problem
    result = replan(problem, [Flying(2, (100.0, 0.0, 60.0))], [])
    assert [leg.kind for leg in result.legs[0]] == [LegKind.RETURN, LegKind.LAND]
    assert result.sensors == () and result.max_time_s == pytest.approx(10.0 + 30.0)


def test_a_sensor_cannot_be_ahead_of_two_copters() -> None:
    problem = load_scenario(FIELD).problem
    with pytest.raises(ValueError, match="ahead of two copters"):
        replan(problem, [Flying(1, (0, 0, 60), (3,)), Flying(2, (0, 0, 60), (3,))], [])
    with pytest.raises(ValueError, match="at least one copter"):
        replan(problem, [], [1])


def test_orphans_beyond_the_copters_endurance_are_named_not_flown(
    planned: tuple[Problem, FlightPlan, list[list[int]]],
) -> None:
    problem, _, routes = planned
    h = problem.fleet.cruise_alt_m
    flying = [Flying(k + 1, (0.0, 0.0, h), tuple(r)) for k, r in enumerate(routes) if k != 1]
    free = replan(problem, flying, routes[1])
    # Each copter may fly what its own route takes and 10 s more: not all orphans fit.
    own = replan(problem, flying, [])
    limits = [t + 10.0 for t in own.time_s]
    tight = replan(problem, flying, routes[1], endurance_s=limits)
    assert tight.unreachable and set(tight.unreachable) <= set(routes[1])
    assert all(t <= limit for t, limit in zip(tight.time_s, limits, strict=True))
    assert not set(tight.unreachable) & set(tight.sensors)
    _collected_by_the_new_legs(problem, tight.legs, list(tight.sensors))
    assert free.unreachable == () and tight.max_time_s <= max(limits)


@pytest.mark.parametrize("firmware", list(Firmware))
def test_a_replan_becomes_missions_from_mid_air_that_pass_the_robustness_check(
    firmware: Firmware,
) -> None:
    scenario = load_scenario(FIELD)
    problem = planning_problem(scenario, firmware)
    flight = plan(problem, "vrp")
    routes = [sensor_order(v.legs) for v in flight.vehicles]
    h = problem.fleet.cruise_alt_m
    flying = []
    for k, route in enumerate(routes):
        if k == 1:
            continue
        x, y = problem.xy_m[route[len(route) // 2]]
        # Mid-dive, a little off its visit point.
        flying.append(
            Flying(k + 1, (float(x) + 5, float(y) - 3, h - 7), tuple(route[len(route) // 2 :]))
        )
    result = replan(problem, flying, routes[1])
    missions = replan_missions(scenario, firmware, result, [f.at_m for f in flying])
    assert [m.vehicle for m in missions.missions] == [1, 3, 4, 5]
    assert missions.robust.all_collected
    for mission, f in zip(missions.missions, flying, strict=True):
        validate_mission(mission, f"vehicle {mission.vehicle}")
        commands = [i.command for i in mission.flight_items]
        assert MavCmd.NAV_TAKEOFF not in commands and commands[-1] == MavCmd.NAV_LAND
        # Straight up to the cruise altitude first, above where it is.
        first = next(i for i in mission.flight_items if i.command == MavCmd.NAV_WAYPOINT)
        east, north, _ = scenario.frame.to_local(first.lat_deg, first.lon_deg)
        assert (east, north, first.z) == pytest.approx((f.at_m[0], f.at_m[1], h), abs=0.02)


def _lost_second_copter(scenario: Scenario) -> tuple[list[Flying], list[int], list[float]]:
    """Copters 1, 3, 4, 5 at the base at cruise altitude, 2 lost with all its sensors (FTPM's
    routes: fixed by the paper, where the default planner's may change)."""
    problem = planning_problem(scenario, Firmware.ARDUPILOT)
    routes = [sensor_order(v.legs) for v in plan(problem, "ftpm").vehicles]
    h = problem.fleet.cruise_alt_m
    flying = [Flying(k + 1, (0.0, 0.0, h), tuple(r)) for k, r in enumerate(routes) if k != 1]
    return flying, routes[1], [30.0] * len(flying)


def test_a_replan_keeps_to_the_fence_and_names_what_it_leaves_out() -> None:
    scenario = load_scenario(FIELD)
    flying, orphans, flown = _lost_second_copter(scenario)
    free = replan_within_limits(scenario, Firmware.ARDUPILOT, flying, orphans, flown)
    assert free.refused == ()
    # A fence short of the farthest orphan's disk: everything beyond a line across the way
    # to it, just before its disk, is out (as if that corner were closed now).
    problem = scenario.problem
    far = max(orphans, key=lambda g: float(np.hypot(*problem.xy_m[g])))
    u = problem.xy_m[far] / np.hypot(*problem.xy_m[far])
    w = np.array([-u[1], u[0]])
    cut_m = float(np.hypot(*problem.xy_m[far])) - problem.disk_radius_m - 1.0
    corners_m = [a * u + b * w for a, b in ((-5e3, -5e3), (cut_m, -5e3), (cut_m, 5e3), (-5e3, 5e3))]
    fence = tuple(scenario.frame.on_field(x, y) for x, y in corners_m)
    fenced = replace(scenario, limits=replace(scenario.limits, fence_polygon=fence))
    limited = replan_within_limits(fenced, Firmware.ARDUPILOT, flying, orphans, flown)
    refused = dict(limited.refused)
    assert far in refused and all(
        why == "its visit would break limits.fence_polygon" for why in refused.values()
    )
    # Those left out reach past the cut; those wholly inside the fence are all flown.
    along = {g: float(problem.xy_m[g] @ u) for g in orphans}
    r = problem.disk_radius_m
    assert all(along[g] + r > cut_m for g in refused)
    inside = [g for g in orphans if along[g] + r < cut_m]
    assert inside and not set(inside) & set(refused)
    assert set(inside) <= {g for taken in limited.result.taken for g in taken}
    assert set(limited.result.unreachable) == set(refused)


def test_a_replan_keeps_to_the_endurance_as_the_firmware_flies_it() -> None:
    scenario = load_scenario(FIELD)
    flying, orphans, flown = _lost_second_copter(scenario)
    free = replan_within_limits(scenario, Firmware.ARDUPILOT, flying, orphans, flown)
    longest = max(free.missions.expected_time_s)
    # What is left of the endurance after 30 s flown: 10 s less than the free re-plan needs.
    tight = replace(
        scenario, limits=replace(scenario.limits, max_flight_time_s=30.0 + longest - 10)
    )
    limited = replan_within_limits(tight, Firmware.ARDUPILOT, flying, orphans, flown)
    assert limited.refused and all(why == ENDURANCE for _, why in limited.refused)
    # Every copter that took an orphan keeps to what is left (one with only its own route
    # keeps it: that was checked against the limit before it flew).
    times = limited.missions.expected_time_s
    took = [t for t, taken in zip(times, limited.result.taken, strict=True) if taken]
    assert took and max(took) <= longest - 10
    assert {g for g, _ in limited.refused} <= set(orphans)
