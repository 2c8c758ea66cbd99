"""The time-optimal trapezoidal speed profile along one straight segment, stepped exactly.

Accelerate, cruise, brake onto the end speed (a triangle when the segment is too short to
cruise); jerk is not modelled. Stepping is exact: the profile re-planned from any point on it is
the same profile, so the flight does not depend on the step size.
"""

from __future__ import annotations

import math

# Below these a distance (m), a speed difference (m/s), a time (s) counts as none: floats
# summed over a flight must still end exactly where a segment ends.
EPS_D = 1e-9
EPS_V = 1e-9
EPS_T = 1e-12


def _time_to_cover(x: float, v: float, acc: float) -> float:
    """The first t >= 0 with v t + acc t^2 / 2 = x, or inf if the motion stops first."""
    if x <= 0.0:
        return 0.0
    disc = v * v + 2.0 * acc * x
    if disc < 0.0:
        return math.inf
    denominator = v + math.sqrt(disc)
    return 2.0 * x / denominator if denominator > 0.0 else math.inf


def profile_step(
    remaining_m: float,
    speed_m_s: float,
    max_speed_m_s: float,
    accel_m_s2: float,
    end_speed_m_s: float,
    dt_s: float,
    mark_m: float = 0.0,
) -> tuple[float, float, float]:
    """Advance along a straight segment on its time-optimal trapezoidal profile.

    Starting ``remaining_m`` from the end at ``speed_m_s``, with at most ``max_speed_m_s`` and
    ``accel_m_s2``, arriving at ``end_speed_m_s``: move for ``dt_s`` seconds, or less if the
    end (or the point ``mark_m`` before it) comes first. Returns (metres moved, new speed,
    seconds used). Exact: the profile re-planned from any point on it is the same profile.

    >>> profile_step(100.0, 0.0, 10.0, 2.5, 0.0, 60.0)
    (100.0, 0.0, 14.0)
    """
    moved = used = 0.0
    v = speed_m_s
    a = accel_m_s2
    vmax = max(max_speed_m_s, 1e-6)
    for _ in range(16):  # a handful of phases at most
        left = dt_s - used
        rem = remaining_m - moved
        if left <= EPS_T or rem <= EPS_D:
            break
        stop_at = rem - mark_m if rem > mark_m + EPS_D else rem
        if v > end_speed_m_s and (v * v - end_speed_m_s**2) / (2.0 * a) >= rem - EPS_D:
            acc = -(v * v - end_speed_m_s**2) / (2.0 * rem)  # brake exactly onto the end
            t_phase = (v - end_speed_m_s) / -acc
        elif v > vmax + EPS_V:
            acc, t_phase = -a, (v - vmax) / a
        elif v < vmax - EPS_V:
            acc = a
            peak = math.sqrt(a * rem + 0.5 * (v * v + end_speed_m_s**2))
            t_phase = (min(peak, vmax) - v) / a
        else:
            v, acc = vmax, 0.0
            t_phase = (rem - (vmax * vmax - end_speed_m_s**2) / (2.0 * a)) / vmax
        t_phase = max(t_phase, 0.0)
        t_cover = _time_to_cover(stop_at, v, acc)
        tau = min(left, t_phase, t_cover)
        if tau == t_cover:
            moved += stop_at
            v = max(v + acc * tau, 0.0)
            used += tau
            break
        moved += v * tau + 0.5 * acc * tau * tau
        v = max(v + acc * tau, 0.0)
        used += tau
    if remaining_m - moved <= EPS_D:
        moved = remaining_m
    return moved, v, used
