"""How deep each visit dives, chosen on the routes as flown by a continuous 1-D search.

PPSA picks a visit's dive on a grid, for an idealised radial round trip. Once the routes are
drawn, what the rest of the fleet's legs gather from each sensor is known, and a visit's time
is a function of its hover altitude a alone (its point stays where the route has it):

    t(a) = 2 (h - a) / v_h + hold(max(N - D_vert(a), 0) / C(rho, a))

N is the data the visit's own dive, hover and climb must gather (what the sensor still
lacks once every other leg has flown, corners cut as the robustness model cuts them:
flown.fit_stops), D_vert(a) what the dive and the climb gather (Gauss-Legendre on the
vertical legs), C the rate at the hover and ``hold`` the autopilot's rule for a stop (at
least its shortest stop, rounded up to its step: FlightRules.stop_s). Disks are disjoint, so
each visit's depth is independent of the others'.

``best_altitudes_m`` minimises the continuous t (hold = identity) over [h0, h] by a coarse
scan for the basin (t need not be unimodal) then golden-section search in it; then, with
the hold, it also tries the shallowest dive whose hover still fits in the same held time
(a hover of 47.3 s that ArduCopter holds for 48 s leaves 0.7 s to spend on diving less) and
the shallowest whose hover fits in one step less. Each is found by bisection: the hover
only grows with the altitude.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from ftpgcs.planning.flown import fit_stops
from ftpgcs.planning.plan import LegKind
from ftpgcs.planning.problem import Problem
from ftpgcs.planning.radio import rate
from ftpgcs.planning.route import Stop, legs_for

FloatArray = NDArray[np.float64]

_SCAN = 65  # altitudes of the coarse scan, h0 to h
_STEPS = 40  # golden section and bisection: the bracket shrinks to ~1e-8 of its width
_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(24)
_WORTH_S = 1e-3  # a new depth must save this much on its visit
_MARGIN_S = 0.05
"""What a hover fitted into a held time keeps to spare: missions store altitudes to the
centimetre, and 1 cm shallower lengthens a hover-heavy visit's hover by about 0.01 s."""


def _vertical_data(problem: Problem, rho: FloatArray, alt: FloatArray) -> FloatArray:
    """What a dive from the cruise altitude to ``alt`` (k, j) and the climb back gather, for
    visits (k,) at ``rho`` m from their sensors."""
    fleet = problem.fleet
    h = fleet.cruise_alt_m
    # Gauss-Legendre on [a, h]: z = a + (h - a)(1 + node) / 2, weight (h - a) / 2.
    z = alt[..., None] + (h - alt)[..., None] * 0.5 * (1.0 + _NODES)
    c = rate(np.sqrt(rho[:, None, None] ** 2 + z**2), problem.radio)
    return np.asarray(
        2.0 / fleet.vertical_speed_m_s * (h - alt) * 0.5 * np.einsum("kjn,n->kj", c, _WEIGHTS)
    )


