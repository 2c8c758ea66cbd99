"""The time to fly from a to b at cruise in Problem.wind: the cost every planner compares.

In still air a horizontal leg of length d takes d / v_f (the paper's model, ``Leg.duration_s``)
and this module returns exactly that. In a wind it takes d / v_f times the leg's slowdown,
``Airframe.slowdown``: v_e / min(v_e, g), the ratio flight_time.py's cruise of that leg has in
the wind to its cruise in still air (g the wind-triangle ground speed of planning/wind.py for
the commanded v_f and the firmware's airspeed cap, carried in ``Problem.flight.air``). So the
planners' times stay the paper's model, stretched leg by leg as the firmware's expected time
stretches them; a time from a to b is not that from b to a. Vertical legs and hovers are as in
still air (planning/wind.py: climbs and hovers in wind take their still-air time).

Matrices (the routing's) read the slowdown from a table of headings (``HEADINGS``, linear in
between), a scalar leg computes it exactly; in still air both are 1.0, exactly.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Sequence
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from ftpgcs.planning.plan import Leg, LegKind
from ftpgcs.planning.problem import Problem
from ftpgcs.planning.route import Stop
from ftpgcs.planning.wind import Airframe, Wind

FloatArray = NDArray[np.float64]

HEADINGS = 1440
"""Headings in the routing's slowdown table (every 0.25 degrees): between two of them the
slowdown moves by at most a few 1e-4 of itself in a 10 m/s wind, far below the routing's
other approximations."""

_ANGLES = np.linspace(0.0, 2.0 * math.pi, HEADINGS + 1)
"""The table's headings, radians from east (one more closes the circle)."""

UNFLYABLE = 1e6
"""The slowdown a matrix gives a heading that cannot be flown (a leg the wind forbids is
refused before any plan is kept; a finite number keeps the routing's integers finite)."""

_TABLES: dict[tuple[object, ...], FloatArray] = {}
_TABLES_LOCK = threading.Lock()  # the routing models are built in threads


def windy(problem: Problem) -> bool:
    """Whether the wind changes any planner's time: a wind, and an airspeed cap to fly it with."""
    return not problem.wind.calm and problem.flight.air.max_airspeed_m_s is not None


@lru_cache(maxsize=1 << 16)
def _slowdown(air: Airframe, east_m: float, north_m: float, v_f: float, wind: Wind) -> float:
    # Remembered: the planners time the same legs over and over (every candidate plan, every
    # move), and each is a bisection (planning/wind.py).
    length = math.hypot(east_m, north_m)
    return air.slowdown((east_m / length, north_m / length), v_f, wind)


def slowdown(problem: Problem, east_m: float, north_m: float) -> float:
    """How much longer than in still air a leg along (east_m, north_m) takes: 1.0 in still
    air, inf where the wind forbids the heading."""
    if not windy(problem) or (east_m == 0.0 and north_m == 0.0):
        return 1.0
    air, v_f = problem.flight.air, problem.fleet.horizontal_speed_m_s
    return _slowdown(air, float(east_m), float(north_m), v_f, problem.wind)


def horizontal_s(problem: Problem, start: Sequence[float], end: Sequence[float]) -> float:
    """The time from ``start`` to ``end`` (east, north metres) at cruise: |ab| / v_f in still
    air, to the bit, and that times the leg's slowdown in the wind."""
    dx, dy = end[0] - start[0], end[1] - start[1]
    still = math.hypot(dx, dy) / problem.fleet.horizontal_speed_m_s
    if not windy(problem):
        return still
    return still * slowdown(problem, dx, dy)


def leg_s(problem: Problem, leg: Leg) -> float:
    """A leg's time in the paper's model in the wind: ``Leg.duration_s`` in still air, to the
    bit; a horizontal leg's part stretched by its slowdown."""
    fleet = problem.fleet
    if not windy(problem) or leg.kind is LegKind.HOVER or leg.horizontal_m == 0.0:
        return leg.duration_s(fleet)
    return max(horizontal_s(problem, leg.start, leg.end), leg.vertical_m / fleet.vertical_speed_m_s)


def legs_s(problem: Problem, legs: Sequence[Leg]) -> float:
    """One vehicle's legs in the wind, summed in flight order (the evaluator's order)."""
    total = 0.0
    for leg in legs:
        total += leg_s(problem, leg)
    return total


def _table(problem: Problem) -> FloatArray:
    """The slowdown at HEADINGS headings round the compass (one more closes the circle)."""
    air, wind, v_f = problem.flight.air, problem.wind, problem.fleet.horizontal_speed_m_s
    key = (air, wind, v_f)
    with _TABLES_LOCK:
        known = _TABLES.get(key)
    if known is not None:
        return known
    table = np.array(
        [min(air.slowdown((math.cos(a), math.sin(a)), v_f, wind), UNFLYABLE) for a in _ANGLES]
    )
    with _TABLES_LOCK:
        if len(_TABLES) > 64:  # a bound on the memory: forgotten all at once
            _TABLES.clear()
        _TABLES[key] = table
    return table


def _table_slowdown(problem: Problem, d: FloatArray) -> FloatArray:
    """The slowdown of legs along each (..., 2) vector ``d``, read from the table."""
    angle = np.mod(np.arctan2(d[..., 1], d[..., 0]), 2.0 * math.pi)
    return np.asarray(np.interp(angle, _ANGLES, _table(problem)))


def segments_s(problem: Problem, a_m: FloatArray, b_m: FloatArray) -> FloatArray:
    """The cruise time from each a to its b, (k, 2) arrays (the slowdown from the table):
    for a search's estimates; |ab| / v_f in still air."""
    d = np.asarray(b_m, dtype=float) - np.asarray(a_m, dtype=float)
    still = np.hypot(d[..., 0], d[..., 1]) / problem.fleet.horizontal_speed_m_s
    if not windy(problem):
        return np.asarray(still)
    return np.asarray(still * _table_slowdown(problem, d))


def slowdown_matrix(problem: Problem, points_m: FloatArray) -> FloatArray:
    """(k, k): the slowdown from point i to point j (rows: from), 1.0 on the diagonal and in
    still air."""
    k = len(points_m)
    if not windy(problem):
        return np.ones((k, k))
    out = _table_slowdown(problem, points_m[None, :, :] - points_m[:, None, :])
    np.fill_diagonal(out, 1.0)
    return np.asarray(out)


def path_s(problem: Problem, points_m: Sequence[Sequence[float]]) -> float:
    """The cruise time along the points in order (exact, leg by leg)."""
    return sum(
        horizontal_s(problem, points_m[i], points_m[i + 1]) for i in range(len(points_m) - 1)
    )


def route_path_s(problem: Problem, route: Sequence[Stop]) -> float:
    """The cruise time of a route: from the base through its stops and back."""
    points = [(0.0, 0.0), *((s.east_m, s.north_m) for s in route), (0.0, 0.0)]
    return path_s(problem, points)


def oriented(problem: Problem, route: Sequence[Stop]) -> list[Stop]:
    """The route flown the way round that is shorter in the wind (its stops reversed, or as
    given); as given in still air, and on a tie. Dives, hovers and climbs take the same time
    either way, so the cruise decides."""
    stops = list(route)
    if not windy(problem) or len(stops) < 2:
        return stops
    back = stops[::-1]
    if route_path_s(problem, back) < route_path_s(problem, stops):
        return back
    return stops
