"""The flight's log files (JSONL, CSV, .tlog, summary.json), written by a monitor subscriber.

A log directory holds, per vehicle K (1-based, plan order):

- ``vehicle-K.jsonl``: one JSON object per message of the vehicle's autopilot that the
  monitor reads (the types in ``LOGGED_TYPES``):
  ``{"wall_s": 1752000000.123456, "mono_s": 12.345678, "sysid": 1, "compid": 1,
  "type": "GLOBAL_POSITION_INT", "fields": {"time_boot_ms": 1000, "lat": -353632620, ...}}``.
  ``wall_s`` is the Unix time, ``mono_s`` the ground station's monotonic clock from the
  monitor's start (neither runs faster in a sped-up simulation; the vehicle's own time is in
  the fields, e.g. ``time_boot_ms``). Fields are as pymavlink names them; NaN becomes null.
- ``vehicle-K.csv``: one row per GLOBAL_POSITION_INT, the columns of ``CSV_COLUMNS``:
  times (``boot_s`` is the vehicle's clock, empty when it gives none), lat/lon (7 decimals:
  exactly what was received), ``alt_rel_m`` (above home), east/north/up metres of the
  base, ground speed, and the vehicle's mode, armed (0/1), in_air (0/1) and mission seq then.

and for the whole fleet ``telemetry.tlog`` (every message heard on every link, the standard
format: 8-byte big-endian microseconds since 1970, then the packet), ``summary.json`` (what
``run`` returns, written when it ends), and copies of the plan's ``plan.json``,
``scenario.toml`` and ``vehicle-K.waypoints``, so that ``ftpgcs report LOGDIR`` needs nothing
else. Files are written every ``FLUSH_EVERY_S``, in whole lines (records): a Ctrl-C, a crash
or a SIGKILL leaves what was heard up to the last second.

The directory is checked before take-off (``check_log_dir``: writable, and room for the
flight). A write that fails in flight (a full disk) stops the logging, never the monitor: it
says once what stopped being logged and when, follows the fleet to the ground on screen, and
the summary says the log is incomplete; the exit status is that of the flight.

``FlightLogs`` is the subscriber (events.py) that writes them; the checks before take-off and
the record formats are plain functions, for ``ftpgcs plan --upload`` and the demo too.
"""

from __future__ import annotations

import csv
import errno
import json
import math
import os
import shutil
import struct
import tempfile
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from ftpgcs.errors import InputError
from ftpgcs.formats.waypoints import e7_text
from ftpgcs.link.transport import Message
from ftpgcs.telemetry.events import (
    Event,
    FleetEnding,
    LogFailure,
    MessageHeard,
    MonitorEnded,
    Notice,
    PositionFix,
    Tick,
)
from ftpgcs.telemetry.plan_dir import PLAN_FILES
from ftpgcs.telemetry.planned import PlannedFleet
from ftpgcs.telemetry.state import HANDLED_TYPES

# HANDLED_TYPES holds WIND and WIND_COV (the wind watch's), so the jsonl keeps them.
LOGGED_TYPES = HANDLED_TYPES | {"COMMAND_ACK", "MISSION_ACK", "HOME_POSITION"}
CSV_COLUMNS = (
    "wall_s",
    "mono_s",
    "boot_s",
    "lat_deg",
    "lon_deg",
    "alt_rel_m",
    "east_m",
    "north_m",
    "up_m",
    "speed_m_s",
    "mode",
    "armed",
    "in_air",
    "seq",
)
FLUSH_EVERY_S = 1.0
LOG_BYTES_PER_VEHICLE_S = 10_000
"""Log space per vehicle and second of flight, generously: measured on our simulated copters,
about 4 kB/s (jsonl 2.6, csv 0.5, tlog 0.5); an autopilot that streams more than we ask for
fills the tlog faster."""
LOG_RESERVE_BYTES = 5_000_000
"""Room left over besides the flight's logs: summary.json, the report, and the disk's other
writers."""


