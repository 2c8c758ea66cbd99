"""The paper's Section VI experiments (Figs. 7-10): seeded random fields, FTPM, a CSV and a plot."""

from __future__ import annotations

import csv
import math
import statistics
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

import numpy as np

from ftpgcs.errors import InputError, PlanningError
from ftpgcs.planning.problem import Fleet, Problem, Radio, Sensor
from ftpgcs.planning.solve import plan_ftpm_fleets

Base = Literal["corner", "centre"]
"""Where the base station sits: a corner of the field (the paper's first quadrant) or its centre."""

SeriesValue = float | tuple[float, float]
"""A figure's series parameter: m, R_m or h_m as a number, or V_range as (low, high)."""

Progress = Callable[[int, int], None]
"""Called as progress(done, total) after every planned instance (fig 7: instance of all m)."""

PAPER_FIELD_M = 2000.0
PAPER_REF_SNR_DB = 80.0
PAPER_PATH_LOSS_EXPONENT = 3.0

# Candidates drawn per sensor before random_instance gives up: random sequential placement
# of the paper's densest fields (about a third of the area under disks) needs a few per sensor.
_TRIES_PER_SENSOR = 1000
_BATCH = 256


def random_instance(
    rng: np.random.Generator,
    n: int,
    radio: Radio,
    fleet: Fleet,
    data_range: tuple[float, float],
    field_m: float = PAPER_FIELD_M,
    *,
    base: Base = "corner",
) -> Problem:
    """n sensors uniform in a field_m square, disks disjoint, data uniform in data_range.

    Placement is random sequential: uniform candidates, each kept when its centre is at least
    2r from every sensor kept so far (a grid of 2r cells makes the check O(1)). Conditioning
    the whole field on disjointness would reject almost every field at the paper's densities.
    The base is the origin; with ``base="centre"`` the field is shifted to be centred on it.

    >>> from ftpgcs.planning.problem import Fleet, Radio
    >>> radio, fleet = Radio(100.0, 2.0, 80.0, 3.0), Fleet(1, 60.0, 10.0, 10.0, 2.0)
    >>> random_instance(np.random.default_rng(1), 30, radio, fleet, (1.0, 3.0)).n
    30
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"n must be a whole number >= 1, got {n!r}")
    low, high = data_range
    if not 0.0 < low <= high:
        raise ValueError(f"data_range must satisfy 0 < low <= high, got {data_range!r}")
    if not field_m > 0.0:
        raise ValueError(f"field_m must be > 0, got {field_m!r}")
    if base not in ("corner", "centre"):
        raise ValueError(f"base must be 'corner' or 'centre', got {base!r}")
    if fleet.cruise_alt_m >= radio.range_m:
        raise ValueError(
            f"cruise altitude {fleet.cruise_alt_m} m must be below the range {radio.range_m} m"
        )
    spacing = 2.0 * math.sqrt(radio.range_m**2 - fleet.cruise_alt_m**2)
    cells: dict[tuple[int, int], list[int]] = {}
    kept: list[tuple[float, float]] = []
    tries, max_tries = 0, _TRIES_PER_SENSOR * n
    while len(kept) < n and tries < max_tries:
        batch = rng.uniform(0.0, field_m, size=(min(_BATCH, max_tries - tries), 2))
        for x, y in batch.tolist():
            tries += 1
            # Cells are 2r wide, so any sensor closer than 2r lies in the 3 x 3 block around.
            ci, cj = int(x // spacing), int(y // spacing)
            clear = all(
                math.hypot(x - kept[k][0], y - kept[k][1]) >= spacing
                for di in (-1, 0, 1)
                for dj in (-1, 0, 1)
                for k in cells.get((ci + di, cj + dj), ())
            )
            if clear:
                cells.setdefault((ci, cj), []).append(len(kept))
                kept.append((x, y))
                if len(kept) == n:
                    break
    if len(kept) < n:
        raise ValueError(
            f"could not place n = {n} sensors with disjoint disks (r = {spacing / 2:.1f} m) in a "
            f"{field_m:g} m field after {tries} tries; only {len(kept)} fit"
        )
    data = rng.uniform(low, high, size=n)
    shift = field_m / 2.0 if base == "centre" else 0.0
    sensors = tuple(
        Sensor(f"s{i + 1}", x - shift, y - shift, float(v))
        for i, ((x, y), v) in enumerate(zip(kept, data.tolist(), strict=True))
    )
    return Problem(radio, fleet, sensors)


@dataclass(frozen=True)
class PointSetting:
    """Every parameter of one point of a figure; FTPM is planned for each fleet size given."""

    sensors: int
    range_m: float
    cruise_alt_m: float
    min_alt_m: float
    bandwidth: float
    horizontal_speed_m_s: float
    vertical_speed_m_s: float
    data_range: tuple[float, float]
    vehicles: tuple[int, ...]
    field_m: float = PAPER_FIELD_M

    def __post_init__(self) -> None:
        if self.sensors < 1:
            raise InputError(f"sensors must be >= 1, got {self.sensors}")
        if not self.vehicles or min(self.vehicles) < 1:
            raise InputError(f"vehicles must be fleet sizes >= 1, got {self.vehicles}")
        low, high = self.data_range
        if not 0.0 < low <= high:
            raise InputError(f"data_range must satisfy 0 < low <= high, got {self.data_range}")
        # Building them validates every remaining field with the planner's own messages.
        self.radio()
        self.fleet()

    def radio(self) -> Radio:
        return Radio(self.range_m, self.bandwidth, PAPER_REF_SNR_DB, PAPER_PATH_LOSS_EXPONENT)

    def fleet(self) -> Fleet:
        return Fleet(
            self.vehicles[0],
            self.cruise_alt_m,
            self.min_alt_m,
            self.horizontal_speed_m_s,
            self.vertical_speed_m_s,
        )


def _with(setting: PointSetting, name: str, value: SeriesValue) -> PointSetting:
    """The setting with the figure parameter ``name`` (a CSV series or x name) set."""
    if name == "V_range":
        if not isinstance(value, tuple):
            raise InputError(f"V_range values are (low, high) pairs, got {value!r}")
        return replace(setting, data_range=(float(value[0]), float(value[1])))
    if isinstance(value, tuple):
        raise InputError(f"{name} values are numbers, got {value!r}")
    v = float(value)
    if name == "m":
        return replace(setting, vehicles=(int(v),))
    if name == "n":
        return replace(setting, sensors=int(v))
    if name == "R_m":
        return replace(setting, range_m=v)
    if name == "h_m":
        return replace(setting, cruise_alt_m=v)
    if name == "v_h_m_s":
        return replace(setting, vertical_speed_m_s=v)
    if name == "v_f_m_s":
        return replace(setting, horizontal_speed_m_s=v)
    if name == "W":
        return replace(setting, bandwidth=v)
    raise InputError(f"unknown figure parameter {name!r}")


@dataclass(frozen=True)
class FigureSetting:
    """One of the paper's figures: fixed parameters, a series parameter and an x parameter."""

    fig: int
    title: str
    fixed: PointSetting
    """The parameters the figure holds fixed; the series and x parameters override it."""
    series_name: str
    series: tuple[SeriesValue, ...]
    x_name: str
    xs: tuple[float, ...]
    note: str = ""
    """What we had to choose because the paper does not say."""

    @property
    def shares_instances(self) -> bool:
        """Series over m: every fleet size flies the same fields, planned in one call."""
        return self.series_name == "m"

    def point(self, series: SeriesValue, x: float) -> PointSetting:
        return _with(_with(self.fixed, self.x_name, x), self.series_name, series)


