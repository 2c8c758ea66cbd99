"""Regenerate tests/data/golden from tests/data/small.toml (run when a change is intended)."""

from pathlib import Path

from ftpgcs.formats.qgcplan import write_qgc_plan
from ftpgcs.formats.waypoints import write_waypoints
from ftpgcs.mission import Firmware, build_missions
from ftpgcs.scenario import load_scenario
from tests.conftest import robust_plan

DATA = Path(__file__).parent / "data"

if __name__ == "__main__":
    scenario = load_scenario(DATA / "small.toml")
    p = scenario.problem
    for mission in build_missions(robust_plan(p), p, scenario.frame, Firmware.ARDUPILOT).missions:
        write_waypoints(DATA / "golden" / f"small-vehicle-{mission.vehicle}.waypoints", mission)
        write_qgc_plan(DATA / "golden" / f"small-vehicle-{mission.vehicle}.plan", mission)
    print("wrote", sorted(p.name for p in (DATA / "golden").iterdir()))
