"""`ftpgcs bench scale`: how planning time and memory grow with the field, against issue 9.

Each case is a Fig. 7-like field (R = 100 m, h = 60 m, h0 = 10 m, W = 2, gamma0 = 80 dB,
alpha = 3, v_f = 10 m/s, v_h = 2 m/s, data 1-3) of n sensors in a square whose side grows as
sqrt(n) (2000 m for 60 sensors, the paper's density), the base at its centre, flown by m
copters. Every case is planned in a child process of its own, so that its peak memory
(the process's peak resident set, interpreter and libraries included) is its own and one
case's garbage does not slow the next. The planning time is the median of the repeats; the
growth exponent is log(t2 / t1) / log(n2 / n1) between consecutive sizes.

Beside the planner, the whole command is timed as a user times it: the case's field written
as a scenario file and ``python -m ftpgcs plan FILE --out DIR`` run as a process of its own
(interpreter start, imports, planning in the firmware's shrunk disks, the missions, their
checks, every file and the picture), the median of the repeats, against issue 19's targets.
"""

from __future__ import annotations

import csv
import itertools
import math
import multiprocessing
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ftpgcs.errors import InputError, PlanningError
from ftpgcs.planning.problem import Fleet, Problem, Radio

DEFAULT_CASES = "80:9,1000:20,10000:100"

TIME_TARGETS_S: dict[tuple[int, int], float] = {(80, 9): 0.5, (1000, 20): 3.0, (10000, 100): 30.0}
"""Issue 9's planning-time targets on this 2-core machine, by (sensors, copters)."""

COMMAND_TARGETS_S: dict[tuple[int, int], float] = {(1000, 20): 3.0, (10000, 100): 25.0}
"""Issue 19's targets for the whole ``ftpgcs plan`` command, as a user times it."""

MEMORY_TARGET_MB = 2048.0
"""Issue 9's peak-memory target, for every case."""

PAPER_DENSITY_SENSORS = 60
"""The paper's Fig. 7 puts this many sensors in its 2000 m field: our density."""

_FIELD_M = 2000.0


@dataclass(frozen=True)
class Case:
    """One field size and fleet size to plan."""

    sensors: int
    vehicles: int

    def __post_init__(self) -> None:
        if self.sensors < 1:
            raise InputError(f"--cases: a case needs >= 1 sensor, got {self.sensors}")
        if self.vehicles < 1:
            raise InputError(f"--cases: a case needs >= 1 copter, got {self.vehicles}")

    @property
    def field_m(self) -> float:
        """Side of the square field: the paper's density at any n."""
        return _FIELD_M * math.sqrt(self.sensors / PAPER_DENSITY_SENSORS)


