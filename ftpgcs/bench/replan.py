"""`ftpgcs bench replan`: how long an in-flight re-plan takes, against issue 11's target.

Each run is ``ftpgcs demo``, run as a user runs it (``python -m ftpgcs``, a process of its
own), on a seeded Fig. 7-like field (``scale.scale_problem``: the
paper's density, base at the centre) flown by our simulated copters, with one copter lost
for good part of the way round (``--lose-vehicle``). The time measured is the re-planner's
own (``ReplanEvent.seconds``, from summary.json): from the decision that the copter is out
to the last new mission verified on board, re-planning, building, checking and uploading
included. The silence before the decision (``--lost-after``) is the user's setting and not
counted. Each run must also end with every sensor collected by the copters left, or it
counts as failed.
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from ftpgcs.bench.scale import Case, scale_problem
from ftpgcs.bench.suite import SUITE_BASE
from ftpgcs.geodesy import LocalFrame
from ftpgcs.scenario import Scenario, scenario_toml

TARGET_S = 5.0
"""Issue 11: a re-plan for 10 copters and 200 sensors under 5 s, upload included."""


@dataclass(frozen=True)
class ReplanRun:
    seed: int
    exit_code: int
    seconds: float | None
    """The re-plan's time (None: none happened)."""
    taken: int
    """Sensors the others took over."""
    collected: bool


def run_once(case: Case, seed: int, lose: int, after_s: float, speedup: float) -> ReplanRun:
    """One ``ftpgcs demo`` run, as a user starts it: a process of its own."""
    problem = scale_problem(case, seed)
    frame = LocalFrame(SUITE_BASE.lat_deg, SUITE_BASE.lon_deg, SUITE_BASE.alt_amsl_m)
    scenario = Scenario(f"replan-n{case.sensors}-m{case.vehicles}", SUITE_BASE, problem, frame)
    with tempfile.TemporaryDirectory(prefix="ftpgcs-bench-replan-") as tmp:
        path = Path(tmp) / "field.toml"
        path.write_text(scenario_toml(scenario), encoding="utf-8")
        out = Path(tmp) / "demo"
        argv = [sys.executable, "-m", "ftpgcs", "demo", str(path), "--out", str(out)]
        argv += ["--speedup", f"{speedup:g}", "--lose-vehicle", str(lose)]
        argv += ["--after", f"{after_s:g}"]
        # Its stderr (a failure's one line) reaches the user; the live view does not.
        code = subprocess.run(argv, stdout=subprocess.DEVNULL, check=False).returncode
        summary = out / "flight" / "summary.json"
        if not summary.is_file():  # the demo failed before it flew (its stderr said why)
            return ReplanRun(seed, code, None, 0, False)
        doc = json.loads(summary.read_text(encoding="utf-8"))
    events = doc.get("replan_events", [])
    seconds = float(events[0]["seconds"]) if events else None
    taken = sum(len(ids) for _, ids in events[0]["moved"]) if events else 0
    return ReplanRun(seed, code, seconds, taken, not doc.get("missing"))


def format_table(case: Case, runs: Sequence[ReplanRun], speedup: float) -> str:
    lines = [
        f"re-plan in flight: {case.sensors} sensors, {case.vehicles} simulated copters at "
        f"{speedup:g}x, one lost; from the decision to the last verified upload",
        f"{'seed':>6}  {'re-plan_s':>9}  {'taken':>5}  {'all collected':>13}  exit",
    ]
    for r in runs:
        seconds = "-" if r.seconds is None else f"{r.seconds:.2f}"
        collected = "yes" if r.collected else "NO"
        lines.append(f"{r.seed:>6}  {seconds:>9}  {r.taken:>5}  {collected:>13}  {r.exit_code}")
    times = [r.seconds for r in runs if r.seconds is not None]
    if times:
        median = statistics.median(times)
        verdict = "met" if median < TARGET_S and all(r.collected for r in runs) else "NOT met"
        lines.append(
            f"median {median:.2f} s over {len(times)} runs (target under {TARGET_S:g} s, every "
            f"sensor collected): {verdict}"
        )
    else:
        lines.append("no run re-planned: NOT met")
    return "\n".join(lines)
