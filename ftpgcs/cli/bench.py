"""`ftpgcs bench ...`: the benchmarks run on demand (paper, compare, make-suite, sitl,
scale, replan, link, wind, sorties)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ftpgcs.errors import InputError


def _progress(line: str) -> None:
    """A benchmark's progress line, on stderr as it comes."""
    print(line, file=sys.stderr, flush=True)


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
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
    bp.set_defaults(func=run_paper)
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
    bc.set_defaults(func=run_compare)
    bm = bsub.add_parser("make-suite", help="regenerate the seeded suite of bench compare")
    bm.add_argument("--out", metavar="DIR", help="where to write it (default: missions/bench/)")
    bm.add_argument("--seed", type=int, help="another suite's seed (default: the committed one)")
    bm.set_defaults(func=run_make_suite)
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
    bs.set_defaults(func=run_sitl)
    bsc = bsub.add_parser(
        "scale",
        help="planning time and memory on fields of growing size, and the whole ftpgcs plan's "
        "time (issues 9 and 19's targets)",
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
    bsc.add_argument(
        "--no-command",
        dest="command",
        action="store_false",
        help="time the planner only, not the whole ftpgcs plan command beside it",
    )
    bsc.set_defaults(func=run_scale)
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
    br.set_defaults(func=run_replan)
    bl = bsub.add_parser(
        "link", help="uploads through lossy, duplicating, reordering links (issue 10's targets)"
    )
    bl.add_argument("--rates", default="0,10,20,30,40", help="loss per cent, both ways")
    bl.add_argument("--repeats", type=int, default=3, help="seeds per rate (default 3)")
    bl.add_argument("--vehicles", type=int, default=3, help="copters of the plan (default 3)")
    bl.add_argument("--scenario", help="the field to plan (default: the bundled Fig. 7 field)")
    bl.add_argument("--out", default="bench-out/link", help="where link.csv goes")
    bl.set_defaults(func=run_link)
    bw = bsub.add_parser(
        "wind",
        help="the wind-aware plan against the still-air plan, both flown in a wind (issue 20)",
    )
    bw.add_argument(
        "--cases", default="40:3", help="N:M fields, comma-separated, as bench scale (default 40:3)"
    )
    bw.add_argument("--fields", type=int, default=6, help="seeded fields per case (default 6)")
    bw.add_argument("--seed", type=int, default=2024)
    bw.add_argument("--wind", type=float, default=10.0, help="wind speed, m/s (default 10)")
    bw.add_argument(
        "--directions",
        default="0,90,180,270",
        help="where the wind blows from, degrees, comma-separated (default 0,90,180,270)",
    )
    bw.add_argument(
        "--max-airspeed",
        type=float,
        metavar="M_S",
        help="fly an airframe with this airspeed cap (default: ArduCopter's 10.3 m/s)",
    )
    bw.add_argument(
        "--endurance", type=float, default=1500.0, help="endurance to check, s (default 1500)"
    )
    bw.add_argument("--json", metavar="FILE", help="also write the results as JSON here")
    bw.set_defaults(func=run_wind)
    bt = bsub.add_parser(
        "terrain",
        help="what a DEM adds to planning time, and what a flat plan loses on hills (issue 21)",
    )
    bt.add_argument(
        "--sizes", default="1000,10000", help="sensors per timed field (default 1000,10000)"
    )
    bt.add_argument("--repeats", type=int, default=3, help="runs per timing, median (default 3)")
    bt.add_argument("--fields", type=int, default=6, help="steep fields for the loss (default 6)")
    bt.add_argument("--seed", type=int, default=2024)
    bt.set_defaults(func=run_terrain)
    bso = bsub.add_parser(
        "sorties",
        help="campaigns of sorties on seeded fields: end against bounds and the split (issue 22)",
    )
    bso.add_argument(
        "--cases",
        default="200:3,200:10,200:100,1000:3,1000:10,1000:100",
        help="N:M fields, comma-separated (default 200 and 1,000 sensors, 3, 10, 100 copters)",
    )
    bso.add_argument("--endurance", type=float, default=1200.0, help="battery, s (default 1200)")
    bso.add_argument("--swap", type=float, default=180.0, help="battery swap, s (default 180)")
    bso.add_argument("--seed", type=int, default=2024)
    bso.set_defaults(func=run_sorties)
    bweb = bsub.add_parser(
        "web", help="the web map at scale in headless chromium: render time, server CPU"
    )
    bweb.add_argument("--sensors", type=int, default=10_000, help="default 10000")
    bweb.add_argument("--vehicles", type=int, default=100, help="default 100")
    bweb.add_argument(
        "--seconds", type=float, default=20.0, help="how long the fleet streams (default 20)"
    )
    bweb.set_defaults(func=run_web)


def run_paper(args: argparse.Namespace) -> int:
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


def run_compare(args: argparse.Namespace) -> int:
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


def run_make_suite(args: argparse.Namespace) -> int:
    from ftpgcs.bench import suite

    out = Path(args.out) if args.out else suite.default_suite_dir()
    seed = suite.SUITE_SEED if args.seed is None else args.seed
    written = suite.make_suite(out, seed=seed)
    print(f"wrote {len(written)} files to {out}/")
    return 0


def run_sitl(args: argparse.Namespace) -> int:
    from ftpgcs.bench import sitl
    from ftpgcs.mission import Firmware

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


def run_link(args: argparse.Namespace) -> int:
    from ftpgcs.bench import link

    rows, csv_path = link.run(
        Path(args.scenario) if args.scenario else None,
        Path(args.out),
        vehicles=args.vehicles,
        rates=link.parse_rates(args.rates),
        repeats=args.repeats,
        progress=_progress,
    )
    print(link.format_table(link.summarise(rows)))
    print(f"wrote {csv_path}")
    for why in link.failures(rows):
        print(f"FAIL: {why}")
    return 1 if link.failures(rows) else 0


def run_replan(args: argparse.Namespace) -> int:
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


def run_scale(args: argparse.Namespace) -> int:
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
        progress=_progress,
        command=args.command,
    )
    print(scale.format_table(rows))
    if args.out:
        print(f"wrote {scale.write_csv(rows, Path(args.out) / 'scale.csv')}")
    return 0


