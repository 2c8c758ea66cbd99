"""Shared fixtures: named problems built in code, and a random-instance strategy."""

from __future__ import annotations

import os
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import settings

from ftpgcs.mission import Firmware, MissionItem, build_missions
from ftpgcs.planning.plan import FlightPlan
from ftpgcs.planning.problem import Fleet, Problem, Radio, Sensor
from ftpgcs.planning.solve import plan
from ftpgcs.scenario import load_scenario

# Locally every run draws new examples (that is how they find bugs); in CI the draws are fixed,
# so a submission never fails on an example nobody has seen.
settings.register_profile("ci", derandomize=True, deadline=None)
if os.environ.get("CI"):
    settings.load_profile("ci")


PAPER_RADIO = Radio(range_m=100.0, bandwidth=2.0, ref_snr_db=80.0, path_loss_exponent=3.0)


def paper_fleet(vehicles: int = 1, **overrides: float) -> Fleet:
    """The paper's Fig. 7 fleet: h = 60, h0 = 10, v_f = 10, v_h = 2."""
    values: dict[str, float] = {
        "cruise_alt_m": 60.0,
        "min_alt_m": 10.0,
        "horizontal_speed_m_s": 10.0,
        "vertical_speed_m_s": 2.0,
    }
    values.update(overrides)
    return Fleet(vehicles, **values)  # type: ignore[arg-type]


def make_problem(
    xy: list[tuple[float, float]] | np.ndarray,
    data: list[float] | np.ndarray,
    vehicles: int = 1,
    radio: Radio = PAPER_RADIO,
    **fleet: float,
) -> Problem:
    sensors = tuple(
        Sensor(f"s{i + 1}", float(x), float(y), float(v))
        for i, ((x, y), v) in enumerate(zip(xy, data, strict=True))
    )
    return Problem(radio, paper_fleet(vehicles, **fleet), sensors)


def random_field(
    rng: np.random.Generator, n: int, size_m: float = 2000.0, gap_m: float = 160.0
) -> np.ndarray:
    """n points in a square, at least gap_m apart (disks of r = 80 m stay disjoint)."""
    pts: list[np.ndarray] = []
    while len(pts) < n:
        p = rng.uniform(0.0, size_m, 2)
        if all(np.hypot(*(p - q)) >= gap_m for q in pts):
            pts.append(p)
    return np.array(pts)


@pytest.fixture
def small_problem() -> Problem:
    """Five sensors around the base, Fig. 7's radio and fleet, three copters."""
    xy = [(300.0, 100.0), (600.0, 450.0), (200.0, 700.0), (-400.0, 300.0), (-250.0, -500.0)]
    return make_problem(xy, [1.5, 2.0, 40.0, 2.5, 3.0], vehicles=3)


ROBUST_ERROR_M = 2.5  # both firmwares' default position error


def robust_plan(problem: Problem, algorithm: str = "ftpm") -> FlightPlan:
    """A plan for missions: made with the default robustness margin, as ``ftpgcs plan`` does."""
    return plan(problem.with_position_error(ROBUST_ERROR_M), algorithm)


def hovering_missions(firmware: Firmware) -> list[tuple[MissionItem, ...]]:
    """small.toml for three copters, with 200 times the data: missions that dive and hover,
    for the link tests."""
    scenario = load_scenario(Path(__file__).parent / "data" / "small.toml")
    problem = scenario.problem
    problem = replace(
        problem,
        fleet=replace(problem.fleet, vehicles=3),
        sensors=tuple(replace(s, data=s.data * 200) for s in problem.sensors),
    )
    built = build_missions(robust_plan(problem), problem, scenario.frame, firmware).missions
    return [m.items for m in built]
