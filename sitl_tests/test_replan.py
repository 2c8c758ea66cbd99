"""Re-planning in flight on real autopilots: three ArduCopter (two PX4) SITL vehicles fly, one
SITL process is killed in flight, and the others take over its sensors with missions uploaded
while they fly, verified by download, and collect every sensor's data."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ftpgcs.sim.sitl import SitlFleet

ROOT = Path(__file__).resolve().parents[1]
TRANSIT = ROOT / "sitl_tests" / "data" / "transit.toml"
HOME = (-35.363262, 149.165237, 584.0)
SPEEDUP = 5.0


def _needs(firmware: str) -> None:
    wanted = ("ARDUPILOT_SITL", "ARDUPILOT_DEFAULTS") if firmware == "ardupilot" else ("PX4_SITL",)
    missing = [v for v in wanted if not os.environ.get(v)]
    if missing:
        pytest.skip(f"{firmware} SITL: set {' and '.join(missing)}")


def _airborne_rows(path: Path) -> int:
    if not path.is_file():
        return 0
    with path.open() as f:
        return sum(1 for row in csv.DictReader(f) if row.get("in_air") == "1")


@pytest.mark.slow
@pytest.mark.parametrize(
    ("firmware", "vehicles"),
    # Three PX4 SIH processes overload this 2-core machine (their uploads fail before any
    # re-plan, with nothing to do with it): PX4 flies two, and the one left takes over.
    [("ardupilot", 3), ("px4", 2)],
)
def test_a_sitl_vehicle_killed_in_flight_leaves_its_sensors_to_the_others(
    tmp_path: Path, firmware: str, vehicles: int
) -> None:
    _needs(firmware)
    scenario = tmp_path / "field.toml"
    scenario.write_text(TRANSIT.read_text().replace("vehicles = 2", f"vehicles = {vehicles}"))
    out, log = tmp_path / "plan", tmp_path / "flight"
    # Instances apart from the other SITL tests' (1-2), so that they never share a port.
    with SitlFleet(firmware, vehicles, HOME, speedup=SPEEDUP, first_instance=4) as fleet:
        uploads = [part for url in fleet.urls for part in ("--upload", url)]
        sysids = ",".join(map(str, fleet.sysids))
        command = [
            sys.executable, "-m", "ftpgcs", "plan", str(scenario), "--out", str(out),
            "--firmware", firmware, *uploads, "--sysids", sysids, "--start", "--watch",
            "--replan", "--lost-after", "4", "--log", str(log), "--timeout", "600",
            "--connect-timeout", "60",
        ]  # fmt: skip
        with subprocess.Popen(
            command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
        ) as run:
            try:
                # Vehicle 2 is killed after about 20 s of its flight (4 s of ours at 5x).
                deadline = time.monotonic() + 300
                while _airborne_rows(log / "vehicle-2.csv") < 4 * 4:
                    assert run.poll() is None, run.stdout.read() if run.stdout else ""
                    assert time.monotonic() < deadline, "vehicle 2 never took off"
                    time.sleep(0.5)
                os.kill(fleet.pids[1], signal.SIGKILL)
                text, _ = run.communicate(timeout=900)
            finally:
                if run.poll() is None:
                    run.kill()
    assert run.returncode == 0, text[-4000:]
    assert "re-plan: vehicle 2 (silent for" in text, text[-4000:]
    assert "takes over" in text
    assert "expected landings: vehicle 1 in" in text
    summary = json.loads((log / "summary.json").read_text())
    assert summary["missing"] == [] and [v for v, _ in summary["out"]] == [2]
    for k in [k for k in range(1, vehicles + 1) if k != 2]:
        rows = list(csv.DictReader((log / f"vehicle-{k}.csv").open()))
        end = rows[-1]
        assert end["armed"] == "0" and end["in_air"] == "0"
        assert abs(float(end["east_m"])) < 3.0 and abs(float(end["north_m"])) < 3.0
