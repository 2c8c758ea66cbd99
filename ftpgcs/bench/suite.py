"""The fixed, seeded benchmark suite of `ftpgcs bench compare`: its classes, files and loader.

The committed files in ``missions/bench/`` are what the benchmark reads; ``make_suite``
regenerates them (``ftpgcs bench make-suite``) and a test checks that they have not drifted.
A file is named ``{family}-n{n}-m{m}-i{j}.toml``; its class is the family and the fleet size.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Literal

import numpy as np

from ftpgcs.bench.paper import FIG7, FIG8, FIG9, FIG10, PointSetting, random_instance
from ftpgcs.errors import InputError
from ftpgcs.geodesy import LocalFrame
from ftpgcs.planning.problem import Problem, Sensor
from ftpgcs.scenario import Base, Scenario, load_scenario, scenario_toml

SUITE_SEED = 2024
"""The seed of the committed suite."""

SUITE_BASE = Base(-35.363262, 149.165237, 584.0)
"""ArduPilot SITL's default home, as in missions/fig7-n30-m5.toml."""

README_NAME = "README.md"


@dataclass(frozen=True)
class SuiteFamily:
    """One setting of the suite: its parameters, the field sizes and fleet sizes it is run at."""

    name: str
    """Lower-case letters and digits: the start of every file name of the family."""
    key: int
    """Part of every field's seed, so that families draw independent fields."""
    description: str
    setting: PointSetting
    """Every parameter but n and m (taken from ``sizes`` and ``fleets``)."""
    sizes: tuple[int, ...]
    fleets: tuple[int, ...]
    instances: int
    """Fields drawn per n; every fleet size flies the same fields (as in bench paper's Fig. 7)."""

    def __post_init__(self) -> None:
        if not re.fullmatch(r"[a-z][a-z0-9]*", self.name):
            raise InputError(f"family name must be lower-case letters and digits: {self.name!r}")
        if not self.sizes or min(self.sizes) < 1:
            raise InputError(f"{self.name}: sizes must be field sizes >= 1, got {self.sizes}")
        if not self.fleets or min(self.fleets) < 1:
            raise InputError(f"{self.name}: fleets must be fleet sizes >= 1, got {self.fleets}")
        if self.instances < 1:
            raise InputError(f"{self.name}: instances must be >= 1, got {self.instances}")


HOVER_HEAVY = replace(FIG7.fixed, bandwidth=0.05, data_range=(20.0, 40.0))
"""Issue 9's hover-heavy setting: hovers, not flight, make up most of every mission."""

# Fig. 8-10 contribute one point each (the middle of the paper's series and x axes), at the
# figure's own fleet size: enough to see a planner's behaviour under their speeds, ranges and
# altitudes without multiplying the run time.
FAMILIES: tuple[SuiteFamily, ...] = (
    SuiteFamily(
        "fig7",
        7,
        "the paper's Fig. 7 setting: W = 2, V in [1, 3], R = 100 m, h = 60 m, v_f = 10 m/s, "
        "v_h = 2 m/s",
        FIG7.fixed,
        (20, 50, 80),
        (1, 3, 5, 7, 9),
        2,
    ),
    SuiteFamily(
        "fig8",
        8,
        "one point of Fig. 8: V in [3, 4], v_h = 4 m/s, v_f = 15 m/s (else as Fig. 7)",
        FIG8.point((3.0, 4.0), 4.0),
        (60,),
        (5,),
        3,
    ),
    SuiteFamily(
        "fig9",
        9,
        "one point of Fig. 9: R = 100 m, h = 50 m, v_f = 14 m/s (else as Fig. 7)",
        FIG9.point(100.0, 14.0),
        (30,),
        (3,),
        3,
    ),
    SuiteFamily(
        "fig10",
        10,
        "one point of Fig. 10: h = 70 m, W = 4, V in [5, 6], v_h = 3 m/s (else as Fig. 7)",
        FIG10.point(70.0, 4.0),
        (60,),
        (3,),
        3,
    ),
    SuiteFamily(
        "hover",
        11,
        "hover-heavy: W = 0.05, V in [20, 40], v_f = 10 m/s, v_h = 2 m/s, R = 100 m, h = 60 m",
        HOVER_HEAVY,
        (20, 50, 80),
        (1, 2, 3),
        2,
    ),
)

Metric = Literal["ref", "reach"]
"""What a target bounds: E_max over the reference planner's (FTPM) on the same field, or over
the reach bound, the farthest disk's round trip."""


