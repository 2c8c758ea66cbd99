"""The robustness model: disks shrunk by the position error, pass-by corners cut by the
acceptance radius. Plans made without it lose sensors in it (the real-autopilots finding);
every planner's missions pass it; `ftpgcs check` names who falls short and why."""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from ftpgcs.autopilots import autopilot
from ftpgcs.bench.paper import random_instance
from ftpgcs.cli import main
from ftpgcs.geodesy import LocalFrame
from ftpgcs.mission import Firmware, build_missions, flown_problem, robust_check
from ftpgcs.planning.corners import cut_corners
from ftpgcs.planning.plan import Leg, LegKind
from ftpgcs.planning.problem import Fleet, Radio
from ftpgcs.planning.solve import plan
from tests.conftest import robust_plan

DATA = Path(__file__).parent / "data"
FRAME = LocalFrame(-35.363262, 149.165237, 584.0)
RADIO = Radio(100.0, 2.0, 80.0, 3.0)


def fig7_field(seed: int, n: int = 40, vehicles: int = 1):
    fleet = Fleet(vehicles, 60.0, 10.0, 10.0, 2.0)
    return random_instance(
        np.random.default_rng(seed), n, RADIO, fleet, (1.0, 3.0), 2000.0, base="centre"
    )


def hover_heavy_field(seed: int, n: int = 20, vehicles: int = 1):
    fleet = Fleet(vehicles, 60.0, 10.0, 10.0, 2.0)
    radio = Radio(100.0, 0.05, 80.0, 3.0)
    return random_instance(
        np.random.default_rng(seed), n, radio, fleet, (20.0, 40.0), 2000.0, base="centre"
    )


# --- corners -------------------------------------------------------------------------------


def test_a_corner_is_cut_by_a_chord_from_a_before_to_a_after() -> None:
    legs = [
        Leg(LegKind.TAKEOFF, (0, 0, 0), (0, 0, 30)),
        Leg(LegKind.TRANSIT, (0, 0, 30), (100, 0, 30)),
        Leg(LegKind.TRANSIT, (100, 0, 30), (100, 100, 30)),
        Leg(LegKind.HOVER, (100, 100, 30), (100, 100, 30), hover_s=5.0),
        Leg(LegKind.TRANSIT, (100, 100, 30), (0, 100, 30)),
        Leg(LegKind.DIVE, (0, 100, 30), (0, 100, 12)),
        Leg(LegKind.CLIMB, (0, 100, 12), (0, 100, 30)),
        Leg(LegKind.RETURN, (0, 100, 30), (0, 0, 30)),
        Leg(LegKind.LAND, (0, 0, 30), (0, 0, 0)),
    ]
    flown, source = cut_corners(legs, 2.0)
    corners = [(leg.start, leg.end) for leg in flown if leg.kind is LegKind.CORNER]
    assert corners == [
        ((98.0, 0.0, 30.0), (100.0, 2.0, 30.0)),  # the pass-by turn
        ((2.0, 100.0, 30.0), (0.0, 100.0, 28.0)),  # into the dive
        ((0.0, 100.0, 14.0), (0.0, 100.0, 14.0)),  # the bottom of a dive with no hover
        ((0.0, 100.0, 28.0), (0.0, 98.0, 30.0)),  # out of the climb
    ]
    # Take-off top, the hover and the point above the landing are stops: never cut.
    kinds = [leg.kind for leg in flown]
    assert kinds[0] is LegKind.TAKEOFF and flown[1].start == (0, 0, 30)
    hover = kinds.index(LegKind.HOVER)
    assert flown[hover - 1].end == (100, 100, 30) and flown[hover + 1].start == (100, 100, 30)
    assert flown[-2].end == (0, 0, 30) and flown[-1].kind is LegKind.LAND
    assert source[hover] == 3 and sorted(set(source)) == list(range(len(legs)))


def test_a_cut_takes_at_most_half_of_a_short_leg_and_a_passed_hover_stays_a_marker() -> None:
    legs = [
        Leg(LegKind.TRANSIT, (0, 0, 30), (100, 0, 30)),
        Leg(LegKind.HOVER, (100, 0, 30), (100, 0, 30)),
        Leg(LegKind.TRANSIT, (100, 0, 30), (100, 1, 30)),
        Leg(LegKind.TRANSIT, (100, 1, 30), (0, 1, 30)),
    ]
    kept, _ = cut_corners(legs, 2.0)
    assert kept[1].end == (100, 0, 30)  # the hover is a stop
    flown, source = cut_corners(legs, 2.0, passed_hovers={1})
    assert flown[0].end == (99.5, 0.0, 30.0)  # half of the 1 m leg, not 2 m
    assert flown[1].kind is LegKind.CORNER
    assert flown[2].kind is LegKind.HOVER and source[2] == 1  # a marker, for the hover fit
    assert math.dist(flown[3].start, (100.0, 0.5, 30.0)) < 1e-9


