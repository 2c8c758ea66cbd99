"""`ftpgcs bench compare` and its suite: committed files as generated, tiny runs, loud failures."""

import csv
import math
import shutil
import statistics
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from ftpgcs.bench import compare
from ftpgcs.bench.suite import (
    FAMILIES,
    README_NAME,
    default_suite_dir,
    load_suite,
    suite_files,
    target_for,
)
from ftpgcs.cli import main
from ftpgcs.errors import InputError, PlanningError
from ftpgcs.planning.problem import Problem
from ftpgcs.scenario import load_scenario

SUITE = Path(__file__).parents[1] / "missions" / "bench"
TINY = ("fig7-n20-m1-i0.toml", "fig7-n20-m5-i0.toml", "hover-n20-m2-i0.toml")


def _tiny_suite(tmp_path: Path, names: tuple[str, ...] = TINY) -> Path:
    suite = tmp_path / "suite"
    suite.mkdir()
    for name in names:
        shutil.copy(SUITE / name, suite / name)
    return suite


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def test_committed_suite_is_what_the_generator_makes() -> None:
    committed = {p.name: p.read_text(encoding="utf-8") for p in SUITE.iterdir()}
    generated = suite_files()
    assert sorted(committed) == sorted(generated), "regenerate: ftpgcs bench make-suite"
    drifted = [name for name in generated if committed[name] != generated[name]]
    assert not drifted, f"regenerate with ftpgcs bench make-suite: {drifted[:5]}"
    assert default_suite_dir() == SUITE


def test_every_suite_file_loads_into_its_class() -> None:
    cases = load_suite(SUITE)
    counts: dict[str, int] = {}
    for case in cases:
        counts[case.class_name] = counts.get(case.class_name, 0) + 1
    expected = {f"{f.name} m={m}": len(f.sizes) * f.instances for f in FAMILIES for m in f.fleets}
    assert counts == expected
    assert min(c.n for c in cases) >= 20 and max(c.n for c in cases) <= 80
    assert {c.m for c in cases if c.family == "fig7"} == {1, 3, 5, 7, 9}
    hover = next(c for c in cases if c.family == "hover").scenario.problem
    assert hover.radio.bandwidth == 0.05 and hover.fleet.vertical_speed_m_s == 2.0
    assert float(hover.data.min()) >= 20.0 and float(hover.data.max()) <= 40.0
    # Every fleet size of a family flies the same fields.
    m1 = load_scenario(SUITE / "fig7-n50-m1-i1.toml").problem
    m9 = load_scenario(SUITE / "fig7-n50-m9-i1.toml").problem
    assert m1.sensors == m9.sensors and m9.fleet.vehicles == 9


def _target(family: str, m: int) -> tuple[str, float]:
    target = target_for(family, m)
    assert target is not None, (family, m)
    return target.metric, target.limit


def test_targets_are_issue_9s() -> None:
    assert [_target("fig7", m) for m in (1, 3)] == [("ref", 0.97), ("ref", 0.84)]
    assert [_target("fig7", m) for m in (5, 7, 9)] == [("reach", 1.01)] * 3
    assert [_target("hover", m)[1] for m in (1, 2, 3)] == [0.99, 0.92, 0.85]
    assert target_for("fig8", 5) is None and target_for("fig7", 2) is None


