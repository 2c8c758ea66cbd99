"""`ftpgcs upload`: mission files to vehicles, verified by download; also plan's --upload."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from ftpgcs.cli.options import DEFAULT_WIND_TOLERANCE_M_S, FIRMWARES, link_options
from ftpgcs.errors import InputError

if TYPE_CHECKING:
    from ftpgcs.link.fleet import VehicleOutcome
    from ftpgcs.mission import Firmware, Mission
    from ftpgcs.scenario import Scenario


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    u = sub.add_parser("upload", help="upload mission files to vehicles, verified by download")
    u.add_argument("files", nargs="+", help="vehicle missions (.waypoints or .plan), in order")
    u.add_argument("--firmware", default="ardupilot", choices=FIRMWARES)
    u.add_argument(
        "--scenario",
        metavar="TOML",
        help="the scenario the files were planned for: with its [terrain], an item below "
        "home is allowed where it keeps the clearance over the DEM, and every leg is "
        "checked against it before upload",
    )
    link_options(
        u,
        "--to",
        "link URL: once per file in order, or once for a link carrying all",
        required=True,
    )
    u.set_defaults(func=run_upload)


def run_upload(args: argparse.Namespace) -> int:
    from ftpgcs.formats.mission_files import read_mission_file
    from ftpgcs.items import MavCmd
    from ftpgcs.mission import Firmware, Ground
    from ftpgcs.scenario import load_scenario

    firmware = Firmware(args.firmware)
    scenario = load_scenario(Path(args.scenario)) if args.scenario else None
    terrain = None if scenario is None else scenario.terrain
    ground = None if scenario is None or terrain is None else Ground(terrain, scenario.frame)
    missions = [
        read_mission_file(Path(f), k, firmware, ground) for k, f in enumerate(args.files, 1)
    ]
    if scenario is not None and terrain is not None:
        _refuse_low_legs(missions, scenario)
    args.upload = args.to
    takeoff = next(
        (i.z for m in missions for i in m.items if i.command == MavCmd.NAV_TAKEOFF), 10.0
    )
    return upload_missions(args, missions, firmware, float(takeoff))


def _refuse_low_legs(missions: list[Mission], scenario: Scenario) -> None:
    """One InputError naming the first leg that comes closer to the scenario's DEM than the
    clearance (or flies where it has no height); nothing is sent then."""
    from ftpgcs.mission import mission_clearances

    terrain = scenario.terrain
    assert terrain is not None
    for low, seq in mission_clearances(missions, scenario.frame, scenario.problem, terrain):
        if low.clearance_m >= terrain.margin_m - 0.01:
            continue
        lat, lon = scenario.frame.on_field(low.east_m, low.north_m)
        if low.clearance_m != low.clearance_m:
            what = f"flies over ground {terrain.source} does not cover"
        else:
            what = (
                f"comes within {low.clearance_m:.1f} m of the ground, under the "
                f"{terrain.margin_m:g} m it must keep"
            )
        raise InputError(
            f"vehicle {low.vehicle}'s mission: leg {low.leg} (to item {seq}) {what} at "
            f"({lat:.7f}, {lon:.7f}); nothing was sent"
        )


def _wind_tolerance_m_s(args: argparse.Namespace) -> float:
    # `plan` gives --wind-tolerance with --watch; a caller without the option watches at the
    # default.
    return float(getattr(args, "wind_tolerance", DEFAULT_WIND_TOLERANCE_M_S))


def _check_options(args: argparse.Namespace, missions: list[Mission], signing: object) -> None:
    """Refuse option combinations before any link is opened."""
    if getattr(args, "watch", False):
        from ftpgcs.telemetry.wind_watch import check_wind_tolerance

        check_wind_tolerance(_wind_tolerance_m_s(args))
    mavsdk = args.backend == "mavsdk"
    if mavsdk and signing is not None:
        raise InputError("--signing-key needs the pymavlink backend (MAVSDK's does not sign)")
    if mavsdk and (args.start or getattr(args, "watch", False)):
        raise InputError("--start and --watch need the pymavlink backend")
    fenced = any(m.fence for m in missions)
    if args.enforce_fence:
        if mavsdk:
            raise InputError(
                "--enforce-fence needs the pymavlink backend (it uploads the fence and sets "
                "the parameters that enforce it)"
            )
        if not fenced:
            raise InputError(
                "--enforce-fence: the missions carry no fence (give the scenario a [limits] "
                "fence, or a .plan file with one)"
            )
    if mavsdk and fenced:
        raise InputError(
            "the missions carry a fence (the scenario's [limits]), which the pymavlink "
            "backend uploads and verifies: drop --backend mavsdk"
        )


def upload_missions(
    args: argparse.Namespace,
    missions: list[Mission],
    firmware: Firmware,
    takeoff_alt_m: float,
    plan_dir: Path | None = None,
) -> int:
    """Upload, verify, optionally start and watch; one line per vehicle; exit status 3 on any
    vehicle's failure."""
    from ftpgcs.console import ProgressBoard
    from ftpgcs.link.fleet import (
        FleetLinks,
        explain_outcomes,
        fleet_targets,
        parse_sysids,
        upload_fleet,
    )
    from ftpgcs.link.signing import signing_key_option
    from ftpgcs.validation import validate_mission

    for mission in missions:  # before any link is opened
        validate_mission(mission, f"vehicle {mission.vehicle}'s mission")
    targets = fleet_targets(args.upload, len(missions), parse_sysids(args.sysids))
    signing = signing_key_option(args.signing_key)
    board = ProgressBoard([t.vehicle for t in targets])
    _check_options(args, missions, signing)
    if args.backend == "mavsdk":
        from ftpgcs.link.mavsdk_backend import MavsdkBackend

        backend = MavsdkBackend(targets, firmware)
        try:
            outcomes = upload_fleet(
                targets, missions, firmware, uploader=backend.put, progress=board.update
            )
        finally:
            backend.close()
    else:
        with FleetLinks(targets, signing=signing) as links:
            monitor = None
            if getattr(args, "watch", False) and plan_dir is not None:
                from ftpgcs.telemetry.session import open_monitor

                # Listening before the start, so that the take-off is in the logs.
                log_dir = Path(args.log) if args.log else None
                lost_after_s = args.lost_after if getattr(args, "replan", False) else None
                monitor = open_monitor(
                    plan_dir,
                    targets,
                    links,
                    log_dir,
                    lost_after_s=lost_after_s,
                    wind_tolerance_m_s=_wind_tolerance_m_s(args),
                    web=getattr(args, "web_map", None),  # plan --web: the live map's state
                )
            outcomes = upload_fleet(
                targets,
                missions,
                firmware,
                links=links,
                start=args.start,
                takeoff_alt_m=takeoff_alt_m,
                progress=board.update,
                heartbeat_wait_s=args.connect_timeout,
                enforce_fence=args.enforce_fence,
            )
            outcomes, signing_lines = explain_outcomes(outcomes, links)
            for warn, line in signing_lines:
                print(
                    f"ftpgcs: warning: {line}" if warn else line, file=sys.stderr if warn else None
                )
            if monitor is not None:
                if all(o.ok for o in outcomes):
                    from ftpgcs.telemetry.plan_dir import default_timeout_s

                    timeout_s = args.timeout or default_timeout_s(monitor.plan)
                    summary = monitor.run(timeout_s, view=True)
                    print(f"logs in {monitor.log_dir}/ (ftpgcs report {monitor.log_dir})")
                    if summary.exit_code != 0:
                        return summary.exit_code
                else:
                    monitor.finish()
    return report_outcomes(outcomes)


