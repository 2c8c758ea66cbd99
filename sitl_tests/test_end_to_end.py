"""The whole job as a user runs it, against a fleet of autopilots: plan, upload, start, watch,
report. The same checks for our simulated copters (always) and ArduPilot / PX4 SITL (when
their binaries are named in the environment, see conftest.py)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from ftpgcs.formats.waypoints import read_waypoints
from ftpgcs.mission import Firmware, MavCmd
from ftpgcs.scenario import load_scenario
from sitl_tests.conftest import SCENARIO, TRANSIT, Fleet, plan_and_fly, run_ftpgcs


def _csv(path: Path) -> list[dict[str, str]]:
    import csv

    with path.open() as f:
        return list(csv.DictReader(f))


def fly_and_check(fleet: Fleet, tmp_path: Path, scenario_path: Path = SCENARIO) -> None:
    out = tmp_path / "plan"
    log = tmp_path / "flight"
    run = plan_and_fly(scenario_path, out, log, fleet.firmware, fleet.urls)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    # Every mission accepted and read back equal.
    assert run.stdout.count("uploaded and verified") == len(fleet.urls), run.stdout
    if load_scenario(scenario_path).limits.fence_polygon:
        # The fence too, where the autopilot keeps one (our MAVSDK-based simulator does not).
        kept = fleet.name != "sim"
        fenced = run.stdout.count("fence of 5 items verified")
        assert fenced == (len(fleet.urls) if kept else 0), run.stdout
        if fleet.name == "sim":
            assert run.stderr.count("it keeps no fence (MISSION_ACK UNSUPPORTED)") == len(
                fleet.urls
            )
        elif fleet.firmware == "ardupilot":  # FENCE_ENABLE is 0 by default
            assert run.stderr.count("FENCE_ENABLE is 0: it keeps") == len(fleet.urls), run.stderr
        else:  # PX4's GF_ACTION defaults to 2 (hold): enforced, nothing to warn about
            assert "warning" not in run.stderr, run.stderr

    report = run_ftpgcs("report", str(log), timeout_s=120)
    assert report.returncode == 0, report.stdout + report.stderr
    assert "data collected" in report.stdout
    flight = json.loads((log / "report.json").read_text())
    assert flight["all_collected"] is True and flight["missing"] == []

    plan = json.loads((out / "plan.json").read_text())
    scenario = load_scenario(out / "scenario.toml")
    firmware = Firmware(fleet.firmware)
    for k, (planned, flown) in enumerate(
        zip(plan["vehicles"], flight["vehicles"], strict=True), start=1
    ):
        mission = read_waypoints(out / f"vehicle-{k}.waypoints", firmware, k)
        samples = _csv(log / f"vehicle-{k}.csv")
        assert flown["landed"], f"vehicle {k} did not land"
        # Items reached in plan order (de-duplicated: PX4 repeats ITEM_REACHED).
        reached: list[int] = []
        for line in (log / f"vehicle-{k}.jsonl").read_text().splitlines():
            msg = json.loads(line)
            if msg["type"] == "MISSION_ITEM_REACHED" and msg["fields"]["seq"] not in reached:
                reached.append(msg["fields"]["seq"])
        assert reached == sorted(reached), f"vehicle {k} reached items out of order: {reached}"
        last_nav = max(i.seq for i in mission.items if i.command == MavCmd.NAV_LAND)
        assert reached and reached[-1] >= last_nav - 1
        # Lands at the base.
        end = samples[-1]
        assert math.hypot(float(end["east_m"]), float(end["north_m"])) < 3.0
        # On the ground and disarmed. (PX4 SIH's altitude estimate drifts once it has landed:
        # seen at +1.17 and -0.45 m, disarmed on the ground.)
        assert abs(float(end["up_m"])) < 2.0 and end["armed"] == "0" and end["in_air"] == "0"
        # The flown track passes through every hover point.
        track = [(float(s["east_m"]), float(s["north_m"]), float(s["up_m"])) for s in samples]
        for item in mission.items:
            if item.command != MavCmd.NAV_LOITER_TIME:
                continue
            e, n, _ = scenario.frame.to_local(item.lat_deg, item.lon_deg)
            target = (float(e), float(n), float(item.z))
            closest = min(math.dist(target, p) for p in track)
            assert closest < 3.0, f"vehicle {k} missed the hover at item {item.seq} by {closest}"
        # Flown time (the vehicle's clock, so the speed-up is out) against the expected time:
        # within 5 % on a real autopilot (`ftpgcs bench sitl` reports the figure; the model is
        # calibrated on SITL flights, see tests/test_sitl_calibration.py). Our simulator keeps
        # its own, simpler flight model (a stop at every waypoint, published accelerations).
        expected = planned["expected_flight_time_s"]
        tolerance = 0.10 if fleet.name == "sim" else 0.05
        assert abs(flown["flown_s"] - expected) <= tolerance * expected, (
            k,
            flown["flown_s"],
            expected,
        )


def test_simulated_fleet(simulated_fleet: Fleet, tmp_path: Path) -> None:
    fly_and_check(simulated_fleet, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("field", [SCENARIO, TRANSIT], ids=["hovers", "transit"])
def test_ardupilot_sitl(ardupilot_fleet: Fleet, tmp_path: Path, field: Path) -> None:
    fly_and_check(ardupilot_fleet, tmp_path, field)


@pytest.mark.slow
@pytest.mark.parametrize("field", [SCENARIO, TRANSIT], ids=["hovers", "transit"])
def test_px4_sitl(px4_fleet: Fleet, tmp_path: Path, field: Path) -> None:
    fly_and_check(px4_fleet, tmp_path, field)