def default_log_dir(plan_dir: Path, wall_s: float | None = None) -> Path:
    stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(wall_s))
    path = plan_dir / f"flight-{stamp}"
    n = 2
    while path.exists():
        path = plan_dir / f"flight-{stamp}-{n}"
        n += 1
    return path


def log_bytes_needed(vehicles: int, flight_s: float) -> int:
    """The free space ``check_log_dir`` asks for: the logs of ``vehicles`` flying ``flight_s``
    (the longest mission's time), plus a reserve.

    >>> log_bytes_needed(2, 300.0)
    11000000
    """
    return LOG_RESERVE_BYTES + math.ceil(LOG_BYTES_PER_VEHICLE_S * vehicles * max(0.0, flight_s))


def _megabytes(n: int) -> str:
    return f"{n / 1e6:.1f} MB"


def check_log_dir(log_dir: Path, needed_bytes: int) -> None:
    """Before take-off: ``log_dir`` (or the directory it will be made in) can be written and
    has ``needed_bytes`` free; else InputError naming it, and saying how much is needed.

    Nothing is left behind: the directory is not made here, and the probe file is removed.
    """
    where = log_dir
    while not where.exists() and where.parent != where:
        where = where.parent
    if not where.is_dir():
        raise InputError(f"--log {log_dir}: {where} exists and is not a directory")
    try:
        fd, probe = tempfile.mkstemp(prefix=".ftpgcs-probe-", dir=where)
        try:
            os.write(fd, bytes(4096))
        finally:
            os.close(fd)
            os.unlink(probe)
    except OSError as error:
        raise InputError(
            f"--log {log_dir}: cannot write in {where}: {error.strerror or error}"
        ) from None
    free = shutil.disk_usage(where).free
    if free < needed_bytes:
        raise InputError(
            f"--log {log_dir}: {_megabytes(free)} free on its disk, the flight's logs need "
            f"about {_megabytes(needed_bytes)} ({LOG_BYTES_PER_VEHICLE_S // 1000} kB per vehicle "
            f"and second of the longest mission, plus {_megabytes(LOG_RESERVE_BYTES)}): free "
            "some space or give another --log"
        )


def check_plan_log_dir(log_dir: Path, plan: PlannedFleet) -> None:
    """``check_log_dir`` with the room ``plan``'s flight needs."""
    longest = max(
        (max(v.planned_time_s, v.expected_time_s or 0.0) for v in plan.vehicles), default=0.0
    )
    flying = sum(1 for v in plan.vehicles if not v.empty)
    check_log_dir(log_dir, log_bytes_needed(flying, longest))


def _json_value(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, bytes | bytearray):
        return bytes(value).decode("latin-1")
    if isinstance(value, list | tuple):
        return [_json_value(v) for v in value]
    return value


def tlog_record(message: Message, wall_s: float) -> bytes:
    """The standard .tlog record: 8-byte big-endian microseconds since 1970, then the packet."""
    return struct.pack(">Q", int(wall_s * 1e6)) + bytes(message.get_msgbuf())


def message_json(message: Message, wall_s: float, mono_s: float) -> str:
    fields = {k: _json_value(v) for k, v in message.to_dict().items() if k != "mavpackettype"}
    doc = {
        "wall_s": round(wall_s, 6),
        "mono_s": round(mono_s, 6),
        "sysid": int(message.get_srcSystem()),
        "compid": int(message.get_srcComponent()),
        "type": message.get_type(),
        "fields": fields,
    }
    return json.dumps(doc, allow_nan=False, separators=(",", ":"))


