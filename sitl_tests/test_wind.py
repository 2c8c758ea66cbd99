"""Expected flight times in wind against ArduCopter SITL flying in its simulated wind.

`ftpgcs plan SCENARIO --upload --start --watch` as a user runs it, the scenario's `[wind]` the
wind SITL is given (SIM_WIND_SPD, SIM_WIND_DIR; SIM_WIND_TURB 0). SITL scales its wind by
sqrt(h / SIM_WIND_T_ALT) below SIM_WIND_T_ALT (60 m by default: 0.71 of it at 30 m); the model
takes one wind at every height, so SIM_WIND_T_ALT is 5 m here: full strength over the field,
and none on the ground. (SIM_WIND_T 1, the same wind down to the ground, pushes the landed
copter across the ground: its landing detector never fires, and it never disarms.) Each case:
every sensor's data collected (the report), landed at the base, and the flown time (the
autopilot's clock) within 5 % of plan.json's expected time.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import pytest

from sitl_tests.conftest import ROOT, plan_and_fly, run_ftpgcs

FIELD = ROOT / "sitl_tests" / "data" / "wind.toml"
FIRST_INSTANCE = 20  # TCP 5960, sysid 20: clear of the other sitl_tests' fleets
SPEEDUP = 10.0
TOLERANCE = 0.05


def _scenario_in_wind(tmp_path: Path, speed_m_s: float, from_deg: float) -> Path:
    path = tmp_path / "wind.toml"
    path.write_text(
        FIELD.read_text() + f"\n[wind]\nspeed_m_s = {speed_m_s!r}\nfrom_deg = {from_deg!r}\n"
    )
    return path


# Measured (speed-up 10, ArduPilot 90700977, ArduCopter's sideslip_exponent 0.17): 10 m/s from
# 250 deg, every leg a cross wind: flown 237.25 s against 225.47 s expected (+5.2 %), the legs
# (take-off, out, across, back, landing) 24 / 44 / 91 / 45 / 37 s against 21.7 / 43.0 / 81.5 /
# 43.0 / 38.2 s: the long leg flew at 3.81 m/s where the two others, the cross wind from the
# other side, flew at 4.41 and 4.38 m/s (the sideslip fit: 4.10). Without the sideslip term
# (isotropic triangle, 2.47 m/s) it expected 324.0 s (-27 %). 5 m/s from 0 deg: 177.25 s against
# 172.08 s (+3.0 %).
CASES = [
    pytest.param(
        10.0,
        250.0,
        id="10-from-250",
        marks=pytest.mark.xfail(
            strict=True,
            reason="flown 237.25 s vs 225.47 s expected (+5.2 %): in a 10 m/s cross wind SITL "
            "flies one direction 14 % slower than the other (3.81 vs 4.41 m/s), which the "
            "model, symmetric in the cross wind, does not predict",
        ),
    ),
    pytest.param(5.0, 0.0, id="5-from-0"),
]


@pytest.mark.slow
@pytest.mark.parametrize(("speed_m_s", "from_deg"), CASES)
def test_flown_in_wind_as_expected(tmp_path: Path, speed_m_s: float, from_deg: float) -> None:
    from ftpgcs.scenario import load_scenario
    from ftpgcs.sim.sitl import SitlFleet

    if not (os.environ.get("ARDUPILOT_SITL") and os.environ.get("ARDUPILOT_DEFAULTS")):
        pytest.skip("ArduPilot SITL: set ARDUPILOT_SITL (arducopter) and ARDUPILOT_DEFAULTS")
    scenario_path = _scenario_in_wind(tmp_path, speed_m_s, from_deg)
    scenario = load_scenario(scenario_path)
    base = scenario.base
    wind = {
        "SIM_WIND_SPD": speed_m_s,
        "SIM_WIND_DIR": from_deg,
        "SIM_WIND_TURB": 0.0,
        "SIM_WIND_T": 0.0,
        "SIM_WIND_T_ALT": 5.0,
    }
    fleet = SitlFleet(
        "ardupilot",
        scenario.problem.fleet.vehicles,
        (base.lat_deg, base.lon_deg, base.alt_amsl_m),
        speedup=SPEEDUP,
        first_instance=FIRST_INSTANCE,
        params=wind,
    )
    out, log = tmp_path / "plan", tmp_path / "flight"
    started = time.monotonic()
    with fleet:
        run = plan_and_fly(
            scenario_path, out, log, "ardupilot", fleet.urls, fleet.sysids, timeout_s=600
        )
    wall_s = time.monotonic() - started
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    planned_for = load_scenario(out / "scenario.toml").wind  # the wind the plan was made for
    assert (planned_for.speed_m_s, planned_for.from_deg) == (speed_m_s, from_deg)

    report = run_ftpgcs("report", str(log), timeout_s=120)
    assert report.returncode == 0, report.stdout + report.stderr
    flight = json.loads((log / "report.json").read_text())
    assert flight["all_collected"] is True and flight["missing"] == []

    plan = json.loads((out / "plan.json").read_text())
    measured = []
    for k, (planned, flown) in enumerate(
        zip(plan["vehicles"], flight["vehicles"], strict=True), start=1
    ):
        assert flown["landed"], f"vehicle {k} did not land"
        last = (log / f"vehicle-{k}.csv").read_text().splitlines()[-1].split(",")
        header = (log / f"vehicle-{k}.csv").read_text().splitlines()[0].split(",")
        end = dict(zip(header, last, strict=True))
        assert math.hypot(float(end["east_m"]), float(end["north_m"])) < 3.0, end
        assert end["armed"] == "0" and end["in_air"] == "0", end
        measured.append((k, flown["flown_s"], planned["expected_flight_time_s"]))
    print(
        f"wind {speed_m_s:g} m/s from {from_deg:g}: {wall_s:.0f} s wall; (vehicle, flown, "
        f"expected) {measured}"
    )
    for k, flown_s, expected_s in measured:
        assert abs(flown_s - expected_s) <= TOLERANCE * expected_s, (k, flown_s, expected_s)