# --- plans and missions --------------------------------------------------------------------


PARAMS = autopilot(Firmware.ARDUPILOT).defaults  # e = 2.5 m, a = 2 m


def _lost(problem, fp) -> int:
    """Sensors short in the robustness model for missions built with no margin at all."""
    razor = replace(PARAMS, position_error_m=0.0, acceptance_radius_m=0.0)
    built = build_missions(fp, problem, FRAME, Firmware.ARDUPILOT, razor)
    assert built.evaluation.all_collected  # everything, in the paper's model
    return len(robust_check(built.missions, FRAME, problem, PARAMS).short)


def test_plans_made_without_a_margin_lose_sensors_in_real_flight() -> None:
    # The finding, kept as a test that the model has teeth: the paper's plan on a
    # Fig. 7 field collects everything on paper and loses sensors with 2.5 m of error.
    p = fig7_field(7)
    assert _lost(p, plan(p, "ftpm")) >= 3


@pytest.mark.parametrize("algorithm", ["ftpm", "ftpsa", "balanced", "vrp"])
@pytest.mark.parametrize("firmware", list(Firmware))
@pytest.mark.parametrize("field", ["fig7", "hover-heavy"])
def test_every_planners_missions_pass_the_robust_check(
    algorithm: str, firmware: Firmware, field: str
) -> None:
    p = fig7_field(3, vehicles=3) if field == "fig7" else hover_heavy_field(5, vehicles=2)
    pilot = autopilot(firmware)
    planned = plan(flown_problem(p, pilot, pilot.defaults), algorithm)  # as `ftpgcs plan` does
    built = build_missions(planned, p, FRAME, firmware)
    check = robust_check(built.missions, FRAME, p, autopilot(firmware).defaults)
    assert check.all_collected and check.violations == ()
    assert built.robust.all_collected
    if field == "fig7":
        # ... and with more error than planned for, transit visits fall short: it measures.
        worse = replace(PARAMS, position_error_m=12.0)
        assert robust_check(built.missions, FRAME, p, worse).short


def test_the_margin_costs_little_time() -> None:
    p = fig7_field(11, vehicles=3)
    paper = plan(p, "ftpm").max_time_s
    robust = build_missions(robust_plan(p), p, FRAME, Firmware.ARDUPILOT).evaluation.max_time_s
    assert paper < robust < 1.10 * paper


# --- ftpgcs check --------------------------------------------------------------------------


def test_check_names_the_sensors_a_razor_thin_plan_loses_and_why(tmp_path: Path, capsys) -> None:
    thin = tmp_path / "thin.toml"
    text = (DATA / "small.toml").read_text()
    thin.write_text(text + "\n[autopilot]\nposition_error_m = 0.0\nacceptance_radius_m = 0.0\n")
    out = tmp_path / "out"
    assert main(["plan", str(thin), "--out", str(out)]) == 0
    capsys.readouterr()
    files = sorted(str(f) for f in out.glob("vehicle-*.waypoints"))
    # In the paper's model they are fine ...
    args = ["check", str(DATA / "small.toml"), *files]
    assert main([*args, "--position-error", "0", "--acceptance-radius", "0"]) == 0
    capsys.readouterr()
    # ... and with the default margin, sensors fall short, each with its reason.
    assert main(args) == 1
    shown = capsys.readouterr().out
    assert "disks shrunk by 2.5 m of position error, pass-by waypoints cut by 2 m" in shown
    shorts = [line for line in shown.splitlines() if line.startswith("short: ")]
    assert shorts
    assert all(("edge" in line) or ("passes without stopping" in line) for line in shorts)
    # The files ftpgcs plan writes by default pass.
    robust = tmp_path / "robust"
    assert main(["plan", str(DATA / "small.toml"), "--out", str(robust)]) == 0
    capsys.readouterr()
    files = sorted(str(f) for f in robust.glob("vehicle-*.waypoints"))
    assert main(["check", str(DATA / "small.toml"), *files]) == 0
    assert "all 4 sensors' data collected" in capsys.readouterr().out


def test_check_refuses_a_position_error_the_disks_cannot_take(tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    assert main(["plan", str(DATA / "small.toml"), "--out", str(out)]) == 0
    files = sorted(str(f) for f in out.glob("vehicle-*.waypoints"))
    capsys.readouterr()
    assert main(["check", str(DATA / "small.toml"), *files, "--position-error", "500"]) == 2
    assert "position_error_m: must be in [0, r/2)" in capsys.readouterr().err