_COMMON = PointSetting(
    sensors=60,
    range_m=100.0,
    cruise_alt_m=60.0,
    min_alt_m=10.0,
    bandwidth=2.0,
    horizontal_speed_m_s=10.0,
    vertical_speed_m_s=2.0,
    data_range=(1.0, 3.0),
    vehicles=(1,),
)

FIG7 = FigureSetting(
    7,
    "Fig. 7: varying the number of sensors n under different m",
    replace(_COMMON, sensors=20),
    "m",
    (1, 3, 5, 7, 9),
    "n",
    tuple(float(n) for n in range(20, 81, 5)),
)
FIG8 = FigureSetting(
    8,
    "Fig. 8: varying v_h under different data sizes V",
    replace(_COMMON, horizontal_speed_m_s=15.0, vehicles=(5,), data_range=(1.0, 2.0)),
    "V_range",
    ((1.0, 2.0), (2.0, 3.0), (3.0, 4.0), (4.0, 5.0), (5.0, 6.0)),
    "v_h_m_s",
    tuple(float(v) for v in range(1, 8)),
    note="the paper does not state W for Fig. 8; we use W = 2 as in Figs. 7 and 9",
)
FIG9 = FigureSetting(
    9,
    "Fig. 9: varying v_f under different ranges R",
    replace(_COMMON, sensors=30, cruise_alt_m=50.0, vehicles=(3,)),
    "R_m",
    (60.0, 80.0, 100.0, 120.0, 140.0),
    "v_f_m_s",
    tuple(float(v) for v in range(8, 21, 2)),
    note="the paper does not state v_h or h0 for Fig. 9; we use v_h = 2 m/s and h0 = 10 m",
)
FIG10 = FigureSetting(
    10,
    "Fig. 10: varying the bandwidth W under different altitudes h",
    replace(_COMMON, vertical_speed_m_s=3.0, vehicles=(3,), data_range=(5.0, 6.0)),
    "h_m",
    (50.0, 60.0, 70.0, 80.0, 90.0),
    "W",
    tuple(float(w) for w in range(1, 8)),
    note="the paper gives V in Mb and W in Mb/s here (MB elsewhere); only V/W matters",
)

