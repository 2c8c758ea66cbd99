"""Lower bounds: provable ones never exceed a feasible plan; the paper's can."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ftpgcs.planning.bounds import (
    lower_bound_s,
    mst_length,
    pair_bound_s,
    paper_lower_bound_s,
    reach_bound_s,
)
from ftpgcs.planning.pps import ppsa
from ftpgcs.planning.solve import plan_ftpm, plan_ftpsa, plan_vrp
from tests.conftest import make_problem, random_field


def test_mst_of_a_square_and_of_collinear_points() -> None:
    square = np.array([[0, 0], [0, 1], [1, 1], [1, 0], [0.5, 0.5]], dtype=float)
    assert mst_length(square) == pytest.approx(4 * np.sqrt(0.5))
    line = np.array([[0, 0], [1, 0], [2, 0], [3, 0], [5, 0]], dtype=float)  # Delaunay fails
    assert mst_length(line) == pytest.approx(5.0)
    # Disks of radius 1: gaps are distance - 2, never below 0 (touching or closer disks).
    spread = np.array([[0, 0], [3, 0], [6, 0], [10, 0], [11, 0]], dtype=float)
    assert mst_length(spread, shift_m=2.0) == pytest.approx(1 + 1 + 2 + 0)


def test_a_depot_joins_with_its_own_offset() -> None:
    pts = np.array([[0, 0], [10, 0], [10, 4]], dtype=float)  # row 0 is the depot
    # depot - disk gap 10 - 1 = 9; disk - disk gap 4 - 2 = 2.
    assert mst_length(pts, offset=1.0, shift_m=2.0) == pytest.approx(11.0)


def test_reach_bound_for_a_lone_far_sensor() -> None:
    p = make_problem([(3000.0, 0.0)], [1.0], vehicles=4)
    assert lower_bound_s(p) == pytest.approx(2 * 60 / 2 + 2 * (3000 - 80) / 10, rel=1e-3)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 100_000), st.integers(1, 30), st.integers(1, 9))
def test_the_provable_bound_is_below_every_plan(seed: int, n: int, m: int) -> None:
    rng = np.random.default_rng(seed)
    p = make_problem(random_field(rng, n), rng.uniform(1, 300, n), vehicles=m)
    plan = plan_ftpm(p)
    assert 0 < plan.lower_bound_s <= plan.max_time_s


def test_the_papers_bound_is_not_a_bound_when_disks_crowd_around_the_base() -> None:
    # Six touching disks on a hexagon around the base: a tour of their inner edges is much
    # shorter than the MST of their centres, so Section VI's "lower bound" exceeds a plan
    # we can fly (both in the paper's model, i.e. without take-off and landing).
    angles = np.arange(6) * np.pi / 3
    xy = 160.0 * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    p = make_problem(xy, [0.01] * 6)
    plan = plan_ftpsa(p)
    flown_in_paper_model = plan.max_time_s - 2 * 60 / 2
    assert paper_lower_bound_s(p, ppsa(p).time_s) > flown_in_paper_model
    assert plan.lower_bound_s <= plan.max_time_s


def test_the_pair_bound_of_three_far_sensors_for_two_copters_is_flown() -> None:
    # Two copters, three sensors 1 km out: one copter must take two of them. The cheapest
    # two are east and north, 920 + (1414.2 - 160) + 920 m of flight: 369.4 s with the climbs,
    # where the reach bound says 244 s. The plan flies just that.
    p = make_problem([(1000.0, 0.0), (-1000.0, 0.0), (0.0, 1000.0)], [0.01] * 3, vehicles=2)
    expected = 2 * 60 / 2 + (920 + (1000 * np.sqrt(2) - 160) + 920) / 10
    assert pair_bound_s(p) == pytest.approx(expected, rel=1e-9)
    assert reach_bound_s(p) == pytest.approx(2 * 60 / 2 + 2 * 920 / 10)
    assert lower_bound_s(p) == pytest.approx(expected, rel=1e-9)
    plan = plan_vrp(p)
    assert expected <= plan.max_time_s <= 1.01 * expected


def test_the_pair_bound_needs_more_sensors_than_copters() -> None:
    p = make_problem([(1000.0, 0.0), (-1000.0, 0.0)], [0.01] * 2, vehicles=2)
    assert pair_bound_s(p) == 0.0
    assert lower_bound_s(p) == pytest.approx(reach_bound_s(p))


@settings(max_examples=10, deadline=None)
@given(st.integers(0, 100_000), st.integers(2, 25), st.integers(1, 6))
def test_the_pair_bound_is_below_the_default_planners_plan(seed: int, n: int, m: int) -> None:
    rng = np.random.default_rng(seed)
    p = make_problem(random_field(rng, n), rng.uniform(0.1, 3, n), vehicles=m)
    assert pair_bound_s(p) <= plan_vrp(p).max_time_s * (1 + 1e-9)
