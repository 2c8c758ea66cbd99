"""`ftpgcs bench wind`: on seeded fields in a wind, the wind-aware plan against the still-air one.

Each field (bench scale's seeded generator, ``scale.scale_problem``: the paper's Fig. 7
density, base in the middle) is planned once in still air and once per wind direction with
the wind; both plans' missions are built as `ftpgcs plan` builds them and their longest
mission timed as the firmware flies it in that wind (``FleetMissions.expected_time_s``,
planning/flight_time.py). The target (issue 20): the median of wind-aware / still-air at
most 1 - TARGET_SHORTER. And how many still-air plans break an endurance the wind-aware plan
keeps.

What it flies: ArduCopter with its defaults (the airspeed cap of 10.3 m/s measured on SITL,
sideslip exponent 0.17), the wind taken at the mission's height (the model's assumption). A
10 m/s wind then leaves it 0.3 m/s against it: upwind legs crawl, which is what a copter
with ANGLE_MAX 30 degrees does in such a wind (SITL flew it so). ``max_airspeed_m_s`` flies
a stiffer airframe instead (an [autopilot] override, as a real one would set).
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

from ftpgcs.autopilots import autopilot
from ftpgcs.bench.scale import Case, scale_problem
from ftpgcs.bench.suite import SUITE_BASE
from ftpgcs.errors import InputError
from ftpgcs.formats.atomic import write_text
from ftpgcs.formats.json_text import dumps_indented
from ftpgcs.geodesy import LocalFrame
from ftpgcs.mission import Firmware, build_missions, flown_problem
from ftpgcs.planning.flight_time import AutopilotParams
from ftpgcs.planning.plan import FlightPlan
from ftpgcs.planning.problem import Problem
from ftpgcs.planning.solve import DEFAULT_ALGORITHM, plan
from ftpgcs.planning.wind import Wind

WIND_M_S = 10.0
DIRECTIONS_DEG = (0.0, 90.0, 180.0, 270.0)
ENDURANCE_S = 25 * 60.0
TARGET_SHORTER = 0.10
"""The wind-aware plan's longest mission, on the median (field, direction), at least this
much shorter than the still-air plan's flown in the same wind."""
DEFAULT_CASE = Case(40, 3)
DEFAULT_FIELDS = 6

_FRAME = LocalFrame(SUITE_BASE.lat_deg, SUITE_BASE.lon_deg, SUITE_BASE.alt_amsl_m)


@dataclass(frozen=True)
class WindRow:
    """One field in one wind direction."""

    seed: int
    from_deg: float
    calm_s: float
    """The still-air plan's longest expected mission in still air."""
    still_plan_s: float
    """The still-air plan's longest expected mission flown in the wind."""
    wind_plan_s: float
    """The wind-aware plan's longest expected mission in the wind."""
    plan_still_s: float
    """Seconds to plan the field in still air, and in the wind (wall clock)."""
    plan_wind_s: float

    @property
    def ratio(self) -> float:
        return self.wind_plan_s / self.still_plan_s


@dataclass(frozen=True)
class WindBench:
    case: Case
    wind_m_s: float
    firmware: str
    max_airspeed_m_s: float | None
    endurance_s: float
    rows: tuple[WindRow, ...]

    @property
    def median_ratio(self) -> float:
        return statistics.median(r.ratio for r in self.rows)

    @property
    def met(self) -> bool:
        return self.median_ratio <= 1.0 - TARGET_SHORTER

    @property
    def saved(self) -> int:
        """Rows whose still-air plan breaks the endurance and whose wind-aware plan keeps it."""
        e = self.endurance_s
        return sum(1 for r in self.rows if r.still_plan_s > e >= r.wind_plan_s)

    @property
    def both_break(self) -> int:
        return sum(1 for r in self.rows if min(r.still_plan_s, r.wind_plan_s) > self.endurance_s)

    @property
    def worse(self) -> int:
        """Rows where the wind-aware plan is the longer of the two (it should be none)."""
        return sum(1 for r in self.rows if r.wind_plan_s > r.still_plan_s * (1 + 1e-9))


def _longest_s(flight_plan: FlightPlan, problem: Problem, params: AutopilotParams) -> float:
    built = build_missions(flight_plan, problem, _FRAME, Firmware.ARDUPILOT, params)
    return max(built.expected_time_s)


