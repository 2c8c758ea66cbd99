"""`ftpgcs bench sitl`: fly the SITL fields on real autopilots and compare flown with expected.

For each firmware and each scenario, a SitlFleet of the scenario's vehicles is started and the
job runs as a user runs it, in a subprocess: ``ftpgcs plan SCENARIO --out RUN/plan --firmware
FW --upload URL... --sysids ... --start --watch --log RUN/flight --connect-timeout 60``, then
``ftpgcs report RUN/flight``. The table compares each vehicle's flown time (on the autopilot's
clock, so the speed-up is out) with plan.json's ``expected_flight_time_s``.

A run passes when ``ftpgcs plan`` exits 0, the report finds every sensor's data collected, and
every vehicle flies within TOLERANCE of its expected time.
"""

from __future__ import annotations

import csv
import json
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ftpgcs.errors import InputError
from ftpgcs.items import Firmware

TOLERANCE = 0.03
"""Largest |flown / expected - 1| that passes."""
CONNECT_TIMEOUT_S = 60.0
RUN_TIMEOUT_S = 3600.0
"""Wall-clock limit of one ``ftpgcs plan ... --watch`` (its own flight timeout comes first)."""
CSV_NAME = "sitl.csv"
COLUMNS = (
    "firmware",
    "scenario",
    "vehicle",
    "flown_s",
    "expected_flight_time_s",
    "ratio_pct",
    "all_collected",
    "exit_status",
)


def default_scenarios() -> list[Path]:
    """sitl_tests/data/e2e.toml and transit.toml of the repository beside this installation."""
    data = Path(__file__).resolve().parents[2] / "sitl_tests" / "data"
    paths = [data / "e2e.toml", data / "transit.toml"]
    missing = [p for p in paths if not p.is_file()]
    if missing:
        raise InputError(
            f"the SITL fields {', '.join(p.name for p in missing)} are not beside this "
            "installation; give them: ftpgcs bench sitl --scenario FILE"
        )
    return paths


@dataclass(frozen=True)
class Row:
    """One vehicle of one run (vehicle 0: the run produced no per-vehicle result)."""

    firmware: str
    scenario: str
    vehicle: int
    flown_s: float | None
    expected_s: float | None
    all_collected: bool
    exit_status: int
    note: str = ""

    @property
    def ratio(self) -> float | None:
        """flown / expected - 1, or None when either is missing."""
        if self.flown_s is None or not self.expected_s:
            return None
        return self.flown_s / self.expected_s - 1.0

    def failures(self) -> list[str]:
        """Why this row fails the benchmark (empty when it passes)."""
        where = f"{self.firmware} {self.scenario}" + (
            f" vehicle {self.vehicle}" if self.vehicle else ""
        )
        why = []
        if self.exit_status != 0:
            why.append(f"{where}: ftpgcs plan exited {self.exit_status}")
        if not self.all_collected:
            why.append(f"{where}: not every sensor's data collected")
        ratio = self.ratio
        if ratio is None:
            if self.exit_status == 0 and self.expected_s:
                why.append(f"{where}: no flown time")
        elif abs(ratio) > TOLERANCE:
            why.append(
                f"{where}: flew {self.flown_s:.1f} s against {self.expected_s:.1f} s expected "
                f"({ratio:+.1%}, more than {TOLERANCE:.0%} off)"
            )
        if self.note:
            why.append(f"{where}: {self.note}")
        return why

    def csv_row(self) -> list[str]:
        ratio = self.ratio
        return [
            self.firmware,
            self.scenario,
            str(self.vehicle),
            "" if self.flown_s is None else f"{self.flown_s:.2f}",
            "" if self.expected_s is None else f"{self.expected_s:.2f}",
            "" if ratio is None else f"{100.0 * ratio:.2f}",
            "yes" if self.all_collected else "no",
            str(self.exit_status),
        ]


def _json(path: Path) -> dict[str, Any] | None:
    try:
        doc = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def _number(value: object) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value)


def read_rows(
    firmware: str, scenario: str, plan_dir: Path, log_dir: Path, exit_status: int
) -> list[Row]:
    """The rows of one run, from ``plan_dir/plan.json`` and ``log_dir/report.json``."""
    plan = _json(plan_dir / "plan.json")
    report = _json(log_dir / "report.json")
    collected = bool(report is not None and report.get("all_collected") is True)
    planned = plan.get("vehicles", []) if plan is not None else []
    flown = report.get("vehicles", []) if report is not None else []
    if not planned:
        note = "no plan.json" if plan is None else "plan.json has no vehicles"
        return [Row(firmware, scenario, 0, None, None, collected, exit_status, note)]
    by_vehicle = {int(v["vehicle"]): v for v in flown if isinstance(v, dict) and "vehicle" in v}
    rows = []
    for k, entry in enumerate(planned, start=1):
        expected = _number(entry.get("expected_flight_time_s"))
        got = by_vehicle.get(k, {})
        note = ""
        if report is None:
            note = "no report.json" if exit_status == 0 else ""
        elif not got:
            note = "not in report.json"
        rows.append(
            Row(
                firmware,
                scenario,
                k,
                _number(got.get("flown_s")),
                expected,
                collected,
                exit_status,
                note,
            )
        )
    return rows


