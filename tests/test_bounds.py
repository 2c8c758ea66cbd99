"""Lower bounds: provable ones never exceed a feasible plan; the paper's can."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ftpgcs.planning.bounds import lower_bound_s, mst_length, paper_lower_bound_s
from ftpgcs.planning.pps import ppsa
from ftpgcs.planning.solve import plan_ftpm, plan_ftpsa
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
