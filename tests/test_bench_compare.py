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
