"""`ftpgcs bench compare`: planners side by side on the fixed suite of missions/bench/, as flown.

Every planner plans every scenario of the suite; the report gives per instance the longest
mission E_max of each, the candidates' ratios to the reference's (FTPM's) on the same field,
to their own provable lower bound and to the reach bound (the farthest disk's round trip),
and the planning times; then per class (family and fleet size) the medians against issue 9's
targets (suite.TARGETS), each marked met or not met.

Plans are judged as flown: with a position error e > 0 (default 2.5 m) each plan is made in
disks shrunk by e and turned into ArduCopter missions that pass the robustness model (e, and
corners cut by its 2 m acceptance radius); E_max is the missions' longest time in the paper's
model, where every sensor's data must be collected. With e = 0 the plan itself is flown in the
paper's model (what `ftpgcs bench paper` reproduces). A plan that fails any of this is
reported as FAILED, instance and reason, and counts against its class's target.
"""

from __future__ import annotations

import csv
import math
import statistics
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from ftpgcs.autopilots import autopilot
from ftpgcs.bench.suite import Target, default_suite_dir, family_order, load_suite, target_for
from ftpgcs.errors import InputError
from ftpgcs.items import Firmware
from ftpgcs.mission import build_missions, flown_problem
from ftpgcs.planning.bounds import reach_bound_s
from ftpgcs.planning.evaluate import Evaluation, evaluate
from ftpgcs.planning.problem import Problem
from ftpgcs.scenario import Scenario, load_scenario

REFERENCE = "ftpm"
"""What the targets are stated against."""

DEFAULT_OUT = Path("bench-out") / "compare"


@dataclass(frozen=True)
class Flown:
    """One planner on one scenario: its missions' longest time, or why it has none."""

    algorithm: str
    e_max_s: float
    """NaN when the plan failed."""
    lower_bound_s: float
    """The plan's provable lower bound (NaN when the planner failed)."""
    plan_s: float
    """Wall-clock time of the planner alone (not of building and checking the missions)."""
    error: str | None = None

    @property
    def ok(self) -> bool:
        return self.error is None


@dataclass(frozen=True)
class CaseResult:
    """Every planner on one scenario of the suite."""

    name: str
    family: str
    n: int
    m: int
    reach_bound_s: float
    """2h/v_h + 2 max(d - r, 0)/v_f for the farthest sensor, r the planned (shrunk) radius."""
    flown: tuple[Flown, ...]
    """One per algorithm, in the order of the run's algorithms."""

    @property
    def class_name(self) -> str:
        return f"{self.family} m={self.m}"

    def of(self, algorithm: str) -> Flown:
        return next(f for f in self.flown if f.algorithm == algorithm)

    def ratio(self, algorithm: str, reference: str) -> float:
        """E_max of ``algorithm`` over that of ``reference`` (NaN if either failed)."""
        return self.of(algorithm).e_max_s / self.of(reference).e_max_s

    def over_lb(self, algorithm: str) -> float:
        f = self.of(algorithm)
        return f.e_max_s / f.lower_bound_s

    def over_reach(self, algorithm: str) -> float:
        return self.of(algorithm).e_max_s / self.reach_bound_s

    def floor(self, algorithm: str, reference: str, metric: str) -> float:
        """The least ratio any plan of this field could have in ``metric`` ("ref": over the
        reference's E_max, "reach": over the reach bound): the provable lower bound's."""
        lower = self.of(algorithm).lower_bound_s
        return lower / (self.of(reference).e_max_s if metric == "ref" else self.reach_bound_s)