def parse_cases(text: str) -> list[Case]:
    """``N:M`` pairs, comma-separated; ``N`` alone means m = max(1, N // 100).

    >>> parse_cases("80:9, 1000")
    [Case(sensors=80, vehicles=9), Case(sensors=1000, vehicles=10)]
    """
    cases = []
    for item in (part.strip() for part in text.split(",")):
        if not item:
            continue
        n_text, _, m_text = item.partition(":")
        try:
            n = int(n_text)
            m = int(m_text) if m_text else max(1, n // 100)
        except ValueError:
            raise InputError(f"--cases: {item!r} is not N:M (sensors:copters)") from None
        cases.append(Case(n, m))
    if not cases:
        raise InputError("--cases: give at least one N:M")
    return cases


def scale_problem(case: Case, seed: int) -> Problem:
    """The case's seeded field (``paper.random_instance`` with the base at the centre)."""
    from ftpgcs.bench.paper import random_instance

    radio = Radio(100.0, 2.0, 80.0, 3.0)
    fleet = Fleet(case.vehicles, 60.0, 10.0, 10.0, 2.0)
    rng = np.random.default_rng(seed)
    return random_instance(rng, case.sensors, radio, fleet, (1.0, 3.0), case.field_m, base="centre")


@dataclass(frozen=True)
class ScaleRow:
    """One case's measurements."""

    case: Case
    algorithm: str
    plan_s: tuple[float, ...]
    """Wall-clock time of each repeat of the planner alone (the field is built beforehand)."""
    peak_mb: float
    """Peak resident memory of the case's process (interpreter and libraries included)."""
    e_max_s: float
    lower_bound_s: float
    reach_s: float
    """The farthest disk's round trip: no fleet of any size does better."""
    grounded: int
    """Copters with nothing to fly."""
    command_s: tuple[float, ...] = ()
    """Wall-clock time of each run of the whole ``ftpgcs plan`` command (none: not timed)."""

    @property
    def median_s(self) -> float:
        return statistics.median(self.plan_s)

    @property
    def command_median_s(self) -> float | None:
        return statistics.median(self.command_s) if self.command_s else None

    @property
    def command_target_s(self) -> float | None:
        return COMMAND_TARGETS_S.get((self.case.sensors, self.case.vehicles))

    @property
    def command_met(self) -> bool | None:
        """Under the command's target (None: no target, or not timed)."""
        median, target = self.command_median_s, self.command_target_s
        return None if median is None or target is None else median < target

    @property
    def ratio(self) -> float:
        return self.e_max_s / self.lower_bound_s if self.lower_bound_s > 0 else math.nan

    @property
    def time_target_s(self) -> float | None:
        return TIME_TARGETS_S.get((self.case.sensors, self.case.vehicles))

    @property
    def reach_binds(self) -> bool:
        """The longest mission is the farthest disk's round trip (within 0.1 %)."""
        return self.e_max_s <= self.reach_s * 1.001


def measure(case: Case, algorithm: str, repeats: int, seed: int) -> ScaleRow:
    """Plan the case ``repeats`` times in this process and measure it."""
    from ftpgcs.planning.bounds import reach_bound_s
    from ftpgcs.planning.solve import plan

    problem = scale_problem(case, seed)
    times = []
    result = None
    for _ in range(repeats):
        start = time.perf_counter()
        result = plan(problem, algorithm)
        times.append(time.perf_counter() - start)
    assert result is not None
    peak_kb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss  # KiB on Linux
    return ScaleRow(
        case,
        algorithm,
        tuple(times),
        peak_kb / 1024.0,
        result.max_time_s,
        result.lower_bound_s,
        reach_bound_s(problem),
        sum(1 for v in result.vehicles if not v.legs),
    )


def time_command(case: Case, algorithm: str, repeats: int, seed: int) -> tuple[float, ...]:
    """Run ``ftpgcs plan`` on the case's field ``repeats`` times, each a process of its own,
    as a user starts it; the wall-clock time of each run, from start to exit."""
    from ftpgcs.bench.suite import SUITE_BASE
    from ftpgcs.geodesy import LocalFrame
    from ftpgcs.scenario import Scenario, scenario_toml

    problem = scale_problem(case, seed)
    frame = LocalFrame(SUITE_BASE.lat_deg, SUITE_BASE.lon_deg, SUITE_BASE.alt_amsl_m)
    scenario = Scenario(f"scale-n{case.sensors}-m{case.vehicles}", SUITE_BASE, problem, frame)
    times = []
    with tempfile.TemporaryDirectory(prefix="ftpgcs-bench-scale-") as tmp:
        path = Path(tmp) / "field.toml"
        path.write_text(scenario_toml(scenario), encoding="utf-8")
        argv = [sys.executable, "-m", "ftpgcs", "plan", str(path), "--algorithm", algorithm]
        for k in range(repeats):
            out = Path(tmp) / f"plan-{k}"  # a fresh directory, as a first run writes into
            start = time.perf_counter()
            done = subprocess.run(
                [*argv, "--out", str(out)], capture_output=True, text=True, check=False
            )
            times.append(time.perf_counter() - start)
            if done.returncode != 0:
                why = done.stderr.strip().splitlines()[-1:] or ["no message"]
                raise PlanningError(
                    f"ftpgcs plan on n = {case.sensors}, m = {case.vehicles} exited with "
                    f"{done.returncode}: {why[0]}"
                )
    return tuple(times)


def run(
    cases: Sequence[Case],
    algorithm: str | None = None,
    repeats: int = 3,
    seed: int = 2024,
    progress: Callable[[str], None] | None = None,
    isolate: bool = True,
    command: bool = True,
) -> list[ScaleRow]:
    """Measure every case, each in a fresh child process unless ``isolate`` is False; with
    ``command``, time the whole ``ftpgcs plan`` on it too (after the planner, never beside it:
    the two would share the cores)."""
    if algorithm is None:
        from ftpgcs.planning.solve import DEFAULT_ALGORITHM

        algorithm = DEFAULT_ALGORITHM
    if repeats < 1:
        raise InputError(f"--repeats must be >= 1, got {repeats}")
    rows = []
    for k, case in enumerate(cases, start=1):
        if progress is not None:
            progress(
                f"case {k}/{len(cases)}: n = {case.sensors}, m = {case.vehicles}, "
                f"{algorithm}, {repeats} run(s)"
            )
        if isolate:
            # spawn, not fork: the child starts clean, so its peak memory is the case's own.
            context = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(max_workers=1, mp_context=context) as pool:
                row = pool.submit(measure, case, algorithm, repeats, seed).result()
        else:
            row = measure(case, algorithm, repeats, seed)
        if command:
            if progress is not None:
                progress(f"case {k}/{len(cases)}: ftpgcs plan, {repeats} run(s)")
            row = replace(row, command_s=time_command(case, algorithm, repeats, seed))
        rows.append(row)
    return rows


def growth_exponents(rows: Sequence[ScaleRow]) -> list[float | None]:
    """Per row, log(t / t_prev) / log(n / n_prev) against the previous row (None: first)."""
    out: list[float | None] = [None]
    for prev, row in itertools.pairwise(rows):
        n0, n1 = prev.case.sensors, row.case.sensors
        t0, t1 = prev.median_s, row.median_s
        ok = n1 != n0 and t0 > 0 and t1 > 0
        out.append(math.log(t1 / t0) / math.log(n1 / n0) if ok else None)
    return out


def _verdict(ok: bool) -> str:
    return "met" if ok else "NOT met"


def format_table(rows: Sequence[ScaleRow]) -> str:
    """The report: one line per case, then the targets and what the spare copters mean."""
    header = (
        f"{'n':>6} {'m':>4} {'plan_s':>8} {'command_s':>9} {'peak_MB':>8} {'E_max_s':>9} "
        f"{'E/bound':>8} {'grounded':>8} {'growth':>6}  targets"
    )
    lines = [f"algorithm {rows[0].algorithm}" if rows else "no cases", header]
    for row, growth in zip(rows, growth_exponents(rows), strict=True):
        marks = []
        target = row.time_target_s
        if target is not None:
            marks.append(f"time < {target:g} s {_verdict(row.median_s < target)}")
        command_target, command_median = row.command_target_s, row.command_median_s
        if command_target is not None and command_median is not None:
            met = _verdict(command_median < command_target)
            marks.append(f"command < {command_target:g} s {met}")
        command = "-" if command_median is None else f"{command_median:.2f}"
        marks.append(
            f"memory < {MEMORY_TARGET_MB / 1024:g} GB {_verdict(row.peak_mb < MEMORY_TARGET_MB)}"
        )
        lines.append(
            f"{row.case.sensors:>6} {row.case.vehicles:>4} {row.median_s:>8.2f} "
            f"{command:>9} {row.peak_mb:>8.0f} {row.e_max_s:>9.1f} {row.ratio:>8.3f} "
            f"{row.grounded:>8} "
            f"{'-' if growth is None else f'{growth:.2f}':>6}  " + ", ".join(marks)
        )
    for row in rows:
        if row.grounded:
            why = (
                "the farthest sensor's round trip sets the time"
                if row.reach_binds
                else "the split found no use for them"
            )
            lines.append(
                f"n = {row.case.sensors}, m = {row.case.vehicles}: {row.grounded} copter"
                f"{'s are' if row.grounded > 1 else ' is'} not needed: {why}"
            )
        elif row.reach_binds:
            lines.append(
                f"n = {row.case.sensors}, m = {row.case.vehicles}: the longest mission is the "
                f"farthest sensor's round trip ({row.reach_s:.1f} s): no fleet does better"
            )
    lines.append(
        "plan_s: median wall-clock of the planner; command_s: of the whole ftpgcs plan (its "
        "process, every file and the picture); peak_MB: the planner's own process; "
        "E/bound: longest mission over the provable lower bound; growth: time exponent in n"
    )
    return "\n".join(lines)


CSV_COLUMNS = (
    "sensors",
    "vehicles",
    "algorithm",
    "median_plan_s",
    "plan_s",
    "peak_mb",
    "e_max_s",
    "lower_bound_s",
    "e_max_over_bound",
    "reach_s",
    "grounded",
    "growth_exponent",
    "time_target_s",
    "time_target_met",
    "memory_target_met",
    "median_command_s",
    "command_s",
    "command_target_s",
    "command_target_met",
)


def write_csv(rows: Sequence[ScaleRow], path: Path) -> Path:
    """One line per case, the columns of CSV_COLUMNS."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(CSV_COLUMNS)
        for row, growth in zip(rows, growth_exponents(rows), strict=True):
            target = row.time_target_s
            writer.writerow(
                [
                    row.case.sensors,
                    row.case.vehicles,
                    row.algorithm,
                    f"{row.median_s:.4f}",
                    " ".join(f"{t:.4f}" for t in row.plan_s),
                    f"{row.peak_mb:.1f}",
                    f"{row.e_max_s:.3f}",
                    f"{row.lower_bound_s:.3f}",
                    f"{row.ratio:.5f}",
                    f"{row.reach_s:.3f}",
                    row.grounded,
                    "" if growth is None else f"{growth:.3f}",
                    "" if target is None else f"{target:g}",
                    "" if target is None else str(row.median_s < target).lower(),
                    str(row.peak_mb < MEMORY_TARGET_MB).lower(),
                    "" if row.command_median_s is None else f"{row.command_median_s:.4f}",
                    " ".join(f"{t:.4f}" for t in row.command_s),
                    "" if row.command_target_s is None else f"{row.command_target_s:g}",
                    "" if row.command_met is None else str(row.command_met).lower(),
                ]
            )
    return path
