"""Campaigns of sorties: routes cut to one battery each, and who flies which when.

A copter lands at the base, its battery is swapped (``Fleet.battery_swap_s``) and it takes
off for its next sortie. The objective is the campaign's end: the last landing, swaps
included. Every sortie keeps to the endurance as the firmware flies it: its legs' expected
time (flight_time.py, in the problem's wind) is at most ``endurance_s``.

This module holds the pieces the campaign planner (solve.plan_campaign) puts together: the
time of a sortie, the cut of a route into sorties that each fit a battery, and the
schedule that hands sorties to copters for the earliest end.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from ftpgcs.errors import InputError
from ftpgcs.planning.flight_time import AutopilotParams, expected_time_s
from ftpgcs.planning.plan import FlightPlan, Leg
from ftpgcs.planning.pps import PpsSolution
from ftpgcs.planning.problem import Problem
from ftpgcs.planning.route import Stop, legs_for

SortieTime = Callable[[Sequence[Leg]], float]
"""One sortie's legs (from take-off to landing at the base) as the firmware flies them, s."""


def expected_sortie_time(problem: Problem, params: AutopilotParams) -> SortieTime:
    """The firmware's expected time of a sortie's legs, in ``problem.wind``."""
    fleet = problem.fleet
    ids = [s.id for s in problem.sensors]

    def time_s(legs: Sequence[Leg]) -> float:
        if not legs:
            return 0.0
        return expected_time_s(
            legs, params, fleet.horizontal_speed_m_s, fleet.vertical_speed_m_s, problem.wind, ids
        )

    return time_s


def base_side_visit(
    problem: Problem, pps: PpsSolution, sensor: int, least_hover_s: float = 0.0
) -> Stop:
    """PPSA's visit of ``sensor`` moved to the side of its disk that faces the base: its
    depth in from the edge nearest the base (towards the sensor), its dive and its hover
    (at least ``least_hover_s``). The shortest round trip to the sensor from the base: the
    visit a sortie of its own flies (limits.check_round_trips, solve.plan_campaign)."""
    east, north = (float(v) for v in problem.xy_m[sensor])
    gap = math.hypot(east, north)
    reach = max(gap - max(problem.disk_radius_m - float(pps.depth_m[sensor]), 0.0), 0.0)
    scale = reach / gap if gap > 0 else 0.0
    return Stop(
        east * scale,
        north * scale,
        sensor,
        problem.fleet.cruise_alt_m - float(pps.dive_m[sensor]),
        max(float(pps.hover_s[sensor]), least_hover_s),
    )


@dataclass(frozen=True)
class Sortie:
    """One flight of one copter: from take-off at the base to its landing there."""

    vehicle: int
    """The copter, 1-based."""
    number: int
    """Its place among that copter's sorties, 1-based."""
    start_s: float
    """Take-off, in seconds from the campaign's start."""
    time_s: float
    """Its expected flight time (as the firmware flies it)."""

    @property
    def end_s(self) -> float:
        return self.start_s + self.time_s


CAMPAIGN_SUFFIX = " campaign"
"""How plan_campaign names a plan of sorties ("vrp campaign"): each of its vehicle plans is one
sortie, and its bound is on the campaign's end, not on a sortie (formats/plot.py reads it)."""


@dataclass(frozen=True)
class Campaign:
    """A fleet's sorties: ``plan`` has one VehiclePlan per sortie, in ``sorties`` order."""

    plan: FlightPlan
    sorties: tuple[Sortie, ...]
    battery_swap_s: float
    endurance_s: float
    method: str
    """How the sorties were made: "one sortie per copter", "routes split", "tour cut"."""
    tried: tuple[tuple[str, float], ...] = ()
    """Every campaign the planner made, as (method, its end), the one kept among them."""

    @property
    def flown(self) -> list[Sortie]:
        """The sorties that fly (a copter with nothing to do has an empty one)."""
        return [s for s in self.sorties if s.time_s > 0]

    @property
    def end_s(self) -> float:
        """The last landing."""
        return max((s.end_s for s in self.flown), default=0.0)

    @property
    def one_sortie(self) -> bool:
        """Every copter flies at most one sortie: today's plan and file names."""
        return all(s.number == 1 for s in self.sorties)

    def sorties_of(self, vehicle: int) -> list[Sortie]:
        return [s for s in self.sorties if s.vehicle == vehicle]


