"""The balanced split: optimal among contiguous splits of the tour, and never worse than FTPM."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ftpgcs.planning.balanced import _times, balanced_split
from ftpgcs.planning.evaluate import evaluate
from ftpgcs.planning.ftpsa import ftpsa_tour
from ftpgcs.planning.solve import plan_balanced, plan_ftpm
from tests.conftest import make_problem, random_field


def _route_time(tour, problem, i: int, j: int) -> float:
    out, back, step, visit = _times(tour, problem)
    fixed = 2 * problem.fleet.cruise_alt_m / problem.fleet.vertical_speed_m_s
    return fixed + out[i] + step[i:j].sum() + visit[i : j + 1].sum() + back[j]


@pytest.mark.parametrize("seed", range(8))
def test_the_split_is_the_best_contiguous_one(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n, m = int(rng.integers(2, 8)), int(rng.integers(1, 4))
    p = make_problem(random_field(rng, n, 1500.0), rng.uniform(1, 400, n), vehicles=m)
    tour = ftpsa_tour(p)
    routes = balanced_split(tour, p, m)
    assert len(routes) == m
    assert [s.sensor for r in routes for s in r] == [s.sensor for s in tour.stops]
    bounds, start = [], 0
    for r in routes:
        if r:
            bounds.append((start, start + len(r) - 1))
            start += len(r)
    got = max(_route_time(tour, p, i, j) for i, j in bounds)
    best = np.inf
    for k in range(1, min(m, n) + 1):  # every way to cut n visits into k pieces
        for cuts in itertools.combinations(range(1, n), k - 1):
            edges = [0, *cuts, n]
            worst = max(_route_time(tour, p, a, b - 1) for a, b in itertools.pairwise(edges))
            best = min(best, worst)
    assert got == pytest.approx(best, rel=1e-6)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 100_000), st.integers(1, 30), st.integers(1, 9), st.booleans())
def test_never_worse_than_ftpm_and_every_byte_in(seed: int, n: int, m: int, big: bool) -> None:
    rng = np.random.default_rng(seed)
    data = rng.uniform(50, 3000, n) if big else rng.uniform(1, 3, n)
    p = make_problem(random_field(rng, n, 2000.0), data, vehicles=m)
    balanced, ftpm = plan_balanced(p), plan_ftpm(p)
    assert balanced.max_time_s <= ftpm.max_time_s + 1e-9
    result = evaluate(p, balanced)
    assert result.all_collected and result.violations == ()
    assert balanced.lower_bound_s <= balanced.max_time_s


def test_a_hover_too_long_for_one_copter_keeps_ftpms_shared_hover() -> None:
    # One sensor far out with far more data than the others: FTPM shares its hover among the
    # copters, which no split at visit boundaries can do; balanced keeps FTPM's plan then.
    p = make_problem([(0.0, 1500.0), (600.0, 0.0)], [20_000.0, 1.0], vehicles=3)
    balanced, ftpm = plan_balanced(p), plan_ftpm(p)
    assert balanced.max_time_s == pytest.approx(ftpm.max_time_s)
    assert any("FTPM's split" in note for note in balanced.notes)
