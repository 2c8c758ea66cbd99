"""`ftpgcs bench compare`: planners side by side on the paper's Fig. 7 fields.

Every planner plans the same seeded instances; the table gives medians of the longest
mission, of its ratio to the provable lower bound and to FTPM's on the same field (one run,
so the ratios are not blurred by the machine's noise), and of the planning time.

Plans are judged as flown: with a position error e > 0 (default 2.5 m) each plan is made in
disks shrunk by e and turned into ArduCopter missions that pass the robustness model (e, and
corners cut by its 2 m acceptance radius); E_max is then the missions' longest time, and the
column 'margin' says what the robustness costs against the same planner with e = 0 (the
paper's model, what `ftpgcs bench paper` reproduces).
"""

from __future__ import annotations

import csv
import statistics
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from ftpgcs.autopilots import autopilot
from ftpgcs.bench.paper import random_instance
from ftpgcs.geodesy import LocalFrame
from ftpgcs.items import Firmware
from ftpgcs.mission import build_missions
from ftpgcs.planning.problem import Fleet, Problem, Radio
from ftpgcs.planning.solve import ALGORITHMS

RADIO = Radio(range_m=100.0, bandwidth=2.0, ref_snr_db=80.0, path_loss_exponent=3.0)
FRAME = LocalFrame(-35.363262, 149.165237, 584.0)


def flown_e_max_s(problem: Problem, name: str, position_error_m: float) -> tuple[float, float]:
    """(E_max of the missions that pass the robustness model, the plan's lower bound)."""
    if position_error_m <= 0:
        plan = ALGORITHMS[name](problem)
        return plan.max_time_s, plan.lower_bound_s
    plan = ALGORITHMS[name](problem.with_position_error(position_error_m))
    params = replace(autopilot(Firmware.ARDUPILOT).defaults, position_error_m=position_error_m)
    missions = build_missions(plan, problem, FRAME, Firmware.ARDUPILOT, params)
    return missions.evaluation.max_time_s, plan.lower_bound_s


def run(
    algorithms: Sequence[str] = ("ftpm", "balanced"),
    sizes: Sequence[int] = (20, 50, 80),
    fleets: Sequence[int] = (1, 3, 5, 9),
    instances: int = 20,
    seed: int = 2024,
    out_dir: Path | None = None,
    position_error_m: float = 2.5,
) -> str:
    rows = []
    for n in sizes:
        for m in fleets:
            fleet = Fleet(m, 60.0, 10.0, 10.0, 2.0)
            results: dict[str, list[tuple[float, float, float]]] = {a: [] for a in algorithms}
            margins: dict[str, list[float]] = {a: [] for a in algorithms}
            for j in range(instances):
                rng = np.random.default_rng(np.random.SeedSequence((seed, n, m, j)))
                problem = random_instance(rng, n, RADIO, fleet, (1.0, 3.0), base="centre")
                for name in algorithms:
                    start = time.perf_counter()
                    e_max, lb = flown_e_max_s(problem, name, position_error_m)
                    took = time.perf_counter() - start
                    results[name].append((e_max, lb, took))
                    if position_error_m > 0:
                        margins[name].append(e_max / flown_e_max_s(problem, name, 0.0)[0] - 1)
            reference = results[algorithms[0]]
            for name in algorithms:
                got = results[name]
                rows.append(
                    {
                        "algorithm": name,
                        "n": n,
                        "m": m,
                        "instances": instances,
                        "median_e_max_s": statistics.median(e for e, _, _ in got),
                        "median_e_max_over_lb": statistics.median(e / lb for e, lb, _ in got),
                        f"median_e_max_over_{algorithms[0]}": statistics.median(
                            e / r[0] for (e, _, _), r in zip(got, reference, strict=True)
                        ),
                        "worst_e_max_over_ref": max(
                            e / r[0] for (e, _, _), r in zip(got, reference, strict=True)
                        ),
                        "median_plan_s": statistics.median(t for _, _, t in got),
                        "median_margin_cost": (
                            statistics.median(margins[name]) if margins[name] else 0.0
                        ),
                    }
                )
    if out_dir is not None:
        out_dir.mkdir(parents=True, exist_ok=True)
        with (out_dir / "compare.csv").open("w", newline="") as f:
            writer = csv.DictWriter(f, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
    ref = algorithms[0]
    lines = [
        f"{'algorithm':>10} {'n':>4} {'m':>3} {'E_max s':>9} {'E_max/LB':>9} "
        f"{'vs ' + ref:>9} {'worst':>7} {'plan s':>7} {'margin':>7}"
    ]
    for r in rows:
        lines.append(
            f"{r['algorithm']:>10} {r['n']:>4} {r['m']:>3} {r['median_e_max_s']:>9.1f} "
            f"{r['median_e_max_over_lb']:>9.3f} {r[f'median_e_max_over_{ref}']:>9.3f} "
            f"{r['worst_e_max_over_ref']:>7.3f} {r['median_plan_s']:>7.2f} "
            f"{r['median_margin_cost']:>7.1%}"
        )
    lines.append(
        f"medians over {instances} seeded Fig. 7 fields per row (base at the centre; take-off "
        f"and landing included); 'vs {ref}': E_max over {ref}'s on the same field; "
        + (
            f"missions robust to {position_error_m:g} m of position error and 2 m corner cuts, "
            "'margin': their cost against the paper's model"
            if position_error_m > 0
            else "the paper's model (no margin)"
        )
    )
    return "\n".join(lines)