@dataclass(frozen=True)
class ClassSummary:
    """Medians of one candidate planner over one class, and the class's target."""

    class_name: str
    family: str
    m: int
    algorithm: str
    instances: int
    failed: int
    """Instances where this candidate or the reference failed; they are left out of medians."""
    median_over_ref: float
    worst_over_ref: float
    """The largest E_max over the reference's: above 1, the candidate lost on some field."""
    median_over_lb: float
    median_over_reach: float
    median_plan_s: float
    target: Target | None
    floor: float
    """The median, over the class, of the least ratio any plan could have in the target's
    metric (the provable lower bound's). Every plan's ratio is at least its field's floor, so
    every planner's median is at least this median: a target below it is out of reach."""

    @property
    def target_value(self) -> float:
        """The median the target bounds (NaN without a target)."""
        if self.target is None:
            return math.nan
        return self.median_over_ref if self.target.metric == "ref" else self.median_over_reach

    @property
    def met(self) -> bool | None:
        """None without a target; a class with a failed instance does not meet its target."""
        if self.target is None:
            return None
        return self.failed == 0 and self.target_value <= self.target.limit

    @property
    def out_of_reach(self) -> bool:
        """The target asks less than the provable bound allows (no plan could meet it)."""
        return self.target is not None and self.floor > self.target.limit


@dataclass(frozen=True)
class CompareResult:
    algorithms: tuple[str, ...]
    """The reference first, then the candidates."""
    position_error_m: float
    suite_dir: Path
    cases: tuple[CaseResult, ...]
    classes: tuple[ClassSummary, ...]
    csv_path: Path
    png_path: Path
    elapsed_s: float

    @property
    def reference(self) -> str:
        return self.algorithms[0]

    @property
    def candidates(self) -> tuple[str, ...]:
        return self.algorithms[1:] or self.algorithms[:1]

    @property
    def failures(self) -> list[tuple[CaseResult, Flown]]:
        return [(c, f) for c in self.cases for f in c.flown if not f.ok]


Progress = Callable[[int, int, CaseResult], None]
"""Called as progress(done, total, case) after every scenario."""


class _Rejected(Exception):
    """A plan that ``fly`` turns down (data missed, too many vehicles); never leaves ``fly``."""


def _check(evaluation: Evaluation, problem: Problem, model: str) -> None:
    if evaluation.short:
        ids = ", ".join(problem.sensors[i].id for i in evaluation.short)
        raise _Rejected(f"{model}: data of {ids} not all collected")
    if evaluation.violations:
        raise _Rejected(f"{model}: {evaluation.violations[0]}")


def fly(scenario: Scenario, algorithm: str, position_error_m: float) -> Flown:
    """Plan ``scenario`` with ``algorithm`` and fly the result as compared (module docstring)."""
    from ftpgcs.planning.solve import ALGORITHMS

    problem = scenario.problem
    pilot = autopilot(Firmware.ARDUPILOT)
    params = replace(pilot.params(dict(scenario.autopilot)), position_error_m=position_error_m)
    # Planned as `ftpgcs plan` plans: in the disks shrunk by e, for the rules ArduPilot flies by.
    planned = flown_problem(problem, pilot, params) if position_error_m > 0 else problem
    plan_s, lower_bound = math.nan, math.nan
    try:
        start = time.perf_counter()
        plan = ALGORITHMS[algorithm](planned)
        plan_s = time.perf_counter() - start
        lower_bound = plan.lower_bound_s
        if len(plan.vehicles) > problem.fleet.vehicles:
            raise _Rejected(
                f"the plan has {len(plan.vehicles)} vehicles, the fleet {problem.fleet.vehicles}"
            )
        if position_error_m <= 0:
            evaluation = evaluate(problem, plan)
            _check(evaluation, problem, "the plan in the paper's model")
        else:
            missions = build_missions(plan, problem, scenario.frame, Firmware.ARDUPILOT, params)
            _check(missions.robust, problem, "the missions in the robustness model")
            evaluation = missions.evaluation
            _check(evaluation, problem, "the missions in the paper's model")
    # A benchmark of planners under development must survive one planner's crash on one
    # instance and say which, with the reason; the run then ends with a failure status.
    except Exception as error:
        why = str(error) if isinstance(error, _Rejected) else f"{type(error).__name__}: {error}"
        return Flown(algorithm, math.nan, lower_bound, plan_s, why)
    return Flown(algorithm, evaluation.max_time_s, lower_bound, plan_s)


