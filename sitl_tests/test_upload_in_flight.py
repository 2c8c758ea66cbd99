"""A re-plan's upload retried under ArduCopter SITL copters in flight: each flies its new
mission once. Three copters (SITL instances 40-42), copter 2 killed in flight; each other
copter's first read-back of its new mission is made to differ, 12 s (60 s of flight at 5x)
late, so that its new mission is uploaded again while it flies it."""

from __future__ import annotations

import io
import os
import signal
import threading
import time
from collections import defaultdict
from pathlib import Path

import pytest

from ftpgcs.cli import main as cli_main
from ftpgcs.formats.waypoints import read_waypoints
from ftpgcs.link.fleet import FleetLinks, fleet_targets, upload_fleet
from ftpgcs.link.transport import Message
from ftpgcs.mission import Firmware
from ftpgcs.sim.sitl import SitlFleet
from ftpgcs.telemetry import session
from ftpgcs.telemetry.plan_dir import load_plan
from ftpgcs.telemetry.replanning import InFlightReplanner
from tests.test_sim_upload_in_flight import slow_first_replan_read_back

ROOT = Path(__file__).resolve().parents[1]
SMALL = ROOT / "tests" / "data" / "small.toml"
HOME = (-35.363262, 149.165237, 584.0)
SPEEDUP = 5.0
LATE_S = 12.0


@pytest.mark.slow
def test_a_retried_re_plan_upload_is_flown_once_on_ardupilot_sitl(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    if not (os.environ.get("ARDUPILOT_SITL") and os.environ.get("ARDUPILOT_DEFAULTS")):
        pytest.skip("ArduPilot SITL: set ARDUPILOT_SITL and ARDUPILOT_DEFAULTS")
    scenario = tmp_path / "three.toml"
    scenario.write_text(SMALL.read_text().replace("vehicles = 2", "vehicles = 3"))
    plan_dir = tmp_path / "plan"
    args = ["plan", str(scenario), "--out", str(plan_dir), "--algorithm", "ftpm"]
    assert cli_main([*args, "--firmware", "ardupilot"]) == 0
    plan = load_plan(plan_dir)
    downloads, first_read = slow_first_replan_read_back(monkeypatch, LATE_S)
    reached: dict[int, list[tuple[float, int]]] = defaultdict(list)
    disarmed: dict[int, float] = {}

    def hear(message: Message) -> None:
        sysid, kind = message.get_srcSystem(), message.get_type()
        if kind == "MISSION_ITEM_REACHED":
            reached[sysid].append((time.monotonic(), int(message.seq)))
        elif kind == "STATUSTEXT" and sysid in first_read and "Disarming" in str(message.text):
            # Said before the DO items it runs again once disarmed (HEARTBEAT is too late).
            disarmed.setdefault(sysid, time.monotonic())

    firmware = Firmware.ARDUPILOT
    with SitlFleet(firmware, 3, HOME, speedup=SPEEDUP, first_instance=40) as fleet:
        targets = fleet_targets(fleet.urls, 3, fleet.sysids)
        missions = [
            read_waypoints(plan_dir / f"vehicle-{k}.waypoints", firmware, k) for k in (1, 2, 3)
        ]
        out = io.StringIO()
        with FleetLinks(targets) as links:
            for connection in links.connections():
                connection.add_listener(hear)
            replanner = InFlightReplanner(
                plan, links, targets, lost_after_s=15.0 / SPEEDUP, clock_scale=SPEEDUP
            )
            monitor = session.watch(
                plan, targets, tmp_path / "log", plan_dir=plan_dir, out=out, replanner=replanner
            )
            monitor.attach(links)
            outcomes = upload_fleet(
                targets,
                missions,
                firmware,
                links=links,
                start=True,
                takeoff_alt_m=60.0,
                heartbeat_wait_s=60.0,
            )
            assert all(o.ok for o in outcomes), [o.error for o in outcomes]
            # Copter 2 is killed 25 s after the start (about 2 minutes of its flight at 5x).
            killer = threading.Timer(25.0, os.kill, (fleet.pids[1], signal.SIGKILL))
            killer.start()
            try:
                summary = monitor.run(timeout_s=600.0, view=True)
            finally:
                killer.cancel()
    text = out.getvalue()
    assert summary.exit_code == 0, text[-4000:]
    (event,) = [e for e in replanner.replans if e.failed == ()]
    expected = dict(event.expected_flight_s)
    for vehicle in (1, 3):
        sysid = targets[vehicle - 1].sysid
        assert downloads[sysid] >= 3, dict(downloads)  # its new mission was uploaded again
        # Reported after its first upload went out (and its first item was current), up to
        # its landing: each item once, in order. (Disarmed in AUTO, ArduCopter runs the DO
        # items at its mission's start again and reports them: not part of the flight.)
        flown_seqs = [
            seq for t, seq in reached[sysid] if first_read[sysid] < t < disarmed.get(sysid, 1e18)
        ]
        assert flown_seqs and flown_seqs == sorted(set(flown_seqs)), (vehicle, flown_seqs)
        state = monitor.snapshots()[vehicle - 1]
        assert state.flown_s < 1.08 * expected[vehicle], (vehicle, state.flown_s, text[-3000:])
