"""FTPSA and FTPM: feasible on random fields, within the theorems' bounds, and as the paper cuts."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ftpgcs.planning.evaluate import evaluate
from ftpgcs.planning.ftpsa import EDGE_MARGIN_M, ftpsa_tour
from ftpgcs.planning.plan import LegKind
from ftpgcs.planning.pps import pps_lower_bound, ppsa, uniform_grid
from ftpgcs.planning.solve import plan_ftpm, plan_ftpsa
from tests.conftest import make_problem, random_field

VF, VH, H = 10.0, 2.0, 60.0


def _random_problem(seed: int, n: int, m: int, big_data: bool):
    rng = np.random.default_rng(seed)
    xy = random_field(rng, n, size_m=1800.0)
    data = rng.uniform(20.0, 400.0, n) if big_data else rng.uniform(1.0, 3.0, n)
    return make_problem(xy, data, vehicles=m)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 100_000), st.integers(1, 25), st.integers(1, 7), st.booleans())
def test_every_sensors_data_is_collected_and_the_moves_are_legal(
    seed: int, n: int, m: int, big_data: bool
) -> None:
    p = _random_problem(seed, n, m, big_data)
    plan = plan_ftpm(p)
    result = evaluate(p, plan)
    assert result.all_collected, result.short
    assert result.violations == ()
    assert plan.notes == ()  # the in-flight estimate was low enough: nothing needed repair
    assert len(plan.vehicles) == m
    assert [v.predicted_time_s for v in plan.vehicles] == pytest.approx(result.vehicle_time_s)
    # Hovers follow formula (14): never longer than PPSA's (which counts flight data low),
    # and a sensor with a hover gets exactly its data, not more.
    hover = np.zeros(n)
    for v in plan.vehicles:
        for leg in v.hovers():
            hover[leg.sensor] += leg.hover_s
    assert np.all(hover <= ppsa(p).hover_s * (1 + 1e-5) + 1e-9)
    hovered = hover > 0
    assert result.total[hovered] == pytest.approx(p.data[hovered], rel=1e-5)
    assert plan.lower_bound_s <= plan.max_time_s + 1e-9
    # Theorem 4: E <= (3 + eps) E* + 3r/v_f; with E* >= our lower bound, eps = 0 is asserted.
    assert plan.max_time_s <= 3 * plan.lower_bound_s + 3 * p.disk_radius_m / VF


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 100_000), st.integers(1, 20), st.booleans())
def test_theorem_3_ftpsa_is_within_twice_the_optimum_plus_r_over_vf(
    seed: int, n: int, big_data: bool
) -> None:
    p = _random_problem(seed, n, 1, big_data)
    plan = plan_ftpsa(p)
    assert evaluate(p, plan).all_collected
    assert plan.max_time_s <= 2 * plan.lower_bound_s + p.disk_radius_m / VF


def test_one_vehicle_ftpm_is_ftpsa(small_problem) -> None:
    single = small_problem.with_vehicles(1)
    a, b = plan_ftpsa(single), plan_ftpm(single)
    assert a.vehicles[0].legs == b.vehicles[0].legs
    assert a.max_time_s == b.max_time_s


def test_a_lone_sensor_is_flown_straight_out_and_back() -> None:
    # The optimum is known: fly to the nearest point of the disk, PPS, fly back.
    p = make_problem([(600.0, 800.0)], [250.0])
    r = p.disk_radius_m
    plan = plan_ftpsa(p)
    pps = ppsa(p)
    # FTPSA flies PPSA's path; its hover shrinks to what the real path leaves (formula 14).
    as_ppsa_says = 2 * H / VH + 2 * (1000.0 - r) / VF + pps.time_s[0]
    assert as_ppsa_says - pps.hover_s[0] <= plan.max_time_s <= as_ppsa_says + 1e-9
    best_visit = pps_lower_bound(p, uniform_grid(p, 800, 400))[0]
    optimum_at_least = 2 * H / VH + 2 * (1000.0 - r) / VF + best_visit
    assert plan.max_time_s <= optimum_at_least + r / VF  # Theorem 2 inside Theorem 3


def test_a_big_hover_is_shared_and_stays_within_theorem_4() -> None:
    # One sensor far out with a lot of data: the optimum sends m copters that each gather V/m.
    V, m = 4000.0, 3
    p = make_problem([(0.0, 1500.0)], [V], vehicles=m)
    r = p.disk_radius_m
    plan = plan_ftpm(p)
    assert evaluate(p, plan).all_collected
    hovering = [v for v in plan.vehicles if v.hovers()]
    assert len(hovering) == m
    share = make_problem([(0.0, 1500.0)], [V / m])
    optimum_at_least = (
        2 * H / VH
        + 2 * (1500.0 - r) / VF
        + pps_lower_bound(share, uniform_grid(share, 800, 400))[0]
    )
    assert plan.max_time_s <= 3 * optimum_at_least + 3 * r / VF
    # FTPM cuts at equal virtual length; only the climbs and the legs to the base differ.
    times = [v.predicted_time_s for v in plan.vehicles]
    assert max(times) - min(times) < 2 * (1500.0 + H / VH * VF) / VF


def test_cuts_in_a_dive_move_to_the_visit_so_the_hovering_copter_dives() -> None:
    p = make_problem([(0.0, 400.0), (0.0, 1200.0)], [3000.0, 3000.0], vehicles=4)
    plan = plan_ftpm(p)
    for v in plan.vehicles:
        kinds = [leg.kind for leg in v.legs]
        for j, kind in enumerate(kinds):
            if kind is LegKind.HOVER and v.legs[j].start[2] < H:
                assert kinds[j - 1] is LegKind.DIVE and kinds[j + 1] is LegKind.CLIMB


def test_ftpsa_hovers_lie_on_the_radius_from_the_entry_point() -> None:
    p = _random_problem(7, 12, 1, True)
    tour = ftpsa_tour(p)
    r = p.disk_radius_m
    for stop in tour.stops:
        i = stop.sensor
        b, c = tour.entry_m[i], p.xy_m[i]
        assert math.dist(b, c) == pytest.approx(r, abs=1e-6)
        q = np.array([stop.east_m, stop.north_m])
        # q is depth_m along b -> centre, but at least EDGE_MARGIN_M inside the circle.
        depth = max(tour.pps.depth_m[i], EDGE_MARGIN_M)
        assert math.dist(b, q) == pytest.approx(depth, abs=1e-6)
        assert math.dist(b, q) + math.dist(q, c) == pytest.approx(r, abs=1e-6)
