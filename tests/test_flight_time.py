"""Expected flight times: trapezoidal legs, each firmware's take-off and landing, overrides."""

from __future__ import annotations

from pathlib import Path

import pytest

from ftpgcs.autopilots import autopilot
from ftpgcs.errors import ScenarioError
from ftpgcs.mission import Firmware, build_missions
from ftpgcs.planning.flight_time import expected_time_s, profile_time_s
from ftpgcs.planning.plan import Leg, LegKind
from ftpgcs.scenario import load_scenario
from tests.conftest import robust_plan

DATA = Path(__file__).parent / "data"


def test_profiles_by_hand() -> None:
    assert profile_time_s(100.0, 10.0, 2.5) == pytest.approx(14.0)  # 4 + 6 + 4
    assert profile_time_s(40.0, 10.0, 2.5) == pytest.approx(8.0)  # exactly v^2/a: 4 + 4
    assert profile_time_s(10.0, 10.0, 2.5) == pytest.approx(4.0)  # triangle: 2 sqrt(10/2.5)
    assert profile_time_s(0.0, 10.0, 2.5) == 0.0


def _mission_legs() -> list[Leg]:
    h = 60.0
    return [
        Leg(LegKind.TAKEOFF, (0, 0, 0), (0, 0, h)),
        Leg(LegKind.TRANSIT, (0, 0, h), (1000, 0, h)),
        Leg(LegKind.DIVE, (1000, 0, h), (1000, 0, 20)),
        Leg(LegKind.HOVER, (1000, 0, 20), (1000, 0, 20), hover_s=7.0),
        Leg(LegKind.CLIMB, (1000, 0, 20), (1000, 0, h)),
        Leg(LegKind.RETURN, (1000, 0, h), (0, 0, h)),
        Leg(LegKind.LAND, (0, 0, h), (0, 0, 0)),
    ]


def test_ardupilot_follows_the_missions_vertical_speed_and_lands_slowly_at_the_end() -> None:
    got = expected_time_s(_mission_legs(), autopilot("ardupilot").defaults, 10.0, 2.0)
    takeoff = 60 / 2 + 2 / 1  # v/a = 2 s of ramps at 1 m/s^2
    transit = 1000 / 10 + 10 / 2.5
    dive = climb = 40 / 2 + 2 / 1
    land = (50 / 2 + 2 / 1) + 10 / 0.5  # WPNAV_SPEED_DN (= mission's) to 10 m, then 0.5 m/s
    assert got == pytest.approx(takeoff + 2 * transit + dive + 7 + climb + land)


def test_px4_climbs_and_descends_at_its_own_speeds() -> None:
    got = expected_time_s(_mission_legs(), autopilot("px4").defaults, 10.0, 2.0)
    takeoff = 60 / 1.5 + 1.5 / 3
    transit = 1000 / 10 + 10 / 3
    dive = 40 / 1.5 + 1.5 / 3
    climb = 40 / 3 + 3 / 3
    land = (50 / 1.5 + 1.5 / 3) + 10 / 0.7
    assert got == pytest.approx(takeoff + 2 * transit + dive + 7 + climb + land)


def test_the_expected_time_exceeds_the_paper_model_by_the_stops(tmp_path: Path) -> None:
    scenario = load_scenario(DATA / "small.toml")
    p = scenario.problem
    built = build_missions(robust_plan(p), p, scenario.frame, Firmware.ARDUPILOT)
    for model_s, expected in zip(built.mission_time_s, built.expected_time_s, strict=True):
        # Every stop costs v/a of ramps (4 s at 10 m/s and 2.5 m/s^2), the landing more.
        assert model_s + 10 < expected < model_s * 1.3


def test_a_scenario_may_override_the_autopilot_defaults(tmp_path: Path) -> None:
    text = (DATA / "small.toml").read_text()
    head, tail = text.split("[[sensors]]", 1)
    path = tmp_path / "s.toml"
    path.write_text(
        head
        + "[autopilot]\nhorizontal_accel_m_s2 = 1.0\nland_speed_m_s = 0.3\n\n[[sensors]]"
        + tail
    )
    scenario = load_scenario(path)
    assert scenario.autopilot == {"horizontal_accel_m_s2": 1.0, "land_speed_m_s": 0.3}
    params = autopilot("ardupilot").params(dict(scenario.autopilot))
    assert params.horizontal_accel_m_s2 == 1.0 and params.vertical_accel_m_s2 == 1.0
    path.write_text(head + "[autopilot]\nland_speed = 0.3\n\n[[sensors]]" + tail)
    with pytest.raises(ScenarioError, match=r"autopilot\.land_speed"):
        load_scenario(path)
    path.write_text(head + "[autopilot]\nland_speed_m_s = -1.0\n\n[[sensors]]" + tail)
    with pytest.raises(ScenarioError, match=r"autopilot\.land_speed_m_s"):
        load_scenario(path)
