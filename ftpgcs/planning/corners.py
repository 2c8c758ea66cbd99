"""Corners as a real copter flies them: a waypoint it does not stop at is cut short.

An autopilot passes on to the next waypoint once it is within its acceptance radius a of the
current one (ArduCopter's WPNAV_RADIUS, PX4's NAV_ACC_RAD or the item's own radius), and
rounds the corner from there. The robustness model replaces every such corner with a chord
from a metres before the waypoint to a metres after it, so that no collection claim leans on
the copter reaching a point it only passes by. A copter stops (and reaches the point) where
it hovers, at the top of its take-off and above its landing spot; those corners stay.

Two cuts never overlap: each is at most half of either leg it touches.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Sequence

from ftpgcs.planning.plan import Leg, LegKind, Point

_MOVING = frozenset(LegKind) - {LegKind.HOVER}


def _toward(a: Point, b: Point, distance_m: float) -> Point:
    length = math.dist(a, b)
    t = distance_m / length
    return (a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1]), a[2] + t * (b[2] - a[2]))


def _passed_by(before: Leg, after: Leg) -> bool:
    """Whether the copter flies through the junction of two legs without stopping."""
    if before.kind not in _MOVING or after.kind not in _MOVING:
        return False  # a hover is a stop
    return before.kind is not LegKind.TAKEOFF and after.kind is not LegKind.LAND


def cut_corners(
    legs: Sequence[Leg], acceptance_radius_m: float, passed_hovers: Collection[int] = ()
) -> tuple[list[Leg], list[int]]:
    """The legs as flown with every pass-by corner cut by a chord of reach ``acceptance_radius_m``.

    A hover is a stop, except those whose indices are in ``passed_hovers``: there the copter
    is taken to fly on (a hover point that becomes a plain waypoint if it needs no hover
    time). Those hovers stay in the output, at their point, as markers for their duration.
    Returns the new legs and, for each, the index of the leg it comes from (a chord counts
    as part of the leg that leads into its corner).

    >>> square = [Leg(LegKind.TRANSIT, (0, 0, 30), (10, 0, 30)),
    ...           Leg(LegKind.TRANSIT, (10, 0, 30), (10, 10, 30))]
    >>> flown, source = cut_corners(square, 2.0)
    >>> [(leg.kind.value, leg.start, leg.end) for leg in flown]  # doctest: +NORMALIZE_WHITESPACE
    [('transit', (0, 0, 30), (8.0, 0.0, 30.0)), ('corner', (8.0, 0.0, 30.0), (10.0, 2.0, 30.0)),
     ('transit', (10.0, 2.0, 30.0), (10, 10, 30))]
    >>> source
    [0, 0, 1]
    """
    legs = list(legs)
    if acceptance_radius_m <= 0.0 or len(legs) < 2:
        return legs, list(range(len(legs)))
    passed = {j for j in passed_hovers if legs[j].kind is LegKind.HOVER}
    keep = [j for j in range(len(legs)) if j not in passed]
    # The cut at each junction of kept legs: at most half of either leg it touches.
    cut = [0.0] * len(keep)
    for i in range(len(keep) - 1):
        before, after = legs[keep[i]], legs[keep[i + 1]]
        if not _passed_by(before, after):
            continue
        lb, la = math.dist(before.start, before.end), math.dist(after.start, after.end)
        if lb > 0.0 and la > 0.0:
            cut[i] = min(acceptance_radius_m, 0.5 * lb, 0.5 * la)
    out: list[Leg] = []
    source: list[int] = []
    for i, j in enumerate(keep):
        leg = legs[j]
        start, end = leg.start, leg.end
        if i > 0 and cut[i - 1] > 0.0:
            start = _toward(leg.start, leg.end, cut[i - 1])
        if cut[i] > 0.0:
            end = _toward(leg.end, leg.start, cut[i])
        out.append(Leg(leg.kind, start, end, leg.hover_s, leg.sensor))  # replace() is slower
        source.append(j)
        if cut[i] > 0.0:
            after = legs[keep[i + 1]]
            out.append(Leg(LegKind.CORNER, end, _toward(after.start, after.end, cut[i])))
            source.append(j)
        following = keep[i + 1] if i + 1 < len(keep) else len(legs)
        for marker in range(j + 1, following):
            out.append(legs[marker])
            source.append(marker)
    return out, source
