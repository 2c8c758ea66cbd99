"""The ftpgcs command line: plan, bench; every FtpgcsError becomes one line and an exit status."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

from ftpgcs.errors import FtpgcsError, InputError
from ftpgcs.limits import check_limits, replanner
from ftpgcs.mission import Firmware, MavCmd, Mission
from ftpgcs.planning.evaluate import Evaluation
from ftpgcs.planning.flight_time import with_overrides
from ftpgcs.planning.plan import FlightPlan, LegKind
from ftpgcs.planning.problem import Problem
from ftpgcs.telemetry.state import LOST_AFTER_S


def _plan_table(plan: FlightPlan, problem: Problem, name: str) -> str:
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
        f"times at v_f {fleet.horizontal_speed_m_s:g} m/s, v_h {fleet.vertical_speed_m_s:g} m/s, "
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


def _cmd_plan(args: argparse.Namespace) -> int:
    from ftpgcs.console import StageBar
    from ftpgcs.formats.bundle import write_outputs
    from ftpgcs.mission import planning_problem, scenario_missions
    from ftpgcs.planning.progress import reporting
    from ftpgcs.planning.solve import plan
    from ftpgcs.scenario import load_scenario

    scenario = load_scenario(Path(args.scenario))
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError(f"--out {out}: exists and is not a directory")
    firmware = Firmware(args.firmware)
    # Large fields take seconds to minutes: a bar on stderr (a quick plan shows none).
    with StageBar(sys.stderr) as bar, reporting(bar.update):
        result = plan(planning_problem(scenario, firmware), args.algorithm)
    missions = scenario_missions(scenario, result, firmware)
    check_limits(scenario, missions, replanner(scenario, firmware, args.algorithm))
    written = write_outputs(out, scenario, result, missions)
    print(_plan_table(result, scenario.problem, scenario.name))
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
    print(f"wrote {len(written)} files to {out}/: " + " ".join(p.name for p in written))
    if not args.upload:
        if args.start or args.watch:
            raise InputError("--start and --watch need --upload")
        return 0
    if args.watch and not args.start:
        raise InputError("--watch follows the flight: give --start too (or use ftpgcs monitor)")
    if args.replan and not args.watch:
        raise InputError("--replan acts on what --watch sees: give --start --watch too")
    if args.watch:  # the logs' directory, before anything is uploaded or armed
        from ftpgcs.telemetry.listener import check_log_dir, log_bytes_needed

        needed = log_bytes_needed(len(missions.missions), max(missions.expected_time_s, default=0))
        check_log_dir(Path(args.log) if args.log else out, needed)
    return _upload(
        args, list(missions.missions), firmware, scenario.problem.fleet.cruise_alt_m, plan_dir=out
    )


def _upload(
    args: argparse.Namespace,
    missions: list[Mission],
    firmware: Firmware,
    takeoff_alt_m: float,
    plan_dir: Path | None = None,
) -> int:
    from ftpgcs.console import ProgressBoard
    from ftpgcs.link.fleet import FleetLinks, fleet_targets, parse_sysids, upload_fleet
    from ftpgcs.link.signing import explain_outcomes, signing_key_option
    from ftpgcs.validation import validate_mission

    for mission in missions:  # before any link is opened
        validate_mission(mission, f"vehicle {mission.vehicle}'s mission")
    targets = fleet_targets(args.upload, len(missions), parse_sysids(args.sysids))
    signing = signing_key_option(args.signing_key)
    board = ProgressBoard([t.vehicle for t in targets])
    if args.backend == "mavsdk" and signing is not None:
        raise InputError("--signing-key needs the pymavlink backend (MAVSDK's does not sign)")
    if args.backend == "mavsdk":
        if args.start or getattr(args, "watch", False):
            raise InputError("--start and --watch need the pymavlink backend")
        if any(m.fence for m in missions):
            raise InputError(
                "the missions carry a fence (the scenario's [limits]), which the pymavlink "
                "backend uploads and verifies: drop --backend mavsdk"
            )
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
                from ftpgcs.telemetry.listener import default_timeout_s, open_monitor

                # Listening before the start, so that the take-off is in the logs.
                log_dir = Path(args.log) if args.log else None
                lost_after_s = args.lost_after if getattr(args, "replan", False) else None
                monitor = open_monitor(plan_dir, targets, links, log_dir, lost_after_s=lost_after_s)
            outcomes = upload_fleet(
                targets,
                missions,
                firmware,
                links=links,
                start=args.start,
                takeoff_alt_m=takeoff_alt_m,
                progress=board.update,
                heartbeat_wait_s=args.connect_timeout,
            )
            outcomes, signing_lines = explain_outcomes(outcomes, links)
            for warn, line in signing_lines:
                print(
                    f"ftpgcs: warning: {line}" if warn else line, file=sys.stderr if warn else None
                )
            if monitor is not None:
                if all(o.ok for o in outcomes):
                    timeout_s = args.timeout or default_timeout_s(monitor.plan)
                    summary = monitor.run(timeout_s, view=True)
                    print(f"logs in {monitor.log_dir}/ (ftpgcs report {monitor.log_dir})")
                    if summary.exit_code != 0:
                        return summary.exit_code
                else:
                    monitor.finish()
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


def _cmd_upload(args: argparse.Namespace) -> int:
    from ftpgcs.formats.mission_files import read_mission_file

    firmware = Firmware(args.firmware)
    missions = [read_mission_file(Path(f), k, firmware) for k, f in enumerate(args.files, 1)]
    args.upload = args.to
    takeoff = next(
        (i.z for m in missions for i in m.items if i.command == MavCmd.NAV_TAKEOFF), 10.0
    )
    return _upload(args, missions, firmware, float(takeoff))


def _cmd_check(args: argparse.Namespace) -> int:
    from ftpgcs.autopilots import autopilot
    from ftpgcs.formats.mission_files import read_mission_file
    from ftpgcs.mission import fly_missions, robust_check
    from ftpgcs.scenario import load_scenario

    scenario = load_scenario(Path(args.scenario))
    firmware = None if args.firmware is None else Firmware(args.firmware)
    missions = [read_mission_file(Path(f), k, firmware) for k, f in enumerate(args.files, 1)]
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
    longest = drawn.max_time_s
    print(f"all {problem.n} sensors' data collected; longest mission {longest:.1f} s")
    return 0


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


def _cmd_setup_signing(args: argparse.Namespace) -> int:
    from ftpgcs.link.connection import Connection, LinkUrl
    from ftpgcs.link.signing import install_key, load_signing_key, wait_for_vehicle

    key = load_signing_key(args.signing_key)
    url = LinkUrl.parse(args.to)
    if args.sysid is not None and not 1 <= args.sysid <= 255:
        raise InputError(f"--sysid {args.sysid}: must be in 1..255")
    # Unsigned messages are heard until the key is confirmed: the vehicle may not have it yet.
    with Connection(url, signing=key, accept_unsigned=True) as connection:
        sysid = wait_for_vehicle(connection, args.sysid, args.connect_timeout)
        result = install_key(connection, sysid, key)
    print(
        f"vehicle sysid {sysid} on {url}: signing key {key.fingerprint} installed and in use "
        f"(a signed request answered with messages signed by it, {result.confirmed_after_s:.1f} s "
        "after SETUP_SIGNING)"
    )
    if result.unsigned_refused:
        print(f"{url} now ignores unsigned messages")
    elif result.unsigned_refused is False:
        print(
            f"ftpgcs: warning: {url} still accepts unsigned messages (ArduPilot does on SERIAL0, "
            "its USB port): signing is enforced on its other ports",
            file=sys.stderr,
        )
    return 0


def _cmd_monitor(args: argparse.Namespace) -> int:
    from ftpgcs.telemetry.listener import run_monitor

    return run_monitor(args)


def _cmd_demo(args: argparse.Namespace) -> int:
    from ftpgcs.demo import run_demo

    return run_demo(args)


def _cmd_sim(args: argparse.Namespace) -> int:
    from ftpgcs.sim.fleet import run_sim

    return run_sim(args)


def _cmd_report(args: argparse.Namespace) -> int:
    from ftpgcs.telemetry.report import run_report

    return run_report(args)


def _cmd_bench_paper(args: argparse.Namespace) -> int:
    from ftpgcs.bench import paper

    def progress(done: int, total: int) -> None:
        print(f"\r  {done}/{total} points", end="", file=sys.stderr, flush=True)

    csv_path = paper.run(
        fig=args.fig,
        instances=args.instances,
        seed=args.seed,
        jobs=args.jobs,
        out_dir=Path(args.out),
        progress=progress,
        base=args.base,
    )
    print(file=sys.stderr)
    print(paper.summary(csv_path))
    print(f"wrote {csv_path} and {csv_path.with_suffix('.png')}")
    return 0


def _link_options(
    parser: argparse.ArgumentParser, flag: str, help_text: str, required: bool = False
) -> None:
    parser.add_argument(flag, action="append", default=[], required=required, help=help_text)
    parser.add_argument(
        "--sysids",
        help="system ids of the vehicles in order, e.g. 1,2,3 (default: vehicle K is sysid K)",
    )
    parser.add_argument(
        "--backend",
        default="pymavlink",
        choices=["pymavlink", "mavsdk"],
        help="the mission protocol client (default: ours, on pymavlink)",
    )
    parser.add_argument(
        "--start",
        action="store_true",
        help="after a verified upload, arm and start each mission (never without)",
    )
    parser.add_argument(
        "--connect-timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="how long to wait for each vehicle's HEARTBEAT (default 10 s)",
    )
    _signing_option(parser)


def _lost_after_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--lost-after",
        type=float,
        default=LOST_AFTER_S,
        metavar="S",
        help=f"with re-planning: a copter silent this long is out (default {LOST_AFTER_S:g} s)",
    )


def _replan_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--replan",
        action="store_true",
        help="with --watch: when a copter drops out (silent, landed away, RTL or LAND on its "
        "own), re-plan its sensors onto the others and upload their new missions in flight",
    )
    _lost_after_option(parser)


def _signing_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--signing-key",
        metavar="FILE",
        help="sign every message with the MAVLink 2 key in FILE (64 hex digits, mode 600) "
        "and ignore messages not signed with it",
    )


def _cmd_bench_compare(args: argparse.Namespace) -> int:
    from ftpgcs.bench import compare

    names = None
    if args.algorithms is not None:
        names = [a.strip() for a in args.algorithms.split(",") if a.strip()]

    def progress(done: int, total: int, case: compare.CaseResult) -> None:
        print(compare.progress_line(done, total, case), file=sys.stderr, flush=True)

    result = compare.run(
        Path(args.suite) if args.suite else None,
        Path(args.out),
        names,
        position_error_m=args.position_error,
        jobs=args.jobs,
        progress=progress,
    )
    print(compare.report(result))
    print(f"wrote {result.csv_path} and {result.png_path}")
    if result.failures:
        failed = len(result.failures)
        print(f"ftpgcs: error: {failed} plan(s) FAILED (listed above)", file=sys.stderr)
        return 1
    return 0


def _cmd_bench_make_suite(args: argparse.Namespace) -> int:
    from ftpgcs.bench import suite

    out = Path(args.out) if args.out else suite.default_suite_dir()
    seed = suite.SUITE_SEED if args.seed is None else args.seed
    written = suite.make_suite(out, seed=seed)
    print(f"wrote {len(written)} files to {out}/")
    return 0


def _cmd_bench_sitl(args: argparse.Namespace) -> int:
    from ftpgcs.bench import sitl

    firmwares = list(Firmware) if args.firmware == "both" else [Firmware(args.firmware)]
    scenarios = [Path(s) for s in args.scenario] if args.scenario else sitl.default_scenarios()
    missing = [str(s) for s in scenarios if not s.is_file()]
    if missing:
        raise InputError(f"--scenario {', '.join(missing)}: no such file")
    if not args.speedup > 0:
        raise InputError(f"--speedup must be > 0, got {args.speedup:g}")
    out = Path(args.out)
    rows, csv_path = sitl.run(
        firmwares,
        scenarios,
        out,
        speedup=args.speedup,
        first_instance=args.first_instance,
        echo=lambda line: print(line, flush=True),
    )
    print(sitl.format_table(rows))
    print(f"wrote {csv_path}")
    failures = sitl.failures(rows)
    for why in failures:
        print(f"FAIL: {why}")
    if failures:
        return 1
    print(
        f"every run exited 0, collected every sensor's data and flew within "
        f"{sitl.TOLERANCE:.0%} of its expected time"
    )
    return 0


def _cmd_bench_link(args: argparse.Namespace) -> int:
    from ftpgcs.bench import link

    rows, csv_path = link.run(
        Path(args.scenario) if args.scenario else None,
        Path(args.out),
        vehicles=args.vehicles,
        rates=link.parse_rates(args.rates),
        repeats=args.repeats,
        progress=lambda line: print(line, file=sys.stderr, flush=True),
    )
    print(link.format_table(link.summarise(rows)))
    print(f"wrote {csv_path}")
    for why in link.failures(rows):
        print(f"FAIL: {why}")
    return 1 if link.failures(rows) else 0


def _cmd_bench_replan(args: argparse.Namespace) -> int:
    from ftpgcs.bench import replan
    from ftpgcs.bench.scale import Case

    if args.repeats < 1:
        raise InputError(f"--repeats {args.repeats}: must be >= 1")
    case = Case(args.sensors, args.vehicles)
    if not 1 <= args.lose <= case.vehicles or case.vehicles < 2:
        raise InputError(f"--lose {args.lose}: the fleet has copters 1 to {case.vehicles}")
    runs = []
    for k in range(args.repeats):
        run = replan.run_once(case, args.seed + k, args.lose, args.after, args.speedup)
        print(f"run {k + 1}/{args.repeats}: {run.seconds} s", file=sys.stderr, flush=True)
        runs.append(run)
    print(replan.format_table(case, runs, args.speedup))
    return 0 if all(r.collected and r.seconds is not None for r in runs) else 1


def _cmd_bench_scale(args: argparse.Namespace) -> int:
    from ftpgcs.bench import scale
    from ftpgcs.planning.solve import ALGORITHMS

    if args.algorithm is not None and args.algorithm not in ALGORITHMS:
        known = ", ".join(ALGORITHMS)
        raise InputError(f"--algorithm: unknown {args.algorithm!r} (known: {known})")
    rows = scale.run(
        scale.parse_cases(args.cases),
        args.algorithm,
        repeats=args.repeats,
        seed=args.seed,
        progress=lambda line: print(line, file=sys.stderr, flush=True),
    )
    print(scale.format_table(rows))
    if args.out:
        print(f"wrote {scale.write_csv(rows, Path(args.out) / 'scale.csv')}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from ftpgcs.planning.solve import ALGORITHMS, DEFAULT_ALGORITHM

    parser = argparse.ArgumentParser(
        prog="ftpgcs",
        description="Plan a fleet of copters to collect a sensor network's data, "
        "and turn the plan into MAVLink missions.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("plan", help="plan a scenario; write the plan and every vehicle's mission")
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument(
        "--out",
        required=True,
        help="directory for plan.json, vehicle-K.waypoints/.plan, plan.geojson, plan.png",
    )
    p.add_argument("--algorithm", default=DEFAULT_ALGORITHM, choices=sorted(ALGORITHMS))
    p.add_argument("--firmware", default="ardupilot", choices=["ardupilot", "px4"])
    _link_options(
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
    _replan_options(p)
    p.set_defaults(func=_cmd_plan)

    mon = sub.add_parser("monitor", help="watch the fleet fly its missions; log telemetry")
    mon.add_argument(
        "urls",
        nargs="+",
        metavar="URL",
        help="link URL(s): once per vehicle in order, or once for all",
    )
    mon.add_argument("--plan", required=True, help="the directory ftpgcs plan wrote")
    mon.add_argument("--sysids", help="system ids of the vehicles in order, e.g. 1,2,3")
    mon.add_argument("--log", help="log directory (default: PLAN/flight-YYYYMMDD-HHMMSS)")
    mon.add_argument("--timeout", type=float, help="seconds (default: 2 x longest + 300)")
    _signing_option(mon)
    _replan_options(mon)
    mon.set_defaults(func=_cmd_monitor)

    ss = sub.add_parser(
        "setup-signing",
        help="install a MAVLink 2 signing key on a vehicle (SETUP_SIGNING) and confirm it",
    )
    ss.add_argument("--to", required=True, metavar="URL", help="link URL of the vehicle")
    ss.add_argument(
        "--signing-key", required=True, metavar="FILE", help="the key: 64 hex digits, mode 600"
    )
    ss.add_argument(
        "--sysid", type=int, help="the vehicle's system id (default: the one heard on the link)"
    )
    ss.add_argument(
        "--connect-timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="how long to wait for the vehicle's HEARTBEAT (default 10 s)",
    )
    ss.set_defaults(func=_cmd_setup_signing)

    demo = sub.add_parser(
        "demo",
        help="the whole job on simulated copters or SITL: plan, upload, fly, watch, report",
    )
    demo.add_argument("scenario", nargs="?", help="scenario (default: missions/fig7-n30-m5.toml)")
    demo.add_argument("--out", help="output directory (default: ftpgcs-demo-TIME)")
    demo.add_argument(
        "--autopilot",
        default="sim",
        choices=["sim", "ardupilot", "px4"],
        help="who flies: our simulated copters (default), or ArduCopter / PX4 SITL, one process "
        "per vehicle (set ARDUPILOT_SITL + ARDUPILOT_DEFAULTS, or PX4_SITL + PX4_SITL_ETC)",
    )
    demo.add_argument(
        "--speedup",
        type=float,
        default=None,
        help="simulated time factor (default 20 for sim, 5 for SITL)",
    )
    demo.add_argument(
        "--firmware",
        default=None,
        choices=["ardupilot", "px4"],
        help="missions for, and with sim flying like, this firmware (default ardupilot; with "
        "a SITL autopilot, that autopilot)",
    )
    demo.add_argument("--algorithm", default=DEFAULT_ALGORITHM, choices=sorted(ALGORITHMS))
    demo.add_argument("--timeout", type=float, help="give up after S seconds of flight")
    demo.add_argument(
        "--no-replan",
        dest="replan",
        action="store_false",
        help="do not re-plan when a copter drops out (the demo re-plans by default)",
    )
    demo.add_argument(
        "--lose-vehicle",
        type=int,
        metavar="K",
        help="with --after: simulated copter K goes silent for good, to show the re-plan",
    )
    demo.add_argument(
        "--after",
        type=float,
        metavar="S",
        help="seconds into copter K's flight, on its clock, when it is lost",
    )
    _lost_after_option(demo)
    demo.set_defaults(func=_cmd_demo)

    from ftpgcs.sim.fleet import add_sim_arguments

    sim = sub.add_parser("sim", help="simulated copters on loopback, one MAVLink autopilot each")
    add_sim_arguments(sim)
    sim.set_defaults(func=_cmd_sim)

    rep = sub.add_parser("report", help="planned against flown, from a monitor's log dir")
    rep.add_argument("logdir", help="the directory ftpgcs monitor (or plan --watch) logged to")
    rep.set_defaults(func=_cmd_report)

    u = sub.add_parser("upload", help="upload mission files to vehicles, verified by download")
    u.add_argument("files", nargs="+", help="vehicle missions (.waypoints or .plan), in order")
    u.add_argument("--firmware", default="ardupilot", choices=["ardupilot", "px4"])
    _link_options(
        u,
        "--to",
        "link URL: once per file in order, or once for a link carrying all",
        required=True,
    )
    u.set_defaults(func=_cmd_upload)

    c = sub.add_parser(
        "check", help="fly mission files in the model: does every sensor's data get collected?"
    )
    c.add_argument("scenario", help="scenario TOML file the missions were made for")
    c.add_argument("files", nargs="+", help="vehicle missions (.waypoints or .plan), in order")
    c.add_argument(
        "--firmware",
        choices=["ardupilot", "px4"],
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
    c.set_defaults(func=_cmd_check)

    b = sub.add_parser("bench", help="benchmarks run on demand")
    bsub = b.add_subparsers(dest="bench", required=True)
    bp = bsub.add_parser("paper", help="regenerate the paper's Section VI experiments")
    bp.add_argument("--fig", type=int, default=7, choices=[7, 8, 9, 10])
    bp.add_argument("--instances", type=int, default=100)
    bp.add_argument("--seed", type=int, default=2024)
    bp.add_argument("--jobs", type=int, default=2)
    bp.add_argument("--out", default="bench-out")
    bp.add_argument(
        "--base",
        default="centre",
        choices=["corner", "centre"],
        help="where the base station sits in the 2000 m field (default: centre)",
    )
    bp.set_defaults(func=_cmd_bench_paper)
    bc = bsub.add_parser(
        "compare", help="FTPM and the default planner on the benchmark suite, against targets"
    )
    bc.add_argument(
        "--suite",
        metavar="DIR",
        help="the scenarios to plan, every *.toml in DIR (default: missions/bench/)",
    )
    bc.add_argument(
        "--algorithms",
        help="comma-separated, first is the reference (default: ftpm and the default planner)",
    )
    bc.add_argument(
        "--out", default="bench-out/compare", help="where compare.csv and compare.png go"
    )
    bc.add_argument(
        "--position-error",
        type=float,
        default=2.5,
        metavar="M",
        help="robustness margin of the missions compared (default 2.5; 0: the paper's model)",
    )
    bc.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    bc.set_defaults(func=_cmd_bench_compare)
    bm = bsub.add_parser("make-suite", help="regenerate the seeded suite of bench compare")
    bm.add_argument("--out", metavar="DIR", help="where to write it (default: missions/bench/)")
    bm.add_argument("--seed", type=int, help="another suite's seed (default: the committed one)")
    bm.set_defaults(func=_cmd_bench_make_suite)
    bs = bsub.add_parser(
        "sitl", help="fly the SITL fields on ArduPilot / PX4 SITL: flown against expected time"
    )
    bs.add_argument("--firmware", default="both", choices=["ardupilot", "px4", "both"])
    bs.add_argument(
        "--scenario",
        action="append",
        metavar="FILE",
        help="a field to fly (repeatable; default sitl_tests/data/e2e.toml and transit.toml)",
    )
    bs.add_argument("--out", default="bench-sitl", help="run directories and sitl.csv")
    bs.add_argument("--speedup", type=float, default=5.0, help="SITL time factor (default 5)")
    bs.add_argument(
        "--first-instance",
        type=int,
        metavar="N",
        help="SITL instance of vehicle 1 (default: ArduPilot 1, PX4 0, so vehicle K is sysid K)",
    )
    bs.set_defaults(func=_cmd_bench_sitl)
    bsc = bsub.add_parser(
        "scale", help="planning time and memory on fields of growing size (issue 9's targets)"
    )
    bsc.add_argument(
        "--cases",
        default="80:9,1000:20,10000:100",
        help="sensors:copters pairs, comma-separated; N alone means N/100 copters "
        "(default 80:9,1000:20,10000:100)",
    )
    bsc.add_argument(
        "--algorithm", default=None, help="planner (default: the default of ftpgcs plan)"
    )
    bsc.add_argument("--repeats", type=int, default=3, help="runs per case; the median counts")
    bsc.add_argument("--seed", type=int, default=2024)
    bsc.add_argument("--out", help="also write scale.csv here")
    bsc.set_defaults(func=_cmd_bench_scale)
    br = bsub.add_parser(
        "replan", help="how long an in-flight re-plan takes on the simulated fleet (issue 11)"
    )
    br.add_argument("--sensors", type=int, default=200, help="field size (default 200)")
    br.add_argument("--vehicles", type=int, default=10, help="copters (default 10)")
    br.add_argument("--lose", type=int, default=2, help="the copter lost (default 2)")
    br.add_argument(
        "--after", type=float, default=200.0, help="seconds into its flight (default 200)"
    )
    br.add_argument("--speedup", type=float, default=5.0, help="simulated time factor (default 5)")
    br.add_argument("--repeats", type=int, default=3, help="fields, one run each (default 3)")
    br.add_argument("--seed", type=int, default=2024)
    br.set_defaults(func=_cmd_bench_replan)
    bl = bsub.add_parser(
        "link", help="uploads through lossy, duplicating, reordering links (issue 10's targets)"
    )
    bl.add_argument("--rates", default="0,10,20,30,40", help="loss per cent, both ways")
    bl.add_argument("--repeats", type=int, default=3, help="seeds per rate (default 3)")
    bl.add_argument("--vehicles", type=int, default=3, help="copters of the plan (default 3)")
    bl.add_argument("--scenario", help="the field to plan (default: the bundled Fig. 7 field)")
    bl.add_argument("--out", default="bench-out/link", help="where link.csv goes")
    bl.set_defaults(func=_cmd_bench_link)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code: int = args.func(args)
        return code
    except FtpgcsError as error:
        print(f"ftpgcs: error: {error}", file=sys.stderr)
        return error.exit_code
    except KeyboardInterrupt:
        print("ftpgcs: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
