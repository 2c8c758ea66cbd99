"""Options that several commands share: the link, signing, re-planning and watching flags."""

from __future__ import annotations

import argparse
from collections.abc import Callable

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


DEFAULT_WEB_LINGER_S = 60.0


def _checked(check: Callable[[str], object]) -> Callable[[str], str]:
    """An argparse type that runs ``check`` (the web map's own reader) when the option is
    given: a bad --web or --web-token is refused with exit 2 before anything is planned."""

    def parse(text: str) -> str:
        from ftpgcs.errors import InputError

        try:
            check(text)
        except InputError as error:
            raise argparse.ArgumentTypeError(str(error)) from None
        return text

    return parse


def _web_bind(text: str) -> object:
    from ftpgcs.web.server import parse_bind  # only when --web is given

    return parse_bind(text)


def _web_token(text: str) -> object:
    from ftpgcs.web.server import read_token

    return read_token(text)


def _linger_s(text: str) -> float:
    try:
        seconds = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not seconds >= 0:
        raise argparse.ArgumentTypeError(f"{text}: must be >= 0 seconds")
    return seconds


def web_options(parser: argparse.ArgumentParser, linger: bool = True) -> None:
    """The live web map's options (ftpgcs.web): where it listens, who may see it, tiles."""
    parser.add_argument(
        "--web",
        nargs="?",
        const="",
        default=None,
        type=_checked(_web_bind),
        metavar="[HOST:]PORT",
        help="serve a live map of the fleet in the browser (alone: a free port on 127.0.0.1; "
        "another address needs the access token printed in the URL)",
    )
    parser.add_argument(
        "--web-token",
        type=_checked(_web_token),
        metavar="FILE",
        help="with --web: the access token in FILE (one line, >= 16 characters) instead of a "
        "generated one; asked for on any address",
    )
    if linger:
        parser.add_argument(
            "--web-linger",
            type=_linger_s,
            default=DEFAULT_WEB_LINGER_S,
            metavar="S",
            help="with --web: once the fleet has landed the page stays up this long with the "
            f"final state (default {DEFAULT_WEB_LINGER_S:g} s; Ctrl-C ends it sooner)",
        )
    parser.add_argument(
        "--tiles",
        metavar="URL",
        help="with --web: a map tile URL ({z}/{x}/{y}) drawn under the grid, when online",
    )
    parser.add_argument(
        "--tiles-attribution", default="", metavar="TEXT", help="the --tiles map's attribution"
    )
