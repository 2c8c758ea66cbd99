"""Expected flight times: trapezoidal legs, each firmware's take-off and landing, overrides."""

from __future__ import annotations

from pathlib import Path

import pytest

from ftpgcs.autopilots import autopilot
from ftpgcs.errors import ScenarioError
from ftpgcs.mission import Firmware, build_missions, with_wind_sweep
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


def test_ardupilot_follows_the_missions_vertical_speed_but_lands_at_its_own() -> None:
    p = autopilot("ardupilot").defaults
    got = expected_time_s(_mission_legs(), p, 10.0, 2.0)
    a = p.horizontal_accel_m_s2  # 1.57: its S-curves, as flown
    takeoff = p.takeoff_extra_s + 60 / 2 + 2 / 1  # v/a = 2 s of ramps at 1 m/s^2
    transit = 1000 / 10 + 10 / a  # from a stop (take-off) to a stop (dive)
    dive = 40 / 2 + 2 / 1
    climb = dive + p.climb_settle_s
    # NAV_LAND: WPNAV_SPEED_DN (1.5 m/s, not the mission's 2) to 10 m, then 0.5 m/s, with the
    # speed change between them, and the pause before and the touchdown after.
    high = 50 / 1.5 + (1.5**2 + 1.0**2) / (2 * 1.0 * 1.5)
    low = 10 / 0.5 + 0.5**2 / (2 * 1.0 * 0.5)
    land = p.land_start_s + high + low + p.land_detect_s
    assert got == pytest.approx(takeoff + 2 * transit + dive + 7 + climb + land)


def test_px4_climbs_and_descends_at_its_own_speeds_and_cruises_below_its_setpoint() -> None:
    p = autopilot("px4").defaults
    legs = _mission_legs()
    got = expected_time_s(legs, p, 10.0, 2.0)
    v_e = 10.0 * (1.0 - p.cruise_drag_s_m * 10.0)  # 9.73 m/s at 10 set
    transit = 1000 / v_e + v_e / p.horizontal_accel_m_s2
    dive = 40 / 1.5 + 1.5 / 3
    climb = 40 / 3 + 3 / 3 + p.climb_settle_s
    middle = expected_time_s(legs[1:-1], p, 10.0, 2.0)
    assert middle == pytest.approx(2 * transit + dive + 7 + climb)
    assert got > middle + 60 / 3 + 60 / 1.5  # take-off and landing at least at full speed


def test_a_corner_passed_without_stopping_costs_less_than_a_stop() -> None:
    h = 30.0
    square = [
        Leg(LegKind.TAKEOFF, (0, 0, 0), (0, 0, h)),
        Leg(LegKind.TRANSIT, (0, 0, h), (300, 0, h)),
        Leg(LegKind.TRANSIT, (300, 0, h), (300, 300, h)),
        Leg(LegKind.RETURN, (300, 300, h), (0, 0, h)),
        Leg(LegKind.LAND, (0, 0, h), (0, 0, 0)),
    ]
    stopped = [*square[:2], Leg(LegKind.HOVER, (300, 0, h), (300, 0, h), hover_s=5.0)]
    stopped += square[2:]
    for firmware in ("ardupilot", "px4"):
        p = autopilot(firmware).defaults
        through = expected_time_s(square, p, 8.0, 1.5)
        held = expected_time_s(stopped, p, 8.0, 1.5) - 5.0 - p.hover_settle_s
        assert through < held
    # PX4 flies through a loiter of a second or less: it costs nothing, as a corner.
    short = [*square[:2], Leg(LegKind.HOVER, (300, 0, h), (300, 0, h), hover_s=0.5)]
    short += square[2:]
    px4 = autopilot("px4").defaults
    assert expected_time_s(short, px4, 8.0, 1.5) == pytest.approx(
        expected_time_s(square, px4, 8.0, 1.5)
    )


