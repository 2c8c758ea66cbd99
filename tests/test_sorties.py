"""Campaigns of sorties (issue 22): [fleet] battery_swap_s / max_sorties, the campaign planner,
and what `ftpgcs plan` writes and prints for one."""

from __future__ import annotations

import itertools
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from ftpgcs.autopilots import autopilot
from ftpgcs.bench.paper import random_instance
from ftpgcs.cli import main
from ftpgcs.errors import InputError, ScenarioError
from ftpgcs.items import Firmware
from ftpgcs.mission import flown_problem
from ftpgcs.planning.evaluate import evaluate
from ftpgcs.planning.problem import Fleet, Problem, Radio, Sensor
from ftpgcs.planning.solve import campaign_end_bound_s, plan, plan_campaign
from ftpgcs.planning.sorties import SortieTime, expected_sortie_time, schedule
from ftpgcs.scenario import load_scenario, scenario_toml

SMALL = Path(__file__).parent / "data" / "small.toml"


def _scenario(tmp_path: Path, fleet: str = "", limits: str = "") -> Path:
    """small.toml with extra [fleet] lines and a [limits] table."""
    text = SMALL.read_text()
    text = text.replace("vertical_speed_m_s = 2.0\n", "vertical_speed_m_s = 2.0\n" + fleet, 1)
    if limits:
        at = text.index("[[sensors]]")
        text = text[:at] + "[limits]\n" + limits + "\n\n" + text[at:]
    path = tmp_path / "campaign.toml"
    path.write_text(text)
    return path


def _plan(path: Path, out: Path, capsys: pytest.CaptureFixture[str], *extra: str) -> int:
    code = main(["plan", str(path), "--out", str(out), *extra])
    return code


# --- the scenario ------------------------------------------------------------------------------


def test_fleet_campaign_keys_are_read_and_written_back(tmp_path: Path) -> None:
    path = _scenario(tmp_path, "battery_swap_s = 90\nmax_sorties = 3\n", "max_flight_time_s = 400")
    fleet = load_scenario(path).problem.fleet
    assert (fleet.battery_swap_s, fleet.max_sorties) == (90.0, 3)
    again = tmp_path / "again.toml"
    again.write_text(scenario_toml(load_scenario(path)))
    assert load_scenario(again).problem.fleet == fleet
    # Either key alone asks for a campaign; the swap then defaults to 180 s.
    path = _scenario(tmp_path, "max_sorties = 2\n", "max_flight_time_s = 400")
    assert load_scenario(path).problem.fleet.battery_swap_s == 180.0
    # Neither: no campaign, and the scenario file written back is today's.
    assert load_scenario(SMALL).problem.fleet.battery_swap_s is None
    assert "battery_swap_s" not in scenario_toml(load_scenario(SMALL))


@pytest.mark.parametrize(
    ("fleet", "limits", "words"),
    [
        ("battery_swap_s = -5\n", "max_flight_time_s = 400", "fleet.battery_swap_s: must be >= 0"),
        ('battery_swap_s = "3 min"\n', "max_flight_time_s = 400", "fleet.battery_swap_s"),
        ("max_sorties = 0\n", "max_flight_time_s = 400", "fleet.max_sorties: must be a whole"),
        ("max_sorties = 1.5\n", "max_flight_time_s = 400", "fleet.max_sorties: must be a whole"),
        ("max_sorties = true\n", "max_flight_time_s = 400", "fleet.max_sorties"),
        ("battery_swap_s = 60\n", "", "fleet.battery_swap_s: a campaign of sorties needs"),
    ],
)
def test_bad_campaign_keys_are_one_clear_error_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], fleet: str, limits: str, words: str
) -> None:
    path = _scenario(tmp_path, fleet, limits)
    with pytest.raises(ScenarioError):
        load_scenario(path)
    assert _plan(path, tmp_path / "out", capsys) == 2
    err = capsys.readouterr().err
    assert words in err
    assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "out").exists()


# --- the planner -------------------------------------------------------------------------------


_PILOT = autopilot(Firmware.ARDUPILOT)
_PARAMS = _PILOT.defaults


def _field(n: int, m: int, seed: int, swap_s: float = 60.0) -> tuple[Problem, SortieTime]:
    """A seeded 2 km field, the base at its centre, as ArduCopter flies it."""
    fleet = Fleet(m, 60.0, 10.0, 10.0, 2.0, swap_s)
    rng = np.random.default_rng(seed)
    radio = Radio(100.0, 2.0, 80.0, 3.0)
    field = random_instance(rng, n, radio, fleet, (1.0, 3.0), 2000.0, base="centre")
    problem = flown_problem(field, _PILOT, _PARAMS)
    return problem, expected_sortie_time(problem, _PARAMS)


