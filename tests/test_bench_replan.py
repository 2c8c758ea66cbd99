"""`ftpgcs bench replan`: the in-flight re-plan's time, measured on the simulated fleet."""

from __future__ import annotations

import pytest

from ftpgcs.bench.replan import ReplanRun, format_table
from ftpgcs.bench.scale import Case
from ftpgcs.cli import main


def test_a_small_bench_replan_measures_one_re_plan_that_collects_everything(
    capsys: pytest.CaptureFixture[str],
) -> None:
    argv = ["bench", "replan", "--sensors", "12", "--vehicles", "3", "--after", "60"]
    assert main([*argv, "--speedup", "20", "--repeats", "1"]) == 0
    table = capsys.readouterr().out
    [row] = [line for line in table.splitlines() if line.strip().startswith("2024")]
    _, seconds, taken, collected, code = row.split()
    assert 0.0 < float(seconds) < 30.0 and int(taken) >= 1 and collected == "yes" and code == "0"
    assert "(target under 5 s, every sensor collected)" in table


def test_the_verdict_needs_every_sensor_collected() -> None:
    case = Case(200, 10)
    fast = [ReplanRun(1, 0, 1.5, 20, True), ReplanRun(2, 0, 2.5, 18, True)]
    assert format_table(case, fast, 5.0).endswith(
        "median 2.00 s over 2 runs (target under 5 s, every sensor collected): met"
    )
    short = [*fast, ReplanRun(3, 3, 1.0, 20, False)]
    assert format_table(case, short, 5.0).endswith("NOT met")
    assert format_table(case, [ReplanRun(1, 3, None, 0, False)], 5.0).endswith(
        "no run re-planned: NOT met"
    )


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--lose", "11"], "--lose 11: the fleet has copters 1 to 10"),
        (["--repeats", "0"], "--repeats 0"),
    ],
)
def test_bench_replan_options_are_checked(
    capsys: pytest.CaptureFixture[str], args: list[str], words: str
) -> None:
    assert main(["bench", "replan", *args]) == 2
    assert words in capsys.readouterr().err
