"""`ftpgcs bench compare` on a tiny run: both planners on the same fields, balanced never worse."""

import csv
from pathlib import Path

from ftpgcs.bench.compare import run
from ftpgcs.cli import main


def test_compare_rows_and_the_reference_ratio(tmp_path: Path) -> None:
    text = run(["ftpm", "balanced"], sizes=[12], fleets=[3], instances=3, out_dir=tmp_path)
    rows = list(csv.DictReader((tmp_path / "compare.csv").open()))
    assert [r["algorithm"] for r in rows] == ["ftpm", "balanced"]
    assert float(rows[0]["median_e_max_over_ftpm"]) == 1.0
    assert float(rows[1]["worst_e_max_over_ref"]) <= 1.0 + 1e-9
    assert "balanced" in text and "vs ftpm" in text


def test_unknown_algorithms_exit_2(capsys) -> None:
    assert main(["bench", "compare", "--algorithms", "ftpm,magic"]) == 2
    assert "magic" in capsys.readouterr().err


def test_compare_reports_what_the_robustness_margin_costs(tmp_path: Path) -> None:
    text = run(["ftpm"], sizes=[12], fleets=[1], instances=2, out_dir=tmp_path)
    robust = list(csv.DictReader((tmp_path / "compare.csv").open()))
    paper = run(["ftpm"], sizes=[12], fleets=[1], instances=2, position_error_m=0.0)
    cost = float(robust[0]["median_margin_cost"])
    assert 0.0 < cost < 0.05  # a little longer, not much
    assert "robust to 2.5 m of position error" in text and "paper's model (no margin)" in paper
