"""The ftpgcs command line: one module per command; every FtpgcsError becomes one line and an
exit status.

Each command's module declares its options and holds its handler, and imports what the
handler needs only when it runs: building the parser stays cheap, so that ``ftpgcs plan``
does not pay for the link, the watcher or the simulator it does not use.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from ftpgcs.cli import bench, check, demo, monitor, plan, report, signing, upload, view
from ftpgcs.errors import FtpgcsError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="ftpgcs",
        description="Plan a fleet of copters to collect a sensor network's data, "
        "and turn the plan into MAVLink missions.",
    )
    sub = parser.add_subparsers(dest="command", required=True)
    # The order of `ftpgcs --help`.
    plan.add_parser(sub)
    monitor.add_parser(sub)
    signing.add_parser(sub)
    demo.add_parsers(sub)
    report.add_parser(sub)
    view.add_parser(sub)
    upload.add_parser(sub)
    check.add_parser(sub)
    bench.add_parser(sub)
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


__all__ = ["build_parser", "main"]
