"""`ftpgcs demo` and `ftpgcs sim`: the whole job on simulated copters or SITL, and the
simulated fleet alone."""

from __future__ import annotations

import argparse

from ftpgcs.cli.options import (
    ALGORITHM_NAMES,
    DEFAULT_ALGORITHM,
    FIRMWARES,
    lost_after_option,
    web_options,
    wind_tolerance_option,
)


def add_parsers(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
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
        choices=FIRMWARES,
        help="missions for, and with sim flying like, this firmware (default ardupilot; with "
        "a SITL autopilot, that autopilot)",
    )
    demo.add_argument("--algorithm", default=DEFAULT_ALGORITHM, choices=ALGORITHM_NAMES)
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
    lost_after_option(demo)
    web_options(demo)
    wind_tolerance_option(demo)
    _wind_argument(
        demo,
        "our simulated copters fly in this wind, while the plan stays the "
        "scenario's (default: the scenario's [wind], still air without one)",
    )
    demo.set_defaults(func=run_demo)

    sim = sub.add_parser("sim", help="simulated copters on loopback, one MAVLink autopilot each")
    _sim_arguments(sim)
    sim.set_defaults(func=run_sim)


def _wind_argument(parser: argparse.ArgumentParser, what: str) -> None:
    parser.add_argument(
        "--wind", metavar="SPEED,FROM_DEG", help=f"{what}; e.g. 8,270: 8 m/s from the west"
    )


def _sim_arguments(parser: argparse.ArgumentParser) -> None:
    """The options ``ftpgcs.sim.fleet.run_sim`` reads (its docstring says what each does).

    Declared here, not beside ``run_sim``, so that building the parser imports no simulator."""
    parser.add_argument("--vehicles", type=int, default=1, metavar="M", help="copters (sysid 1..M)")
    parser.add_argument(
        "--home", required=True, metavar="LAT,LON,ALT", help="where they boot (alt AMSL, m)"
    )
    parser.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="URL",
        help="vehicle K's link, once per vehicle in order (default udpin:127.0.0.1:14560+K); "
        "or once as udpout:HOST:PORT for one ground-station port for all",
    )
    parser.add_argument(
        "--speedup", type=float, default=1.0, metavar="K", help="simulated time runs K x faster"
    )
    parser.add_argument("--firmware", default="ardupilot", choices=FIRMWARES)
    parser.add_argument(
        "--loss", type=float, default=0.0, metavar="P", help="drop each message with probability P"
    )
    parser.add_argument(
        "--mute-after",
        type=float,
        metavar="S",
        help="every vehicle falls silent after S simulated seconds (it flies on)",
    )
    parser.add_argument(
        "--mute-for",
        type=float,
        metavar="S",
        help="with --mute-after: the vehicles are heard again after S simulated seconds",
    )
    parser.add_argument("--seed", type=int, default=0, help="seed of the --loss draws")
    parser.add_argument(
        "--telemetry-hz",
        type=float,
        default=4.0,
        metavar="HZ",
        help="GLOBAL_POSITION_INT rate in simulated time (default 4)",
    )
    parser.add_argument(
        "--signing-key",
        metavar="FILE",
        help="require MAVLink 2 signing with the key in FILE (64 hex digits, mode 600), as "
        "ArduPilot does once a key is set: unsigned and wrongly signed messages are ignored",
    )
    _wind_argument(
        parser,
        "the copters fly in this wind and send their estimate of it (WIND, "
        "WIND_COV, at the rate asked); default still air",
    )


def run_demo(args: argparse.Namespace) -> int:
    from ftpgcs.demo import run_demo as demo

    return demo(args)


def run_sim(args: argparse.Namespace) -> int:
    from ftpgcs.sim.fleet import run_sim as sim

    return sim(args)