@dataclass(frozen=True)
class Target:
    """Issue 9's goal for a class: the median of ``metric`` over its fields at most ``limit``."""

    family: str
    min_m: int
    max_m: int | None
    """None: every fleet size from min_m up."""
    metric: Metric
    limit: float
    text: str

    @property
    def fleets(self) -> str:
        if self.max_m is None:
            return f"m >= {self.min_m}"
        if self.max_m == self.min_m:
            return f"m = {self.min_m}"
        return f"m = {self.min_m}-{self.max_m}"

    def applies(self, family: str, m: int) -> bool:
        return family == self.family and m >= self.min_m and (self.max_m is None or m <= self.max_m)


TARGETS: tuple[Target, ...] = (
    Target("fig7", 1, 1, "ref", 0.97, "<= 0.97 x FTPM (a better tour)"),
    Target("fig7", 3, 3, "ref", 0.84, "<= 0.84 x FTPM"),
    Target("fig7", 5, None, "reach", 1.01, "<= 1.01 x the farthest disk's round trip"),
    Target("hover", 1, 1, "ref", 0.99, "<= 0.99 x FTPM"),
    Target("hover", 2, 2, "ref", 0.92, "<= 0.92 x FTPM"),
    Target("hover", 3, 3, "ref", 0.85, "<= 0.85 x FTPM"),
)


def target_for(family: str, m: int) -> Target | None:
    """The target of the class (family, m), if issue 9 sets one."""
    return next((t for t in TARGETS if t.applies(family, m)), None)


_FILE_NAME = re.compile(r"(?P<family>[a-z][a-z0-9]*)-n(?P<n>\d+)-m(?P<m>\d+)-i(?P<i>\d+)")


def file_name(family: str, n: int, m: int, instance: int) -> str:
    return f"{family}-n{n}-m{m}-i{instance}.toml"


def _field(family: SuiteFamily, n: int, instance: int, seed: int) -> Problem:
    """The seeded field of one instance, rounded as the file stores it (cm, and 3 decimals)."""
    setting = replace(family.setting, sensors=n)
    rng = np.random.default_rng(np.random.SeedSequence((seed, family.key, n, instance)))
    drawn = random_instance(
        rng, n, setting.radio(), setting.fleet(), setting.data_range, setting.field_m, base="centre"
    )
    # Short numbers keep the files readable; disks closer than 2r after rounding would be
    # refused here, by Problem, rather than by the benchmark.
    sensors = tuple(
        Sensor(s.id, round(s.east_m, 2), round(s.north_m, 2), round(s.data, 3))
        for s in drawn.sensors
    )
    return Problem(drawn.radio, drawn.fleet, sensors)


def suite_files(
    families: tuple[SuiteFamily, ...] = FAMILIES, seed: int = SUITE_SEED
) -> dict[str, str]:
    """Every file of the suite (the README included), by name: what ``make_suite`` writes."""
    frame = LocalFrame(SUITE_BASE.lat_deg, SUITE_BASE.lon_deg, SUITE_BASE.alt_amsl_m)
    files: dict[str, str] = {}
    for family in families:
        for n in family.sizes:
            for j in range(family.instances):
                field = _field(family, n, j, seed)
                for m in family.fleets:
                    name = file_name(family.name, n, m, j)
                    stem = name.removesuffix(".toml")
                    scenario = Scenario(stem, SUITE_BASE, field.with_vehicles(m), frame)
                    header = (
                        f"# ftpgcs bench suite, family {family.name}:\n# {family.description}.\n"
                        f"# Field {j} of n = {n} (seed {seed}, base at the centre of a "
                        f"{family.setting.field_m:g} m square), m = {m}.\n"
                        "# Generated by `ftpgcs bench make-suite`: regenerate, do not edit.\n"
                    )
                    files[name] = header + scenario_toml(scenario)
    files[README_NAME] = _readme(families, seed)
    return files