def test_the_expected_time_exceeds_the_paper_model_by_the_stops(tmp_path: Path) -> None:
    scenario = load_scenario(DATA / "small.toml")
    p = scenario.problem
    built = build_missions(robust_plan(p), p, scenario.frame, Firmware.ARDUPILOT)
    for model_s, expected in zip(built.mission_time_s, built.expected_time_s, strict=True):
        # Every stop costs v/a of ramps (6 s at 10 m/s and 1.57 m/s^2), the landing more.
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


def _with_wind(tmp_path: Path, table: str, autopilot_table: str = "") -> Path:
    text = (DATA / "small.toml").read_text()
    head, tail = text.split("[[sensors]]", 1)
    path = tmp_path / "windy.toml"
    path.write_text(head + autopilot_table + f"[wind]\n{table}\n\n[[sensors]]" + tail)
    return path


def test_a_still_wind_leaves_the_golden_missions_and_their_times(tmp_path: Path) -> None:
    from ftpgcs.formats.qgcplan import qgc_plan_text
    from ftpgcs.formats.waypoints import waypoints_text

    today = load_scenario(DATA / "small.toml")
    still = load_scenario(_with_wind(tmp_path, "speed_m_s = 0\nfrom_deg = 200"))
    built = [
        build_missions(robust_plan(s.problem), s.problem, s.frame, Firmware.ARDUPILOT)
        for s in (today, still)
    ]
    assert built[0].expected_time_s == built[1].expected_time_s
    for mission in built[1].missions:
        for suffix, text in (
            ("waypoints", waypoints_text(mission)),
            ("plan", qgc_plan_text(mission)),
        ):
            assert (
                text == (DATA / "golden" / f"small-vehicle-{mission.vehicle}.{suffix}").read_text()
            )


def test_the_missions_expected_times_are_flown_in_the_scenarios_wind(tmp_path: Path) -> None:
    # Needs ftpgcs/mission.py to pass problem.wind to expected_time_s (see docs/wind.md).
    today = load_scenario(DATA / "small.toml")
    windy = load_scenario(_with_wind(tmp_path, "speed_m_s = 8\nfrom_deg = 270"))
    still = build_missions(robust_plan(today.problem), today.problem, today.frame, Firmware.PX4)
    blown = build_missions(robust_plan(windy.problem), windy.problem, windy.frame, Firmware.PX4)
    assert [m.items for m in blown.missions] == [m.items for m in still.missions]
    for calm_s, wind_s in zip(still.expected_time_s, blown.expected_time_s, strict=True):
        # 8 m/s against a copter of at most 9.8 m/s airspeed: far longer, not without end.
        assert calm_s * 1.2 < wind_s < calm_s * 5
    # The legs kept with the missions are the ones those times are flown on.
    params, fleet = blown.params, windy.problem.fleet
    ids = [s.id for s in windy.problem.sensors]
    for legs, wind_s in zip(blown.legs, blown.expected_time_s, strict=True):
        v, h = fleet.horizontal_speed_m_s, fleet.vertical_speed_m_s
        assert expected_time_s(legs, params, v, h, windy.wind, ids) == wind_s
    assert blown.wind_sweep is None  # asked for by `ftpgcs plan` only (with_wind_sweep)
    swept = with_wind_sweep(blown, windy.problem).wind_sweep
    assert swept is not None and swept.planned_s == max(blown.expected_time_s)
    assert swept.still_air_s == max(still.expected_time_s)
    assert with_wind_sweep(still, today.problem) is still  # still air: nothing to sweep


def test_a_wind_beyond_the_copter_is_refused_before_anything_is_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Needs ftpgcs/mission.py to pass problem.wind to expected_time_s (see docs/wind.md).
    from ftpgcs.cli import main

    path = _with_wind(
        tmp_path, "speed_m_s = 14\nfrom_deg = 270", "[autopilot]\nmax_airspeed_m_s = 12.0\n\n"
    )
    out = tmp_path / "out"
    assert main(["plan", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0
    assert "cannot be reached against a 14 m/s wind from 270 deg" in err
    assert "the copter holds at most 12.0 m/s airspeed" in err
    assert not out.exists()