@pytest.mark.parametrize("seed", [3, 11])
def test_every_sortie_keeps_to_the_battery_and_the_campaign_beats_the_split_routes(
    seed: int,
) -> None:
    problem, time_s = _field(24, 2, seed)
    today = plan(problem)
    longest = max(time_s(v.legs) for v in today.vehicles)
    endurance = 0.75 * longest
    campaign = plan_campaign(problem, time_s, endurance, today=today)
    flown = [s for s in campaign.sorties if s.time_s > 0]
    assert len(flown) > problem.fleet.vehicles
    for sortie, vehicle in zip(campaign.sorties, campaign.plan.vehicles, strict=True):
        assert time_s(vehicle.legs) <= endurance
        assert sortie.time_s == pytest.approx(time_s(vehicle.legs))
    # Every sensor's data is collected by the sorties together.
    assert evaluate(problem, [v.legs for v in campaign.plan.vehicles]).all_collected
    # A copter's sorties follow each other with a swap between; the end is the last landing.
    for k in range(1, problem.fleet.vehicles + 1):
        own = [s for s in campaign.sorties_of(k) if s.time_s > 0]
        assert [s.number for s in own] == list(range(1, len(own) + 1))
        for before, after in itertools.pairwise(own):
            assert after.start_s == pytest.approx(before.end_s + 60.0)
    assert campaign.end_s == max(s.end_s for s in flown)
    tried = dict(campaign.tried)
    assert campaign.end_s == min(tried.values())
    # Earlier than the obvious split of today's routes (on these fields by 3 % and 5 %).
    assert campaign.end_s < 0.99 * tried["routes split"]
    work = plan(problem.with_vehicles(1)).lower_bound_s
    assert campaign.end_s >= campaign_end_bound_s(problem, work, endurance)


def test_a_field_that_fits_one_sortie_per_copter_is_todays_plan() -> None:
    problem, time_s = _field(12, 2, 5)
    today = plan(problem)
    campaign = plan_campaign(problem, time_s, 10_000.0, today=today)
    assert campaign.plan is today
    assert campaign.one_sortie and campaign.method == "one sortie per copter"


def test_a_sensor_beyond_the_battery_is_refused_with_its_name() -> None:
    problem, _ = _field(12, 2, 5)
    # Every sensor of the field is within 1,500 m of the base: its round trip alone takes
    # under 500 s; one more, 4 km out, needs over 800 s.
    far = Sensor("far", 4000.0, 0.0, 2.0)
    problem = replace(problem, sensors=(*problem.sensors, far))
    with pytest.raises(InputError, match=r"sensor 'far': a sortie to it alone takes 8\d\d s"):
        plan_campaign(problem, expected_sortie_time(problem, _PARAMS), 600.0)


def test_the_schedule_hands_the_longest_sorties_out_first_and_keeps_to_max_sorties() -> None:
    assert schedule([100.0, 300.0, 200.0, 50.0], 2, 10.0, None) == [(2, 2), (1, 1), (2, 1), (1, 2)]
    with pytest.raises(InputError, match=r"fleet\.max_sorties: the field needs 3 sorties"):
        schedule([100.0, 300.0, 200.0], 1, 10.0, 2)


# --- `ftpgcs plan` -----------------------------------------------------------------------------


