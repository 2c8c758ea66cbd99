"""A terrain mission on real autopilots: accepted, verified, flown at the altitudes it asks for.

`ftpgcs plan SCENARIO --upload --start --watch` as a user runs it, over the bundled example's
DEM (missions/terrain/field.tif): one copter to a hilltop sensor 96 m above the base, one on a
slope and one on the side of the valley, 47 m below it, so the mission climbs and descends by
far more than 30 m. SITL's own ground is flat, so this checks what the autopilot flies, not
the terrain: at every waypoint the flown relative altitude (GLOBAL_POSITION_INT.relative_alt,
logged as alt_rel_m) is within 2 m of the mission's, and along the flown track, judged in the
3-D model (each sensor's cylinder on its own ground), every sensor's data is collected.

SITL's flat ground is also why a mission below home (the example's valley sensor, 68 m down,
flown 7.9 m under home) is not flown there: it would fly into SITL's ground. It is uploaded
and verified (the firmware accepts relative altitudes under 0); `ftpgcs upload` refuses it
without `--scenario`.
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path

import numpy as np
import pytest

from sitl_tests.conftest import ROOT, plan_and_fly, run_ftpgcs

DEM = ROOT / "missions" / "terrain" / "field.tif"
FIRST_INSTANCE = 30  # TCP 6060 (ArduCopter), UDP 14570 (PX4): instances 30..39 are this test's
SPEEDUP = 10.0
ALT_TOLERANCE_M = 2.0
SENSORS = (("hilltop", 1100.0, 1000.0), ("slope", 750.0, 1150.0), ("valley-side", 1800.0, 560.0))


def _scenario(tmp_path: Path) -> Path:
    head = (ROOT / "missions" / "terrain" / "field.toml").read_text()
    head = head[: head.index("[[sensors]]")].replace("vehicles = 2", "vehicles = 1")
    head = head.replace('dem = "field.tif"', f"dem = {str(DEM)!r}".replace("'", '"'))
    body = "".join(
        f'\n[[sensors]]\nid = "{i}"\neast_m = {e}\nnorth_m = {n}\ndata = 2.0\n'
        for i, e, n in SENSORS
    )
    path = tmp_path / "terrain.toml"
    path.write_text(head + body)
    return path


def _track(path: Path) -> list[dict[str, float]]:
    with path.open() as f:
        rows = list(csv.DictReader(f))
    keys = ("boot_s", "east_m", "north_m", "alt_rel_m", "in_air")
    return [{k: float(row[k]) for k in keys} for row in rows if row["east_m"]]


def _flown_data(scenario, track: list[dict[str, float]]) -> np.ndarray:
    """Each sensor's data along the flown track in the 3-D model: every pair of samples a
    straight piece at its own duration (the autopilot's clock)."""
    from ftpgcs.planning.radio import pair_data
    from ftpgcs.telemetry.planned import ALT_TOLERANCE_M as CYLINDER_SLACK_M

    # The cylinder a metre taller each way, as the flight report counts it: a copter holding
    # h reads 60.3 m as often as 59.7 m.
    problem = scenario.problem
    fleet = problem.fleet
    got = np.zeros(problem.n)
    pts = np.array([(p["east_m"], p["north_m"], p["alt_rel_m"]) for p in track])
    dt = np.diff([p["boot_s"] for p in track])
    ok = dt > 0
    start, end, dt = pts[:-1][ok], pts[1:][ok], dt[ok]
    ground = problem.ground_m
    assert ground is not None
    for i in range(problem.n):
        rows = len(start)
        got[i] = pair_data(
            start,
            end,
            dt,
            np.repeat(problem.xy_m[i : i + 1], rows, axis=0),
            problem.radio,
            problem.full_disk_radius_m,
            fleet.min_alt_m - CYLINDER_SLACK_M,
            fleet.cruise_alt_m + CYLINDER_SLACK_M,
            np.full(rows, ground[i]),
        ).sum()
    return got


@pytest.mark.slow
@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_terrain_mission_flown_at_its_altitudes(tmp_path: Path, firmware: str) -> None:
    from ftpgcs.formats.mission_files import read_mission_file
    from ftpgcs.mission import Firmware, Ground
    from ftpgcs.scenario import load_scenario
    from ftpgcs.sim.sitl import SitlFleet

    need = ("ARDUPILOT_SITL", "ARDUPILOT_DEFAULTS") if firmware == "ardupilot" else ("PX4_SITL",)
    if not all(os.environ.get(v) for v in need):
        pytest.skip(f"{firmware} SITL: set {', '.join(need)}")
    scenario_path = _scenario(tmp_path)
    scenario = load_scenario(scenario_path)
    base = scenario.base
    fleet = SitlFleet(
        firmware,
        1,
        (base.lat_deg, base.lon_deg, base.alt_amsl_m),
        speedup=SPEEDUP,
        first_instance=FIRST_INSTANCE,
    )
    out, log = tmp_path / "plan", tmp_path / "flight"
    with fleet:
        run = plan_and_fly(scenario_path, out, log, firmware, fleet.urls, fleet.sysids)
    text = run.stdout[-3000:] + run.stderr[-3000:]
    assert "verified" in run.stdout.lower() or "uploaded" in run.stdout.lower(), text
    track = _track(log / "vehicle-1.csv")
    assert track, text
    assert track[-1]["in_air"] == 0 and math.hypot(track[-1]["east_m"], track[-1]["north_m"]) < 3

    suffix = ".waypoints" if firmware == "ardupilot" else ".plan"
    assert scenario.terrain is not None
    ground = Ground(scenario.terrain, scenario.frame)
    mission = read_mission_file(out / f"vehicle-1{suffix}", 1, Firmware(firmware), ground)
    frame = scenario.frame
    alts = [float(item.z) for item in mission.flight_items if item.command == 16]
    assert max(alts) - min(alts) >= 30.0, alts
    flown = np.array([(p["east_m"], p["north_m"], p["alt_rel_m"]) for p in track])
    in_air = np.array([p["in_air"] == 1 for p in track])
    worst, after = 0.0, 0
    for item in mission.flight_items:
        if item.command != 16:  # NAV_WAYPOINT: the altitudes the terrain sets
            continue
        east, north, _ = frame.to_local(item.lat_deg, item.lon_deg)
        # The samples in the air within 3 m of it, after the last waypoint's: the one
        # nearest its altitude is where the copter was as it passed (a stack of waypoints
        # over the base has the whole climb there).
        near = np.hypot(flown[:, 0] - east, flown[:, 1] - north) <= 3.0
        near &= in_air & (np.arange(len(flown)) >= after)
        candidates = np.flatnonzero(near)
        assert len(candidates), f"item {item.seq}: never within 3 m of it"
        error = np.abs(flown[candidates, 2] - float(item.z))
        best = int(np.argmin(error))
        after = int(candidates[best])
        worst = max(worst, float(error[best]))
        assert error[best] <= ALT_TOLERANCE_M, (item.seq, flown[after], item.z)
    got = _flown_data(scenario, track)
    need_data = scenario.problem.data
    print(f"{firmware}: worst altitude error at a waypoint {worst:.2f} m; data {got / need_data}")
    assert (got >= need_data).all(), (got, need_data)


@pytest.mark.slow
@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_a_mission_below_home_is_accepted_and_verified(tmp_path: Path, firmware: str) -> None:
    from ftpgcs.sim.sitl import SitlFleet

    need = ("ARDUPILOT_SITL", "ARDUPILOT_DEFAULTS") if firmware == "ardupilot" else ("PX4_SITL",)
    if not all(os.environ.get(v) for v in need):
        pytest.skip(f"{firmware} SITL: set {', '.join(need)}")
    example = ROOT / "missions" / "terrain" / "field.toml"
    out = tmp_path / "plan"
    planned = run_ftpgcs(
        "plan", str(example), "--out", str(out), "--firmware", firmware, timeout_s=300
    )
    assert planned.returncode == 0, planned.stderr
    suffix = ".waypoints" if firmware == "ardupilot" else ".plan"
    below = [
        path
        for path in sorted(out.glob(f"vehicle-*{suffix}"))
        if _lowest_alt_m(path, firmware) < -5.0
    ]
    assert below, "the example's valley pass is below home"
    base = (-35.363262, 149.165237, 584.0)
    fleet = SitlFleet(firmware, 1, base, speedup=SPEEDUP, first_instance=FIRST_INSTANCE + 1)
    with fleet:
        url, sysid = fleet.urls[0], str(fleet.sysids[0])
        args = ("upload", str(below[0]), "--firmware", firmware, "--to", url, "--sysids", sysid)
        refused = run_ftpgcs(*args, timeout_s=120)
        accepted = run_ftpgcs(*args, "--scenario", str(example), "--connect-timeout", "60",
                           timeout_s=300)  # fmt: skip
    assert refused.returncode == 2 and "below home" in refused.stderr, refused.stderr
    text = accepted.stdout + accepted.stderr
    assert accepted.returncode == 0, text
    assert "uploaded and verified" in accepted.stdout, text


def _lowest_alt_m(path: Path, firmware: str) -> float:
    from ftpgcs.formats.mission_files import read_mission_file
    from ftpgcs.mission import Firmware, Ground
    from ftpgcs.scenario import load_scenario

    scenario = load_scenario(ROOT / "missions" / "terrain" / "field.toml")
    assert scenario.terrain is not None
    mission = read_mission_file(
        path, 1, Firmware(firmware), Ground(scenario.terrain, scenario.frame)
    )
    return min(float(i.z) for i in mission.flight_items if i.command == 16)
