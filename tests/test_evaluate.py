"""The evaluator on hand-made legs: times, data, shortfalls and forbidden moves."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from ftpgcs.planning.evaluate import evaluate
from ftpgcs.planning.plan import Leg, LegKind
from ftpgcs.planning.problem import Problem
from ftpgcs.planning.radio import leg_data, rate
from ftpgcs.planning.solve import plan_balanced
from tests.conftest import PAPER_RADIO, make_problem, random_field

H = 60.0


def _out_and_back(x: float, hover_s: float, dive_to: float | None = None) -> list[Leg]:
    top = (x, 0.0, H)
    legs = [
        Leg(LegKind.TAKEOFF, (0, 0, 0), (0, 0, H)),
        Leg(LegKind.TRANSIT, (0, 0, H), top),
    ]
    at = top
    if dive_to is not None:
        at = (x, 0.0, dive_to)
        legs.append(Leg(LegKind.DIVE, top, at, sensor=0))
    legs.append(Leg(LegKind.HOVER, at, at, hover_s=hover_s, sensor=0))
    if dive_to is not None:
        legs.append(Leg(LegKind.CLIMB, at, top, sensor=0))
    legs += [Leg(LegKind.RETURN, top, (0, 0, H)), Leg(LegKind.LAND, (0, 0, H), (0, 0, 0))]
    return legs


def test_times_and_data_of_a_simple_mission() -> None:
    p = make_problem([(1000.0, 0.0)], [50.0])
    legs = _out_and_back(1000.0, hover_s=4.0, dive_to=20.0)
    result = evaluate(p, [legs])
    # 30 s up, 100 s out, 20 s dive, 4 s hover, 20 s climb, 100 s back, 30 s down.
    assert result.vehicle_time_s == pytest.approx((304.0,))
    transit = quad(lambda x: float(rate(math.hypot(x, H), PAPER_RADIO)), 0, 80)[0] / 10
    vertical = quad(lambda z: float(rate(z, PAPER_RADIO)), 20, 60)[0] / 2
    hover = float(rate(20.0, PAPER_RADIO)) * 4
    assert result.total[0] == pytest.approx(2 * transit + 2 * vertical + hover, rel=1e-9)
    assert result.all_collected


def test_a_short_mission_names_the_sensor() -> None:
    p = make_problem([(1000.0, 0.0), (0.0, 1000.0)], [500.0, 1.0])
    result = evaluate(p, [_out_and_back(1000.0, hover_s=0.1)])
    assert result.short == [0, 1]
    assert 0 < result.fraction[0] < 1 and result.fraction[1] == 0


def test_forbidden_moves_are_reported() -> None:
    p = make_problem([(1000.0, 0.0)], [1.0])
    legs = [
        Leg(LegKind.TAKEOFF, (0, 0, 0), (0, 0, H)),
        Leg(LegKind.TRANSIT, (0, 0, H), (500.0, 0.0, 30.0)),  # diagonal
        Leg(LegKind.DIVE, (500.0, 0.0, H), (500.0, 0.0, 30.0)),  # outside any disk
        Leg(LegKind.DIVE, (1000.0, 0.0, H), (1000.0, 0.0, 5.0)),  # below h0
    ]
    problems = evaluate(p, [legs]).violations
    assert any("leg 2" in v and "diagonal" in v for v in problems)
    assert any("leg 3" in v and "outside any data area" in v for v in problems)
    assert any("leg 4" in v and "below the lowest dive altitude" in v for v in problems)


def test_the_fleet_at_once_gives_what_each_leg_gives_alone() -> None:
    # The evaluator integrates every (leg, sensor) pair of the fleet in one go; each leg
    # flown alone through leg_data must give the same data and the same times.
    rng = np.random.default_rng(5)
    p = make_problem(random_field(rng, 40, size_m=2500.0), rng.uniform(1.0, 3.0, 40), 4)
    fleet_legs = [list(v.legs) for v in plan_balanced(p).vehicles]
    result = evaluate(p, fleet_legs)
    f, r = p.fleet, p.disk_radius_m
    for k, legs in enumerate(fleet_legs):
        h0, h = f.min_alt_m, f.cruise_alt_m
        alone = sum(
            leg_data(leg.start, leg.end, leg.duration_s(f), p.xy_m, p.radio, r, h0, h)
            for leg in legs
        )
        assert result.collected[k] == pytest.approx(alone, rel=1e-9, abs=1e-12)
        assert result.vehicle_time_s[k] == sum(leg.duration_s(f) for leg in legs)
    assert result.all_collected and not result.violations


def test_a_vehicle_flown_before_counts_as_if_flown_afresh() -> None:
    # The evaluator remembers the vehicles it has flown: what it answers for a fleet that
    # shares vehicles with earlier ones must be what it answers knowing nothing.
    from ftpgcs.planning.evaluate import _MEMOS

    rng = np.random.default_rng(11)
    p = make_problem(random_field(rng, 14), rng.uniform(1.0, 3.0, 14), vehicles=3)
    fleet = [list(v.legs) for v in plan_balanced(p).vehicles]
    longer = [*fleet[1][:-1], Leg(LegKind.HOVER, fleet[1][-1].start, fleet[1][-1].start, 5.0)]
    asked = [fleet, [fleet[1], fleet[0], fleet[2]], [fleet[0], longer, fleet[2]], fleet[:2]]
    remembered = [evaluate(p, legs) for legs in asked]
    _MEMOS.clear()
    for legs, known in zip(asked, remembered, strict=True):
        fresh = evaluate(p, legs)
        _MEMOS.clear()
        assert known.vehicle_time_s == fresh.vehicle_time_s
        assert np.array_equal(known.collected, fresh.collected)
        assert known.violations == fresh.violations
    assert remembered[2].vehicle_time_s[1] == pytest.approx(fleet_time(p, longer))
    assert remembered[1].vehicle_time_s[:2] == remembered[0].vehicle_time_s[1::-1]


def fleet_time(p: Problem, legs: list[Leg]) -> float:
    return sum(leg.duration_s(p.fleet) for leg in legs)