def test_plan_writes_a_mission_per_copter_and_sortie_and_the_timeline(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # small.toml's two vehicles need about 410 s and 360 s as ArduPilot flies them.
    path = _scenario(tmp_path, "battery_swap_s = 120\n", "max_flight_time_s = 400.0")
    out = tmp_path / "out"
    assert _plan(path, out, capsys) == 0
    printed = capsys.readouterr().out
    doc = json.loads((out / "plan.json").read_text())
    campaign = doc["campaign"]
    assert campaign["battery_swap_s"] == 120.0 and campaign["max_flight_time_s"] == 400.0
    names = sorted(p.name for p in out.glob("vehicle-*"))
    expected_names = []
    for entry in doc["vehicles"]:
        stem = f"vehicle-{entry['vehicle']}-sortie-{entry['sortie']}"
        expected_names += [f"{stem}.plan", f"{stem}.waypoints"]
        assert entry["expected_flight_time_s"] <= 400.0
        assert entry["landed_s"] - entry["takeoff_s"] == pytest.approx(
            entry["expected_flight_time_s"]
        )
    assert names == sorted(expected_names)
    assert campaign["sorties"] == len(doc["vehicles"]) > 2
    ends = []
    for copter in campaign["timeline"]:
        events = copter["events"]
        assert [e["event"] for e in events][::2] == ["sortie"] * copter["sorties"]
        for swap in events[1::2]:
            assert swap["event"] == "battery_swap"
            assert swap["end_s"] - swap["start_s"] == pytest.approx(120.0)
        ends.append(events[-1]["end_s"])
    assert campaign["end_s"] == pytest.approx(max(ends))
    assert f"campaign ends {campaign['end_s']:.1f} s" in printed
    assert "sorties per vehicle: 1: " in printed
    assert "vehicle-2-sortie-2.waypoints" in printed


def test_a_campaign_that_fits_one_sortie_writes_todays_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert _plan(SMALL, tmp_path / "today", capsys) == 0
    today = capsys.readouterr().out
    path = _scenario(tmp_path, "battery_swap_s = 120\n", "max_flight_time_s = 3000.0")
    assert _plan(path, tmp_path / "campaign", capsys) == 0
    printed = capsys.readouterr().out
    for name in ("vehicle-1.waypoints", "vehicle-2.plan", "plan.json"):
        assert (tmp_path / "campaign" / name).read_bytes() == (
            tmp_path / "today" / name
        ).read_bytes()
    assert not list((tmp_path / "campaign").glob("*sortie*"))
    assert printed.replace(str(tmp_path / "campaign"), "") == today.replace(
        str(tmp_path / "today"), ""
    )


def test_campaign_refusals_exit_2_and_write_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _scenario(tmp_path, "max_sorties = 1\n", "max_flight_time_s = 400.0")
    assert _plan(path, tmp_path / "out", capsys) == 2
    assert "fleet.max_sorties: the field needs 3 sorties" in capsys.readouterr().err
    path = _scenario(tmp_path, "battery_swap_s = 120\n", "max_flight_time_s = 400.0")
    code = _plan(path, tmp_path / "out", capsys, "--upload", "udpout:127.0.0.1:1")
    assert code == 2
    assert "flying a campaign of several sorties is not built yet" in capsys.readouterr().err
    # s1's round trip alone takes about 338 s as ArduPilot flies it, the longest of four.
    path = _scenario(tmp_path, "battery_swap_s = 120\n", "max_flight_time_s = 250.0")
    assert _plan(path, tmp_path / "out", capsys) == 2
    err = capsys.readouterr().err
    assert "sensor 's1': its round trip from the base alone takes 338 s in still air" in err
    assert not (tmp_path / "out").exists()


def test_a_plan_without_campaign_keys_is_still_refused_over_its_endurance(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _scenario(tmp_path, "", "max_flight_time_s = 400.0")
    assert _plan(path, tmp_path / "out", capsys) == 2
    assert "3 vehicles would do" in capsys.readouterr().err


# --- `ftpgcs bench sorties` --------------------------------------------------------------------


def test_bench_sorties_prints_the_campaign_against_its_bound_and_the_split(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["bench", "sorties", "--cases", "30:2", "--endurance", "380", "--seed", "7"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].split()[:6] == ["n", "m", "field_m", "today_s", "sorties", "end_s"]
    n, m, _, today, sorties, end, split, gain, bound, ratio, share = lines[1].split()[:11]
    assert (n, m) == ("30", "2") and float(today) > 380 and int(sorties) > 2
    assert float(bound) <= float(share) <= float(end) <= float(split)
    assert float(gain.rstrip("%")) == pytest.approx(100 * (1 - float(end) / float(split)), abs=0.1)
    assert float(ratio) == pytest.approx(float(end) / float(bound), rel=5e-3)
    assert "batteries of 380 s" in lines[2]
    assert main(["bench", "sorties", "--endurance", "-1"]) == 2


def test_a_campaign_in_a_wind_keeps_every_sortie_to_the_battery_in_that_wind(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _scenario(tmp_path, "battery_swap_s = 120\n", "max_flight_time_s = 450.0")
    text = path.read_text()
    at = text.index("[limits]")
    path.write_text(text[:at] + "[wind]\nspeed_m_s = 5.0\nfrom_deg = 250.0\n\n" + text[at:])
    out = tmp_path / "out"
    assert _plan(path, out, capsys) == 0
    doc = json.loads((out / "plan.json").read_text())
    assert doc["campaign"]["sorties"] == len(doc["vehicles"]) >= 3
    flights = [v["expected_flight_time_s"] for v in doc["vehicles"]]
    assert max(flights) <= 450.0
    # The same missions in still air fly shorter: the wind was planned for.
    assert doc["wind"]["still_air_longest_expected_flight_time_s"] < max(flights)