@dataclass(frozen=True)
class _Task:
    path: Path
    family: str
    algorithms: tuple[str, ...]
    position_error_m: float


def _run_case(task: _Task) -> CaseResult:
    # Workers load their own scenario: a path pickles, a geodesy frame need not.
    scenario = load_scenario(task.path)
    problem = scenario.problem
    return CaseResult(
        task.path.stem,
        task.family,
        problem.n,
        problem.fleet.vehicles,
        reach_bound_s(problem.with_position_error(task.position_error_m)),
        tuple(fly(scenario, a, task.position_error_m) for a in task.algorithms),
    )


def default_algorithms() -> tuple[str, ...]:
    """FTPM and the default planner, read when called: the default may change under us."""
    from ftpgcs.planning.solve import DEFAULT_ALGORITHM

    return tuple(dict.fromkeys((REFERENCE, DEFAULT_ALGORITHM)))


def run(
    suite_dir: Path | None = None,
    out_dir: Path = DEFAULT_OUT,
    algorithms: Sequence[str] | None = None,
    position_error_m: float = 2.5,
    jobs: int = 1,
    progress: Progress | None = None,
) -> CompareResult:
    """Plan every scenario of ``suite_dir`` (default missions/bench/) with every algorithm.

    The first algorithm is the reference the others are compared with (default: FTPM and
    the default planner). Writes ``compare.csv`` (one row per scenario and algorithm) and
    ``compare.png`` into ``out_dir`` (created if missing). Results do not depend on ``jobs``
    but for the planning times.
    """
    from ftpgcs.planning.solve import ALGORITHMS

    names = tuple(dict.fromkeys(algorithms)) if algorithms is not None else default_algorithms()
    unknown = [a for a in names if a not in ALGORITHMS]
    if unknown or not names:
        what = f"unknown {', '.join(unknown)}" if unknown else "none given"
        raise InputError(f"--algorithms: {what} (known: {', '.join(ALGORITHMS)})")
    if jobs < 1:
        raise InputError(f"--jobs must be >= 1, got {jobs}")
    if not math.isfinite(position_error_m) or position_error_m < 0:
        raise InputError(f"--position-error must be >= 0 m, got {position_error_m:g}")
    suite_dir = Path(suite_dir) if suite_dir is not None else default_suite_dir()
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"--out {out_dir}: exists and is not a directory")
    cases = load_suite(suite_dir)
    for case in cases:
        try:
            case.scenario.problem.with_position_error(position_error_m)
        except InputError as error:
            raise InputError(f"--position-error {position_error_m:g}: {error}") from None

    start = time.perf_counter()
    tasks = [_Task(c.path, c.family, names, position_error_m) for c in cases]
    results = _execute(tasks, jobs, progress)
    elapsed_s = time.perf_counter() - start

    out_dir.mkdir(parents=True, exist_ok=True)
    result = CompareResult(
        names,
        position_error_m,
        suite_dir,
        tuple(results),
        _summaries(results, names),
        out_dir / "compare.csv",
        out_dir / "compare.png",
        elapsed_s,
    )
    _write_csv(result)
    _plot(result)
    return result


def _execute(tasks: list[_Task], jobs: int, progress: Progress | None) -> list[CaseResult]:
    results: list[CaseResult | None] = [None] * len(tasks)
    total = len(tasks)
    if jobs == 1 or total == 1:
        for i, task in enumerate(tasks):
            case = _run_case(task)
            results[i] = case
            if progress is not None:
                progress(i + 1, total, case)
    else:
        with ProcessPoolExecutor(max_workers=min(jobs, total)) as pool:
            futures: dict[Future[CaseResult], int] = {
                pool.submit(_run_case, task): i for i, task in enumerate(tasks)
            }
            try:
                for done, future in enumerate(as_completed(futures), start=1):
                    case = future.result()
                    results[futures[future]] = case
                    if progress is not None:
                        progress(done, total, case)
            except BaseException:
                # Ctrl-C or a broken worker: do not plan the rest of the queue.
                pool.shutdown(wait=True, cancel_futures=True)
                raise
    return [r for r in results if r is not None]


