"""FTPM (the paper's Algorithm 3): FTPSA's tour cut into m pieces of equal virtual length.

The tour becomes one line: horizontal legs at their length, and for each visit its dive,
hover and climb as virtual paths of length time * v_f. The line is cut at k*L/m. A cut in a
leg ends one copter's piece and starts the next one's there; a cut in a hover splits the
hover between the two copters, each diving and climbing; a cut in a dive moves to the dive's
start, one in a climb to the climb's end, so that every dive is flown by the copter that
hovers. Each copter then flies base -> the visits of its piece -> base.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from ftpgcs.planning.ftpsa import SingleTour
from ftpgcs.planning.problem import Fleet
from ftpgcs.planning.route import Stop

_EPS_M = 1e-9


@dataclass(frozen=True)
class _Move:
    start: tuple[float, float]
    end: tuple[float, float]
    at_m: float  # where it starts on the virtual line

    @property
    def length_m(self) -> float:
        return float(np.hypot(self.end[0] - self.start[0], self.end[1] - self.start[1]))


@dataclass(frozen=True)
class _Visit:
    stop: Stop
    dive_from_m: float  # the block [dive_from, hover_from) dive, [hover_from, climb_from) hover,
    hover_from_m: float  # [climb_from, end) climb, on the virtual line
    climb_from_m: float
    end_m: float


def _virtual_line(tour: SingleTour, fleet: Fleet) -> tuple[list[_Move | _Visit], float]:
    vf, vh, h = fleet.horizontal_speed_m_s, fleet.vertical_speed_m_s, fleet.cruise_alt_m
    items: list[_Move | _Visit] = []
    pos = 0.0
    here = (0.0, 0.0)
    for stop in tour.stops:
        move = _Move(here, (stop.east_m, stop.north_m), pos)
        items.append(move)
        pos += move.length_m
        here = move.end
        alt = h if stop.hover_alt_m is None else stop.hover_alt_m
        vertical = (h - alt) / vh * vf
        hover = stop.hover_s * vf
        visit = _Visit(
            stop, pos, pos + vertical, pos + vertical + hover, pos + 2 * vertical + hover
        )
        items.append(visit)
        pos = visit.end_m
    back = _Move(here, (0.0, 0.0), pos)
    items.append(back)
    return items, pos + back.length_m


def _snap(cut: float, items: list[_Move | _Visit]) -> float:
    """Move a cut out of a dive (to its start) or a climb (to its end)."""
    for item in items:
        if isinstance(item, _Visit) and item.dive_from_m < cut < item.end_m:
            if cut <= item.hover_from_m + _EPS_M:
                return item.dive_from_m
            if cut >= item.climb_from_m - _EPS_M:
                return item.end_m
            return cut
    return cut


def split_tour(tour: SingleTour, fleet: Fleet, vehicles: int) -> list[list[Stop]]:
    """Cut FTPSA's tour into ``vehicles`` routes, each the visits one copter flies from the base.

    As in Algorithm 3, a piece's path is trimmed to start and end at its first and last
    visits (c_k^b, c_k^e = s_i^1 there): a copter flies from the base straight to the first
    sensor it serves, not to the cut point. A piece that holds no visit leaves its copter on
    the ground.
    """
    items, total = _virtual_line(tour, fleet)
    cuts = [0.0] + [_snap(k * total / vehicles, items) for k in range(1, vehicles)] + [total]
    vf = fleet.horizontal_speed_m_s
    routes: list[list[Stop]] = []
    for a, b in itertools.pairwise(cuts):
        stops: list[Stop] = []
        for item in items:
            if not isinstance(item, _Visit):
                continue
            if min(b, item.end_m) - max(a, item.dive_from_m) <= _EPS_M:
                continue
            s = item.stop
            if a <= item.hover_from_m and item.climb_from_m <= b:
                hover_s = s.hover_s  # the whole hover, not a length turned back into time
            else:
                hover_s = max(min(b, item.climb_from_m) - max(a, item.hover_from_m), 0.0) / vf
            stops.append(Stop(s.east_m, s.north_m, s.sensor, s.hover_alt_m, hover_s))
        routes.append(stops)
    return routes
