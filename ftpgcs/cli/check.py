"""`ftpgcs check`: fly mission files in the model and say whether every sensor is collected.

Over a scenario's [terrain] the missions are flown in 3-D (each sensor's cylinder on its own
ground) and every leg's least clearance over the DEM is reported, naming the legs too low.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import TYPE_CHECKING

from ftpgcs.cli.options import FIRMWARES

if TYPE_CHECKING:
    from collections.abc import Sequence

    from ftpgcs.mission import Mission
    from ftpgcs.planning.evaluate import Evaluation
    from ftpgcs.scenario import Scenario


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    c = sub.add_parser(
        "check", help="fly mission files in the model: does every sensor's data get collected?"
    )
    c.add_argument("scenario", help="scenario TOML file the missions were made for")
    c.add_argument("files", nargs="+", help="vehicle missions (.waypoints or .plan), in order")
    c.add_argument(
        "--firmware",
        choices=FIRMWARES,
        default=None,
        help="how to read .waypoints (default ardupilot); .plan files say it themselves",
    )
    c.add_argument(
        "--position-error",
        type=float,
        metavar="M",
        help="metres of position error to allow for (default: the scenario's [autopilot] "
        "position_error_m, else 2.5; 0 with --acceptance-radius 0 is the paper's model)",
    )
    c.add_argument(
        "--acceptance-radius",
        type=float,
        metavar="M",
        help="metres by which pass-by waypoints are cut (default: the firmware's own)",
    )
    c.set_defaults(func=run_check)


def run_check(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from ftpgcs.autopilots import autopilot
    from ftpgcs.formats.mission_files import read_mission_file
    from ftpgcs.mission import Firmware, Ground, fly_missions, robust_check
    from ftpgcs.planning.flight_time import with_overrides
    from ftpgcs.scenario import load_scenario

    scenario = load_scenario(Path(args.scenario))
    firmware = None if args.firmware is None else Firmware(args.firmware)
    terrain = scenario.terrain
    ground = None if terrain is None else Ground(terrain, scenario.frame)
    missions = [
        read_mission_file(Path(f), k, firmware, ground) for k, f in enumerate(args.files, 1)
    ]
    problem = scenario.problem
    pilot = autopilot(missions[0].firmware)
    params = pilot.params(dict(scenario.autopilot))
    given = {"position_error_m": args.position_error, "acceptance_radius_m": args.acceptance_radius}
    params = with_overrides(params, {k: v for k, v in given.items() if v is not None})
    drawn = fly_missions(missions, scenario.frame, problem)
    result = robust_check(missions, scenario.frame, problem, params)
    e, a = params.position_error_m, params.acceptance_radius_m
    print(
        f"robustness model ({pilot.firmware}): disks shrunk by {e:g} m of position error, "
        f"pass-by waypoints cut by {a:g} m"
    )
    for k, (name, time_s) in enumerate(zip(args.files, drawn.vehicle_time_s, strict=True)):
        served = int((drawn.collected[k] > 0).sum())
        print(f"vehicle {k + 1}: {time_s:.1f} s, gathers from {served} sensors  ({name})")
    for v in drawn.violations:
        print(f"violation: {v}")
    too_low = _clearance_lines(scenario, missions) if scenario.terrain is not None else []
    for line in too_low:
        print(line)
    short = result.short
    if short:
        edge = replace(params, acceptance_radius_m=0.0)
        corner = replace(params, position_error_m=0.0)
        edge_only = robust_check(missions, scenario.frame, problem, edge)
        corner_only = robust_check(missions, scenario.frame, problem, corner)
    for i in short:
        sensor = problem.sensors[i]
        why = _why_short(i, drawn, edge_only, corner_only, e, a)
        print(f"short: sensor {sensor.id!r} gets {result.fraction[i]:.1%} of its data: {why}")
    if short or drawn.violations:
        print(f"the missions do not collect every sensor's data ({len(short)} short)")
        return 1
    if too_low[1:]:
        print("the missions collect every sensor's data but fly too close to the ground")
        return 1
    longest = drawn.max_time_s
    print(f"all {problem.n} sensors' data collected; longest mission {longest:.1f} s")
    return 0


def _clearance_lines(scenario: Scenario, missions: Sequence[Mission]) -> list[str]:
    """The least clearance of the missions over the scenario's DEM, then every leg that
    comes closer to the ground than it must, where."""
    from ftpgcs.mission import ITEM_ROUNDING_M, mission_clearances

    terrain = scenario.terrain
    assert terrain is not None
    lows = mission_clearances(missions, scenario.frame, scenario.problem, terrain)
    must = terrain.margin_m
    known = [low.clearance_m for low, _ in lows if low.clearance_m == low.clearance_m]
    least = min(known, default=float("nan"))
    lines = [
        f"terrain ({terrain.source}): least clearance {least:.1f} m over the ground, "
        f"{must:g} m required (clearance_m {terrain.clearance_m:g} + dem_error_m "
        f"{terrain.dem_error_m:g}), take-off and landing aside"
    ]
    for low, seq in lows:  # seq: the item the leg flies to, as the file numbers it
        if low.clearance_m >= must - ITEM_ROUNDING_M:
            continue
        lat, lon = scenario.frame.on_field(low.east_m, low.north_m)
        if low.clearance_m != low.clearance_m:
            what = "flies over ground the DEM does not cover"
        else:
            what = f"is {low.clearance_m:.1f} m above the ground"
        lines.append(
            f"too low: vehicle {low.vehicle} leg {low.leg} ({low.kind}, to item {seq}) {what} at "
            f"({lat:.7f}, {lon:.7f}), {low.east_m:.0f} m east {low.north_m:.0f} m north"
        )
    return lines


def _why_short(
    i: int, drawn: Evaluation, edge: Evaluation, corner: Evaluation, e: float, a: float
) -> str:
    """Which part of the robustness model takes sensor i's data away."""
    if i in drawn.short:
        return f"only {drawn.fraction[i]:.1%} even as drawn, at the missions' speeds"
    edge_short = i in edge.short
    corner_short = i in corner.short
    if edge_short and not corner_short:
        return f"the track runs too close to its disk's edge: {e:g} m of position error loses it"
    if corner_short and not edge_short:
        return (
            f"it is collected at a waypoint the copter passes without stopping: cutting that "
            f"corner by {a:g} m loses it (a hover there would make it a stop)"
        )
    return (
        f"near its disk's edge and at a pass-by waypoint: {e:g} m of position error and "
        f"{a:g} m corner cuts together lose it"
    )