def _median(values: Sequence[float]) -> float:
    return statistics.median(values) if values else math.nan


def _summaries(
    cases: Sequence[CaseResult], algorithms: tuple[str, ...]
) -> tuple[ClassSummary, ...]:
    reference = algorithms[0]
    candidates = algorithms[1:] or algorithms[:1]
    by_class: dict[tuple[str, int], list[CaseResult]] = {}
    for case in cases:
        by_class.setdefault((case.family, case.m), []).append(case)
    summaries = []
    for (family, m), group in sorted(
        by_class.items(), key=lambda item: (family_order(item[0][0]), item[0][1])
    ):
        target = target_for(family, m)
        metric = "ref" if target is None else target.metric
        for name in candidates:
            ok = [c for c in group if c.of(name).ok and c.of(reference).ok]
            summaries.append(
                ClassSummary(
                    group[0].class_name,
                    family,
                    m,
                    name,
                    len(group),
                    len(group) - len(ok),
                    _median([c.ratio(name, reference) for c in ok]),
                    max((c.ratio(name, reference) for c in ok), default=math.nan),
                    _median([c.over_lb(name) for c in ok]),
                    _median([c.over_reach(name) for c in ok]),
                    _median([c.of(name).plan_s for c in ok]),
                    target,
                    _median([c.floor(name, reference, metric) for c in ok]),
                )
            )
    return tuple(summaries)


CSV_COLUMNS = (
    "instance",
    "family",
    "class",
    "n",
    "m",
    "algorithm",
    "status",
    "e_max_s",
    "lower_bound_s",
    "reach_bound_s",
    "plan_s",
    "reference",
    "e_max_over_ref",
    "e_max_over_lb",
    "e_max_over_reach",
    "error",
)


def _write_csv(result: CompareResult) -> None:
    with result.csv_path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(CSV_COLUMNS)
        for case in result.cases:
            for flown in case.flown:
                writer.writerow(
                    [
                        case.name,
                        case.family,
                        case.class_name,
                        case.n,
                        case.m,
                        flown.algorithm,
                        "ok" if flown.ok else "FAILED",
                        repr(flown.e_max_s),
                        repr(flown.lower_bound_s),
                        repr(case.reach_bound_s),
                        repr(flown.plan_s),
                        result.reference,
                        repr(case.ratio(flown.algorithm, result.reference)),
                        repr(case.over_lb(flown.algorithm)),
                        repr(case.over_reach(flown.algorithm)),
                        flown.error or "",
                    ]
                )


_SAME = 1e-9
"""Relative difference below which two E_max count as equal."""


def _cell(value: float, fmt: str, missing: str = "FAILED") -> str:
    return missing if math.isnan(value) else f"{value:{fmt}}"


def _table(
    header: Sequence[str], rows: Sequence[Sequence[str]], left: Sequence[int] = (0,)
) -> list[str]:
    """Columns two spaces apart, numbers right-aligned, the ``left`` columns left-aligned."""
    widths = [max(len(r[i]) for r in (header, *rows)) for i in range(len(header))]
    return [
        "  ".join(
            cell.ljust(width) if i in left else cell.rjust(width)
            for i, (cell, width) in enumerate(zip(row, widths, strict=True))
        ).rstrip()
        for row in (header, *rows)
    ]


