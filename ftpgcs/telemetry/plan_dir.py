"""The plan directory ``ftpgcs plan --out DIR`` writes, read back for the watcher."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from ftpgcs.errors import InputError
from ftpgcs.formats.plan_json import read_plan
from ftpgcs.formats.waypoints import read_waypoints
from ftpgcs.mission import Firmware
from ftpgcs.scenario import load_scenario
from ftpgcs.telemetry.planned import PlannedFleet, PlannedVehicle

TIMEOUT_MARGIN_S = 300.0
"""The default timeout: twice the longest planned mission, plus this for starting up."""

PLAN_FILES = ("plan.json", "scenario.toml")


def load_plan(plan_dir: Path) -> PlannedFleet:
    """Read what ``ftpgcs plan --out DIR`` wrote (or a log directory's copies of it)."""
    if not plan_dir.is_dir():
        raise InputError(f"{plan_dir}: not a directory (expected a plan written by ftpgcs plan)")
    for name in PLAN_FILES:
        if not (plan_dir / name).is_file():
            raise InputError(f"{plan_dir}: no {name}; is this a directory written by ftpgcs plan?")
    scenario = load_scenario(plan_dir / "scenario.toml")
    plan_path = plan_dir / "plan.json"
    plan = read_plan(plan_path, scenario.problem)
    # read_plan gives the plan itself; the missions' times as written and the firmware are
    # beside it in the same document.
    doc = json.loads(plan_path.read_text(encoding="utf-8"))
    try:
        firmware = Firmware(doc.get("firmware") or Firmware.ARDUPILOT)
    except ValueError:
        raise InputError(f"{plan_path}: unknown firmware {doc.get('firmware')!r}") from None
    vehicles = []
    for k, (entry, planned) in enumerate(zip(doc["vehicles"], plan.vehicles, strict=True), 1):
        path = plan_dir / f"vehicle-{k}.waypoints"
        if not path.is_file():
            raise InputError(f"{plan_dir}: no {path.name} for vehicle {k} of {len(plan.vehicles)}")
        mission = read_waypoints(path, firmware, k)
        # The paper model's time, and the expected one as the firmware flies it (braking,
        # take-off, landing), which flown time is compared with; an older plan lacks it.
        paper_s = _seconds(entry, "mission_time_s", plan_path, k)
        planned_s = planned.predicted_time_s if paper_s is None else paper_s
        expected_s = _seconds(entry, "expected_flight_time_s", plan_path, k)
        sensors = [i for i, amount in planned.collected.items() if amount > 0]
        vehicles.append(
            PlannedVehicle.from_mission(mission, scenario.frame, planned_s, sensors, expected_s)
        )
    return PlannedFleet(scenario, plan, firmware, tuple(vehicles))


def _seconds(entry: dict[str, Any], key: str, path: Path, vehicle: int) -> float | None:
    """plan.json vehicle ``key`` in seconds; None when absent; InputError when not a time."""
    value = entry.get(key)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or not value >= 0.0:
        raise InputError(f"{path}: vehicle {vehicle}: {key} {value!r} is not a time in seconds")
    if not math.isfinite(value):
        raise InputError(f"{path}: vehicle {vehicle}: {key} {value!r} is not finite")
    return float(value)


def default_timeout_s(plan: PlannedFleet) -> float:
    longest = max(
        (max(v.planned_time_s, v.expected_time_s or 0.0) for v in plan.vehicles), default=0.0
    )
    return 2.0 * longest + TIMEOUT_MARGIN_S


__all__ = ["PLAN_FILES", "TIMEOUT_MARGIN_S", "default_timeout_s", "load_plan"]
