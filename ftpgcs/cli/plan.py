"""`ftpgcs plan`: plan a scenario, write the plan and every mission, and upload if asked."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from ftpgcs.cli.options import (
    ALGORITHM_NAMES,
    DEFAULT_ALGORITHM,
    FIRMWARES,
    link_options,
    replan_options,
    web_options,
    wind_tolerance_option,
)
from ftpgcs.errors import InputError

if TYPE_CHECKING:
    from ftpgcs.planning.flight_time import WindSweep
    from ftpgcs.planning.plan import FlightPlan
    from ftpgcs.planning.problem import Problem
    from ftpgcs.planning.sorties import Campaign


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("plan", help="plan a scenario; write the plan and every vehicle's mission")
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument(
        "--out",
        required=True,
        help="directory for plan.json, vehicle-K.waypoints/.plan, plan.geojson, plan.png",
    )
    p.add_argument("--algorithm", default=DEFAULT_ALGORITHM, choices=ALGORITHM_NAMES)
    p.add_argument("--firmware", default="ardupilot", choices=FIRMWARES)
    link_options(
        p,
        "--upload",
        "upload each vehicle's mission (pymavlink URL: udpin:HOST:PORT, "
        "udpout:HOST:PORT, tcp:HOST:PORT, serial:/dev/X:BAUD); once per vehicle in "
        "order, or once for a link carrying them all",
    )
    p.add_argument(
        "--watch",
        action="store_true",
        help="after --start, show the fleet's progress until it has landed",
    )
    p.add_argument("--log", help="with --watch: log directory (default: OUT/flight-TIME)")
    p.add_argument(
        "--timeout",
        type=float,
        help="with --watch: give up after S seconds (default: 2 x longest mission + 300)",
    )
    replan_options(p)
    wind_tolerance_option(p)
    web_options(p)
    p.set_defaults(func=run_plan)


def plan_table(plan: FlightPlan, problem: Problem, name: str) -> str:
    """The plan as the user reads it: one line per vehicle, then the bound and the notes."""
    from ftpgcs.planning.plan import LegKind

    fleet = problem.fleet
    lines = [
        f"scenario {name}: {problem.n} sensors, {len(plan.vehicles)} vehicles, "
        f"algorithm {plan.algorithm}",
        f"{'vehicle':>7}  {'time_s':>9}  {'sensors':>7}  {'hover_s':>8}  {'distance_m':>10}",
    ]
    for k, v in enumerate(plan.vehicles, start=1):
        served = {leg.sensor for leg in v.legs if leg.sensor is not None}
        hover = sum(leg.hover_s for leg in v.legs if leg.kind is LegKind.HOVER)
        dist = sum(leg.horizontal_m for leg in v.legs)
        lines.append(
            f"{k:>7}  {v.predicted_time_s:>9.1f}  {len(served):>7}  {hover:>8.1f}  {dist:>10.0f}"
        )
    ratio = plan.max_time_s / plan.lower_bound_s if plan.lower_bound_s > 0 else float("nan")
    lines.append(
        f"longest mission {plan.max_time_s:.1f} s, shortest {plan.min_time_s:.1f} s, "
        f"lower bound {plan.lower_bound_s:.1f} s (longest / bound = {ratio:.3f}); "
        f"times at v_f {fleet.horizontal_speed_m_s:g} m/s, v_h {fleet.vertical_speed_m_s:g} m/s"
        f"{'' if problem.wind.calm else f' in {problem.wind.describe()}'}, "
        "take-off and landing included"
    )
    grounded = sum(1 for v in plan.vehicles if not v.legs)
    if grounded:
        from ftpgcs.planning.bounds import reach_bound_s

        # The plan is made in the shrunk disks: so is the round trip that may bind.
        planned = problem.with_position_error(plan.position_error_m)
        binds = plan.max_time_s <= 1.01 * reach_bound_s(planned)
        why = (
            "the farthest sensor's round trip sets the time"
            if binds
            else "flying them would not shorten the longest mission"
        )
        copters = "copters are" if grounded > 1 else "copter is"
        lines.append(f"{grounded} {copters} not needed: {why}")
    lines.extend(f"note: {note}" for note in plan.notes)
    return "\n".join(lines)


def campaign_table(campaign: Campaign, problem: Problem, name: str) -> str:
    """A campaign of sorties as the user reads it: each copter's sorties (take-off, landing,
    sensors), then the campaign's end and what bounds it."""
    flown = campaign.flown
    copters = sorted({s.vehicle for s in flown})
    lines = [
        f"scenario {name}: {problem.n} sensors, {problem.fleet.vehicles} vehicles, "
        f"algorithm {campaign.plan.algorithm}",
        f"a campaign of {len(flown)} sorties "
        f"({campaign.method}), each within limits.max_flight_time_s = "
        f"{campaign.endurance_s:g} s, battery swaps of {campaign.battery_swap_s:g} s",
        f"{'vehicle':>7}  {'sortie':>6}  {'takeoff_s':>9}  {'landed_s':>9}  {'flight_s':>8}  "
        f"{'sensors':>7}",
    ]
    for sortie, vehicle_plan in zip(campaign.sorties, campaign.plan.vehicles, strict=True):
        if sortie.time_s <= 0:
            continue
        served = {leg.sensor for leg in vehicle_plan.legs if leg.sensor is not None}
        lines.append(
            f"{sortie.vehicle:>7}  {sortie.number:>6}  {sortie.start_s:>9.1f}  "
            f"{sortie.end_s:>9.1f}  {sortie.time_s:>8.1f}  {len(served):>7}"
        )
    per_copter = ", ".join(f"{k}: {len(campaign.sorties_of(k))}" for k in copters)
    lines.append(f"sorties per vehicle: {per_copter}")
    lines.append(
        f"campaign ends {campaign.end_s:.1f} s after the first take-off (the last landing, "
        f"swaps included; times as the firmware flies the missions); lower bound "
        f"{campaign.plan.lower_bound_s:.1f} s"
    )
    lines.extend(f"note: {note}" for note in campaign.plan.notes)
    return "\n".join(lines)


