"""`ftpgcs monitor`: watch the fleet fly the missions a plan directory holds, and log it."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ftpgcs.cli.options import replan_options, signing_option, web_options, wind_tolerance_option
from ftpgcs.errors import FtpgcsError, InputError


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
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
    signing_option(mon)
    replan_options(mon)
    wind_tolerance_option(mon)
    web_options(mon)
    mon.set_defaults(func=run_monitor)


def run_monitor(args: argparse.Namespace) -> int:
    """``ftpgcs monitor --plan DIR URL... [--sysids 1,2] [--log DIR] [--timeout S]``.

    Exit status: 0 when every vehicle with a mission has landed and disarmed (with
    ``--replan``: every vehicle still in the mission, and every sensor's data on one landed at
    the base); 3 on timeout, when a vehicle went silent and never came back (the summary
    names it), or when data stays uncollected; 130 on Ctrl-C;
    2 for bad input, among it a log directory that cannot be written or lacks the room the
    flight needs (checked before the links are opened). Logs that stopped in flight (a full
    disk) leave the status as the flight's, and the summary says "log incomplete".
    An FtpgcsError is printed as one line, as ``ftpgcs.cli.main`` does.
    """
    from ftpgcs.link.fleet import FleetLinks, fleet_targets, parse_sysids
    from ftpgcs.link.signing import signing_key_option
    from ftpgcs.telemetry.logs import check_plan_log_dir, default_log_dir
    from ftpgcs.telemetry.plan_dir import default_timeout_s, load_plan
    from ftpgcs.telemetry.session import open_monitor
    from ftpgcs.telemetry.wind_watch import check_wind_tolerance
    from ftpgcs.web.serve import linger, start_web

    try:
        plan_dir = Path(args.plan)
        plan = load_plan(plan_dir)
        targets = fleet_targets(args.urls, len(plan.vehicles), parse_sysids(args.sysids))
        log_dir = Path(args.log) if args.log else default_log_dir(plan_dir)
        timeout_s = args.timeout if args.timeout is not None else default_timeout_s(plan)
        if timeout_s <= 0:
            raise InputError(f"--timeout {timeout_s:g}: must be > 0 seconds")
        wind_tolerance_m_s = check_wind_tolerance(args.wind_tolerance)
        check_plan_log_dir(log_dir, plan)  # before a link is opened
        signing = signing_key_option(getattr(args, "signing_key", None))
        web = start_web(args)  # the live map (--web), its URL said before the links open
        with FleetLinks(targets, signing=signing) as links:
            lost_after_s = args.lost_after if getattr(args, "replan", False) else None
            monitor = open_monitor(
                plan_dir,
                targets,
                links,
                log_dir,
                plan=plan,
                lost_after_s=lost_after_s,
                wind_tolerance_m_s=wind_tolerance_m_s,
                web=None if web is None else web.live,
            )
            where = ", ".join(f"{t.vehicle}: sysid {t.sysid} on {t.url}" for t in targets)
            print(
                f"monitoring {len(targets)} vehicles ({where}); logging to {log_dir}/; "
                f"timeout {timeout_s:.0f} s; Ctrl-C ends",
                flush=True,
            )
            summary = monitor.run(timeout_s, view=True)
        linger(web, getattr(args, "web_linger", None))
        return summary.exit_code
    except FtpgcsError as error:
        print(f"ftpgcs: error: {error}", file=sys.stderr)
        return error.exit_code
