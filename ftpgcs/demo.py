"""`ftpgcs demo`: the whole job on one machine, with no drone: plan, files, a simulated fleet
on free loopback ports, upload and verify, start, the live view at a speed-up, the report.

``--autopilot sim`` (the default) flies our simulated copters; ``--autopilot ardupilot|px4``
flies the same demo on real SITL autopilots (``ftpgcs.sim.sitl``), one process per vehicle.
The simulated copters fly in ``--wind`` if given, else in the scenario's ``[wind]`` (still
air without one), while the plan is always the scenario's: a ``--wind`` the plan did not
expect is what the wind watch (``--wind-tolerance``) is for.
"""

from __future__ import annotations

import argparse
import time
from contextlib import ExitStack
from pathlib import Path

from ftpgcs.console import ProgressBoard
from ftpgcs.errors import FtpgcsError, InputError
from ftpgcs.formats.bundle import write_outputs
from ftpgcs.limits import check_limits, replanner
from ftpgcs.link.fleet import HEARTBEAT_WAIT_S, FleetLinks, fleet_targets, upload_fleet
from ftpgcs.mission import Firmware, planning_problem, scenario_missions
from ftpgcs.planning.solve import plan
from ftpgcs.scenario import load_scenario

EXAMPLE = "fig7-n30-m5.toml"
SIM_SPEEDUP = 20.0
"""The simulated fleet's default time factor."""
SITL_SPEEDUP = 5.0
"""The SITL autopilots' default time factor."""
SITL_CONNECT_TIMEOUT_S = 60.0
"""How long the upload waits for a SITL vehicle's first HEARTBEAT (they boot for a while)."""


def bundled_example() -> Path:
    """The example scenario in the repository's missions/ folder."""
    path = Path(__file__).resolve().parent.parent / "missions" / EXAMPLE
    if not path.is_file():
        raise InputError(
            f"the bundled example {EXAMPLE} is not beside this installation; "
            "give a scenario: ftpgcs demo SCENARIO"
        )
    return path