def cut_route(
    stops: Sequence[Stop],
    problem: Problem,
    time_s: SortieTime,
    endurance_s: float,
    nearest: Callable[[Stop], Stop] | None = None,
) -> list[list[Stop]]:
    """``stops`` in order, cut into the fewest consecutive sorties that each keep to
    ``endurance_s`` (each sortie as long as it can be, then the next): a sortie's time grows
    with every stop it takes on, so a bisection finds each cut. A visit that does not fit a
    sortie of its own is made ``nearest(visit)`` (the same sensor's visit nearest the base)
    and flown alone; if that does not fit either, it is refused (InputError naming its
    sensor)."""
    fleet = problem.fleet
    stops = list(stops)

    def fits(first: int, last: int) -> bool:
        return time_s(legs_for(stops[first : last + 1], fleet)) <= endurance_s

    pieces: list[list[Stop]] = []
    first = 0
    while first < len(stops):
        if not fits(first, first) and nearest is not None:
            stops[first] = nearest(stops[first])
            if fits(first, first):
                pieces.append([stops[first]])
                first += 1
                continue
        if not fits(first, first):
            stop = stops[first]
            alone = time_s(legs_for([stop], fleet))
            name = "a waypoint" if stop.sensor is None else repr(problem.sensors[stop.sensor].id)
            raise InputError(
                f"sensor {name}: a sortie to it alone takes {alone:,.0f} s as flown, over "
                f"limits.max_flight_time_s = {endurance_s:,.0f} s"
            )
        # Doubling, then bisecting: the last stop that still fits.
        step, good = 1, first
        while good + step < len(stops) and fits(first, good + step):
            good, step = good + step, step * 2
        bad = min(good + step, len(stops))
        while bad - good > 1:
            middle = (good + bad) // 2
            if fits(first, middle):
                good = middle
            else:
                bad = middle
        pieces.append(list(stops[first : good + 1]))
        first = good + 1
    return pieces


def copter_end_s(times_s: Sequence[float], swap_s: float) -> float:
    """When a copter flying these sorties one after the other lands the last time."""
    flown = [t for t in times_s if t > 0]
    return sum(flown) + swap_s * max(len(flown) - 1, 0)


def schedule(
    times_s: Sequence[float], vehicles: int, swap_s: float, max_sorties: int | None
) -> list[tuple[int, int]]:
    """Who flies each sortie: (copter, its sortie number), both 1-based, by index of
    ``times_s``. Longest first, each to the copter that would land it soonest (LPT: within
    4/3 of the best end); a copter with ``max_sorties`` flown takes no more. Raises
    InputError when the fleet cannot fly them all."""
    flown = [k for k, t in enumerate(times_s) if t > 0]
    capacity = None if max_sorties is None else vehicles * max_sorties
    if capacity is not None and len(flown) > capacity:
        raise InputError(
            f"fleet.max_sorties: the field needs {len(flown)} sorties within "
            f"limits.max_flight_time_s, more than fleet.vehicles x fleet.max_sorties = "
            f"{vehicles} x {max_sorties} = {capacity}: give more copters or sorties"
        )
    # (the copter's end with one more sortie's swap, copter): the heap's least is next.
    ready = [(0.0, k) for k in range(vehicles)]
    counts = [0] * vehicles
    out: list[tuple[int, int]] = [(0, 0)] * len(times_s)
    for k in sorted(flown, key=lambda k: (-times_s[k], k)):
        load, vehicle = heapq.heappop(ready)
        counts[vehicle] += 1
        out[k] = (vehicle + 1, counts[vehicle])
        if max_sorties is None or counts[vehicle] < max_sorties:
            heapq.heappush(ready, (load + times_s[k] + swap_s, vehicle))
    # A sortie that flies nothing keeps a copter on the ground: numbered after the rest.
    for k, t in enumerate(times_s):
        if t <= 0:
            vehicle = k % vehicles
            counts[vehicle] += 1
            out[k] = (vehicle + 1, counts[vehicle])
    return out