FIGURES: dict[int, FigureSetting] = {s.fig: s for s in (FIG7, FIG8, FIG9, FIG10)}


@dataclass(frozen=True)
class InstanceResult:
    """One planned field at one fleet size, in the paper's model (no take-off, no landing)."""

    vehicles: int
    e_max_s: float
    e_min_s: float
    """The shortest mission among copters that fly (FTPM may leave a copter on the ground)."""
    paper_lb_s: float
    our_lb_s: float
    plan_s: float
    """Wall time of plan_ftpm_fleets; with shared instances (fig 7), of the call for all m."""
    idle_vehicles: int

    @property
    def e_max_over_paper_lb(self) -> float:
        return self.e_max_s / self.paper_lb_s

    @property
    def e_max_over_our_lb(self) -> float:
        return self.e_max_s / self.our_lb_s

    @property
    def e_min_over_paper_lb(self) -> float:
        return self.e_min_s / self.paper_lb_s

    @property
    def e_min_over_our_lb(self) -> float:
        return self.e_min_s / self.our_lb_s

    @property
    def e_max_over_e_min(self) -> float:
        return self.e_max_s / self.e_min_s


METRICS = (
    "e_max_s",
    "e_min_s",
    "paper_lb_s",
    "our_lb_s",
    "e_max_over_paper_lb",
    "e_max_over_our_lb",
    "e_min_over_paper_lb",
    "e_min_over_our_lb",
    "e_max_over_e_min",
    "idle_vehicles",
    "plan_s",
)
"""Every per-instance quantity; the CSV has mean_<metric> and median_<metric> for each."""


@dataclass(frozen=True)
class _Task:
    point: PointSetting
    entropy: tuple[int, ...]
    base: Base
    where: str


def _solve(task: _Task) -> tuple[InstanceResult, ...]:
    """Generate one field and plan it for every fleet size of the point (runs in a worker)."""
    p = task.point
    rng = np.random.default_rng(np.random.SeedSequence(list(task.entropy)))
    problem = random_instance(
        rng, p.sensors, p.radio(), p.fleet(), p.data_range, p.field_m, base=task.base
    )
    start = time.perf_counter()
    try:
        plans = plan_ftpm_fleets(problem, p.vehicles)
    except PlanningError as error:
        raise PlanningError(f"{task.where}: {error}") from error
    plan_s = time.perf_counter() - start
    # The paper's copters start and end at cruise altitude over the base: our take-off climb
    # and landing are exactly h/v_h each, for every copter that flies.
    vertical_s = 2.0 * p.cruise_alt_m / p.vertical_speed_m_s
    out = []
    for m in p.vehicles:
        plan = plans[m]
        flying = [v.predicted_time_s - vertical_s for v in plan.vehicles if v.legs]
        out.append(
            InstanceResult(
                m,
                max(flying),
                min(flying),
                plan.paper_lower_bound_s,
                plan.lower_bound_s - vertical_s,
                plan_s,
                m - len(flying),
            )
        )
    return tuple(out)


def _fleet_sizes(values: Sequence[SeriesValue]) -> tuple[int, ...]:
    sizes = []
    for value in values:
        if isinstance(value, tuple) or value != int(value):
            raise InputError(f"m values are whole numbers, got {value!r}")
        sizes.append(int(value))
    return tuple(sizes)


def _x_key(x: float) -> int:
    # SeedSequence takes non-negative integers; millis keep x = 2.5 and x = 2 apart.
    return round(x * 1000)


