"""Everything `ftpgcs plan` writes into its output directory, made in memory, then written."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from ftpgcs.formats.atomic import write_bytes
from ftpgcs.formats.plan_files import plan_only_files
from ftpgcs.formats.plan_json import plan_json_text
from ftpgcs.formats.qgcplan import qgc_plan_text
from ftpgcs.formats.waypoints import waypoints_text
from ftpgcs.mission import FleetMissions
from ftpgcs.planning.plan import FlightPlan
from ftpgcs.planning.sorties import Campaign
from ftpgcs.scenario import Scenario, scenario_toml
from ftpgcs.validation import validate_mission


def write_outputs(
    out_dir: Path,
    scenario: Scenario,
    plan: FlightPlan,
    missions: FleetMissions,
    plan_files: Callable[[], dict[str, bytes]] | None = None,
    campaign: Campaign | None = None,
) -> list[Path]:
    """plan.json, vehicle-K.waypoints and .plan for K = 1..m, plan.geojson, plan.png, and the
    scenario itself as scenario.toml (what `ftpgcs monitor --plan DIR` reads).

    Every file is rendered before the first is written, and each is written atomically, so
    a failure leaves either the previous outputs or complete new ones, never half a file.
    ``plan_files`` gives plan.geojson and plan.png when they are made elsewhere (a child
    process, formats/plan_files.py); it is asked for last, while they are made beside the rest.
    In a campaign of several sorties (``campaign``, ``plan`` its sorties) each copter's
    sortie J is vehicle-K-sortie-J.waypoints and .plan, and plan.json holds the timeline.
    """
    for mission in missions.missions:  # ours are checked as a user's file would be
        validate_mission(mission, f"{mission.name} mission")
    plan_json = plan_json_text(plan, scenario.problem, scenario.name, missions, campaign)
    files: dict[str, bytes] = {
        "scenario.toml": scenario_toml(scenario).encode("utf-8"),
        "plan.json": plan_json.encode("utf-8"),
    }
    for mission in missions.missions:
        stem = mission.name
        files[f"{stem}.waypoints"] = waypoints_text(mission).encode("utf-8")
        files[f"{stem}.plan"] = qgc_plan_text(mission).encode("utf-8")
    made = plan_only_files(scenario, plan) if plan_files is None else plan_files()
    files["plan.geojson"] = made["plan.geojson"]
    files["plan.png"] = made["plan.png"]
    written = []
    for name, data in files.items():
        write_bytes(out_dir / name, data)
        written.append(out_dir / name)
    return written
