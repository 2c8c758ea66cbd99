"""`ftpgcs bench sorties`: campaigns of sorties on seeded fields, against bounds and the split.

Each case is a seeded field of n sensors (bench scale's radio, fleet and data; the base at the
centre) in a square of the paper's density, its side capped at FIELD_CAP_M so that the
farthest sensor's round trip fits the battery, flown by m copters as ArduCopter flies them
(its default parameters) with ``endurance_s`` batteries and ``swap_s`` swaps. For each: the
campaign planner's end (solve.plan_campaign), the obvious campaign's (today's routes split
into battery-sized sorties, each copter flying its own), the campaign's end over its lower
bounds (the total work shared by the fleet with the swaps it forces; the farthest sensor's
round trip), and the planning times (today's plan, then the campaign from it).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ftpgcs.bench.scale import Case
from ftpgcs.planning.problem import Fleet, Radio
from ftpgcs.planning.sorties import Sortie

DEFAULT_CASES = "200:3,200:10,200:100,1000:3,1000:10,1000:100"
FIELD_CAP_M = 7000.0
"""The widest field: from a base at its centre the corner is 4,950 m out, a round trip of
about 1,100 s at 10 m/s with take-off, landing and a visit, within a 20-minute battery."""


@dataclass(frozen=True)
class SortiesRow:
    """One case's measurements."""

    case: Case
    field_m: float
    endurance_s: float
    swap_s: float
    today_s: float
    """Today's longest mission as flown (one sortie per copter)."""
    end_s: float
    """The campaign's end: the last landing, swaps included."""
    split_end_s: float
    """The obvious campaign's: today's routes cut into sorties, each copter its own."""
    method: str
    sorties: int
    work_bound_s: float
    reach_bound_s: float
    fleet_bound_s: float
    """The bound on today's plan's longest mission (bounds.py): flying a copter's sorties
    back to back with no swap is one mission, so no campaign ends before it either."""
    flown_share_s: float
    """The campaign's own sorties (flight times) and the swaps they force, over the fleet:
    no schedule of these sorties ends earlier; end / this is how well they are shared."""
    plan_s: float
    """Planning time of today's plan."""
    campaign_s: float
    """Planning time of the campaign on top of it."""

    @property
    def bound_s(self) -> float:
        return max(self.work_bound_s, self.reach_bound_s, self.fleet_bound_s)

    @property
    def gain(self) -> float:
        """How much earlier the campaign ends than the split (a fraction of the split's)."""
        return 1.0 - self.end_s / self.split_end_s


def _flown_share_s(sorties: Sequence[Sortie], vehicles: int, swap_s: float) -> float:
    flown = [s.time_s for s in sorties if s.time_s > 0]
    return (sum(flown) + swap_s * max(len(flown) - vehicles, 0)) / vehicles


def field_side_m(sensors: int) -> float:
    """The paper's density, capped at FIELD_CAP_M."""
    return min(Case(sensors, 1).field_m, FIELD_CAP_M)


def run_case(case: Case, seed: int, endurance_s: float, swap_s: float) -> SortiesRow:
    """Plan one case's campaign and measure it."""
    from ftpgcs.autopilots import autopilot
    from ftpgcs.bench.paper import random_instance
    from ftpgcs.items import Firmware
    from ftpgcs.mission import flown_problem
    from ftpgcs.planning.bounds import lower_bound_s, reach_bound_s
    from ftpgcs.planning.pps import pps_lower_bound
    from ftpgcs.planning.solve import campaign_end_bound_s, plan, plan_campaign
    from ftpgcs.planning.sorties import expected_sortie_time

    pilot = autopilot(Firmware.ARDUPILOT)
    params = pilot.defaults
    fleet = Fleet(case.vehicles, 60.0, 10.0, 10.0, 2.0, swap_s)
    side = field_side_m(case.sensors)
    rng = np.random.default_rng(seed)
    field = random_instance(
        rng, case.sensors, Radio(100.0, 2.0, 80.0, 3.0), fleet, (1.0, 3.0), side, base="centre"
    )
    problem = flown_problem(field, pilot, params)
    time_s = expected_sortie_time(problem, params)
    started = time.perf_counter()
    today = plan(problem)
    planned = time.perf_counter()
    campaign = plan_campaign(problem, time_s, endurance_s, today=today)
    done = time.perf_counter()
    tried = dict(campaign.tried)
    single = problem.with_vehicles(1)
    work = lower_bound_s(single, pps_lower_bound(single))
    return SortiesRow(
        case,
        side,
        endurance_s,
        swap_s,
        max(time_s(v.legs) for v in today.vehicles),
        campaign.end_s,
        tried.get("routes split", campaign.end_s),
        campaign.method,
        len(campaign.flown),
        campaign_end_bound_s(problem, work, endurance_s),
        reach_bound_s(problem),
        today.lower_bound_s,
        _flown_share_s(campaign.sorties, case.vehicles, swap_s),
        planned - started,
        done - planned,
    )


def run(
    cases: Sequence[Case],
    seed: int,
    endurance_s: float,
    swap_s: float,
    progress: Callable[[str], None] = lambda _: None,
) -> list[SortiesRow]:
    rows = []
    for case in cases:
        row = run_case(case, seed, endurance_s, swap_s)
        progress(
            f"{case.sensors}:{case.vehicles}: ends {row.end_s:,.0f} s, split "
            f"{row.split_end_s:,.0f} s ({row.plan_s + row.campaign_s:.1f} s)"
        )
        rows.append(row)
    return rows


def format_table(rows: Sequence[SortiesRow]) -> str:
    head = (
        f"{'n':>5} {'m':>4} {'field_m':>7} {'today_s':>8} {'sorties':>7} {'end_s':>8} "
        f"{'split_s':>8} {'gain':>6} {'bound_s':>8} {'end/bnd':>7} {'share_s':>8} {'plan_s':>6} "
        f"{'camp_s':>6}  method"
    )
    lines = [head]
    for r in rows:
        lines.append(
            f"{r.case.sensors:>5} {r.case.vehicles:>4} {r.field_m:>7.0f} {r.today_s:>8.0f} "
            f"{r.sorties:>7} {r.end_s:>8.0f} {r.split_end_s:>8.0f} {100 * r.gain:>5.1f}% "
            f"{r.bound_s:>8.0f} {r.end_s / r.bound_s:>7.3f} {r.flown_share_s:>8.0f} "
            f"{r.plan_s:>6.1f} {r.campaign_s:>6.1f}  {r.method}"
        )
    if rows:
        r = rows[0]
        lines.append(
            f"batteries of {r.endurance_s:g} s as ArduCopter flies (its defaults), swaps of "
            f"{r.swap_s:g} s; bound: max(total work / m with the swaps it forces, the farthest "
            "sensor's round trip, today's plan's bound), in the paper's model; gain: earlier "
            "than today's routes split into sorties; share: the sorties' flight and swaps over m"
        )
    return "\n".join(lines)