@dataclass(frozen=True)
class PointResult:
    """All instances of one (series, x) point of a figure."""

    series: SeriesValue
    x: float
    results: tuple[InstanceResult, ...]

    def values(self, metric: str) -> list[float]:
        return [float(getattr(r, metric)) for r in self.results]

    def mean(self, metric: str) -> float:
        return statistics.fmean(self.values(metric))

    def median(self, metric: str) -> float:
        return statistics.median(self.values(metric))


def _series_text(name: str, value: SeriesValue) -> str:
    """The series value as the CSV writes it: 5, 60, or 1-2 for a V range."""
    if isinstance(value, tuple):
        return f"{value[0]:g}-{value[1]:g}"
    return f"{value:g}"


def _series_label(name: str, text: str) -> str:
    if name == "V_range":
        low, high = text.split("-")
        return f"V in [{low}, {high}] MB"
    unit = " m" if name.endswith("_m") else ""
    return f"{name.removesuffix('_m')} = {text}{unit}"


_X_LABELS = {
    "n": "number of sensors n",
    "v_h_m_s": "vertical speed v_h (m/s)",
    "v_f_m_s": "horizontal speed v_f (m/s)",
    "W": "bandwidth W (MB/s)",
}


def run(
    fig: int,
    instances: int,
    seed: int,
    jobs: int,
    out_dir: Path,
    progress: Progress | None = None,
    *,
    xs: Sequence[float] | None = None,
    series: Sequence[SeriesValue] | None = None,
    base: Base = "centre",
) -> Path:
    """Plan ``instances`` seeded fields for every point of Fig. ``fig``; write CSVs and a PNG.

    Instance j of the point at x is generated from SeedSequence((seed, fig, x, j)), so results
    do not depend on ``jobs`` and every series of a figure sees the same random draws (fig 7:
    the same fields for every m). Writes, in ``out_dir`` (created if missing):

    - ``fig{N}.csv``: one row per (series, x) point, mean_ and median_ of every METRICS entry;
    - ``fig{N}_instances.csv``: one row per instance and fleet size;
    - ``fig{N}.png``: the paper's panels, ratios against both lower bounds.

    Returns the first. ``xs`` and ``series`` replace the figure's values (quick runs, tests);
    ``progress(done, total)`` is called after each planned field.
    """
    if fig not in FIGURES:
        raise InputError(f"fig must be one of {sorted(FIGURES)}, got {fig!r}")
    if instances < 1:
        raise InputError(f"instances must be >= 1, got {instances}")
    if jobs < 1:
        raise InputError(f"jobs must be >= 1, got {jobs}")
    if seed < 0:
        raise InputError(f"seed must be >= 0, got {seed}")
    if base not in ("corner", "centre"):
        raise InputError(f"base must be 'corner' or 'centre', got {base!r}")
    setting = FIGURES[fig]
    if xs is not None:
        setting = replace(setting, xs=tuple(float(x) for x in xs))
    if series is not None:
        setting = replace(setting, series=tuple(series))
    if not setting.xs or not setting.series:
        raise InputError("xs and series must not be empty")
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"{out_dir}: exists and is not a directory")
    out_dir.mkdir(parents=True, exist_ok=True)

    # Each task is one field; with shared instances it carries every m of the figure.
    groups: list[tuple[tuple[SeriesValue, ...], float]] = []
    if setting.shares_instances:
        groups = [(setting.series, x) for x in setting.xs]
    else:
        groups = [((s,), x) for s in setting.series for x in setting.xs]
    tasks: list[_Task] = []
    for group, x in groups:
        point = setting.point(group[0], x)
        if setting.shares_instances:
            point = replace(point, vehicles=_fleet_sizes(group))
        values = ",".join(_series_text(setting.series_name, s) for s in group)
        for j in range(instances):
            where = (
                f"fig {fig} {setting.series_name}={values} {setting.x_name}={x:g} "
                f"instance {j} (seed {seed})"
            )
            tasks.append(_Task(point, (seed, fig, _x_key(x), j), base, where))
    solved = _execute(tasks, jobs, progress)

    by_point: dict[tuple[str, float], list[InstanceResult]] = {}
    for (group, x), start in zip(groups, range(0, len(tasks), instances), strict=True):
        for results in solved[start : start + instances]:
            for s, result in zip(group, results, strict=True):
                by_point.setdefault((_series_text(setting.series_name, s), x), []).append(result)
    points = [
        PointResult(s, x, tuple(by_point[(_series_text(setting.series_name, s), x)]))
        for s in setting.series
        for x in setting.xs
    ]
    csv_path = out_dir / f"fig{fig}.csv"
    _write_points(csv_path, setting, points, instances)
    _write_instances(out_dir / f"fig{fig}_instances.csv", setting, points)
    _plot(out_dir / f"fig{fig}.png", setting, points, instances)
    return csv_path


