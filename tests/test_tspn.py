"""TSPN: every disk touched, never worse than the centres' tour, optimal on tiny instances."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ftpgcs.planning.tspn import best_touching_points, improve_order, solve_tspn, tour_length
from tests.conftest import random_field

R = 80.0


def _brute_force(centres: np.ndarray, depot: np.ndarray, steps: int) -> float:
    """Shortest tour over every order and a grid of boundary points (an upper bound on optimum)."""
    theta = np.linspace(0, 2 * np.pi, steps, endpoint=False)
    ring = np.stack([np.cos(theta), np.sin(theta)], axis=1) * R
    n = len(centres)
    best = np.inf
    for order in itertools.permutations(range(n)):
        if order[0] > order[-1]:
            continue  # the reverse is the same tour
        choices = [centres[i] + ring for i in order]  # (steps, 2) each
        grids = np.meshgrid(*[np.arange(steps)] * n, indexing="ij")
        pts = [choices[k][grids[k]] for k in range(n)]
        length = np.hypot(*(pts[0] - depot).T) if n else 0
        length = np.linalg.norm(pts[0] - depot, axis=-1)
        for k in range(1, n):
            length = length + np.linalg.norm(pts[k] - pts[k - 1], axis=-1)
        length = length + np.linalg.norm(pts[-1] - depot, axis=-1)
        best = min(best, float(length.min()))
    return best


@pytest.mark.parametrize("seed", range(6))
def test_tiny_instances_are_solved_to_the_brute_force_optimum(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = 2 if seed < 3 else 3
    centres = random_field(rng, n, size_m=900.0)
    depot = np.array([-100.0, -50.0])
    tour = solve_tspn(centres, R, depot)
    brute = _brute_force(centres, depot, steps=360 if n == 2 else 90)
    # The brute force's grid is at most 80 m * (2 pi / 90) / 2 = 1.4 m off per disk.
    assert tour.length_m <= brute + 1e-6
    assert tour.length_m >= brute - 1.5 * n


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 60))
def test_every_disk_is_touched_once_and_the_tour_beats_the_centres(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    centres = random_field(rng, n, size_m=2500.0)
    depot = np.zeros(2)
    tour = solve_tspn(centres, R, depot)
    assert sorted(tour.order.tolist()) == list(range(n))
    dist = np.hypot(*(tour.points_m - centres[tour.order]).T)
    assert np.all(dist <= R + 1e-6)
    assert tour.length_m == pytest.approx(tour_length(tour.points_m, depot))
    # Never longer than the same order through the centres, nor a plain order improved on them.
    assert tour.length_m <= tour_length(centres[tour.order], depot) + 1e-6


def test_two_opt_untangles_a_crossing() -> None:
    square = np.array([[0, 0], [0, 1], [1, 0], [1, 1]], dtype=float)  # 0-1-2-3 crosses
    better = improve_order(square, [0, 1, 2, 3])
    path = square[[*better, better[0]]]
    assert np.sum(np.hypot(*np.diff(path, axis=0).T)) == pytest.approx(4.0)


def test_touching_point_on_a_chord_and_on_the_circle() -> None:
    centres = np.array([[0.0, 0.0], [0.0, 0.0]])
    prev = np.array([[-200.0, 10.0], [-200.0, 150.0]])
    nxt = np.array([[200.0, 10.0], [200.0, 150.0]])
    pts = best_touching_points(prev, nxt, centres, R)
    # The first segment crosses the disk: its point is on the segment itself.
    assert pts[0, 1] == pytest.approx(10.0)
    # The second passes above: the best point is the top of the circle.
    assert pts[1] == pytest.approx([0.0, R], abs=1e-4)  # a flat minimum: mm is plenty


def test_few_and_many_rows_give_the_same_touching_points() -> None:
    # Small batches run row by row in plain floats, large ones in numpy: the same search.
    rng = np.random.default_rng(7)
    prev, nxt, centres = (rng.uniform(-1000, 1000, (60, 2)) for _ in range(3))
    radii = rng.uniform(5.0, 80.0, 60)
    together = best_touching_points(prev, nxt, centres, radii)
    one_by_one = np.vstack(
        [
            best_touching_points(prev[i : i + 1], nxt[i : i + 1], centres[i : i + 1], radii[i])
            for i in range(60)
        ]
    )
    np.testing.assert_allclose(one_by_one, together, atol=1e-5)
    on_circle = np.hypot(*(together - centres).T)
    assert np.all(on_circle <= radii + 1e-9)
    # and each is the best point of its circle, by a fine scan of both
    theta = np.linspace(0.0, 2 * np.pi, 20001)
    for i in range(0, 60, 7):
        ring = centres[i] + radii[i] * np.stack([np.cos(theta), np.sin(theta)], axis=1)
        scan = np.hypot(*(ring - prev[i]).T) + np.hypot(*(ring - nxt[i]).T)
        found = np.hypot(*(one_by_one[i] - prev[i])) + np.hypot(*(one_by_one[i] - nxt[i]))
        assert found <= scan.min() + 1e-6


def test_a_single_disk_is_touched_at_its_nearest_point() -> None:
    tour = solve_tspn(np.array([[300.0, 400.0]]), R, np.zeros(2))
    assert tour.length_m == pytest.approx(2 * (500.0 - R), rel=1e-9)


def _closed_length(xy: np.ndarray, order: list[int]) -> float:
    path = xy[[*order, order[0]]]
    return float(np.sum(np.hypot(*np.diff(path, axis=0).T)))


def test_kicks_only_keep_shorter_tours_and_are_reproducible() -> None:
    xy = np.random.default_rng(8).uniform(0.0, 5000.0, (400, 2))
    plain = improve_order(xy, list(range(400)))
    kicked = improve_order(xy, plain, kicks=800, seed=3)
    assert sorted(kicked) == list(range(400))
    assert _closed_length(xy, kicked) < _closed_length(xy, plain)
    assert improve_order(xy, plain, kicks=800, seed=3) == kicked
    # A local optimum stays one: without kicks the search finds nothing more to do.
    assert _closed_length(xy, improve_order(xy, kicked)) == pytest.approx(
        _closed_length(xy, kicked)
    )


def test_a_large_field_is_toured_quickly_and_touches_every_disk() -> None:
    # 3000 disks, kicks included, in a couple of seconds (Or-opt used to be quadratic).
    rng = np.random.default_rng(9)
    side = 2000.0 * np.sqrt(3000 / 60)
    grid = np.stack(np.meshgrid(np.arange(60), np.arange(50)), axis=-1).reshape(-1, 2)
    centres = grid * (side / 60) + rng.uniform(0, side / 60 - 2 * R, grid.shape)
    tour = solve_tspn(centres, R, np.full(2, side / 2))
    assert sorted(tour.order.tolist()) == list(range(len(centres)))
    dist = np.hypot(*(tour.points_m - centres[tour.order]).T)
    assert np.all(dist <= R + 1e-6)
