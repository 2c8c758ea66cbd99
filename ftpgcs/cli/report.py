"""`ftpgcs report`: planned against flown, from the log directory of a watched flight."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ftpgcs.errors import FtpgcsError


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    rep = sub.add_parser("report", help="planned against flown, from a monitor's log dir")
    rep.add_argument("logdir", help="the directory ftpgcs monitor (or plan --watch) logged to")
    rep.set_defaults(func=run_report)


def run_report(args: argparse.Namespace) -> int:
    """``ftpgcs report LOGDIR``: prints the table, writes LOGDIR/report.json and
    LOGDIR/report.png.

    Exit status: 0 when every sensor's data was collected, 1 when not (they are named), 2 for
    a bad log directory (one line on stderr, as ``ftpgcs.cli.main`` prints errors).
    """
    from ftpgcs.telemetry.report import format_report, write_report

    try:
        log_dir = Path(args.logdir)
        report = write_report(log_dir)
    except FtpgcsError as error:
        print(f"ftpgcs: error: {error}", file=sys.stderr)
        return error.exit_code
    print(format_report(report))
    print(f"wrote {log_dir / 'report.json'} and {log_dir / 'report.png'}")
    return 0 if report.all_collected else 1
