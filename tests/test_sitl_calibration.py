"""The expected flight time against what SITL really flew.

``tests/data/sitl_flights/`` holds missions flown on ArduCopter SITL and PX4 SITL (SIH) from
``../shared/sitl``, at speed-up 5, and their flown times on the vehicle's clock (take-off to
landed and disarmed, as the flight report counts them): missions ftpgcs planned (e2e.toml,
small.toml, the Fig. 7 example) and missions written to time each phase (long legs, corners
of 28-150 degrees, dives, hovers). Each repeat is a row. The model's defaults were fitted on the
phase and corner missions only; the planned ones are the check.
"""

from __future__ import annotations

import csv
import statistics
from pathlib import Path

import pytest

from ftpgcs.autopilots import autopilot
from ftpgcs.formats.waypoints import read_waypoints
from ftpgcs.mission import mission_legs
from ftpgcs.planning.flight_time import expected_time_s
from ftpgcs.scenario import load_scenario

FLIGHTS = Path(__file__).parent / "data" / "sitl_flights"


def _errors(firmware: str) -> dict[str, float]:
    scenario = load_scenario(FLIGHTS / "calib.toml")  # same base; speeds come from the items
    params = autopilot(firmware).defaults
    out = {}
    for row in csv.DictReader((FLIGHTS / "flights.csv").open()):
        if row["firmware"] != firmware:
            continue
        mission = read_waypoints(FLIGHTS / row["mission"], autopilot(firmware).firmware, 1)
        flight = mission_legs(mission, scenario.frame, scenario.problem)
        expected = expected_time_s(
            flight.legs, params, flight.horizontal_speed_m_s, flight.vertical_speed_m_s
        )
        out[row["flight"]] = float(row["flown_s"]) / expected - 1.0
    return out


def test_ardupilot_flies_within_one_percent_of_expected() -> None:
    errors = _errors("ardupilot")
    assert len(errors) == 16
    assert max(abs(e) for e in errors.values()) < 0.01, errors


def test_px4_flies_within_three_percent_of_expected() -> None:
    errors = _errors("px4")
    assert len(errors) == 16
    # SIH repeats to 1.6-2.7 % on the same mission; one corner-heavy repeat sits at +3.1 %.
    assert statistics.median(abs(e) for e in errors.values()) < 0.015, errors
    assert sum(abs(e) > 0.03 for e in errors.values()) <= 1, errors
    assert max(abs(e) for e in errors.values()) < 0.035, errors


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_the_old_stop_everywhere_model_would_not_do(firmware: str) -> None:
    # The same flights against the published defaults with no corner, settle or landing
    # terms: the calibration is what brings them in.
    from dataclasses import replace

    plain = replace(
        autopilot(firmware).defaults,
        horizontal_accel_m_s2=3.0 if firmware == "px4" else 2.5,
        corner_speed_90_m_s=0.0,
        corner_exponent=0.0,
        corner_reverse_m_s=0.0,
        cruise_drag_s_m=0.0,
        pass_hover_max_s=0.0,
        hover_settle_s=0.0,
        climb_settle_s=0.0,
        takeoff_extra_s=0.0,
        land_start_s=0.0,
        land_detect_s=0.0,
    )
    scenario = load_scenario(FLIGHTS / "calib.toml")
    worst = 0.0
    for row in csv.DictReader((FLIGHTS / "flights.csv").open()):
        if row["firmware"] != firmware:
            continue
        mission = read_waypoints(FLIGHTS / row["mission"], autopilot(firmware).firmware, 1)
        flight = mission_legs(mission, scenario.frame, scenario.problem)
        expected = expected_time_s(
            flight.legs, plain, flight.horizontal_speed_m_s, flight.vertical_speed_m_s
        )
        worst = max(worst, abs(float(row["flown_s"]) / expected - 1.0))
    assert worst > 0.03