def run_wind(args: argparse.Namespace) -> int:
    from ftpgcs.bench import scale, wind

    try:
        directions = [float(d) for d in args.directions.split(",") if d.strip()]
    except ValueError:
        raise InputError(f"--directions {args.directions!r}: give degrees, e.g. 0,90") from None
    if args.endurance <= 0:
        raise InputError(f"--endurance {args.endurance:g}: must be > 0")
    if args.max_airspeed is not None and args.max_airspeed <= 0:
        raise InputError(f"--max-airspeed {args.max_airspeed:g}: must be > 0")
    benches = []
    for case in scale.parse_cases(args.cases):
        bench = wind.run(
            case,
            args.fields,
            args.seed,
            directions,
            args.wind,
            args.max_airspeed,
            args.endurance,
            progress=_progress,
        )
        print(wind.format_table(bench))
        benches.append(bench)
    if args.json:
        print(f"wrote {wind.write_json(benches, Path(args.json))}")
    return 0


def run_terrain(args: argparse.Namespace) -> int:
    from ftpgcs.bench import terrain

    try:
        sizes = [int(n) for n in args.sizes.split(",") if n.strip()]
    except ValueError:
        raise InputError(f"--sizes {args.sizes!r}: give sensor counts, e.g. 1000,10000") from None
    if any(n < 1 for n in sizes) or args.repeats < 1 or args.fields < 0:
        raise InputError("bench terrain: --sizes and --repeats >= 1, --fields >= 0")

    if args.fields:
        print(
            terrain.format_losses(
                terrain.loss_rows(args.fields, seed=args.seed, progress=_progress)
            )
        )
    if sizes:
        rows = terrain.time_rows(sizes, args.repeats, args.seed, progress=_progress)
        print(terrain.format_times(rows))
    return 0


def run_web(args: argparse.Namespace) -> int:
    from ftpgcs.web.bench import run_web_bench

    if args.sensors < 1 or args.vehicles < 1 or not args.seconds > 0:
        raise InputError("bench web: --sensors and --vehicles >= 1, --seconds > 0")
    print("\n".join(run_web_bench(args.sensors, args.vehicles, args.seconds).lines()))
    return 0


def run_sorties(args: argparse.Namespace) -> int:
    from ftpgcs.bench import scale, sorties

    if not args.endurance > 0:
        raise InputError(f"--endurance {args.endurance:g}: must be > 0")
    if not args.swap >= 0:
        raise InputError(f"--swap {args.swap:g}: must be >= 0")
    rows = sorties.run(
        scale.parse_cases(args.cases),
        args.seed,
        args.endurance,
        args.swap,
        progress=_progress,
    )
    print(sorties.format_table(rows))
    return 0