class _LogFile:
    """One log file, written only at ``flush`` and only in whole lines (tlog records).

    What is written in between waits here, not in a file buffer that the OS would get cut
    anywhere when it fills: a SIGKILL leaves complete lines up to the last flush. The file is
    opened for each flush, so that a write error is one ``OSError`` out of ``flush``.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self._pending: list[bytes] = []
        path.write_bytes(b"")  # made (or emptied) now: a directory we cannot write fails here

    def write(self, data: str | bytes) -> None:
        """Queue one or more whole lines (``csv.writer`` hands over one row per call)."""
        self._pending.append(data.encode("utf-8") if isinstance(data, str) else data)

    def flush(self) -> None:
        if not self._pending:
            return
        data = memoryview(b"".join(self._pending))
        self._pending.clear()
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
        try:
            while data:
                data = data[os.write(fd, data) :]
        finally:
            os.close(fd)

    def drop(self) -> None:
        self._pending.clear()


@dataclass
class _VehicleLog:
    jsonl: _LogFile
    csv_file: _LogFile
    csv: Any  # a csv.writer; the csv module's writer type is private
    last_row_state: tuple[bool, bool] | None = None
    """(armed, in_air) of the last CSV row written."""


def _csv_row(fix: PositionFix, wall_s: float, mono_s: float) -> list[str]:
    p = fix.position
    return [
        f"{wall_s:.6f}",
        repr(mono_s),
        "" if p.boot_s is None else f"{p.boot_s:.3f}",
        e7_text(p.lat_e7),
        e7_text(p.lon_e7),
        f"{p.alt_rel_m:.3f}",
        f"{p.east_m:.3f}",
        f"{p.north_m:.3f}",
        f"{p.up_m:.3f}",
        f"{p.speed_m_s:.2f}",
        fix.mode,
        str(int(fix.armed)),
        str(int(fix.in_air)),
        "" if fix.seq is None else str(fix.seq),
    ]


class FlightLogs:
    """The subscriber that writes a log directory (the files above) from the monitor's events.

    Made before the flight: the directory is made (InputError if it is not a directory, or
    already holds a flight log, or cannot be written) and the plan's files are copied. It
    flushes every FLUSH_EVERY_S of the monitor's clock; the first failed write stops every
    log, and is told (``LogFailure`` and a ``Notice``, through ``publish``) at the next round
    of the monitor's loop or at its end, on the loop's thread.
    """

    def __init__(
        self,
        log_dir: Path,
        vehicles: Iterable[int],
        publish: Callable[[Event], None],
        *,
        plan_dir: Path | None = None,
    ) -> None:
        self.log_dir = log_dir
        self._publish = publish
        vehicles = list(vehicles)
        if log_dir.exists() and not log_dir.is_dir():
            raise InputError(f"--log {log_dir}: exists and is not a directory")
        if (log_dir / "telemetry.tlog").exists() or any(log_dir.glob("vehicle-*.jsonl")):
            raise InputError(f"--log {log_dir}: already holds a flight log; give a new directory")
        try:
            log_dir.mkdir(parents=True, exist_ok=True)
            if plan_dir is not None:
                for name in (*PLAN_FILES, *(f"vehicle-{k}.waypoints" for k in vehicles)):
                    if (plan_dir / name).is_file():
                        shutil.copyfile(plan_dir / name, log_dir / name)
            self._tlog = _LogFile(log_dir / "telemetry.tlog")
            self._logs: dict[int, _VehicleLog] = {}
            for k in vehicles:
                jsonl = _LogFile(log_dir / f"vehicle-{k}.jsonl")
                csv_file = _LogFile(log_dir / f"vehicle-{k}.csv")
                writer = csv.writer(csv_file, lineterminator="\n")
                writer.writerow(CSV_COLUMNS)
                csv_file.flush()
                self._logs[k] = _VehicleLog(jsonl, csv_file, writer)
        except OSError as error:
            raise InputError(f"--log {log_dir}: cannot write: {error}") from None
        # Its own lock: messages come on the links' reader threads, rounds on the loop's.
        self._lock = threading.Lock()
        self._last_flush_s = 0.0
        self._closed = False
        self.failure: LogFailure | None = None
        self._told = False

    def on_event(self, event: Event) -> None:
        if isinstance(event, MessageHeard):
            self._message(event)
        elif isinstance(event, PositionFix):
            with self._lock:
                if self._logging():
                    self._row(event, event.wall_s, event.mono_s)
        elif isinstance(event, Tick):
            with self._lock:
                if event.at_s - self._last_flush_s >= FLUSH_EVERY_S:
                    self._flush(event.wall_s, event.at_s)
            self._tell()
        elif isinstance(event, FleetEnding):
            self._end(event)
            self._tell()
        elif isinstance(event, MonitorEnded):
            self._write_summary(event)

    def _logging(self) -> bool:
        return not self._closed and self.failure is None

    def _message(self, event: MessageHeard) -> None:
        message = event.message
        with self._lock:
            if not self._logging():
                return
            try:
                self._tlog.write(tlog_record(message, event.wall_s))
                if event.vehicle is not None and message.get_type() in LOGGED_TYPES:
                    line = message_json(message, event.wall_s, event.mono_s)
                    self._logs[event.vehicle].jsonl.write(line + "\n")
            except (TypeError, ValueError, AttributeError):
                pass  # a message that cannot be written down is left out, not the log
            if event.mono_s - self._last_flush_s >= FLUSH_EVERY_S:
                self._flush(event.wall_s, event.mono_s)

    def _row(self, fix: PositionFix, wall_s: float, mono_s: float) -> None:
        log = self._logs[fix.vehicle]
        log.csv.writerow(_csv_row(fix, wall_s, mono_s))
        log.last_row_state = (fix.armed, fix.in_air)

    def _files(self) -> list[_LogFile]:
        return [self._tlog, *(f for log in self._logs.values() for f in (log.jsonl, log.csv_file))]

    def _flush(self, wall_s: float, mono_s: float) -> None:
        if not self._logging():
            return
        for file in self._files():
            try:
                file.flush()
            except OSError as error:
                self._stop(file, error, wall_s, mono_s)
                return
        self._last_flush_s = mono_s

    def _stop(self, file: _LogFile, error: OSError, wall_s: float, mono_s: float) -> None:
        """Every log stops at the first failed write. On a full disk the others fail at their
        next write anyway; logs that all end at one moment say plainly what they hold."""
        self.failure = LogFailure(
            at_wall_s=wall_s,
            at_s=mono_s,
            file=file.path.name,
            error=error.strerror or str(error),
            disk_full=error.errno in (errno.ENOSPC, errno.EDQUOT),
        )
        for other in self._files():
            other.drop()

    def _end(self, event: FleetEnding) -> None:
        with self._lock:
            if self._logging():
                # The disarm that ends a flight may be the last thing heard, with no position
                # after it: a last row at the last position keeps it in the CSV (and report).
                for fix in event.last_fixes:
                    last = self._logs[fix.vehicle].last_row_state
                    if last not in (None, (fix.armed, fix.in_air)):
                        self._row(fix, event.wall_s, event.at_s)
            self._flush(event.wall_s, event.at_s)
            self._closed = True

    def _tell(self) -> None:
        """Once, on the loop's thread: what stopped being logged, and from when."""
        with self._lock:
            failure = self.failure
            if failure is None or self._told:
                return
            self._told = True
        # Outside the lock: the monitor takes its own lock to record it.
        self._publish(failure)
        self._publish(
            Notice(
                f"warning: logging stopped: {failure.what} ({failure.why}); nothing is logged "
                f"from then on in {self.log_dir}/; the fleet is still followed on screen"
            )
        )

    def _write_summary(self, event: MonitorEnded) -> None:
        try:
            text = json.dumps(asdict(event.summary), indent=1, allow_nan=False) + "\n"
            (self.log_dir / "summary.json").write_text(text, encoding="utf-8")
        except OSError:
            pass  # the summary is printed too; a full disk must not hide it


__all__ = [
    "CSV_COLUMNS",
    "FLUSH_EVERY_S",
    "LOGGED_TYPES",
    "FlightLogs",
    "check_log_dir",
    "check_plan_log_dir",
    "default_log_dir",
    "log_bytes_needed",
    "message_json",
    "tlog_record",
]
