"""A split of FTPSA's tour that beats FTPM's: the contiguous pieces whose longest mission,
base legs included, is as short as it can be.

FTPM cuts the virtual line into m equal lengths and only then adds each copter's flights
from and to the base, so copters far out come back late and a cut inside the leg home can
leave one grounded. Here the pieces are chosen for their real mission time

    T(i..j) = 2h/v_h + (|s0 q_i| + path q_i..q_j + |q_j s0|) / v_f + sum of visits i..j

(visits: dive, hover, climb). By the triangle inequality T(i..j) grows with j and shrinks
with i, so for a bound T the greedy split (each copter takes visits while it stays within T)
needs the fewest copters; a bisection on T finds the least T that m copters can fly. The
result is optimal among splits of this tour at visit boundaries, which FTPM's split is one
of when no hover is shared, and the planner keeps FTPM's plan when that is shorter.

In a wind every leg is timed in it (travel.py): the flight out to q_i and back from q_j
differ, and so do the tour's legs in each direction; still air is as above, to the bit.
"""

from __future__ import annotations

import numpy as np

from ftpgcs.planning.ftpsa import SingleTour
from ftpgcs.planning.problem import Problem
from ftpgcs.planning.route import Stop
from ftpgcs.planning.travel import horizontal_s, windy

_BISECTIONS = 60


def _times(
    tour: SingleTour, problem: Problem
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per visit: the flight out to it from the base, back from it, the leg to the next
    visit, its own time."""
    fleet = problem.fleet
    h, vf, vh = fleet.cruise_alt_m, fleet.horizontal_speed_m_s, fleet.vertical_speed_m_s
    q = np.array([(s.east_m, s.north_m) for s in tour.stops])
    if windy(problem):
        base = (0.0, 0.0)
        out = np.array([horizontal_s(problem, base, p) for p in q])
        back = np.array([horizontal_s(problem, p, base) for p in q])
        step = np.array([horizontal_s(problem, q[i], q[i + 1]) for i in range(len(q) - 1)])
    else:
        out = back = np.hypot(q[:, 0], q[:, 1]) / vf
        step = np.hypot(*np.diff(q, axis=0).T) / vf if len(q) > 1 else np.zeros(0)
    visit = np.array(
        [
            2.0 * (h - (h if s.hover_alt_m is None else s.hover_alt_m)) / vh + s.hover_s
            for s in tour.stops
        ]
    )
    return out, back, step, visit


def _greedy(
    limit_s: float,
    out: np.ndarray,
    back: np.ndarray,
    step: np.ndarray,
    visit: np.ndarray,
    fixed_s: float,
) -> list[tuple[int, int]] | None:
    """Fewest pieces [i, j] with T(i..j) <= limit_s, or None if one visit alone is too long."""
    pieces = []
    n = len(visit)
    i = 0
    while i < n:
        inner = visit[i]
        # (out + back) is 2 home in still air, to the bit: the splits are today's.
        if fixed_s + (out[i] + back[i]) + inner > limit_s:
            return None
        j = i
        while j + 1 < n:
            longer = inner + step[j] + visit[j + 1]
            if fixed_s + out[i] + longer + back[j + 1] > limit_s:
                break
            inner = longer
            j += 1
        pieces.append((i, j))
        i = j + 1
    return pieces


def balanced_split(tour: SingleTour, problem: Problem, vehicles: int) -> list[list[Stop]]:
    """The tour's visits split into at most ``vehicles`` routes with the least longest time."""
    stops = list(tour.stops)
    if not stops:
        return [[] for _ in range(vehicles)]
    out, back, step, visit = _times(tour, problem)
    fleet = problem.fleet
    fixed = 2.0 * fleet.cruise_alt_m / fleet.vertical_speed_m_s
    low = fixed + float(np.max((out + back) + visit))  # the worst single visit, flown alone
    # One copter flying everything; a hair more, so that summing in another order still fits.
    high = (fixed + float(out[0] + step.sum() + visit.sum() + back[-1])) * (1 + 1e-9)
    if windy(problem):
        # Times in a wind (with the sideslip gain) may break the triangle inequality a
        # little: a copter turning home earlier can take longer. One piece must fit.
        prefix = np.concatenate([[0.0], np.cumsum(step)]) + np.cumsum(visit)
        high = max(high, float(np.max(fixed + out[0] + prefix + back)) * (1 + 1e-9))
    best = _greedy(high, out, back, step, visit, fixed)
    assert best is not None and len(best) == 1
    for _ in range(_BISECTIONS):
        if high - low <= 1e-9 * high:
            break
        middle = 0.5 * (low + high)
        pieces = _greedy(middle, out, back, step, visit, fixed)
        if pieces is not None and len(pieces) <= vehicles:
            best, high = pieces, middle
        else:
            low = middle
    routes = [stops[i : j + 1] for i, j in best]
    routes += [[] for _ in range(vehicles - len(routes))]
    return routes
