"""Dive depths chosen on the routes as flown (planning/depths.py), against brute force."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ftpgcs.bench import compare
from ftpgcs.planning import depths
from ftpgcs.planning.evaluate import evaluate
from ftpgcs.planning.flown import flown_times_s
from ftpgcs.planning.plan import LegKind
from ftpgcs.planning.problem import FlightRules, Problem, Radio
from ftpgcs.planning.radio import leg_data
from ftpgcs.planning.route import Stop, legs_for
from ftpgcs.planning.solve import certify
from ftpgcs.scenario import load_scenario

from .conftest import make_problem

HOVER_RADIO = Radio(range_m=100.0, bandwidth=0.05, ref_snr_db=80.0, path_loss_exponent=3.0)
SUITE = Path(__file__).parents[1] / "missions" / "bench"


def _hover_field(vertical_speed_m_s: float, rules: FlightRules | None = None) -> Problem:
    xy = [(400.0, 0.0), (0.0, 500.0), (-450.0, -100.0)]
    problem = make_problem(
        xy, [30.0, 12.0, 3.0], radio=HOVER_RADIO, vertical_speed_m_s=vertical_speed_m_s
    )
    return problem.with_flight(rules or FlightRules())


def _brute_force_s(problem: Problem, rho: np.ndarray, need: np.ndarray) -> np.ndarray:
    fleet = problem.fleet
    grid = np.linspace(fleet.min_alt_m, fleet.cruise_alt_m, 20_001)
    dive, hover = depths._parts_s(problem, rho, need, np.broadcast_to(grid, (len(rho), len(grid))))
    # A visit keeps a hover to stop at (a hover point without one is flown through).
    return np.asarray(np.where(hover >= depths._MARGIN_S, dive + hover, np.inf).min(axis=1))


def test_the_vertical_legs_gather_what_the_evaluator_says() -> None:
    problem = _hover_field(0.5)
    x, y = problem.xy_m[0] + (7.0, 0.0)
    h, vh = problem.fleet.cruise_alt_m, problem.fleet.vertical_speed_m_s
    for alt in (10.0, 33.3, 59.0):
        got = depths._vertical_data(problem, np.array([7.0]), np.array([[alt]]))[0, 0]
        one_way = leg_data(
            (x, y, h), (x, y, alt), (h - alt) / vh, problem.xy_m[:1], problem.radio,
            problem.disk_radius_m, problem.fleet.min_alt_m, h,
        )[0]  # fmt: skip
        assert got == pytest.approx(2 * one_way, rel=1e-9)


@pytest.mark.parametrize("vertical_speed_m_s", [2.0, 0.5, 0.2])
def test_the_search_finds_the_least_time_of_a_fine_grid(vertical_speed_m_s: float) -> None:
    # For the three heavy visits, at 2 m/s diving all the way pays (the optimum is h0); at
    # 0.5 and 0.2 m/s it lies between h0 and h, where PPSA's grid and the range's ends miss it.
    problem = _hover_field(vertical_speed_m_s)
    rho = np.array([0.0, 5.0, 40.0, 0.0, 60.0])
    need = np.array([30.0, 30.0, 30.0, 3.0, 0.5])
    current = np.full(len(rho), problem.fleet.min_alt_m)
    best = depths.best_altitudes_m(problem, rho, need, current)
    dive, hover = depths._parts_s(problem, rho, need, best[:, None])
    assert np.all(dive[:, 0] + hover[:, 0] <= _brute_force_s(problem, rho, need) + 1e-4)
    interior = (best > problem.fleet.min_alt_m + 1) & (best < problem.fleet.cruise_alt_m - 1)
    assert interior[:3].all() == (vertical_speed_m_s < 1.0)


def test_with_whole_second_hovers_a_visit_dives_less_into_the_same_held_time() -> None:
    rules = FlightRules(acceptance_radius_m=2.0, min_stop_s=1.0, hover_step_s=1.0)
    problem = _hover_field(2.0, rules)
    rho, need = np.array([0.0, 3.0]), np.array([30.0, 21.7])
    free = depths._continuous_best_m(problem, rho, need)
    best = depths.best_altitudes_m(problem, rho, need, free)
    free_hover = depths._hover_s(problem, rho, need, free)
    hover = depths._hover_s(problem, rho, need, best)
    # Shallower, the hover still fits in the same whole seconds, with the margin to spare.
    assert np.all(best > free + 0.05)
    assert np.array_equal(np.ceil(hover), np.ceil(free_hover))
    assert np.all(hover <= np.ceil(free_hover) - depths._MARGIN_S + 1e-6)


def test_settled_routes_collect_everything_and_fly_no_longer() -> None:
    rules = FlightRules(acceptance_radius_m=2.0, min_stop_s=1.0, hover_step_s=1.0)
    problem = _hover_field(2.0, rules).with_position_error(2.5)
    routes = [
        [Stop(380.0, 0.0, 0, 10.0, 60.0), Stop(0.0, 470.0, 1, 10.0, 20.0)],
        [Stop(-420.0, -95.0, 2, 10.0, 5.0)],
    ]
    settled = depths.settle_depths(problem, routes)
    before = flown_times_s(problem, [legs_for(r, problem.fleet) for r in routes])
    after = flown_times_s(problem, [legs_for(r, problem.fleet) for r in settled])
    assert max(after) < max(before) and sum(after) < sum(before)
    pairs = zip(routes, settled, strict=True)
    changed = [(a, b) for r, s in pairs for a, b in zip(r, s, strict=True) if a != b]
    assert changed and all((b.hover_alt_m or 60.0) > (a.hover_alt_m or 60.0) for a, b in changed)
    plan = certify(problem, "vrp", settled, 0.0)
    assert evaluate(problem, plan).all_collected
    assert not plan.notes  # no hover came out longer than the settled visit expects
    # Each settled visit's hover, fitted by the evaluator, still fits in its whole seconds.
    moved = {b.sensor for _, b in changed}
    hovers = [
        leg.hover_s
        for v in plan.vehicles
        for leg in v.legs
        if leg.kind is LegKind.HOVER and leg.sensor in moved
    ]
    assert hovers and all(h % 1.0 <= 1.0 - 0.9 * depths._MARGIN_S for h in hovers)


def test_the_default_planner_beats_ftpm_on_a_hover_heavy_field_by_settled_depths() -> None:
    # hover-n50-m1: one copter, and FTPM's tour is the shortest there is; with every dive
    # settled for ArduCopter's whole-second hovers the missions as built are shorter.
    scenario = load_scenario(SUITE / "hover-n50-m1-i0.toml")
    ftpm = compare.fly(scenario, "ftpm", 2.5)
    vrp = compare.fly(scenario, "vrp", 2.5)
    assert ftpm.ok and vrp.ok, (ftpm.error, vrp.error)
    assert vrp.e_max_s < ftpm.e_max_s * 0.999