def run_demo(args: argparse.Namespace) -> int:
    from ftpgcs.sim.fleet import SimFleet, parse_wind
    from ftpgcs.sim.sitl import SitlFleet
    from ftpgcs.telemetry.logs import check_log_dir, log_bytes_needed
    from ftpgcs.telemetry.plan_dir import default_timeout_s
    from ftpgcs.telemetry.report import format_report, write_report
    from ftpgcs.telemetry.session import open_monitor
    from ftpgcs.telemetry.wind_watch import (
        DEFAULT_WIND_TOLERANCE_M_S,
        check_wind_tolerance,
        planned_text,
    )
    from ftpgcs.web.serve import linger, start_web

    autopilot = getattr(args, "autopilot", None) or "sim"
    given_firmware: str | None = args.firmware
    if autopilot == "sim":
        firmware = Firmware(given_firmware or Firmware.ARDUPILOT)
        default_speedup = SIM_SPEEDUP
    else:
        if given_firmware is not None and given_firmware != autopilot:
            raise InputError(
                f"--firmware {given_firmware} with --autopilot {autopilot}: the missions are "
                f"for the autopilot that flies them (leave --firmware out)"
            )
        firmware = Firmware(autopilot)
        default_speedup = SITL_SPEEDUP
    speedup = default_speedup if args.speedup is None else float(args.speedup)
    lose: int | None = getattr(args, "lose_vehicle", None)
    after_s: float | None = getattr(args, "after", None)
    if (lose is None) != (after_s is None):
        raise InputError("--lose-vehicle K and --after S go together")
    wind_text: str | None = getattr(args, "wind", None)
    flown_wind = None if wind_text is None else parse_wind(wind_text)
    if flown_wind is not None and autopilot != "sim":
        raise InputError("--wind: only our simulated copters fly in a wind given here")
    tolerance_m_s = check_wind_tolerance(
        float(getattr(args, "wind_tolerance", DEFAULT_WIND_TOLERANCE_M_S))
    )
    scenario_path = Path(args.scenario) if args.scenario else bundled_example()
    scenario = load_scenario(scenario_path)
    if flown_wind is None and not scenario.wind.calm:
        flown_wind = scenario.wind  # the sky the plan was made for
    out = Path(args.out) if args.out else Path(f"ftpgcs-demo-{time.strftime('%Y%m%d-%H%M%S')}")
    if out.exists() and any(out.iterdir()):
        raise InputError(f"--out {out}: exists and is not empty")
    problem = scenario.problem
    m = problem.fleet.vehicles
    if lose is not None:
        if autopilot != "sim":
            raise InputError("--lose-vehicle: only our simulated copters can be lost on cue")
        if not 1 <= lose <= m:
            raise InputError(f"--lose-vehicle {lose}: the fleet has vehicles 1 to {m}")
        if after_s is None or not after_s >= 0:
            raise InputError(f"--after {after_s:g}: must be >= 0 seconds")
    home = (scenario.base.lat_deg, scenario.base.lon_deg, scenario.base.alt_amsl_m)
    # Checks the environment (the binaries) before anything is planned or written.
    sitl = None if autopilot == "sim" else SitlFleet(firmware, m, home, speedup=speedup)

    print(f"1. planning {scenario.name}: {problem.n} sensors, {m} copters ({firmware})")
    flight_plan = plan(planning_problem(scenario, firmware), args.algorithm)
    missions = scenario_missions(scenario, flight_plan, firmware)
    check_limits(scenario, missions, replanner(scenario, firmware, args.algorithm))
    log_dir = out / "flight"
    # Room for the logs before anything is written or flown (the monitor's own check).
    check_log_dir(log_dir, log_bytes_needed(m, max(missions.expected_time_s, default=0.0)))
    plan_dir = out / "plan"
    written = write_outputs(plan_dir, scenario, flight_plan, missions)
    print(
        f"   longest mission {flight_plan.max_time_s:.0f} s in the paper's model, expected "
        f"{max(missions.expected_time_s):.0f} s as flown; lower bound "
        f"{flight_plan.lower_bound_s:.0f} s; {len(written)} files in {plan_dir}/"
    )

    # The live map (--web): its URL said before the flight; a daemon thread, gone with us.
    web = start_web(args)
    with ExitStack() as stack:
        if sitl is None:
            print(f"2. starting {m} simulated copters on loopback at {speedup:g}x speed")
            sim = SimFleet(
                m, home, firmware=firmware, speedup=speedup, free_ports=True, wind=flown_wind
            )
            if flown_wind is not None:
                print(
                    f"   they fly in {flown_wind.describe()} (the plan is for "
                    f"{planned_text(scenario.wind)})"
                )
            if lose is not None:
                sim.vehicles[lose - 1].lose_in_flight_s = after_s
                print(f"   vehicle {lose} will be lost {after_s:g} s into its flight")
            stack.enter_context(sim)
            targets = fleet_targets(sim.gcs_urls, m)
            heartbeat_wait_s = HEARTBEAT_WAIT_S
        else:
            print(
                f"2. starting {m} {sitl.label} vehicles (instances "
                f"{', '.join(map(str, sitl.instances))}) on loopback at {speedup:g}x speed"
            )
            stack.enter_context(sitl)
            targets = fleet_targets(sitl.urls, m, sitl.sysids)
            heartbeat_wait_s = SITL_CONNECT_TIMEOUT_S
        with FleetLinks(targets) as links:
            replan = getattr(args, "replan", True)
            # The lost-after time is the vehicles' (simulated) seconds: the monitor counts
            # the ground station's.
            lost_after_s = args.lost_after / speedup if replan else None
            monitor = open_monitor(
                plan_dir,
                targets,
                links,
                log_dir,
                lost_after_s=lost_after_s,
                clock_scale=speedup,
                wind_tolerance_m_s=tolerance_m_s,
                web=None if web is None else web.live,
            )
            print("3. uploading, verifying by download, starting")
            board = ProgressBoard([t.vehicle for t in targets])
            outcomes = upload_fleet(
                targets,
                list(missions.missions),
                firmware,
                links=links,
                start=True,
                takeoff_alt_m=problem.fleet.cruise_alt_m,
                progress=board.update,
                heartbeat_wait_s=heartbeat_wait_s,
            )
            failed = [o for o in outcomes if not o.ok]
            if failed:
                monitor.finish()
                for o in failed:
                    print(f"   vehicle {o.vehicle}: FAILED: {o.error}")
                raise FtpgcsError(f"{len(failed)} of {m} vehicles could not start")
            print("4. flying (the live view follows; Ctrl-C ends it, logs kept)")
            # run prints the live view and then the closing summary, once.
            summary = monitor.run(args.timeout or default_timeout_s(monitor.plan), view=True)

    print("5. report")
    print(format_report(write_report(log_dir)))
    print(
        f"\noutputs: the plan and missions in {plan_dir}/ (plan.png, vehicle-K.waypoints, "
        f"vehicle-K.plan, plan.geojson), the flight logs and report in {log_dir}/ "
        "(report.png, telemetry.tlog)"
    )
    linger(web, getattr(args, "web_linger", None))
    return summary.exit_code
