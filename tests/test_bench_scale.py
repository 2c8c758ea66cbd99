"""`ftpgcs bench scale` on tiny fields: the table, the CSV, the targets and the words."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import pytest

from ftpgcs.bench.scale import (
    CSV_COLUMNS,
    Case,
    ScaleRow,
    format_table,
    growth_exponents,
    parse_cases,
    run,
    scale_problem,
    time_command,
    write_csv,
)
from ftpgcs.cli import main
from ftpgcs.errors import InputError, PlanningError


def _row(
    n: int,
    m: int,
    seconds: float,
    grounded: int = 0,
    e_max_s: float = 500.0,
    command_s: tuple[float, ...] = (),
) -> ScaleRow:
    return ScaleRow(
        Case(n, m), "balanced", (seconds,), 150.0, e_max_s, 400.0, 480.0, grounded, command_s
    )


def test_cases_are_pairs_and_a_bare_size_gets_one_copter_per_hundred() -> None:
    assert parse_cases("80:9, 1000:20,250") == [Case(80, 9), Case(1000, 20), Case(250, 2)]
    assert parse_cases("30") == [Case(30, 1)]
    for bad in ("", "80:x", "0:3", "5:0"):
        with pytest.raises(InputError, match="--cases"):
            parse_cases(bad)


def test_fields_keep_the_papers_density_with_the_base_at_the_centre() -> None:
    case = Case(240, 3)
    assert case.field_m == pytest.approx(4000.0)  # 4 x the sensors of Fig. 7, twice the side
    problem = scale_problem(case, seed=1)
    assert problem.n == 240 and problem.fleet.vehicles == 3
    assert abs(problem.xy_m).max() <= case.field_m / 2
    assert problem.data.min() >= 1.0 and problem.data.max() <= 3.0


def test_growth_exponent_between_consecutive_sizes() -> None:
    rows = [_row(100, 1, 1.0), _row(1000, 10, 10.0), _row(10000, 100, 1000.0)]
    assert growth_exponents(rows) == [None, pytest.approx(1.0), pytest.approx(2.0)]


def test_table_marks_targets_and_says_why_copters_stay_on_the_ground() -> None:
    rows = [_row(80, 9, 0.2), _row(1000, 20, 4.0, grounded=3, e_max_s=480.2)]
    text = format_table(rows)
    lines = text.splitlines()
    assert lines[0] == "algorithm balanced"
    assert lines[1].split()[:5] == ["n", "m", "plan_s", "command_s", "peak_MB"]
    assert lines[2].split()[3] == "-"  # the command not timed
    assert "time < 0.5 s met" in lines[2] and "memory < 2 GB met" in lines[2]
    assert "time < 3 s NOT met" in lines[3]
    assert lines[3].split()[-1] != "-"  # a growth exponent
    assert (
        "n = 1000, m = 20: 3 copters are not needed: the farthest sensor's round trip sets "
        "the time" in text
    )


def test_the_command_is_judged_against_its_own_targets() -> None:
    rows = [
        _row(1000, 20, 2.0, command_s=(2.9, 3.4, 2.5)),
        _row(10000, 100, 20.0, command_s=(26.0, 24.0, 27.5)),
        _row(80, 9, 0.2, command_s=(1.2,)),
    ]
    lines = format_table(rows).splitlines()
    assert lines[2].split()[2:4] == ["2.00", "2.90"]  # the medians: planner, command
    assert "time < 3 s met, command < 3 s met" in lines[2]
    assert lines[3].split()[3] == "26.00" and "command < 25 s NOT met" in lines[3]
    assert lines[4].split()[3] == "1.20" and "command <" not in lines[4]  # no target there
    assert [r.command_met for r in rows] == [True, False, None]


def test_measured_cases_fill_the_table_and_the_csv(tmp_path: Path) -> None:
    # The planner alone here (each run of the command is a second of start-up): the command's
    # own timing is measured in test_cli_runs_each_case_in_its_own_process.
    rows = run(
        [Case(6, 1), Case(15, 2)], "balanced", repeats=2, seed=3, isolate=False, command=False
    )
    assert [(r.case.sensors, r.case.vehicles) for r in rows] == [(6, 1), (15, 2)]
    for row in rows:
        assert len(row.plan_s) == 2 and row.median_s > 0
        assert row.e_max_s >= row.lower_bound_s >= row.reach_s > 0
        assert 0 <= row.grounded < row.case.vehicles
        assert row.peak_mb > 10
    path = write_csv(rows, tmp_path / "scale.csv")
    with path.open() as f:
        reader = csv.DictReader(f)
        assert tuple(reader.fieldnames or ()) == CSV_COLUMNS
        got = list(reader)
    assert [int(r["sensors"]) for r in got] == [6, 15]
    assert got[0]["growth_exponent"] == "" and got[1]["growth_exponent"] != ""
    for r, row in zip(got, rows, strict=True):
        assert float(r["e_max_over_bound"]) == pytest.approx(row.ratio, rel=1e-4)
        assert float(r["median_plan_s"]) == pytest.approx(row.median_s, abs=1e-4)
        assert len(r["plan_s"].split()) == 2
        assert r["memory_target_met"] == "true" and r["time_target_met"] == ""
        assert row.command_s == () and row.command_median_s is None
        assert r["median_command_s"] == r["command_s"] == r["command_target_met"] == ""
    assert not math.isnan(rows[1].ratio)


def test_cli_runs_each_case_in_its_own_process(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["bench", "scale", "--cases", "8:2", "--repeats", "1", "--algorithm", "balanced"]
    code = main([*args, "--out", str(tmp_path)])
    out, err = capsys.readouterr()
    assert code == 0
    assert "algorithm balanced" in out and "memory < 2 GB met" in out
    assert (tmp_path / "scale.csv").is_file()
    assert "case 1/1: n = 8, m = 2" in err and "case 1/1: ftpgcs plan, 1 run(s)" in err
    # ftpgcs plan ran as a process of its own: slower than the planner alone, and in the CSV.
    measured = out.splitlines()[2].split()
    assert measured[:2] == ["8", "2"] and float(measured[3]) > float(measured[2]) > 0
    with (tmp_path / "scale.csv").open() as f:
        (row,) = csv.DictReader(f)
    assert float(row["median_command_s"]) == pytest.approx(float(measured[3]), abs=0.01)
    assert len(row["command_s"].split()) == 1 and row["command_target_met"] == ""


def test_cli_can_leave_the_command_out(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    args = ["bench", "scale", "--cases", "8:2", "--repeats", "1", "--algorithm", "balanced"]
    assert main([*args, "--no-command"]) == 0
    out, err = capsys.readouterr()
    assert out.splitlines()[2].split()[3] == "-" and "ftpgcs plan" not in err


def test_a_failing_command_is_an_error_naming_the_case(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr("sys.executable", "false")  # a "python" that fails at once
    with pytest.raises(PlanningError, match="n = 6, m = 1 exited with 1"):
        time_command(Case(6, 1), "balanced", repeats=1, seed=3)


def test_cli_names_an_unknown_algorithm(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "scale", "--cases", "8:2", "--algorithm", "nope"]) == 2
    assert "--algorithm: unknown 'nope'" in capsys.readouterr().err
