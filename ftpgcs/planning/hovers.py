"""Hover times as the paper's formula (14) defines them: the data the flight legs leave over.

PPSA sizes each hover from a low estimate of the data gathered in flight, on an idealised
round trip. Once the legs are drawn, the evaluator knows exactly what they gather, so every
hover is set to the rest: no longer than needed, never too short. Where two copters share a
sensor they keep the proportions the planner gave them.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import numpy as np

from ftpgcs.errors import PlanningError
from ftpgcs.planning.evaluate import Evaluation, evaluate
from ftpgcs.planning.plan import Leg, LegKind
from ftpgcs.planning.problem import Problem
from ftpgcs.planning.radio import hover_rate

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
    zeroed = [
        [replace(leg, hover_s=0.0) if leg.kind is LegKind.HOVER else leg for leg in legs]
        for legs in fleet_legs
    ]
    flight = evaluate(problem, zeroed)
    missing = np.maximum(flight.required * (1 + _SAFETY) - flight.total, 0.0)
    # Per sensor, the planner's hovers as (vehicle, leg, rate, planned data).
    shares: dict[int, list[tuple[int, int, float, float]]] = {}
    for k, legs in enumerate(fleet_legs):
        for j, leg in enumerate(legs):
            if leg.kind is LegKind.HOVER and leg.sensor is not None:
                c = hover_rate(leg.start, problem.xy_m[leg.sensor], problem.radio)
                shares.setdefault(leg.sensor, []).append((k, j, c, leg.hover_s * c))
    new_hover: dict[tuple[int, int], float] = {}
    lengthened = []
    for i in np.flatnonzero(missing > 0).tolist():
        if i not in shares:
            raise PlanningError(
                f"sensor {problem.sensors[i].id!r} lacks {missing[i]:.6g} of its data and no "
                "vehicle hovers there"
            )
        planned = sum(s[3] for s in shares[i])
        if planned * (1 + 1e-9) < missing[i]:
            lengthened.append(i)
        for k, j, c, data in shares[i]:
            part = data / planned if planned > 0 else 1.0 / len(shares[i])
            new_hover[(k, j)] = float(round_up(float(missing[i]) * part / c))
    legs_out = []
    for k, legs in enumerate(fleet_legs):
        kept = []
        for j, leg in enumerate(legs):
            if leg.kind is LegKind.HOVER:
                hover_s = new_hover.get((k, j), 0.0)
                if hover_s <= 0.0 and not keep_unneeded:
                    continue  # the flight legs already gather this sensor's data
                leg = replace(leg, hover_s=hover_s)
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
