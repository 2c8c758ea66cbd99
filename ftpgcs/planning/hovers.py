"""Hover times as the paper's formula (14) defines them: the data the flight legs leave over.

PPSA sizes each hover from a low estimate of the data gathered in flight, on an idealised
round trip. Once the legs are drawn, the evaluator knows exactly what they gather, so every
hover is set to the rest: no longer than needed, never too short. Where two copters share a
sensor they keep the proportions the planner gave them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ftpgcs.errors import PlanningError
from ftpgcs.planning.evaluate import Evaluation, evaluate
from ftpgcs.planning.plan import Leg, LegKind
from ftpgcs.planning.problem import Problem
from ftpgcs.planning.radio import hover_rates

# Ask for a hair more than the exact rest, so that float rounding never leaves a sensor short.
_SAFETY = 1e-6


def _exact(hover_s: float) -> float:
    return hover_s


@dataclass(frozen=True)
class FittedHovers:
    legs: list[list[Leg]]
    """The legs with hovers set; unneeded hovers dropped."""
    hover_s: dict[tuple[int, int], float]
    """New duration of each input hover leg, by (vehicle, leg index in the input); 0: dropped."""
    result: Evaluation
    lengthened: tuple[int, ...]
    """Sensors whose hovers had to grow beyond what the planner gave (its estimate was high)."""


def fit_hovers(
    problem: Problem,
    fleet_legs: Sequence[Sequence[Leg]],
    round_up: Callable[[float], float] = _exact,
    keep_unneeded: bool = False,
) -> FittedHovers:
    """Set every hover to what its sensor still needs; ``round_up`` applies a firmware's rule.

    A hover that is not needed is dropped, or with ``keep_unneeded`` kept at 0 s as a place
    to hover should a later step (rounding coordinates for a mission) need one. A sensor that
    still lacks data and has no hover is a PlanningError.
    """
    # Legs built directly, not by dataclasses.replace: a field of 10,000 sensors makes
    # hundreds of thousands here, and replace costs several times the constructor.
    hover = LegKind.HOVER
    zeroed = [
        [
            Leg(hover, leg.start, leg.end, 0.0, leg.sensor) if leg.kind is hover else leg
            for leg in legs
        ]
        for legs in fleet_legs
    ]
    flight = evaluate(problem, zeroed)
    missing = np.maximum(flight.required * (1 + _SAFETY) - flight.total, 0.0)
    # The planner's hovers, in flight order: where, for which sensor, and what they gather.
    where = [
        (k, j)
        for k, legs in enumerate(fleet_legs)
        for j, leg in enumerate(legs)
        if leg.kind is LegKind.HOVER and leg.sensor is not None
    ]
    hovers = [fleet_legs[k][j] for k, j in where]
    sensor = np.array([leg.sensor for leg in hovers], dtype=np.int64)
    at = np.array([leg.start for leg in hovers], dtype=float).reshape(-1, 3)
    ground = None if problem.ground_m is None else problem.ground_m[sensor]
    c = hover_rates(at, problem.xy_m[sensor], problem.radio, ground)
    data = np.array([leg.hover_s for leg in hovers], dtype=float) * c
    planned = np.bincount(sensor, weights=data, minlength=problem.n)
    shares = np.bincount(sensor, minlength=problem.n)
    short = missing > 0
    alone = np.flatnonzero(short & (shares == 0))
    if len(alone):
        i = int(alone[0])
        raise PlanningError(
            f"sensor {problem.sensors[i].id!r} lacks {missing[i]:.6g} of its data and no "
            "vehicle hovers there"
        )
    lengthened = np.flatnonzero(short & (planned * (1 + 1e-9) < missing)).tolist()
    # Sensors served by several hovers keep the planner's proportions between them.
    total = planned[sensor]
    part = np.where(total > 0, data / np.where(total > 0, total, 1.0), 1.0 / shares[sensor])
    needed = missing[sensor] * part / c
    new_hover = {
        key: float(round_up(float(s)))
        for key, s, i in zip(where, needed.tolist(), sensor.tolist(), strict=True)
        if short[i]
    }
    legs_out = []
    for k, legs in enumerate(fleet_legs):
        kept = []
        for j, leg in enumerate(legs):
            if leg.kind is LegKind.HOVER:
                hover_s = new_hover.get((k, j), 0.0)
                if hover_s <= 0.0 and not keep_unneeded:
                    continue  # the flight legs already gather this sensor's data
                leg = Leg(leg.kind, leg.start, leg.end, hover_s, leg.sensor)
            kept.append(leg)
        legs_out.append(kept)
    result = evaluate(problem, legs_out)
    if result.short:
        ids = ", ".join(problem.sensors[i].id for i in result.short)
        raise PlanningError(f"data still missing after fitting the hovers: {ids}")
    durations = {
        (k, j): new_hover.get((k, j), 0.0)
        for k, legs in enumerate(fleet_legs)
        for j, leg in enumerate(legs)
        if leg.kind is LegKind.HOVER
    }
    return FittedHovers(legs_out, durations, result, tuple(lengthened))
