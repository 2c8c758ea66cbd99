"""FTPSA (the paper's Algorithm 2): one copter's tour through every sensor's cylinder.

TSPN tour of the disks (counter-clockwise, as the paper walks it), the first point where it
enters each disk as PPSA's entry point b, PPSA for each disk, and the tour re-drawn through
the hover points' projections q_i.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ftpgcs.planning.pps import PpsSolution, ppsa
from ftpgcs.planning.problem import Problem
from ftpgcs.planning.route import Stop
from ftpgcs.planning.tspn import TspnTour, solve_tspn

FloatArray = NDArray[np.float64]

Tspn = Callable[[FloatArray, float, FloatArray], TspnTour]
"""A TSPN solver: (centres, radius, depot) -> tour."""

EDGE_MARGIN_M = 0.5
"""Hover points stay this far inside their disk, so that rounding coordinates to 1e-7 deg
(about 1 cm) or a small position error never moves one out of the cylinder, where the model
gathers nothing."""


@dataclass(frozen=True)
class SingleTour:
    """FTPSA's result before it becomes legs: one visit per sensor, in tour order."""

    stops: tuple[Stop, ...]
    tspn: TspnTour
    entry_m: FloatArray  # (n, 2) entry point b of each disk, by sensor index
    pps: PpsSolution  # by sensor index


def counter_clockwise(tour: TspnTour) -> TspnTour:
    """The same tour, walked counter-clockwise around the base (positive signed area)."""
    ring = np.vstack([np.zeros(2), tour.points_m])
    x, y = ring[:, 0], ring[:, 1]
    area = 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))
    if area >= 0.0:
        return tour
    return TspnTour(tour.order[::-1].copy(), tour.points_m[::-1].copy(), tour.length_m)


def entry_points(tour: TspnTour, centres_m: FloatArray, r_m: float) -> FloatArray:
    """Where the tour first meets each disk's circle, in tour order.

    The leg into disk k runs from the previous touching point (or the base) to the touching
    point of k; it meets the circle at the smallest root of |a + s(p - a) - c| = r. When the
    previous point is already inside the disk (a base under a disk), b is the circle's point
    in the direction of that previous point.
    """
    n = len(tour.order)
    prev = np.vstack([np.zeros(2), tour.points_m[:-1]])
    pts = tour.points_m
    c = centres_m[tour.order]
    out = np.empty((n, 2))
    for k in range(n):
        a, p, o = prev[k], pts[k], c[k]
        rel = a - o
        if np.hypot(*rel) < r_m:
            direction = rel if np.hypot(*rel) > 1e-9 else (pts[k] - o)
            norm = np.hypot(*direction)
            out[k] = o + r_m * (direction / norm if norm > 1e-9 else np.array([1.0, 0.0]))
            continue
        d = p - a
        qa, qb, qc = d @ d, 2.0 * rel @ d, rel @ rel - r_m * r_m
        disc = qb * qb - 4 * qa * qc
        if qa <= 0.0 or disc < 0.0:
            # Touching at a point of the circle only (or rounding): b is that point.
            v = p - o
            out[k] = o + r_m * v / max(np.hypot(*v), 1e-12)
            continue
        s = (-qb - np.sqrt(disc)) / (2 * qa)
        b = a + np.clip(s, 0.0, 1.0) * d
        v = b - o
        out[k] = o + r_m * v / max(np.hypot(*v), 1e-12)  # exactly on the circle
    return out


def ftpsa_tour(
    problem: Problem, pps: PpsSolution | None = None, tspn: Tspn = solve_tspn
) -> SingleTour:
    """Algorithm 2 up to the tour through the hover projections; ``tspn`` draws the tour of
    the disks (tspn.py's by default, as the paper's planners use)."""
    r = problem.disk_radius_m
    centres = problem.xy_m
    solution = ppsa(problem) if pps is None else pps
    tour = counter_clockwise(tspn(centres, r, np.zeros(2)))
    entries_in_order = entry_points(tour, centres, r)
    entry = np.empty_like(centres)
    entry[tour.order] = entries_in_order
    h = problem.fleet.cruise_alt_m
    margin = min(EDGE_MARGIN_M, r / 4)
    stops = []
    for i in tour.order.tolist():
        b = entry[i]
        outward = (b - centres[i]) / r
        # PPSA's node at depth x sits r - x from the centre; never closer to the edge than the
        # margin. Being nearer the centre only raises the rate, so PPSA's sums stay low.
        q = centres[i] + min(r - solution.depth_m[i], r - margin) * outward
        stops.append(
            Stop(
                float(q[0]),
                float(q[1]),
                sensor=i,
                hover_alt_m=float(h - solution.dive_m[i]),
                hover_s=float(solution.hover_s[i]),
            )
        )
    return SingleTour(tuple(stops), tour, entry, solution)