def _parts_s(
    problem: Problem, rho: FloatArray, need: FloatArray, alt: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """(dive and climb, hover) for visits (k,) at ``rho`` m from their sensors that must gather
    ``need``, at hover altitudes ``alt`` of shape (k, j)."""
    fleet = problem.fleet
    left = np.maximum(need[:, None] - _vertical_data(problem, rho, alt), 0.0)
    hover = left / rate(np.sqrt(rho[:, None] ** 2 + alt**2), problem.radio)
    return np.asarray(2.0 * (fleet.cruise_alt_m - alt) / fleet.vertical_speed_m_s), hover


def _hover_s(problem: Problem, rho: FloatArray, need: FloatArray, alt: FloatArray) -> FloatArray:
    return _parts_s(problem, rho, need, alt[:, None])[1][:, 0]


def _held_s(problem: Problem, hover_s: FloatArray) -> FloatArray:
    """Hovers as the autopilot holds them (vectorised FlightRules.stop_s)."""
    rules = problem.flight
    held = hover_s
    if rules.hover_step_s > 0:
        held = np.ceil(hover_s / rules.hover_step_s - 1e-9) * rules.hover_step_s
    return np.asarray(np.maximum(held, rules.min_stop_s))


def _shallowest_m(
    problem: Problem,
    rho: FloatArray,
    need: FloatArray,
    lo: FloatArray,
    hi: FloatArray,
    hover_s: FloatArray,
) -> FloatArray:
    """Per visit, the highest altitude in [lo, hi] whose hover is at most ``hover_s``, or NaN
    where even ``lo`` needs more."""
    fits = _hover_s(problem, rho, need, lo) <= hover_s
    top = _hover_s(problem, rho, need, hi) <= hover_s
    for _ in range(_STEPS):
        middle = 0.5 * (lo + hi)
        ok = _hover_s(problem, rho, need, middle) <= hover_s
        lo, hi = np.where(ok, middle, lo), np.where(ok, hi, middle)
    return np.asarray(np.where(top, hi, np.where(fits, lo, np.nan)))


def _continuous_best_m(problem: Problem, rho: FloatArray, need: FloatArray) -> FloatArray:
    """Per visit, the altitude of least continuous t(a) (hovers not held)."""
    fleet = problem.fleet
    h, h0 = fleet.cruise_alt_m, fleet.min_alt_m
    k = len(rho)

    def t(alt: FloatArray) -> FloatArray:
        dive, hover = _parts_s(problem, rho, need, alt)
        return dive + hover

    grid = np.linspace(h0, h, _SCAN)
    at = np.argmin(t(np.broadcast_to(grid, (k, _SCAN))), axis=1)
    lo, hi = grid[np.maximum(at - 1, 0)], grid[np.minimum(at + 1, _SCAN - 1)]
    ratio = 0.5 * (np.sqrt(5.0) - 1.0)
    x1, x2 = hi - ratio * (hi - lo), lo + ratio * (hi - lo)
    t1, t2 = t(x1[:, None])[:, 0], t(x2[:, None])[:, 0]
    for _ in range(_STEPS):
        left = t1 <= t2  # the minimum lies in [lo, x2]: drop (x2, hi], else [lo, x1)
        hi, lo = np.where(left, x2, hi), np.where(left, lo, x1)
        keep, kept_t = np.where(left, x1, x2), np.where(left, t1, t2)
        fresh = np.where(left, hi - ratio * (hi - lo), lo + ratio * (hi - lo))
        fresh_t = t(fresh[:, None])[:, 0]
        x1, t1 = np.where(left, fresh, keep), np.where(left, fresh_t, kept_t)
        x2, t2 = np.where(left, keep, fresh), np.where(left, kept_t, fresh_t)
    # The search's end, the scan's best node, or either end of the range: the least.
    options = np.stack([np.where(t1 <= t2, x1, x2), grid[at], np.full(k, h0), np.full(k, h)], 1)
    return np.asarray(options[np.arange(k), np.argmin(t(options), axis=1)])


def best_altitudes_m(
    problem: Problem, rho_m: FloatArray, need: FloatArray, current_m: FloatArray
) -> FloatArray:
    """Per visit, the hover altitude in [h0, h] of least t(a) as held (module docstring); the
    ``current_m`` altitude where nothing is quicker. Every visit keeps a hover of at least
    _MARGIN_S: a hover point without one is flown through, its corner cut."""
    rules = problem.flight
    fleet = problem.fleet
    low = np.full(len(rho_m), fleet.min_alt_m)
    top = np.full(len(rho_m), fleet.cruise_alt_m)
    free = _continuous_best_m(problem, rho_m, need)
    # Where the dive and climb alone would gather it all, the shallowest dive that still
    # leaves a hover worth holding.
    least = np.full(len(rho_m), 2 * _MARGIN_S)
    candidates = [current_m, free, _shallowest_m(problem, rho_m, need, low, top, least)]
    if rules.hover_step_s > 0 or rules.min_stop_s > 0:
        held = _held_s(problem, _hover_s(problem, rho_m, need, free))
        candidates.append(_shallowest_m(problem, rho_m, need, free, top, held - _MARGIN_S))
        fewer = held - rules.hover_step_s
        fewer = np.where(fewer >= max(rules.min_stop_s, _MARGIN_S), fewer, -1.0)
        candidates.append(_shallowest_m(problem, rho_m, need, low, free, fewer - _MARGIN_S))
    options = np.stack(candidates, axis=1)
    usable = ~np.isnan(options)
    options = np.where(usable, options, current_m[:, None])
    dive, hover = _parts_s(problem, rho_m, need, options)
    usable &= hover >= _MARGIN_S
    usable[:, 0] = True
    cost = np.where(usable, dive + _held_s(problem, hover), np.inf)
    cost[:, 1:] += _WORTH_S  # the current depth wins ties
    return np.asarray(options[np.arange(len(rho_m)), np.argmin(cost, axis=1)])


def settle_depths(problem: Problem, routes: Sequence[Sequence[Stop]]) -> list[list[Stop]]:
    """The routes with each diving visit's hover altitude chosen for the legs as flown.

    Only visits that dive and stop to hover move: one at the cruise altitude stays there (a
    dive would change which corners the copter cuts), and a sensor visited by more than one
    copter (a hover shared between them) keeps its visits. The hovers themselves are sized
    afterwards by the evaluator (solve.certify).
    """
    fleet = problem.fleet
    h = fleet.cruise_alt_m
    out = [list(r) for r in routes]
    if all(s.hover_alt_m is None for r in routes for s in r):
        return out  # no visit dives (Fig. 7's fields): nothing to fly as flown
    legs = [legs_for(r, fleet) for r in routes]
    fit = fit_stops(problem, legs, problem.flight.acceptance_radius_m)
    counts = np.bincount(
        [s.sensor for r in routes for s in r if s.sensor is not None], minlength=problem.n
    )
    # Each visit's hover leg follows its dive; its place in the route is its visit's.
    moving: list[tuple[int, int, Stop, float, float]] = []  # (vehicle, stop, it, alt, hover)
    for k, route in enumerate(routes):
        visits = iter(j for j, s in enumerate(route) if s.sensor is not None)
        for j, leg in enumerate(legs[k]):
            if leg.kind is not LegKind.DIVE:
                continue
            at = next(visits)
            while route[at].sensor != leg.sensor:
                at = next(visits)
            stop = route[at]
            held = fit.hover_s.get((k, j + 1), 0.0) if j + 1 in fit.stops[k] else 0.0
            if held > 0 and counts[leg.sensor] == 1 and stop.hover_alt_m is not None:
                moving.append((k, at, stop, stop.hover_alt_m, held))
    if not moving:
        return out
    sensor = np.array([s.sensor for _, _, s, _, _ in moving], dtype=np.int64)
    xy = np.array([(s.east_m, s.north_m) for _, _, s, _, _ in moving])
    rho = np.hypot(*(xy - problem.xy_m[sensor]).T)
    current = np.array([alt for _, _, _, alt, _ in moving])
    hover = np.array([s for _, _, _, _, s in moving])
    # What the visit's own dive, hover and climb gather at its depth now: its need.
    c = rate(np.hypot(rho, current), problem.radio)
    need = np.asarray(_vertical_data(problem, rho, current[:, None])[:, 0] + hover * c)
    best = best_altitudes_m(problem, rho, need, current)
    # The hover each will need (a little over: the evaluator sizes it exactly afterwards,
    # and a planned hover shorter than the fitted one reads as an estimate gone wrong).
    hovers = _hover_s(problem, rho, need, best) * (1 + 1e-3)
    for (k, at, stop, _, _), alt, hover in zip(moving, best.tolist(), hovers.tolist(), strict=True):
        if alt != stop.hover_alt_m:
            out[k][at] = replace(stop, hover_alt_m=None if alt >= h - 1e-9 else alt, hover_s=hover)
    return out
