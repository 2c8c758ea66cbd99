"""`ftpgcs view DIR`: the web map of a plan directory (before flight) or a log one (replayed)."""

from __future__ import annotations

import argparse
from pathlib import Path

from ftpgcs.cli.options import web_options


def add_parser(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    view = sub.add_parser(
        "view",
        help="the web map of a plan directory, or of a flight's log directory replayed",
    )
    view.add_argument(
        "directory",
        metavar="DIR",
        help="what ftpgcs plan wrote, or a log directory ftpgcs monitor wrote (its flight is "
        "replayed with a time slider, 1x-50x)",
    )
    web_options(view, linger=False)
    view.set_defaults(func=run_view)


def run_view(args: argparse.Namespace) -> int:
    """Serve the map until Ctrl-C (then exit 0); 2 for a directory that is neither."""
    from ftpgcs.telemetry.plan_dir import load_plan
    from ftpgcs.web.replay import is_log_dir, replay_frames
    from ftpgcs.web.scene import scene
    from ftpgcs.web.serve import linger, start_web

    directory = Path(args.directory)
    if args.web is None:
        args.web = ""  # view always serves: by default on a free port of 127.0.0.1
    # Read before serving: a directory that is neither is one error, and nothing listens.
    if is_log_dir(directory):
        print(f"replaying the flight logged in {directory}/ ...", flush=True)
        frames = replay_frames(directory)
        what = f"the flight logged in {directory}/ ({frames[-1][0]:.0f} s), to replay"
        scene_doc = None
    else:
        plan = load_plan(directory)
        frames = []
        what = f"the plan in {directory}/: {plan.problem.n} sensors, {len(plan.vehicles)} vehicles"
        scene_doc = scene(plan)
    server = start_web(args)
    if server is None:
        return 0
    if scene_doc is not None:
        server.live.set_scene(scene_doc)
    else:
        server.live.set_replay(frames)
    print(f"showing {what}", flush=True)
    linger(server, None)
    return 0