def wind_lines(sweep: WindSweep, endurance_s: float | None = None) -> list[str]:
    """The wind the plan was made for, and its longest mission in it, in still air and from
    the worst direction at the same speed (past ``endurance_s``, it says so)."""
    wind, worst = sweep.wind, sweep.worst
    gust = "" if wind.gust_m_s is None else f" (gusts {wind.gust_m_s:g} m/s)"
    which = "the worst direction it can be flown from" if sweep.refused else "the worst direction"
    worst_s = worst.longest_s or 0.0
    over = ""
    if endurance_s is not None and worst_s > endurance_s:
        over = f", beyond limits.max_flight_time_s ({endurance_s:g} s)"
    lines = [
        f"wind: {wind.speed_m_s:g} m/s from {wind.from_deg:g} deg{gust}: longest mission "
        f"{sweep.planned_s:.1f} s expected; in still air {sweep.still_air_s:.1f} s; from "
        f"{which} ({worst.from_deg:g} deg) {worst_s:.1f} s{over}"
    ]
    if sweep.refused:
        where = ", ".join(f"{d.from_deg:g}" for d in sweep.refused)
        lines.append(f"wind: from {where} deg it cannot be flown: {sweep.refused[0].refusal}")
    return lines


def run_plan(args: argparse.Namespace) -> int:
    from ftpgcs.console import StageBar
    from ftpgcs.formats.bundle import write_outputs
    from ftpgcs.formats.plan_files import PlanFilesProcess
    from ftpgcs.limits import campaign_missions, check_limits, replanner
    from ftpgcs.mission import Firmware, planning_problem, scenario_missions, with_wind_sweep
    from ftpgcs.planning.progress import reporting
    from ftpgcs.planning.solve import plan
    from ftpgcs.scenario import load_scenario

    # plan.png and plan.geojson are made by a child forked now, before any thread starts: it
    # loads the plotting library while this process plans, and draws while it makes the missions.
    with PlanFilesProcess() as plan_files:
        scenario = load_scenario(Path(args.scenario))
        out = Path(args.out)
        if out.exists() and not out.is_dir():
            raise InputError(f"--out {out}: exists and is not a directory")
        firmware = Firmware(args.firmware)
        # Large fields take seconds to minutes: a bar on stderr (a quick plan shows none).
        with StageBar(sys.stderr) as bar, reporting(bar.update):
            result = plan(planning_problem(scenario, firmware), args.algorithm)
        campaign = None
        if scenario.problem.fleet.battery_swap_s is not None:  # [fleet] asks for sorties
            campaign, missions = campaign_missions(scenario, firmware, args.algorithm, result)
            if campaign.one_sortie:
                campaign = None  # today's plan fits the batteries: today's outputs
            elif args.upload:
                raise InputError(
                    "--upload: flying a campaign of several sorties is not built yet; "
                    "plan without --upload and fly each vehicle-K-sortie-J file in turn"
                )
            else:
                result = campaign.plan
            plan_files.send(scenario, result)
        else:
            plan_files.send(scenario, result)
            missions = scenario_missions(scenario, result, firmware)
            check_limits(scenario, missions, replanner(scenario, firmware, args.algorithm))
        missions = with_wind_sweep(missions, scenario.problem)
        written = write_outputs(out, scenario, result, missions, plan_files.files, campaign)
    if campaign is None:
        print(plan_table(result, scenario.problem, scenario.name))
    else:
        print(campaign_table(campaign, scenario.problem, scenario.name))
    times = ", ".join(f"{t:.1f}" for t in missions.mission_time_s)
    expected = ", ".join(f"{t:.1f}" for t in missions.expected_time_s)
    print(f"{args.firmware} missions as written (hovers rounded as stored): {times} s")
    margin = missions.params
    print(
        f"robust to {margin.position_error_m:g} m of position error and corners cut by "
        f"{margin.acceptance_radius_m:g} m: every sensor's data collected"
    )
    print(
        f"expected flight times (as {args.firmware} flies them: corners, stops, its take-off "
        "and landing): "
        f"{expected} s"
    )
    if missions.terrain is not None:
        low = missions.terrain
        # The words of `ftpgcs check`'s line, so the two can be compared at a glance.
        print(
            f"terrain ({low.source}): least clearance {low.least_m:.1f} m over the ground, "
            f"{low.required_m:g} m required (clearance_m {low.clearance_m:g} + dem_error_m "
            f"{low.dem_error_m:g}), take-off and landing aside"
        )
    if missions.wind_sweep is not None:
        print("\n".join(wind_lines(missions.wind_sweep, scenario.limits.max_flight_time_s)))
    print(f"wrote {len(written)} files to {out}/: " + " ".join(p.name for p in written))
    if args.web is not None and not args.watch:
        raise InputError("--web shows what --watch sees: give --upload --start --watch too")
    if not args.upload:
        if args.start or args.watch:
            raise InputError("--start and --watch need --upload")
        if args.enforce_fence:
            raise InputError("--enforce-fence acts on the upload: give --upload too")
        return 0
    if args.watch and not args.start:
        raise InputError("--watch follows the flight: give --start too (or use ftpgcs monitor)")
    if args.replan and not args.watch:
        raise InputError("--replan acts on what --watch sees: give --start --watch too")
    if args.watch:  # the logs' directory, before anything is uploaded or armed
        from ftpgcs.telemetry.logs import check_log_dir, log_bytes_needed

        needed = log_bytes_needed(len(missions.missions), max(missions.expected_time_s, default=0))
        check_log_dir(Path(args.log) if args.log else out, needed)
    from ftpgcs.cli.upload import upload_missions
    from ftpgcs.web.serve import linger, start_web

    web = start_web(args)
    # upload_missions hands it to the monitor it opens for --watch.
    args.web_map = None if web is None else web.live
    code = upload_missions(
        args, list(missions.missions), firmware, scenario.problem.fleet.cruise_alt_m, plan_dir=out
    )
    linger(web, args.web_linger)
    return code