def progress_line(done: int, total: int, case: CaseResult) -> str:
    """One line per scenario for stderr: every planner's E_max, or FAILED."""
    parts = []
    for f in case.flown:
        got = f"{f.e_max_s:.1f} s" if f.ok else "FAILED"
        parts.append(f"{f.algorithm} {got} ({f.plan_s:.2f} s to plan)")
    return f"[{done}/{total}] {case.name}: " + ", ".join(parts)


def report(result: CompareResult) -> str:
    """The per-instance table, the per-class targets table, and every failure."""
    ref, candidates, names = result.reference, result.candidates, result.algorithms
    header = ["instance", *(f"{a} s" for a in names)]
    for c in candidates:
        header += [f"{c}/{ref}", f"{c}/LB", f"{c}/reach"]
    header += [f"plan {a} s" for a in names]
    rows = []
    for case in result.cases:
        row = [case.name, *(_cell(case.of(a).e_max_s, ".1f") for a in names)]
        for c in candidates:
            row += [
                _cell(case.ratio(c, ref), ".3f"),
                _cell(case.over_lb(c), ".3f"),
                _cell(case.over_reach(c), ".3f"),
            ]
        row += [_cell(case.of(a).plan_s, ".2f") for a in names]
        rows.append(row)
    lines = [
        f"{len(result.cases)} scenarios of {result.suite_dir}: E_max as flown, its ratio to "
        f"{ref}'s, to the plan's provable lower bound (LB) and to the reach bound (the farthest "
        "disk's round trip), and the planning time",
        *_table(header, rows),
        "",
        "per class, medians; targets of issue 9:",
    ]
    class_rows = []
    for s in result.classes:
        if s.target is None:
            target, verdict = "-", "(no target)"
        else:
            what = f"/{ref}" if s.target.metric == "ref" else "/reach"
            target = f"{what} <= {s.target.limit:g}"
            verdict = "met" if s.met else "NOT MET"
            if s.out_of_reach:
                verdict += f" (out of reach: no plan beats {s.floor:.3f})"
            if s.failed:
                verdict += f" ({s.failed} failed)"
        class_rows.append(
            [
                s.class_name,
                s.algorithm,
                str(s.instances),
                _cell(s.median_over_ref, ".3f", "-"),
                _cell(s.worst_over_ref, ".3f", "-"),
                _cell(s.median_over_lb, ".3f", "-"),
                _cell(s.median_over_reach, ".3f", "-"),
                _cell(s.median_plan_s, ".2f", "-"),
                _cell(s.floor, ".3f", "-"),
                target,
                verdict,
            ]
        )
    class_header = ["class", "algorithm", "fields", f"/{ref}", "worst", "/LB", "/reach", "plan s"]
    lines += _table([*class_header, "floor", "target", "verdict"], class_rows, left=(0, 1, 9, 10))
    judged = [s for s in result.classes if s.target is not None]
    met = sum(1 for s in judged if s.met)
    lines.append(
        "floor: the median of the provable lower bound in the target's terms (over "
        f"{ref}'s E_max, or over the reach bound); no planner's median can be below it"
    )
    lines.append(
        f"{met} of {len(judged)} targets met; "
        + (
            f"missions robust to {result.position_error_m:g} m of position error and 2 m "
            "corner cuts, flown in the paper's model (take-off and landing included)"
            if result.position_error_m > 0
            else "plans flown in the paper's model (no margin; take-off and landing included)"
        )
        + f"; {result.elapsed_s:.0f} s"
    )
    for c in [name for name in candidates if name != ref]:
        # As flown, not as planned: a planner that keeps the better of its plan and FTPM's
        # in its own model can still come out behind once both are turned into missions.
        worse = [
            (case.name, case.ratio(c, ref))
            for case in result.cases
            if case.ratio(c, ref) > 1.0 + _SAME
        ]
        if worse:
            listed = ", ".join(f"{name} ({ratio:.4f})" for name, ratio in worse)
            lines.append(
                f"{c} is longer than {ref} on {len(worse)} of {len(result.cases)} scenarios "
                f"as flown: {listed}"
            )
    if ref != REFERENCE:
        lines.append(
            f"note: the targets are stated against {REFERENCE}; here the reference is {ref}"
        )
    if result.failures:
        lines += ["", f"{len(result.failures)} plan(s) FAILED (their classes do not meet targets):"]
        lines += [f"  {c.name} {f.algorithm}: {f.error}" for c, f in result.failures]
    return "\n".join(lines)