def _execute(
    tasks: list[_Task], jobs: int, progress: Progress | None
) -> list[tuple[InstanceResult, ...]]:
    results: list[tuple[InstanceResult, ...] | None] = [None] * len(tasks)
    total = len(tasks)
    if jobs == 1:
        for i, task in enumerate(tasks):
            results[i] = _solve(task)
            if progress is not None:
                progress(i + 1, total)
    else:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            futures: dict[Future[tuple[InstanceResult, ...]], int] = {
                pool.submit(_solve, task): i for i, task in enumerate(tasks)
            }
            try:
                for done, future in enumerate(as_completed(futures), start=1):
                    results[futures[future]] = future.result()
                    if progress is not None:
                        progress(done, total)
            except BaseException:
                # One failed instance fails the run: do not plan the hundreds still queued.
                pool.shutdown(wait=True, cancel_futures=True)
                raise
    return [r for r in results if r is not None]


def _write_points(
    path: Path, setting: FigureSetting, points: list[PointResult], instances: int
) -> None:
    header = ["fig", "series_name", "series_value", "x_name", "x_value", "instances"]
    for metric in METRICS:
        header += [f"mean_{metric}", f"median_{metric}"]
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(header)
        for p in points:
            row: list[str] = [
                str(setting.fig),
                setting.series_name,
                _series_text(setting.series_name, p.series),
                setting.x_name,
                f"{p.x:g}",
                str(instances),
            ]
            for metric in METRICS:
                row += [repr(p.mean(metric)), repr(p.median(metric))]
            writer.writerow(row)


def _write_instances(path: Path, setting: FigureSetting, points: list[PointResult]) -> None:
    fields = ["vehicles", "e_max_s", "e_min_s", "paper_lb_s", "our_lb_s", "plan_s"]
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(
            [
                "fig",
                "series_name",
                "series_value",
                "x_name",
                "x_value",
                "instance",
                *fields,
                "idle_vehicles",
            ]
        )
        for p in points:
            for j, r in enumerate(p.results):
                writer.writerow(
                    [
                        setting.fig,
                        setting.series_name,
                        _series_text(setting.series_name, p.series),
                        setting.x_name,
                        f"{p.x:g}",
                        j,
                        *(repr(getattr(r, name)) for name in fields),
                        r.idle_vehicles,
                    ]
                )


