"""Options that several commands share: the link, signing, re-planning and watching flags."""

from __future__ import annotations

import argparse

FIRMWARES = ("ardupilot", "px4")

ALGORITHM_NAMES = ("balanced", "ftpm", "ftpsa", "vrp")
"""--algorithm's choices: the names of ``ftpgcs.planning.solve.ALGORITHMS``."""

DEFAULT_ALGORITHM = "vrp"
"""--algorithm's default: ``ftpgcs.planning.solve.DEFAULT_ALGORITHM``.

Both are repeated here so that building the parser, which every command does, does not import
the planners (and SciPy with them); tests/test_cli.py holds them equal.
"""

DEFAULT_LOST_AFTER_S = 15.0
"""--lost-after's default: ``ftpgcs.telemetry.LOST_AFTER_S``, the re-planner's own.

Repeated here so that building the parser (``ftpgcs plan`` does every time) does not import
the watcher; tests/test_cli.py holds the two equal.
"""

DEFAULT_WIND_TOLERANCE_M_S = 3.0
"""--wind-tolerance's default: ``ftpgcs.telemetry.wind_watch.DEFAULT_WIND_TOLERANCE_M_S``,
repeated for the same reason; tests/test_wind_watch.py holds the two equal."""


def link_options(
    parser: argparse.ArgumentParser, flag: str, help_text: str, required: bool = False
) -> None:
    """The options of every command that uploads: where, which sysids, which client, start."""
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
        "--enforce-fence",
        action="store_true",
        help="set what each firmware needs to enforce the uploaded fence, read it back, and "
        "say what it will do on a breach",
    )
    parser.add_argument(
        "--connect-timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="how long to wait for each vehicle's HEARTBEAT (default 10 s)",
    )
    signing_option(parser)


def lost_after_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--lost-after",
        type=float,
        default=DEFAULT_LOST_AFTER_S,
        metavar="S",
        help="with re-planning: a copter silent this long is out "
        f"(default {DEFAULT_LOST_AFTER_S:g} s)",
    )


def wind_tolerance_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--wind-tolerance",
        type=float,
        default=DEFAULT_WIND_TOLERANCE_M_S,
        metavar="M_S",
        help="while watching: say when a copter's measured wind departs from the plan's by "
        f"more than this, as vectors (default {DEFAULT_WIND_TOLERANCE_M_S:g} m/s)",
    )


def replan_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--replan",
        action="store_true",
        help="with --watch: when a copter drops out (silent, landed away, RTL or LAND on its "
        "own), re-plan its sensors onto the others and upload their new missions in flight",
    )
    lost_after_option(parser)


def signing_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--signing-key",
        metavar="FILE",
        help="sign every message with the MAVLink 2 key in FILE (64 hex digits, mode 600) "
        "and ignore messages not signed with it",
    )
