"""Everything `ftpgcs plan` writes into its output directory, made in memory, then written."""

from __future__ import annotations

import json
from pathlib import Path

from ftpgcs.formats.atomic import write_bytes, write_text
from ftpgcs.formats.geojson import plan_geojson
from ftpgcs.formats.plan_json import plan_json_text
from ftpgcs.formats.plot import render_plot
from ftpgcs.formats.qgcplan import qgc_plan_text
from ftpgcs.formats.waypoints import waypoints_text
from ftpgcs.mission import FleetMissions
from ftpgcs.planning.plan import FlightPlan
from ftpgcs.scenario import Scenario, scenario_toml
from ftpgcs.validation import validate_mission


def write_outputs(
    out_dir: Path, scenario: Scenario, plan: FlightPlan, missions: FleetMissions
) -> list[Path]:
    """plan.json, vehicle-K.waypoints and .plan for K = 1..m, plan.geojson, plan.png, and the
    scenario itself as scenario.toml (what `ftpgcs monitor --plan DIR` reads).

    Every file is rendered before the first is written, and each is written atomically, so
    a failure leaves either the previous outputs or complete new ones, never half a file.
    """
    for mission in missions.missions:  # ours are checked as a user's file would be
        validate_mission(mission, f"vehicle-{mission.vehicle} mission")
    texts: dict[str, str] = {
        "scenario.toml": scenario_toml(scenario),
        "plan.json": plan_json_text(plan, scenario.problem, scenario.name, missions),
    }
    for mission in missions.missions:
        stem = f"vehicle-{mission.vehicle}"
        texts[f"{stem}.waypoints"] = waypoints_text(mission)
        texts[f"{stem}.plan"] = qgc_plan_text(mission)
    texts["plan.geojson"] = json.dumps(plan_geojson(scenario, plan), allow_nan=False) + "\n"
    png = render_plot(scenario, plan)
    written = []
    for name, text in texts.items():
        write_text(out_dir / name, text)
        written.append(out_dir / name)
    write_bytes(out_dir / "plan.png", png)
    written.append(out_dir / "plan.png")
    return written