def _plot(result: CompareResult) -> None:
    # The object API with an Agg canvas leaves pyplot's global backend and any display alone.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    ref = result.reference
    classes = list(dict.fromkeys((s.family, s.m) for s in result.classes))
    labels = [f"{family}\nm={m}" for family, m in classes]
    # The reach bound says little where hovers dominate (hover-heavy: 4-5 x); capping its
    # panel keeps the classes where it binds readable near 1.
    panels: list[tuple[str, str, Callable[[CaseResult, str], float], float]] = [
        ("ref", f"E_max / {ref}'s", lambda c, a: c.ratio(a, ref), math.inf),
        ("reach", "E_max / reach bound (capped)", lambda c, a: c.over_reach(a), 1.5),
        ("lb", "E_max / provable LB", lambda c, a: c.over_lb(a), math.inf),
    ]
    figure = Figure(figsize=(max(8.0, 0.8 * len(classes) + 2.0), 10.0), dpi=80)
    FigureCanvasAgg(figure)
    axes = figure.subplots(3, 1, sharex=True)
    candidates = result.candidates
    spread = 0.6 / len(candidates)
    for ax, (metric, ylabel, value, cap) in zip(axes, panels, strict=True):
        for k, name in enumerate(candidates):
            offset = (k - (len(candidates) - 1) / 2) * spread
            for x, (family, m) in enumerate(classes):
                group = [c for c in result.cases if (c.family, c.m) == (family, m)]
                ys = [value(c, name) for c in group]
                ys = [y for y in ys if math.isfinite(y)]
                # A deterministic spread keeps the points of one class apart without jitter.
                dx = np.linspace(-0.3, 0.3, len(ys)) * spread if len(ys) > 1 else np.zeros(len(ys))
                shown = np.minimum(ys, cap)
                label = name if x == 0 else None
                ax.plot(x + offset + dx, shown, "o", color=f"C{k}", alpha=0.6, ms=4, label=label)
                if ys:
                    half = spread / 2
                    y = statistics.median(ys)
                    ax.plot([x + offset - half, x + offset + half], [min(y, cap)] * 2, "k-", lw=2)
                    if y > cap:
                        ax.annotate(
                            f"median {y:.2f}",
                            (x + offset, cap),
                            xytext=(0, -4),
                            textcoords="offset points",
                            fontsize=7,
                            ha="center",
                            va="top",
                        )
                failed = len(group) - len(ys)
                if failed:
                    ax.annotate(f"{failed} failed", (x + offset, 1.0), color="red", fontsize=7)
        for x, (family, m) in enumerate(classes):
            target = target_for(family, m)
            if target is not None and target.metric == metric:
                ax.plot([x - 0.4, x + 0.4], [target.limit] * 2, "r--", lw=1.5)
        ax.axhline(1.0, color="grey", lw=0.8)
        ax.set_ylabel(ylabel)
        ax.grid(True, axis="y", alpha=0.3)
    axes[0].legend(fontsize=8, title="points: instances; black: median; red: target")
    axes[-1].set_xticks(range(len(classes)), labels, fontsize=8)
    margin = (
        f"missions robust to {result.position_error_m:g} m"
        if result.position_error_m > 0
        else "the paper's model"
    )
    figure.suptitle(
        f"ftpgcs bench compare: {', '.join(candidates)} against {ref} on {len(result.cases)} "
        f"scenarios ({margin})",
        fontsize=10,
    )
    figure.tight_layout()
    figure.savefig(result.png_path, dpi=80)