def timeline(
    times_s: Sequence[float], who: Sequence[tuple[int, int]], swap_s: float
) -> tuple[Sortie, ...]:
    """The sorties with their take-off times: each copter flies its own in number order,
    a swap between two."""
    order = sorted(range(len(times_s)), key=lambda k: who[k])
    clock: dict[int, float] = {}
    start = [0.0] * len(times_s)
    for k in order:
        vehicle = who[k][0]
        at = clock.get(vehicle)
        start[k] = 0.0 if at is None else at + swap_s
        if times_s[k] > 0:
            clock[vehicle] = start[k] + times_s[k]
    return tuple(Sortie(who[k][0], who[k][1], start[k], times_s[k]) for k in range(len(times_s)))


NEAREST_SORTIES = 3
"""A visit moved off the busiest copter is tried in this many other copters' sorties, those
passing nearest it: farther ones take it at a detour that never pays."""


def relocate(
    problem: Problem,
    routes: Sequence[Sequence[Stop]],
    owners: Sequence[int],
    time_s: SortieTime,
    endurance_s: float,
    swap_s: float,
    max_moves: int,
) -> list[list[Stop]]:
    """``routes`` (sorties, flown by copter ``owners[k]``) with visits moved, one at a time,
    off the copter that lands last into another copter's sortie, at the place in it where it
    adds the least path, while that ends the campaign earlier: each move judged exactly as
    flown (``time_s``), no sortie over ``endurance_s``. At most ``max_moves`` moves."""
    fleet = problem.fleet
    out = [list(r) for r in routes]
    times = [time_s(legs_for(r, fleet)) for r in out]
    copters = sorted(set(owners))

    def load(copter: int) -> float:
        return copter_end_s([times[k] for k, c in enumerate(owners) if c == copter], swap_s)

    for _ in range(max_moves):
        loads = {c: load(c) for c in copters}
        busiest = max(copters, key=lambda c: loads[c])
        end = loads[busiest]
        best: tuple[float, int, int, list[Stop], list[Stop], float, float] | None = None
        others = [k for k, c in enumerate(owners) if c != busiest and loads[c] < end and out[k]]
        for a in (k for k, c in enumerate(owners) if c == busiest):
            if len(out[a]) < 2:
                continue
            for pos, stop in enumerate(out[a]):
                if stop.sensor is None:
                    continue
                near = sorted(others, key=lambda k: _gap_m(out[k], stop))[:NEAREST_SORTIES]
                if not near:
                    continue
                shorter = out[a][:pos] + out[a][pos + 1 :]
                t_a = time_s(legs_for(shorter, fleet))
                for b in near:
                    longer = _inserted(out[b], stop)
                    t_b = time_s(legs_for(longer, fleet))
                    if t_b > endurance_s:
                        continue
                    after = max(
                        loads[busiest] - times[a] + t_a,
                        loads[owners[b]] - times[b] + t_b,
                    )
                    if after < end - 1e-6 and (best is None or after < best[0]):
                        best = (after, a, b, shorter, longer, t_a, t_b)
        if best is None:
            break
        _, a, b, shorter, longer, t_a, t_b = best
        out[a], out[b], times[a], times[b] = shorter, longer, t_a, t_b
    return out


def _gap_m(route: Sequence[Stop], stop: Stop) -> float:
    return min(abs(s.east_m - stop.east_m) + abs(s.north_m - stop.north_m) for s in route)


def _inserted(route: Sequence[Stop], stop: Stop) -> list[Stop]:
    """``route`` with ``stop`` where it adds the least path (from and back to the base)."""
    points = [(0.0, 0.0), *((s.east_m, s.north_m) for s in route), (0.0, 0.0)]
    here = (stop.east_m, stop.north_m)

    def added(k: int) -> float:
        a, b = points[k], points[k + 1]
        return math.dist(a, here) + math.dist(here, b) - math.dist(a, b)

    k = min(range(len(points) - 1), key=added)
    return [*route[:k], stop, *route[k:]]
