"""The web map for a command: its --web options to a running server, the URL said, the linger.

``ftpgcs demo``, ``monitor``, ``plan --watch`` and ``view`` call ``start_web`` with their
parsed options (cli/options.py declares them) and, once the flight is over, ``linger``.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from typing import TextIO

from ftpgcs.errors import InputError
from ftpgcs.web.live import LiveMap
from ftpgcs.web.server import MapServer, parse_bind, read_token


def start_web(args: argparse.Namespace, out: TextIO | None = None) -> MapServer | None:
    """The map server ``--web`` asks for (None without it), serving, its URL printed."""
    bind = getattr(args, "web", None)
    if bind is None:
        return None
    out = out if out is not None else sys.stdout
    host, port = parse_bind(bind)
    token_file = getattr(args, "web_token", None)
    token = read_token(token_file) if token_file else None
    linger_s = getattr(args, "web_linger", 0.0)
    if linger_s is not None and not linger_s >= 0:
        raise InputError(f"--web-linger {linger_s:g}: must be >= 0 seconds")
    tiles = getattr(args, "tiles", None)
    live = LiveMap(tiles=tiles, tiles_attribution=getattr(args, "tiles_attribution", "") or "")
    server = MapServer(live, host, port, token=token)
    print(f"web map: {server.url} (read-only)", file=out, flush=True)
    return server


def linger(
    server: MapServer | None,
    seconds: float | None,
    out: TextIO | None = None,
    sleep: Callable[[float], None] = time.sleep,
) -> None:
    """Keep the page up with the final state for ``seconds`` (None: until Ctrl-C), then stop.

    Ctrl-C ends it sooner, quietly: the flight is over, nothing is lost.
    """
    if server is None:
        return
    out = out if out is not None else sys.stdout
    try:
        if seconds is None:
            print(f"web map: {server.url} until Ctrl-C", file=out, flush=True)
            while True:
                sleep(3600.0)
        elif seconds > 0:
            print(
                f"web map: {server.url} stays up {seconds:g} s with the final state "
                "(--web-linger; Ctrl-C ends it)",
                file=out,
                flush=True,
            )
            sleep(seconds)
    except KeyboardInterrupt:
        print("web map: stopped", file=out, flush=True)
    finally:
        server.close()


__all__ = ["linger", "start_web"]
