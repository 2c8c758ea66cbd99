"""A flight replayed for the web map: a log directory's telemetry.tlog through a monitor again.

The messages are handed to a fresh ``Monitor`` on a clock set to their recorded times, with
the web feed subscribed and the re-plans of summary.json published when they happened: the
map's state goes through what the live page showed. After each round of the monitor's loop
the map's delta is kept as one frame; the page plays the frames (time slider, 1x-50x).
"""

from __future__ import annotations

import json
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ftpgcs.errors import InputError
from ftpgcs.link.connection import LinkUrl
from ftpgcs.link.fleet import VehicleTarget
from ftpgcs.link.transport import Message, mavlink
from ftpgcs.telemetry.events import Publisher, ReplanEvent
from ftpgcs.telemetry.monitor import TICK_S, Monitor
from ftpgcs.telemetry.plan_dir import load_plan
from ftpgcs.telemetry.web_feed import WebFeed
from ftpgcs.web.live import LiveMap

_LOG_LABEL = LinkUrl.parse("udpin:127.0.0.1:14550")
"""The replayed messages' link: a label only, nothing listens."""
_MAGIC_V1, _MAGIC_V2 = 0xFE, 0xFD


class _ReplayClock:
    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t


def tlog_messages(path: Path) -> Iterator[tuple[float, Message]]:
    """(Unix time, message) of each record of a .tlog (8-byte big-endian microseconds, then
    one MAVLink packet); a truncated last record (a killed monitor) ends it."""
    data = path.read_bytes()
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    at = 0
    while at + 8 + 3 <= len(data):
        (micros,) = struct.unpack_from(">Q", data, at)
        start = at + 8
        magic, length = data[start], data[start + 1]
        if magic == _MAGIC_V2:
            size = 12 + length + (13 if data[start + 2] & 0x01 else 0)
        elif magic == _MAGIC_V1:
            size = 8 + length
        else:
            raise InputError(f"{path}: not a .tlog (byte {start} starts no MAVLink packet)")
        packet = data[start : start + size]
        if len(packet) < size:
            return
        at = start + size
        for message in parser.parse_buffer(packet) or []:
            if message.get_type() != "BAD_DATA":
                yield micros / 1e6, message


def is_log_dir(path: Path) -> bool:
    return (path / "telemetry.tlog").is_file()


def replay_frames(log_dir: Path) -> list[list[Any]]:
    """The frames of the flight logged in ``log_dir``: [t_s, delta] of the map after each
    round of the monitor (t_s: seconds from the first message), the last one its end."""
    plan = load_plan(log_dir)
    summary_path = log_dir / "summary.json"
    summary = {}
    if summary_path.is_file():
        try:
            summary = json.loads(summary_path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as error:
            raise InputError(f"{summary_path}: unreadable ({error})") from None
    by_vehicle = {int(v["vehicle"]): int(v["sysid"]) for v in summary.get("vehicles", [])}
    targets = [
        VehicleTarget(v.vehicle, by_vehicle.get(v.vehicle, v.vehicle), _LOG_LABEL)
        for v in plan.vehicles
    ]
    messages = list(tlog_messages(log_dir / "telemetry.tlog"))
    if not messages:
        raise InputError(f"{log_dir}/telemetry.tlog: no message in it; nothing to replay")
    first_wall_s = messages[0][0]
    replans = sorted(
        (ReplanEvent.from_json(doc) for doc in summary.get("replan_events", [])),
        key=lambda e: e.at_wall_s,
    )
    clock = _ReplayClock()
    publisher = Publisher()
    live = LiveMap()
    frames: list[list[Any]] = []
    since = 0
    pending = iter(messages)
    upcoming = next(pending, None)
    out: dict[int, str] = {}

    def frame() -> None:
        nonlocal since
        delta = live.delta(since)
        since = delta["version"]
        frames.append([round(clock.t, 2), delta])

    def sleep(seconds: float) -> None:
        nonlocal upcoming
        frame()
        clock.t += seconds
        while upcoming is not None and upcoming[0] - first_wall_s <= clock.t:
            while replans and replans[0].at_wall_s <= upcoming[0]:
                _replanned(replans.pop(0))
            monitor.handle(upcoming[1], _LOG_LABEL)
            upcoming = next(pending, None)

    def _replanned(event: ReplanEvent) -> None:
        for vehicle, reason in zip(event.lost, event.reasons, strict=True):
            out[vehicle] = reason
        monitor.set_out(dict(out))
        publisher.publish(event)

    # The monitor's loop sleeps between rounds: here, that is where time moves on.
    monitor = Monitor(
        plan,
        targets,
        publisher=publisher,
        clock=clock,
        wall_clock=lambda: first_wall_s + clock.t,
        sleep=sleep,
    )
    publisher.subscribe(WebFeed(plan, live, monitor.states, [t.sysid for t in targets]))
    span_s = messages[-1][0] - first_wall_s
    monitor.run(timeout_s=span_s + 2 * TICK_S, view=False)
    frame()
    return frames


__all__ = ["is_log_dir", "replay_frames", "tlog_messages"]