def _readme(families: tuple[SuiteFamily, ...], seed: int) -> str:
    lines = [
        "# The benchmark suite of `ftpgcs bench compare`",
        "",
        "Fixed, seeded fields that `ftpgcs bench compare` plans with FTPM and with the default",
        "planner (issue 9). Every file is an ordinary scenario (`ftpgcs plan FILE` works on it),",
        "named `{family}-n{n}-m{m}-i{j}.toml`: field j of n sensors flown by m copters. A class",
        "is a family and a fleet size; every fleet size of a family flies the same fields.",
        "Sensors are uniform in a 2000 m square centred on the base, disks disjoint",
        "(`ftpgcs.bench.paper.random_instance`), the radio gamma0 = 80 dB and alpha = 3.",
        "",
        "| family | what it is | n | m | fields per n |",
        "|---|---|---|---|---|",
    ]
    for f in families:
        sizes = ", ".join(str(n) for n in f.sizes)
        fleets = ", ".join(str(m) for m in f.fleets)
        lines.append(f"| {f.name} | {f.description} | {sizes} | {fleets} | {f.instances} |")
    lines += [
        "",
        "Targets of issue 9, on the class medians (`ftpgcs bench compare` marks each met or not",
        "met; the reach bound is 2h/v_h + 2 max(d - r, 0)/v_f for the farthest sensor, at",
        "distance d, with r the disk radius the plan was made in):",
        "",
    ]
    for t in TARGETS:
        lines.append(f"- {t.family}, {t.fleets}: {t.text}")
    lines += [
        "",
        f"Seed {seed}. These files are generated (`ftpgcs bench make-suite`, from",
        "`ftpgcs/bench/suite.py`) and checked against the generator by",
        "`tests/test_bench_compare.py`: change the generator, then regenerate.",
    ]
    return "\n".join(lines) + "\n"


def make_suite(
    out_dir: Path, families: tuple[SuiteFamily, ...] = FAMILIES, seed: int = SUITE_SEED
) -> list[Path]:
    """Write the suite's files into ``out_dir`` (created if missing); returns their paths.

    Scenario files of the directory that the suite no longer has are removed, so that the
    benchmark, which reads every ``*.toml`` there, does not keep running them.
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"{out_dir}: exists and is not a directory")
    files = suite_files(families, seed)
    out_dir.mkdir(parents=True, exist_ok=True)
    for stale in out_dir.glob("*.toml"):
        if stale.name not in files:
            stale.unlink()
    written = []
    for name, text in files.items():
        path = out_dir / name
        path.write_text(text, encoding="utf-8")
        written.append(path)
    return written


def default_suite_dir() -> Path:
    """missions/bench/ of the repository beside this installation."""
    return Path(__file__).resolve().parents[2] / "missions" / "bench"


@dataclass(frozen=True)
class SuiteCase:
    """One scenario of a suite and the class it counts in."""

    path: Path
    family: str
    """From the file name; a file not named as the suite names them is a family of its own."""
    scenario: Scenario

    @property
    def name(self) -> str:
        return self.path.stem

    @property
    def n(self) -> int:
        return self.scenario.problem.n

    @property
    def m(self) -> int:
        return self.scenario.problem.fleet.vehicles

    @property
    def class_name(self) -> str:
        return f"{self.family} m={self.m}"


def load_suite(suite_dir: Path) -> tuple[SuiteCase, ...]:
    """Every ``*.toml`` of ``suite_dir``, loaded and checked, class by class (``case_order``).

    A name of the suite's form must agree with the file's n and m: a file that says m = 3 in
    its name and flies 5 copters would put its result in the wrong class.
    """
    suite_dir = Path(suite_dir)
    if not suite_dir.is_dir():
        raise InputError(f"--suite {suite_dir}: no such directory")
    paths = sorted(suite_dir.glob("*.toml"))
    if not paths:
        raise InputError(f"--suite {suite_dir}: no scenario files (*.toml) in it")
    cases = []
    for path in paths:
        scenario = load_scenario(path)
        match = _FILE_NAME.fullmatch(path.stem)
        family = path.stem
        if match is not None:
            family = match["family"]
            n, m = int(match["n"]), int(match["m"])
            problem = scenario.problem
            if (n, m) != (problem.n, problem.fleet.vehicles):
                raise InputError(
                    f"{path}: named for n = {n}, m = {m} but has {problem.n} sensors and "
                    f"{problem.fleet.vehicles} vehicles"
                )
        cases.append(SuiteCase(path, family, scenario))
    return tuple(sorted(cases, key=case_order))


def case_order(case: SuiteCase) -> tuple[int, str, int, int, str]:
    """Class by class, the suite's families first in their order, then by n and file name."""
    return (*family_order(case.family), case.m, case.n, case.name)


def family_order(family: str) -> tuple[int, str]:
    names = [f.name for f in FAMILIES]
    return (names.index(family) if family in names else len(names), family)
