"""The demo in a wind (issue 20): simulated copters fly in --wind or the scenario's [wind], the
wind watch says when the measured wind departs from the plan's, predicts the landings in it,
and with an endurance the wind breaks, the re-planner re-plans for it."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from ftpgcs.cli import main as cli_main

DATA = Path(__file__).parent / "data"


def _line(printed: str, pattern: str) -> re.Match[str]:
    found = re.search(pattern, printed, re.MULTILINE)
    assert found, printed[-3000:]
    return found


def closing(printed: str, vehicle: int) -> tuple[float, float]:
    """(flown, expected) seconds from the monitor's closing line for ``vehicle``."""
    found = _line(
        printed,
        rf"^vehicle {vehicle} \(sysid {vehicle}\): landed; flown ([\d.]+) s, \d+% of expected "
        r"([\d.]+) s",
    )
    return float(found[1]), float(found[2])


def predicted(printed: str, vehicle: int) -> tuple[float, str]:
    """(landing T+ seconds, the whole line) of the wind watch's prediction for ``vehicle``."""
    found = _line(
        printed,
        rf"^vehicle {vehicle}: in the measured wind [\d.]+ m/s from \d+ deg it would land at "
        r"T\+(\d+) s, .*$",
    )
    return float(found[1]), found[0]


def scenario_with(tmp_path: Path, extra: str) -> Path:
    path = tmp_path / "field.toml"
    path.write_text((DATA / "small.toml").read_text() + extra)
    return path


def test_a_wind_the_plan_did_not_expect_is_said_and_the_landings_predicted_in_it(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "demo"
    # --no-replan: at 50x a busy machine's pause of 0.3 s is a copter silent for 15 s.
    args = ["demo", str(DATA / "small.toml"), "--out", str(out), "--speedup", "50", "--no-replan"]
    code = cli_main([*args, "--wind", "8,270"])
    printed = capsys.readouterr().out
    assert code == 0, printed[-3000:]
    assert "they fly in an 8 m/s wind from 270 deg (the plan is for still air)" in printed
    for vehicle in (1, 2):
        assert re.search(
            rf"^vehicle {vehicle}: measured wind [78]\.\d m/s from 2[67]\d deg departs from the "
            r"planned still air by [78]\.\d m/s$",
            printed,
            re.MULTILINE,
        ), printed[-3000:]
        landing_s, line = predicted(printed, vehicle)
        flown_s, expected_s = closing(printed, vehicle)
        # The still-air plan is much too short in this wind, and the prediction made early in
        # the flight, in the wind measured then, says how long the copter really took.
        assert flown_s > 1.2 * expected_s
        assert landing_s == pytest.approx(flown_s, rel=0.08), line
        late = re.search(r"(\d+) s after the plan's$", line)
        assert late and float(late[1]) == pytest.approx(landing_s - expected_s, abs=1.5)
    # (Which sensors' data the track shows is not asserted: at 50x on a busy machine the
    # telemetry has gaps over which nothing is counted.)
    assert "re-plan" not in printed  # no endurance to break


def test_the_scenarios_own_wind_is_flown_and_met_without_a_word(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scenario = scenario_with(tmp_path, "\n[wind]\nspeed_m_s = 6.0\nfrom_deg = 250\n")
    args = ["demo", str(scenario), "--out", str(tmp_path / "d"), "--speedup", "50", "--no-replan"]
    code = cli_main(args)
    printed = capsys.readouterr().out
    assert code == 0, printed[-3000:]
    assert "they fly in a 6 m/s wind from 250 deg (the plan is for 6 m/s from 250 deg)" in printed
    assert "departs" not in printed and "would land" not in printed
    for vehicle in (1, 2):
        flown_s, expected_s = closing(printed, vehicle)
        # The plan's expected time in its wind against the simulated flight in it: within
        # what the two models differ by in still air (test_telemetry: 94-106 %).
        assert 0.94 <= flown_s / expected_s <= 1.06


def test_an_endurance_the_wind_breaks_is_re_planned_for_the_measured_wind(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Planned in still air, copter 1's mission takes 412 s, within 650 s; in 8 m/s from the
    # west it would take about 700 s. The re-plan shares the four sensors for that wind.
    scenario = scenario_with(tmp_path, "\n[limits]\nmax_flight_time_s = 650\n")
    # At the demo's 20x; a copter silent for 60 s of its time (3 s here) only is lost.
    args = ["demo", str(scenario), "--out", str(tmp_path / "d"), "--lost-after", "60"]
    code = cli_main([*args, "--wind", "8,270"])
    printed = capsys.readouterr().out
    assert code == 0, printed[-3000:]
    landing_s, line = predicted(printed, 1)
    assert landing_s > 650 and re.search(r"endurance 650 s, broken by \d+ s$", line), line
    assert re.search(
        r"^re-plan: for the measured wind [78]\.\d m/s from 2[67]\d deg: vehicle 1 would land "
        r"at T\+\d+ s, after its endurance of 650 s$",
        printed,
        re.MULTILINE,
    ), printed[-3000:]
    flight, report = printed.split("\n5. report\n")
    assert flight.count("re-plan: for the measured wind") == 2  # said, and in the summary
    assert re.search(
        r"^ +\d+ s  re-plan: for the measured wind .*; vehicle \d takes \d", report, re.M
    )
    for vehicle in (1, 2):
        flown_s, expected_s = closing(printed, vehicle)
        assert flown_s < 650  # the endurance kept
        # The new missions' expected times are in the measured wind: they hold as flown
        # (101 % on an idle machine; on a busy one the copter flies on while its new mission
        # is uploaded, from a place the re-plan did not start it at).
        assert flown_s == pytest.approx(expected_s, rel=0.12)
    assert "sensors collected: all 4" in printed


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--wind", "8"], "--wind '8': expected SPEED,FROM_DEG"),
        (["--wind", "8,400"], "--wind '8,400': must be in [0, 360) degrees"),
        (["--wind=-3,90"], "--wind '-3,90': must be >= 0"),
        (["--wind", "8,270", "--autopilot", "px4"], "--wind: only our simulated copters"),
        (["--wind-tolerance", "0"], "--wind-tolerance 0: must be > 0 m/s"),
    ],
)
def test_bad_wind_options_are_one_error_and_nothing_is_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], words: str
) -> None:
    out = tmp_path / "d"
    code = cli_main(["demo", str(DATA / "small.toml"), "--out", str(out), *args])
    printed = capsys.readouterr()
    assert code == 2 and printed.out == ""
    assert printed.err == f"ftpgcs: error: {words}" + printed.err.split(words, 1)[1]
    assert printed.err.count("\n") == 1
    assert not out.exists()


def test_the_sim_command_takes_a_wind_or_one_error(capsys: pytest.CaptureFixture[str]) -> None:
    code = cli_main(["sim", "--home=-35.36,149.16,584", "--wind", "fast"])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("ftpgcs: error: --wind 'fast': expected SPEED,FROM_DEG")
