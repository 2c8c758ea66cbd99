"""`ftpgcs bench wind`: its table, its JSON, and its refusals."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from ftpgcs.autopilots import autopilot
from ftpgcs.bench import wind
from ftpgcs.bench.scale import Case, scale_problem
from ftpgcs.cli import main
from ftpgcs.geodesy import LocalFrame
from ftpgcs.mission import Firmware, build_missions, flown_problem
from ftpgcs.planning.solve import plan
from ftpgcs.planning.wind import Wind


def test_the_bench_prints_and_writes_each_field_in_each_wind(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "wind.json"
    argv = ["bench", "wind", "--cases", "12:2", "--fields", "1", "--directions", "0,270"]
    assert main([*argv, "--endurance", "600", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "bench wind: n = 12, m = 2, 10 m/s wind, ardupilot (max airspeed 10.3 m/s)" in printed
    doc = json.loads(out.read_text())
    (bench,) = doc["benches"]
    assert [r["from_deg"] for r in bench["rows"]] == [0.0, 270.0]
    for r in bench["rows"]:
        assert r["ratio"] == pytest.approx(r["wind_plan_s"] / r["still_plan_s"])
        assert r["wind_plan_s"] <= r["still_plan_s"]  # the wind-aware plan is never longer
        assert r["still_plan_s"] > r["calm_s"]  # a 10 m/s wind costs time
        line = f"{r['seed']:>5} {r['from_deg']:>5g} {r['calm_s']:>8.1f}"
        assert line in printed
    ratios = sorted(r["ratio"] for r in bench["rows"])
    assert bench["summary"]["median_ratio"] == pytest.approx(sum(ratios) / 2)
    saved = sum(1 for r in bench["rows"] if r["still_plan_s"] > 600 >= r["wind_plan_s"])
    assert bench["summary"]["saved_endurance"] == saved
    assert f"keeps it on {saved} of 2" in printed
    assert "median wind plan / still-air plan: " in printed


def test_a_row_is_the_missions_expected_time_in_the_wind() -> None:
    # The bench's number is what `ftpgcs plan` would say: the missions as built, flown by
    # expected_time_s in that wind.
    result = wind.run(Case(10, 2), 1, 7, (90.0,))
    (row,) = result.rows
    pilot = autopilot(Firmware.ARDUPILOT)
    field = scale_problem(Case(10, 2), 7)
    windy = field.with_wind(Wind(10.0, 90.0))
    frame = LocalFrame(-35.363262, 149.165237, 584.0)
    aware = plan(flown_problem(windy, pilot, pilot.defaults))
    built = build_missions(aware, windy, frame, Firmware.ARDUPILOT, pilot.defaults)
    assert row.wind_plan_s == max(built.expected_time_s)


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--directions", "north"], "--directions 'north'"),
        (["--fields", "0"], "--fields 0: must be >= 1"),
        (["--endurance", "0"], "--endurance 0: must be > 0"),
        (["--max-airspeed", "-1"], "--max-airspeed -1: must be > 0"),
        (["--directions", "400"], "wind.from_deg: must be in [0, 360)"),
    ],
)
def test_bad_arguments_are_one_error(
    args: list[str], words: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["bench", "wind", "--cases", "8:1", *args]) == 2
    assert words in capsys.readouterr().err