def test_compare_on_a_tiny_suite(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    suite, out = _tiny_suite(tmp_path), tmp_path / "out"
    args = ["bench", "compare", "--suite", str(suite), "--out", str(out)]
    assert main([*args, "--algorithms", "ftpm,balanced"]) == 0
    captured = capsys.readouterr()
    rows = _rows(out / "compare.csv")
    assert list(rows[0]) == list(compare.CSV_COLUMNS)
    assert [(r["instance"], r["algorithm"]) for r in rows] == [
        (Path(name).stem, a) for name in TINY for a in ("ftpm", "balanced")
    ]
    assert all(r["status"] == "ok" and r["error"] == "" for r in rows)
    assert (out / "compare.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    by = {(r["instance"], r["algorithm"]): r for r in rows}
    for name in TINY:
        stem = Path(name).stem
        ftpm, balanced = by[(stem, "ftpm")], by[(stem, "balanced")]
        e_ftpm, e_bal = float(ftpm["e_max_s"]), float(balanced["e_max_s"])
        assert float(ftpm["e_max_over_ref"]) == 1.0
        assert float(balanced["e_max_over_ref"]) == pytest.approx(e_bal / e_ftpm, rel=1e-12)
        assert e_bal <= e_ftpm * (1 + 1e-9)  # balanced keeps FTPM's split where it is shorter
        lb = float(balanced["lower_bound_s"])
        assert 0 < lb <= e_bal and float(balanced["e_max_over_lb"]) == pytest.approx(e_bal / lb)
        # The reach bound, by hand: the farthest sensor's disk shrunk by the 2.5 m margin.
        problem = load_scenario(suite / name).problem
        fleet = problem.fleet
        far = max(math.hypot(s.east_m, s.north_m) for s in problem.sensors)
        r = math.sqrt(100.0**2 - fleet.cruise_alt_m**2) - 2.5
        reach = 2 * fleet.cruise_alt_m / fleet.vertical_speed_m_s + 2 * (far - r) / 10.0
        assert float(balanced["reach_bound_s"]) == pytest.approx(reach, rel=1e-9)
        assert reach <= lb * (1 + 1e-9)  # the provable bound includes the reach bound
        # The per-instance table prints the same numbers.
        line = next(x for x in captured.out.splitlines() if x.startswith(stem))
        assert f"{e_ftpm:.1f}" in line and f"{e_bal:.1f}" in line
        assert f"{e_bal / e_ftpm:.3f}" in line
    assert captured.err.count("] fig7-n20-") == 2  # one progress line per instance

    # Classes: fig7 m=1 and hover m=2 by the ratio to FTPM, fig7 m=5 by the reach bound.
    lines = captured.out.splitlines()
    e_ref = {Path(n).stem: float(by[(Path(n).stem, "ftpm")]["e_max_s"]) for n in TINY}
    for stem, metric, limit in (
        ("fig7-n20-m1-i0", "e_max_over_ref", 0.97),
        ("fig7-n20-m5-i0", "e_max_over_reach", 1.01),
        ("hover-n20-m2-i0", "e_max_over_ref", 0.92),
    ):
        value = statistics.median([float(by[(stem, "balanced")][metric])])
        row = by[(stem, "balanced")]
        line = next(x for x in lines if x.startswith(row["class"] + " "))
        assert f"{value:.3f}" in line and f"<= {limit:g}" in line
        verdict = line.split(f"<= {limit:g}")[1].strip()
        assert verdict.startswith("met" if value <= limit else "NOT MET")
        # The floor: the provable bound in the target's terms; above the limit, no plan of
        # any planner meets it, and the verdict says so.
        lower = float(row["lower_bound_s"])
        floor = lower / (float(row["reach_bound_s"]) if "reach" in metric else e_ref[stem])
        assert f"{floor:.3f}" in line
        assert ("out of reach" in verdict) == (floor > limit)
    assert "targets met" in captured.out and "robust to 2.5 m" in captured.out


def test_default_algorithms_are_read_when_called(monkeypatch: pytest.MonkeyPatch) -> None:
    import ftpgcs.planning.solve as solve

    monkeypatch.setattr(solve, "DEFAULT_ALGORITHM", "ftpsa")
    assert compare.default_algorithms() == ("ftpm", "ftpsa")
    monkeypatch.setattr(solve, "DEFAULT_ALGORITHM", "ftpm")
    assert compare.default_algorithms() == ("ftpm",)


def test_a_failing_plan_is_reported_and_fails_the_run(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import ftpgcs.planning.solve as solve

    def forgets_a_sensor(problem: Problem) -> object:
        # A plan for every sensor but the first: flown, it misses that sensor's data.
        return solve.plan_ftpm(Problem(problem.radio, problem.fleet, problem.sensors[1:], 2.5))

    def crashes(problem: Problem) -> object:
        raise PlanningError("no luck")

    monkeypatch.setitem(solve.ALGORITHMS, "forgets", forgets_a_sensor)
    monkeypatch.setitem(solve.ALGORITHMS, "crashes", crashes)
    suite, out = _tiny_suite(tmp_path, TINY[:1]), tmp_path / "out"
    argv = ["bench", "compare", "--suite", str(suite), "--out", str(out)]
    assert main([*argv, "--algorithms", "ftpm,forgets,crashes"]) == 1
    captured = capsys.readouterr()
    rows = {r["algorithm"]: r for r in _rows(out / "compare.csv")}
    assert rows["ftpm"]["status"] == "ok"
    assert rows["forgets"]["status"] == rows["crashes"]["status"] == "FAILED"
    assert "s1" in rows["forgets"]["error"]
    assert rows["crashes"]["error"] == "PlanningError: no luck"
    assert "2 plan(s) FAILED" in captured.out and "NOT MET (1 failed)" in captured.out
    assert "fig7-n20-m1-i0 crashes: PlanningError: no luck" in captured.out
    assert "FAILED" in captured.err


def test_a_candidate_longer_than_ftpm_is_listed(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # FTPSA flies one copter of the five: far longer than FTPM.
    suite = _tiny_suite(tmp_path, TINY[1:2])
    argv = ["bench", "compare", "--suite", str(suite), "--out", str(tmp_path / "out")]
    assert main([*argv, "--algorithms", "ftpm,ftpsa"]) == 0
    out = capsys.readouterr().out
    assert "ftpsa is longer than ftpm on 1 of 1 scenarios as flown: fig7-n20-m5-i0 (" in out


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda tmp: tmp / "missing", "no such directory"),
        (lambda tmp: tmp, "no scenario files"),
    ],
)
def test_a_bad_suite_dir_exits_2(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    make: Callable[[Path], Path],
    message: str,
) -> None:
    suite = make(tmp_path)
    argv = ["bench", "compare", "--suite", str(suite), "--out", str(tmp_path / "out")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert f"--suite {suite}: {message}" in err and "Traceback" not in err


def test_a_misnamed_suite_file_is_refused(tmp_path: Path) -> None:
    suite = tmp_path / "suite"
    suite.mkdir()
    shutil.copy(SUITE / "fig7-n20-m1-i0.toml", suite / "fig7-n20-m3-i0.toml")
    with pytest.raises(InputError, match="named for n = 20, m = 3 but has 20 sensors and 1"):
        load_suite(suite)


def test_unknown_algorithms_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bench", "compare", "--algorithms", "ftpm,magic"]) == 2
    assert "magic" in capsys.readouterr().err


def test_jobs_do_not_change_results_and_the_margin_costs_little(tmp_path: Path) -> None:
    suite = _tiny_suite(tmp_path, TINY[:2])
    one = compare.run(suite, tmp_path / "one", ["ftpm"])
    two = compare.run(suite, tmp_path / "two", ["ftpm"], jobs=2)
    e_one = [c.of("ftpm").e_max_s for c in one.cases]
    assert e_one == [c.of("ftpm").e_max_s for c in two.cases]
    paper = compare.run(suite, tmp_path / "paper", ["ftpm"], position_error_m=0.0)
    cost = np.array(e_one) / [c.of("ftpm").e_max_s for c in paper.cases] - 1
    assert np.all((cost > 0) & (cost < 0.05))  # robust missions: a little longer, not much
    assert "paper's model (no margin" in compare.report(paper)


def test_make_suite_writes_the_suite_and_drops_stale_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "old-n1-m1-i0.toml").write_text("stale")
    assert main(["bench", "make-suite", "--out", str(tmp_path)]) == 0
    written = {p.name: p.read_text(encoding="utf-8") for p in tmp_path.iterdir()}
    assert written == suite_files() and README_NAME in written
    assert f"wrote {len(written)} files" in capsys.readouterr().out


def _case(name: str, ftpm_s: float, vrp_s: float, lower_s: float, reach_s: float) -> object:
    flown = (
        compare.Flown("ftpm", ftpm_s, lower_s, 0.1),
        compare.Flown("vrp", vrp_s, lower_s, 0.2),
    )
    return compare.CaseResult(name, "hover", 20, 3, reach_s, flown)


def test_a_target_below_the_provable_bound_is_called_out_of_reach() -> None:
    # Three hover m=3 fields whose bounds sit at 0.80, 0.90 and 0.95 x FTPM: no plan of any
    # planner can have a median under 0.90, so the 0.85 target is out of reach.
    cases = [
        _case("a", 1000.0, 900.0, 800.0, 300.0),
        _case("b", 1000.0, 950.0, 900.0, 300.0),
        _case("c", 2000.0, 1950.0, 1900.0, 300.0),
    ]
    (summary,) = compare._summaries(cases, ("ftpm", "vrp"))  # type: ignore[arg-type]
    assert summary.target is not None and summary.target.limit == 0.85
    assert summary.median_over_ref == pytest.approx(0.95)
    assert summary.floor == pytest.approx(0.90)
    assert summary.out_of_reach and not summary.met
    # A class whose bound leaves room is not out of reach, met or not.
    roomy = [_case("d", 1000.0, 900.0, 700.0, 300.0)]
    (summary,) = compare._summaries(roomy, ("ftpm", "vrp"))  # type: ignore[arg-type]
    assert summary.floor == pytest.approx(0.70) and not summary.out_of_reach