def run(
    case: Case = DEFAULT_CASE,
    fields: int = DEFAULT_FIELDS,
    seed: int = 2024,
    directions_deg: Sequence[float] = DIRECTIONS_DEG,
    wind_m_s: float = WIND_M_S,
    max_airspeed_m_s: float | None = None,
    endurance_s: float = ENDURANCE_S,
    progress: Callable[[str], None] | None = None,
) -> WindBench:
    """Plan ``fields`` seeded fields (seeds seed, seed + 1, ...) in still air and in a wind of
    ``wind_m_s`` from each direction, flown by ArduCopter (``max_airspeed_m_s``: its cap
    overridden)."""
    if fields < 1:
        raise InputError(f"--fields {fields}: must be >= 1")
    if not directions_deg:
        raise InputError("--directions: give at least one")
    pilot = autopilot(Firmware.ARDUPILOT)
    overrides = {} if max_airspeed_m_s is None else {"max_airspeed_m_s": max_airspeed_m_s}
    params = pilot.params(overrides)
    rows = []
    for k in range(fields):
        field = scale_problem(case, seed + k)
        start = time.perf_counter()
        still = plan(flown_problem(field, pilot, params), DEFAULT_ALGORITHM)
        plan_still_s = time.perf_counter() - start
        calm_s = _longest_s(still, field, params)
        for from_deg in directions_deg:
            windy = field.with_wind(Wind(wind_m_s, from_deg))  # checks the wind's values
            start = time.perf_counter()
            aware = plan(flown_problem(windy, pilot, params), DEFAULT_ALGORITHM)
            plan_wind_s = time.perf_counter() - start
            row = WindRow(
                seed + k,
                from_deg,
                calm_s,
                _longest_s(still, windy, params),
                _longest_s(aware, windy, params),
                plan_still_s,
                plan_wind_s,
            )
            rows.append(row)
            if progress is not None:
                progress(
                    f"field {k + 1}/{fields} (seed {row.seed}), wind from {from_deg:g} deg: "
                    f"{row.still_plan_s:,.0f} s -> {row.wind_plan_s:,.0f} s"
                )
    return WindBench(case, wind_m_s, "ardupilot", params.max_airspeed_m_s, endurance_s, tuple(rows))


def format_table(bench: WindBench) -> str:
    """The rows, then the verdict on the target and the endurance."""
    e = bench.endurance_s
    lines = [
        f"bench wind: n = {bench.case.sensors}, m = {bench.case.vehicles}, "
        f"{bench.wind_m_s:g} m/s wind, {bench.firmware} (max airspeed "
        f"{bench.max_airspeed_m_s:g} m/s), endurance {e:,.0f} s; longest expected mission, s",
        f"{'seed':>5} {'from':>5} {'calm':>8} {'still-air plan':>15} {'wind plan':>10} "
        f"{'ratio':>6} {'plan s (still/wind)':>20}",
    ]
    for r in bench.rows:
        mark = " *" if r.still_plan_s > e >= r.wind_plan_s else ""
        lines.append(
            f"{r.seed:>5} {r.from_deg:>5g} {r.calm_s:>8.1f} {r.still_plan_s:>15.1f} "
            f"{r.wind_plan_s:>10.1f} {r.ratio:>6.3f} {r.plan_still_s:>9.2f}/{r.plan_wind_s:<9.2f}"
            f"{mark}"
        )
    median = bench.median_ratio
    verdict = "met" if bench.met else f"NOT met by {median - (1 - TARGET_SHORTER):.3f}"
    lines += [
        f"median wind plan / still-air plan: {median:.3f} (target <= {1 - TARGET_SHORTER:.2f}: "
        f"{verdict}); the wind plan longer on {bench.worse} of {len(bench.rows)}",
        f"endurance {e:,.0f} s: the still-air plan breaks it and the wind plan keeps it on "
        f"{bench.saved} of {len(bench.rows)} (marked *); both break it on {bench.both_break}",
    ]
    return "\n".join(lines)


def _doc(bench: WindBench) -> dict[str, object]:
    return {
        "case": {"sensors": bench.case.sensors, "vehicles": bench.case.vehicles},
        "wind_m_s": bench.wind_m_s,
        "firmware": bench.firmware,
        "max_airspeed_m_s": bench.max_airspeed_m_s,
        "endurance_s": bench.endurance_s,
        "rows": [{**asdict(r), "ratio": r.ratio} for r in bench.rows],
        "summary": {
            "median_ratio": bench.median_ratio,
            "target_ratio": 1.0 - TARGET_SHORTER,
            "met": bench.met,
            "wind_plan_longer": bench.worse,
            "saved_endurance": bench.saved,
            "both_break_endurance": bench.both_break,
        },
    }


def write_json(benches: Sequence[WindBench], path: Path) -> Path:
    """The benches (one per case) as JSON: each one's settings, every row (with its ratio)
    and its summary."""
    doc = {"benches": [_doc(bench) for bench in benches]}
    path.parent.mkdir(parents=True, exist_ok=True)
    write_text(path, dumps_indented(doc, 1) + "\n")
    return path