def _plot(path: Path, setting: FigureSetting, points: list[PointResult], instances: int) -> None:
    # The object API with an Agg canvas never touches pyplot's global backend, so the caller's
    # matplotlib state (and a display, if any) is left alone.
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    name = setting.series_name
    xs = list(setting.xs)
    xlabel = _X_LABELS[setting.x_name]

    def curve(s: SeriesValue, metric: str) -> list[float]:
        by_x = {p.x: p.mean(metric) for p in points if p.series == s}
        return [by_x[x] for x in xs]

    styles = [
        Line2D([], [], color="black", linestyle="-", label="vs paper's LB (Sec. VI)"),
        Line2D([], [], color="black", linestyle="--", label="vs our provable LB"),
    ]
    panels = 4 if setting.shares_instances else 2
    figure = Figure(figsize=(10.0, 8.0 if panels == 4 else 4.5), dpi=80)
    FigureCanvasAgg(figure)
    axes = figure.subplots(2, 2) if panels == 4 else figure.subplots(1, 2)
    ax_list = list(np.ravel(axes))

    ax = ax_list[0]
    for i, s in enumerate(setting.series):
        label = _series_label(name, _series_text(name, s))
        ax.plot(xs, curve(s, "e_max_over_paper_lb"), f"C{i}-", marker=".", label=label)
        ax.plot(xs, curve(s, "e_max_over_our_lb"), f"C{i}--", marker=".")
    ax.set(xlabel=xlabel, ylabel="E_max / lower bound", title="(a) mean E_max / lower bound")
    handles, _ = ax.get_legend_handles_labels()
    ax.legend(handles=[*handles, *styles], fontsize=7)

    ax = ax_list[1]
    for i, s in enumerate(setting.series):
        label = _series_label(name, _series_text(name, s))
        ax.plot(xs, curve(s, "e_max_s"), f"C{i}-", marker=".", label=label)
    ax.set(xlabel=xlabel, ylabel="E_max (s)", title="(b) mean longest mission E_max")
    ax.legend(fontsize=7)

    if panels == 4:
        # The paper's panels (c) and (d) show m = 5; with other series take the middle one.
        pick = 5 if 5 in setting.series else setting.series[len(setting.series) // 2]
        m_text = _series_label(name, _series_text(name, pick))
        ax = ax_list[2]
        ax.plot(xs, curve(pick, "e_max_s"), "C0-", marker=".", label="E_max")
        ax.plot(xs, curve(pick, "e_min_s"), "C1-", marker=".", label="E_min")
        ax.plot(xs, curve(pick, "paper_lb_s"), "C2-", marker=".", label="paper's LB")
        ax.plot(xs, curve(pick, "our_lb_s"), "C2--", marker=".", label="our provable LB")
        ax.set(xlabel=xlabel, ylabel="time (s)", title=f"(c) E_max, E_min and LB, {m_text}")
        ax.legend(fontsize=7)
        ax = ax_list[3]
        ax.plot(xs, curve(pick, "e_max_over_paper_lb"), "C0-", marker=".", label="E_max / LB")
        ax.plot(xs, curve(pick, "e_max_over_our_lb"), "C0--", marker=".")
        ax.plot(xs, curve(pick, "e_min_over_paper_lb"), "C1-", marker=".", label="E_min / LB")
        ax.plot(xs, curve(pick, "e_min_over_our_lb"), "C1--", marker=".")
        ax.plot(xs, curve(pick, "e_max_over_e_min"), "C3:", marker=".", label="E_max / E_min")
        ax.set(xlabel=xlabel, ylabel="ratio", title=f"(d) ratios, {m_text}")
        handles, _ = ax.get_legend_handles_labels()
        ax.legend(handles=[*handles, *styles], fontsize=7)

    for ax in ax_list:
        ax.grid(True, alpha=0.3)
    figure.suptitle(
        f"{setting.title}\nFTPM, mean of {instances} instance(s) per point, paper's time model "
        "(no take-off or landing)",
        fontsize=10,
    )
    figure.tight_layout()
    figure.savefig(path, dpi=80)


_PAPER_CLAIMS = {7: 3.0, 8: 1.5}
"""The bound Section VI reports for E_max / Lower Bound in a figure, where it gives one."""


def summary(csv_path: Path) -> str:
    """A few readable lines from a fig{N}.csv: per series, what E_max / LB ranges over.

    For every series value: the range over x of the mean E_max / paper LB, of the mean
    E_max / our provable LB, and of the mean E_max.
    """
    with Path(csv_path).open(newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        return f"{csv_path}: no rows"
    fig = int(rows[0]["fig"])
    series_name, x_name = rows[0]["series_name"], rows[0]["x_name"]
    by_series: dict[str, list[dict[str, str]]] = {}
    for row in rows:
        by_series.setdefault(row["series_value"], []).append(row)
    xs = [float(r["x_value"]) for r in rows]
    lines = [
        f"Fig. {fig}: FTPM, {rows[0]['instances']} instance(s) per point, {x_name} from "
        f"{min(xs):g} to {max(xs):g}; ranges over {x_name} of the means (paper's time model)"
    ]
    worst = 0.0
    for text, group in by_series.items():

        def span(column: str, fmt: str, group: list[dict[str, str]] = group) -> str:
            values = [float(r[column]) for r in group]
            return f"{min(values):{fmt}}-{max(values):{fmt}}"

        worst = max(worst, *(float(r["mean_e_max_over_paper_lb"]) for r in group))
        lines.append(
            f"  {_series_label(series_name, text)}: E_max / paper LB "
            f"{span('mean_e_max_over_paper_lb', '.3f')}, E_max / our LB "
            f"{span('mean_e_max_over_our_lb', '.3f')}, E_max {span('mean_e_max_s', '.0f')} s"
        )
    idle = max(float(r["mean_idle_vehicles"]) for r in rows)
    if idle > 0:
        lines.append(f"  some copters stayed on the ground (up to {idle:.2f} per instance)")
    if fig in _PAPER_CLAIMS:
        claim = _PAPER_CLAIMS[fig]
        verdict = "holds" if worst < claim else "does not hold"
        lines.append(
            f"  the paper reports E_max / LB < {claim:g}; here the largest mean is "
            f"{worst:.3f} ({verdict})"
        )
    note = FIGURES[fig].note if fig in FIGURES else ""
    if note:
        lines.append(f"  note: {note}")
    return "\n".join(lines)