def report_outcomes(outcomes: list[VehicleOutcome]) -> int:
    """One line per vehicle (failures and warnings on stderr); 3 when any vehicle failed."""
    failed = 0
    for outcome in outcomes:
        if outcome.ok:
            t = outcome.transfer
            assert t is not None
            note = "" if t.acknowledged else " (final ACK lost; verified by download)"
            started = ", started" if outcome.started else ""
            fenced = outcome.fence.transfer if outcome.fence else None
            fence = f", fence of {fenced.items} items verified" if fenced else ""
            print(
                f"vehicle {outcome.vehicle} (sysid {outcome.sysid}): {t.items} items uploaded "
                f"and verified in {t.seconds:.1f} s{fence}{note}{started}"
            )
            if outcome.fence and outcome.fence.on_breach:
                print(f"vehicle {outcome.vehicle}: fence enforced: {outcome.fence.on_breach}")
            if outcome.fence and outcome.fence.warning:
                print(
                    f"ftpgcs: warning: vehicle {outcome.vehicle}: {outcome.fence.warning}; "
                    "its mission was checked against the fence before upload",
                    file=sys.stderr,
                )
        else:
            failed += 1
            print(
                f"vehicle {outcome.vehicle} (sysid {outcome.sysid}): FAILED: {outcome.error}",
                file=sys.stderr,
            )
    if failed:
        print(f"ftpgcs: error: {failed} of {len(outcomes)} vehicles failed", file=sys.stderr)
        return 3
    return 0