def format_table(rows: Sequence[Row]) -> str:
    lines = [
        f"{'firmware':<9}  {'scenario':<10}  {'vehicle':>7}  {'flown_s':>8}  "
        f"{'expected_s':>10}  {'ratio':>7}  {'collected':>9}  {'exit':>4}"
    ]
    for r in rows:
        ratio = r.ratio
        lines.append(
            f"{r.firmware:<9}  {r.scenario:<10}  {r.vehicle or '-':>7}  "
            f"{'-' if r.flown_s is None else f'{r.flown_s:.1f}':>8}  "
            f"{'-' if r.expected_s is None else f'{r.expected_s:.1f}':>10}  "
            f"{'-' if ratio is None else f'{100 * ratio:+.1f}%':>7}  "
            f"{'yes' if r.all_collected else 'no':>9}  {r.exit_status:>4}"
        )
    for firmware in dict.fromkeys(r.firmware for r in rows):
        ratios = [abs(r.ratio) for r in rows if r.firmware == firmware and r.ratio is not None]
        if ratios:
            lines.append(
                f"{firmware}: |flown / expected - 1| median {100 * statistics.median(ratios):.1f} "
                f"%, worst {100 * max(ratios):.1f} % over {len(ratios)} vehicles"
            )
        else:
            lines.append(f"{firmware}: no flown times")
    return "\n".join(lines)


def failures(rows: Sequence[Row]) -> list[str]:
    return [why for r in rows for why in r.failures()]


def write_csv(rows: Sequence[Row], path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(COLUMNS)
        writer.writerows(r.csv_row() for r in rows)
    return path


def _ftpgcs(args: Sequence[str], output: Path, timeout_s: float) -> int:
    """``python -m ftpgcs ARGS``, its output to ``output``; its exit status (124: timed out)."""
    with output.open("a") as f:
        f.write("$ ftpgcs " + " ".join(args) + "\n")
        f.flush()
        try:
            done = subprocess.run(
                [sys.executable, "-m", "ftpgcs", *args],
                stdin=subprocess.DEVNULL,
                stdout=f,
                stderr=subprocess.STDOUT,
                timeout=timeout_s,
            )
        except subprocess.TimeoutExpired:
            f.write(f"\n(timed out after {timeout_s:g} s)\n")
            return 124
    return done.returncode


def run_one(
    firmware: Firmware,
    scenario_path: Path,
    run_dir: Path,
    *,
    speedup: float,
    first_instance: int | None,
    echo: Callable[[str], None],
) -> list[Row]:
    """One firmware on one scenario: fleet up, plan + fly + watch, fleet down, report."""
    from ftpgcs.scenario import load_scenario
    from ftpgcs.sim.sitl import SitlFleet

    scenario = load_scenario(scenario_path)
    m = scenario.problem.fleet.vehicles
    home = (scenario.base.lat_deg, scenario.base.lon_deg, scenario.base.alt_amsl_m)
    plan_dir, log_dir, output = run_dir / "plan", run_dir / "flight", run_dir / "output.txt"
    run_dir.mkdir(parents=True, exist_ok=True)
    fleet = SitlFleet(firmware, m, home, speedup=speedup, first_instance=first_instance)
    started = time.monotonic()
    echo(
        f"{firmware} {scenario_path.stem}: {m} {fleet.label} vehicles (instances "
        f"{', '.join(map(str, fleet.instances))}) at {speedup:g}x; output in {output}"
    )
    with fleet:
        uploads = [part for url in fleet.urls for part in ("--upload", url)]
        status = _ftpgcs(
            [
                "plan",
                str(scenario_path),
                "--out",
                str(plan_dir),
                "--firmware",
                str(firmware),
                *uploads,
                "--sysids",
                ",".join(map(str, fleet.sysids)),
                "--start",
                "--watch",
                "--log",
                str(log_dir),
                "--connect-timeout",
                f"{CONNECT_TIMEOUT_S:g}",
            ],
            output,
            RUN_TIMEOUT_S,
        )
    if log_dir.is_dir():
        _ftpgcs(["report", str(log_dir)], output, 300.0)
    rows = read_rows(str(firmware), scenario_path.stem, plan_dir, log_dir, status)
    echo(f"  exit status {status} after {time.monotonic() - started:.0f} s")
    return rows


def run(
    firmwares: Sequence[Firmware],
    scenarios: Sequence[Path],
    out_dir: Path,
    *,
    speedup: float = 5.0,
    first_instance: int | None = None,
    echo: Callable[[str], None] = print,
) -> tuple[list[Row], Path]:
    """Every firmware on every scenario, in turn; the rows and the CSV written in ``out_dir``."""
    from ftpgcs.scenario import load_scenario
    from ftpgcs.sim.sitl import SitlFleet

    if not scenarios:
        raise InputError("bench sitl: no scenario")
    runs = []
    for firmware in firmwares:
        for path in scenarios:
            # Everything checked before the first vehicle flies: the binaries, the scenarios,
            # the instances, and that no earlier run would be overwritten.
            m = load_scenario(path).problem.fleet.vehicles
            SitlFleet(firmware, m, (0.0, 0.0, 0.0), speedup=speedup, first_instance=first_instance)
            run_dir = out_dir / f"{firmware}-{path.stem}"
            if run_dir.exists() and any(run_dir.iterdir()):
                raise InputError(f"--out {out_dir}: {run_dir} exists; give a new --out")
            runs.append((firmware, path, run_dir))
    if len({run_dir for _, _, run_dir in runs}) != len(runs):
        raise InputError("bench sitl: two scenarios have the same file name")
    rows: list[Row] = []
    for firmware, path, run_dir in runs:
        rows += run_one(
            firmware,
            path,
            run_dir,
            speedup=speedup,
            first_instance=first_instance,
            echo=echo,
        )
    return rows, write_csv(rows, out_dir / CSV_NAME)
