"""The fleet monitor: each vehicle's messages to its state and its logs, until the fleet has landed.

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
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import errno
import functools
import json
import math
import os
import shutil
import struct
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

from ftpgcs.errors import FtpgcsError, InputError, LinkError
from ftpgcs.formats.plan_json import read_plan
from ftpgcs.formats.waypoints import e7_text, read_waypoints
from ftpgcs.link.connection import LinkUrl
from ftpgcs.link.fleet import FleetLinks, VehicleTarget, fleet_targets, parse_sysids
from ftpgcs.link.signing import signing_key_option
from ftpgcs.link.transport import AUTOPILOT_COMPID, Clock, Message, MonotonicClock, encoder, mavlink
from ftpgcs.mission import Firmware
from ftpgcs.scenario import load_scenario
from ftpgcs.telemetry.state import (
    HANDLED_TYPES,
    SILENT_S,
    LinkGap,
    PlannedFleet,
    PlannedVehicle,
    VehicleSnapshot,
    VehicleState,
    collected_sensors,
    fleet_data,
)
from ftpgcs.telemetry.view import LiveView, flown_text

if TYPE_CHECKING:
    from ftpgcs.telemetry.replanning import InFlightReplanner, ReplanEvent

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
TICK_S = 0.5
GIVE_UP_SILENT_S = 60.0
"""``run`` stops waiting once every vehicle still to land has been silent (or never heard)
this long: a vehicle that will not speak again cannot land in the log either. While another
vehicle still flies, a lost one is waited for (it may come back), and the others followed."""
LAND_LOG_GRACE_S = 3.0
"""Once a vehicle has landed and disarmed, how long ``run`` waits for a position that shows it
on the ground, so that its CSV, and the report read from it, end there."""
TIMEOUT_MARGIN_S = 300.0
"""The default timeout: twice the longest planned mission, plus this for starting up."""
LOG_BYTES_PER_VEHICLE_S = 10_000
"""Log space per vehicle and second of flight, generously: measured on our simulated copters,
about 4 kB/s (jsonl 2.6, csv 0.5, tlog 0.5); an autopilot that streams more than we ask for
fills the tlog faster."""
LOG_RESERVE_BYTES = 5_000_000
"""Room left over besides the flight's logs: summary.json, the report, and the disk's other
writers."""

# What the monitor asks each autopilot to send, as (message id, Hz). ArduPilot sends its
# telemetry streams only at the rates a ground station asks for (or its SRn_ parameters
# set); PX4 streams these already, and the request does it no harm.
STREAM_RATES_HZ = (
    (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 4.0),
    (mavlink.MAVLINK_MSG_ID_MISSION_CURRENT, 1.0),
    (mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 1.0),
    (mavlink.MAVLINK_MSG_ID_SYS_STATUS, 1.0),
    (mavlink.MAVLINK_MSG_ID_BATTERY_STATUS, 0.5),
)

# --- The plan directory ------------------------------------------------------------------------

PLAN_FILES = ("plan.json", "scenario.toml")


def load_plan(plan_dir: Path) -> PlannedFleet:
    """Read what ``ftpgcs plan --out DIR`` wrote (or a log directory's copies of it)."""
    if not plan_dir.is_dir():
        raise InputError(f"{plan_dir}: not a directory (expected a plan written by ftpgcs plan)")
    for name in PLAN_FILES:
        if not (plan_dir / name).is_file():
            raise InputError(f"{plan_dir}: no {name}; is this a directory written by ftpgcs plan?")
    scenario = load_scenario(plan_dir / "scenario.toml")
    plan_path = plan_dir / "plan.json"
    plan = read_plan(plan_path, scenario.problem)
    # read_plan gives the plan itself; the missions' times as written and the firmware are
    # beside it in the same document.
    doc = json.loads(plan_path.read_text(encoding="utf-8"))
    try:
        firmware = Firmware(doc.get("firmware") or Firmware.ARDUPILOT)
    except ValueError:
        raise InputError(f"{plan_path}: unknown firmware {doc.get('firmware')!r}") from None
    vehicles = []
    for k, (entry, planned) in enumerate(zip(doc["vehicles"], plan.vehicles, strict=True), 1):
        path = plan_dir / f"vehicle-{k}.waypoints"
        if not path.is_file():
            raise InputError(f"{plan_dir}: no {path.name} for vehicle {k} of {len(plan.vehicles)}")
        mission = read_waypoints(path, firmware, k)
        # The paper model's time, and the expected one as the firmware flies it (braking,
        # take-off, landing), which flown time is compared with; an older plan lacks it.
        paper_s = _seconds(entry, "mission_time_s", plan_path, k)
        planned_s = planned.predicted_time_s if paper_s is None else paper_s
        expected_s = _seconds(entry, "expected_flight_time_s", plan_path, k)
        sensors = [i for i, amount in planned.collected.items() if amount > 0]
        vehicles.append(
            PlannedVehicle.from_mission(mission, scenario.frame, planned_s, sensors, expected_s)
        )
    return PlannedFleet(scenario, plan, firmware, tuple(vehicles))


def _seconds(entry: dict[str, Any], key: str, path: Path, vehicle: int) -> float | None:
    """plan.json vehicle ``key`` in seconds; None when absent; InputError when not a time."""
    value = entry.get(key)
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or not value >= 0.0:
        raise InputError(f"{path}: vehicle {vehicle}: {key} {value!r} is not a time in seconds")
    if not math.isfinite(value):
        raise InputError(f"{path}: vehicle {vehicle}: {key} {value!r} is not finite")
    return float(value)


def default_timeout_s(plan: PlannedFleet) -> float:
    longest = max(
        (max(v.planned_time_s, v.expected_time_s or 0.0) for v in plan.vehicles), default=0.0
    )
    return 2.0 * longest + TIMEOUT_MARGIN_S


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


# --- Summary -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class SilentGap:
    """A vehicle's silence on the link, after which it was heard again."""

    from_wall_s: float
    """Unix time it was last heard before the silence."""
    seconds: float


@dataclass(frozen=True)
class VehicleSummary:
    vehicle: int
    sysid: int
    counts: bool
    """False: an empty mission, which need not fly."""
    heard: bool
    planned_s: float
    """The mission's time in the paper's constant-speed model (plan.json mission_time_s)."""
    flown_s: float
    items_done: int
    items_total: int
    reached: int
    """Distinct MISSION_ITEM_REACHED reports."""
    landed: bool
    """Landed and disarmed after having flown."""
    silent_s: float | None
    """Silent this long when the monitor ended (None: never heard)."""
    mode: str
    phase: str
    sensors: tuple[str, ...]
    """Ids of the sensors complete with a share from this vehicle."""
    expected_s: float | None = None
    """The expected flight time as the firmware flies it (plan.json expected_flight_time_s),
    which ``flown_s`` is compared with; None for a plan without it (then: ``planned_s``)."""
    lost: bool = False
    """Lost (silent longer than the monitor's threshold) when the monitor ended."""
    gaps: tuple[SilentGap, ...] = ()
    """Silences it came back from."""
    data_kept: bool = True
    """Whether its data counts (state.data_kept): False for a vehicle out of the mission
    that did not land at the base."""


@dataclass(frozen=True)
class LogFailure:
    """The write that stopped the logs: nothing was logged after ``at_wall_s``."""

    at_wall_s: float
    at_s: float
    """The monitor's clock then."""
    file: str
    error: str
    disk_full: bool

    @property
    def what(self) -> str:
        """'disk full at 12:03:41'."""
        kind = "disk full" if self.disk_full else "a log write failed"
        return f"{kind} at {clock_text(self.at_wall_s)}"

    @property
    def why(self) -> str:
        """'vehicle-1.csv: No space left on device'."""
        return f"{self.file}: {self.error}"


def clock_text(wall_s: float) -> str:
    """Local time of day, as a user reads it beside a clock."""
    return time.strftime("%H:%M:%S", time.localtime(wall_s))


@dataclass(frozen=True)
class MonitorSummary:
    vehicles: tuple[VehicleSummary, ...]
    sensor_ids: tuple[str, ...]
    fraction: tuple[float, ...]
    """Each sensor's estimated collected fraction (capped at 1), over the fleet."""
    collected: tuple[str, ...]
    missing: tuple[str, ...]
    all_landed: bool
    timed_out: bool
    interrupted: bool
    gave_up: bool
    """Ended because every vehicle still to land had gone silent for GIVE_UP_SILENT_S."""
    silent: tuple[int, ...]
    """Vehicles (1-based) that were to fly, have not landed, and are silent or never heard."""
    log_dir: str
    elapsed_s: float
    errors: tuple[str, ...] = ()
    """Messages the monitor could not take (it carried on)."""
    log_failure: LogFailure | None = None
    """Why the logs stop early (None: they are complete)."""
    unlogged_s: float = 0.0
    """Seconds from the log failure to the monitor's end: heard but not logged."""
    replanning: bool = False
    """Whether vehicles out of the mission were re-planned for (``--replan``)."""
    out: tuple[tuple[int, str], ...] = ()
    """Vehicles declared out of the mission, and why; their data is not counted."""
    replans: tuple[str, ...] = ()
    """What each re-plan did, as said on screen."""
    replan_events: tuple[ReplanEvent, ...] = ()
    """The same, as data: when, where the lost were, the new tracks and times."""

    @property
    def exit_code(self) -> int:
        """0 when every vehicle that was to fly has landed; 130 on Ctrl-C; 3 otherwise.

        With re-planning, 0 needs every sensor's data on a vehicle landed at the base too
        (the vehicles out of the mission need not land).

        A log that stopped early (a full disk) does not change it: the status says how the
        flight ended, which is what a user acts on; the summary says the log is incomplete.
        """
        if self.all_landed and not (self.replanning and self.missing):
            return 0
        if self.interrupted:
            return 130
        return 3


def format_summary(summary: MonitorSummary) -> str:
    lines = []
    if summary.interrupted:
        ending = "interrupted"
    elif summary.all_landed:
        ending = (
            "every vehicle has landed"
            if not summary.out
            else "every vehicle still in the mission has landed"
        )
    elif summary.timed_out:
        ending = "timed out"
    elif summary.gave_up:
        ending = "gave up waiting for silent vehicles"
    else:
        ending = "not every vehicle has landed"
    lines.append(f"monitor ended after {summary.elapsed_s:.0f} s: {ending}")
    lines.extend(summary.replans)
    out = dict(summary.out)
    for v in summary.vehicles:
        head = f"vehicle {v.vehicle} (sysid {v.sysid}): "
        if v.vehicle in out:
            fate = "landed at the base with its data" if v.data_kept else "its data is lost with it"
            lines.append(head + f"out of the mission ({out[v.vehicle]}); {fate}")
            continue
        if not v.counts:
            lines.append(head + "empty mission, not flown")
            continue
        if not v.heard:
            lines.append(head + "never heard")
            continue
        times = flown_text(
            v.flown_s, v.expected_s, v.planned_s, landed=v.landed, decimals=1, note=True
        )
        state = "landed" if v.landed else f"not landed ({v.phase}, {v.mode or 'no mode'})"
        sensors = " ".join(v.sensors) if v.sensors else "none"
        silent = ""
        if v.lost and not v.landed:
            silent = f", silent for {v.silent_s or 0.0:.0f} s: lost"
        gaps = ""
        if v.gaps:
            each = ", ".join(f"{g.seconds:.0f} s from {clock_text(g.from_wall_s)}" for g in v.gaps)
            gaps = f"; link lost and found again: {each}"
        lines.append(
            head + f"{state}{silent}; {times}; items {v.items_done}/{v.items_total} done"
            f" ({v.reached} reported reached); sensors collected: {sensors}{gaps}"
        )
    n = len(summary.sensor_ids)
    if summary.missing:
        short = ", ".join(
            f"{i} ({summary.fraction[summary.sensor_ids.index(i)]:.0%})" for i in summary.missing
        )
        lines.append(f"sensors collected: {len(summary.collected)}/{n}; not yet: {short}")
    else:
        lines.append(f"sensors collected: all {n}")
    if summary.silent:
        which = ", ".join(str(k) for k in summary.silent)
        lines.append(f"silent or never heard, not landed: vehicle {which}")
    lines.extend(f"warning: {e}" for e in summary.errors)
    if summary.log_failure is not None:
        lines.append(
            f"log incomplete: {summary.log_failure.what}, {summary.unlogged_s:.0f} s not logged "
            f"({summary.log_failure.why})"
        )
    lines.append(f"log: {summary.log_dir}")
    return "\n".join(lines)


# --- The monitor -------------------------------------------------------------------------------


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


class Monitor:
    """Routes messages to each vehicle's state and logs; ``run`` waits for the fleet to land.

    ``handle`` is the listener each connection calls on its reader thread; everything it
    touches is behind one lock. The clocks and ``sleep`` are injected so that a test can run
    the whole loop on a fake clock.
    """

    def __init__(
        self,
        plan: PlannedFleet,
        targets: Sequence[VehicleTarget],
        log_dir: Path,
        *,
        plan_dir: Path | None = None,
        clock: Clock | None = None,
        wall_clock: Callable[[], float] = time.time,
        sleep: Callable[[float], None] = time.sleep,
        out: TextIO | None = None,
        silent_after_s: float = SILENT_S,
        give_up_silent_s: float = GIVE_UP_SILENT_S,
    ) -> None:
        if len(targets) != len(plan.vehicles):
            raise InputError(f"{len(targets)} link targets for {len(plan.vehicles)} vehicles")
        self.plan = plan
        self.targets = list(targets)
        self.log_dir = log_dir
        self._clock = clock or MonotonicClock()
        self._wall = wall_clock
        self._sleep = sleep
        self.out = out if out is not None else sys.stdout
        self.silent_after_s = silent_after_s
        self.give_up_silent_s = give_up_silent_s
        self._t0 = self._clock.now()
        self._wall0 = self._wall()
        self.log_failure: LogFailure | None = None
        self._failure_told = False
        self._lock = threading.Lock()
        self._closed = False
        self._links: FleetLinks | None = None
        self._requested: set[int] = set()
        self.replanner: InFlightReplanner | None = None
        self._out: dict[int, str] = {}
        self.errors: list[str] = []
        by_vehicle = {v.vehicle: v for v in plan.vehicles}
        self.states: dict[int, VehicleState] = {
            t.vehicle: VehicleState(
                by_vehicle[t.vehicle], plan.problem, plan.frame, t.sysid, silent_after_s
            )
            for t in self.targets
        }
        self._route: dict[tuple[LinkUrl, int], VehicleState] = {
            (t.url, t.sysid): self.states[t.vehicle] for t in self.targets
        }
        self._by_sysid: dict[int, VehicleState] = {}
        for t in self.targets:
            self._by_sysid.setdefault(t.sysid, self.states[t.vehicle])
        self._open_logs(plan_dir)
        self._last_flush = self.now()

    # -- files ----------------------------------------------------------------------------

    def _open_logs(self, plan_dir: Path | None) -> None:
        log_dir = self.log_dir
        if log_dir.exists() and not log_dir.is_dir():
            raise InputError(f"--log {log_dir}: exists and is not a directory")
        if (log_dir / "telemetry.tlog").exists() or any(log_dir.glob("vehicle-*.jsonl")):
            raise InputError(f"--log {log_dir}: already holds a flight log; give a new directory")
        try:
            log_dir.mkdir(parents=True, exist_ok=True)
            if plan_dir is not None:
                for name in (*PLAN_FILES, *(f"vehicle-{k}.waypoints" for k in self.states)):
                    if (plan_dir / name).is_file():
                        shutil.copyfile(plan_dir / name, log_dir / name)
            self._tlog = _LogFile(log_dir / "telemetry.tlog")
            self._logs: dict[int, _VehicleLog] = {}
            self._landed_at: dict[int, float] = {}
            for k in self.states:
                jsonl = _LogFile(log_dir / f"vehicle-{k}.jsonl")
                csv_file = _LogFile(log_dir / f"vehicle-{k}.csv")
                writer = csv.writer(csv_file, lineterminator="\n")
                writer.writerow(CSV_COLUMNS)
                csv_file.flush()
                self._logs[k] = _VehicleLog(jsonl, csv_file, writer)
        except OSError as error:
            raise InputError(f"--log {log_dir}: cannot write: {error}") from None

    def _files(self) -> list[_LogFile]:
        return [self._tlog, *(f for log in self._logs.values() for f in (log.jsonl, log.csv_file))]

    def flush(self) -> None:
        with self._lock:
            self._flush_locked()

    def _flush_locked(self) -> None:
        if self._closed or self.log_failure is not None:
            return
        for file in self._files():
            try:
                file.flush()
            except OSError as error:
                self._stop_logging(file, error)
                return
        self._last_flush = self.now()

    def _stop_logging(self, file: _LogFile, error: OSError) -> None:
        """Every log stops at the first failed write. On a full disk the others fail at their
        next write anyway; logs that all end at one moment say plainly what they hold."""
        self.log_failure = LogFailure(
            at_wall_s=self._wall(),
            at_s=self.now(),
            file=file.path.name,
            error=error.strerror or str(error),
            disk_full=error.errno in (errno.ENOSPC, errno.EDQUOT),
        )
        for other in self._files():
            other.drop()

    def _log_landing_rows(self) -> None:
        # The disarm that ends a flight may be the last thing heard, with no position after
        # it: a last row at the last position keeps it in the CSV (and the report).
        wall_s, now_s = self._wall(), self.now()
        for vehicle, log in self._logs.items():
            state = self.states[vehicle]
            current = (state.armed, state.in_air)
            if state.position is not None and log.last_row_state not in (None, current):
                log.csv.writerow(_csv_row(state, wall_s, now_s))
                log.last_row_state = current

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            if self.log_failure is None:
                self._log_landing_rows()
            self._flush_locked()
            self._closed = True

    # -- messages -------------------------------------------------------------------------

    def now(self) -> float:
        """Seconds since the monitor started, on its monotonic clock."""
        return self._clock.now() - self._t0

    def attach(self, links: FleetLinks) -> None:
        """Listen to every connection of ``links``; ask the vehicles for telemetry through them."""
        self._links = links
        for connection in links.connections():
            connection.add_listener(functools.partial(self.handle, url=connection.url))

    def handle(self, message: Message, url: LinkUrl | None = None) -> None:
        """Take one message heard on ``url`` (None: any link). Never raises: it runs on a
        connection's reader thread, which an exception would end."""
        try:
            self._handle(message, url)
        except Exception as error:  # a malformed message must not stop the monitor
            with self._lock:
                if len(self.errors) < 20:
                    kind = getattr(message, "get_type", lambda: type(message).__name__)()
                    self.errors.append(f"a {kind} message was not taken: {error!r}")

    def _handle(self, message: Message, url: LinkUrl | None) -> None:
        kind = message.get_type()
        with self._lock:
            if self._closed:
                return
            now_s = self.now()
            wall_s = self._wall()
            logging = self.log_failure is None
            if kind != "BAD_DATA" and logging:
                self._tlog.write(tlog_record(message, wall_s))
            if kind == "BAD_DATA" or message.get_srcComponent() != AUTOPILOT_COMPID:
                return
            sysid = message.get_srcSystem()
            state = self._by_sysid.get(sysid) if url is None else self._route.get((url, sysid))
            if state is None:
                return
            before = state.position
            state.handle(message, now_s)
            if not logging:
                return
            log = self._logs[state.vehicle]
            if kind in LOGGED_TYPES:
                log.jsonl.write(message_json(message, wall_s, now_s) + "\n")
            if kind == "GLOBAL_POSITION_INT" and state.position is not before:
                log.csv.writerow(_csv_row(state, wall_s, now_s))
                log.last_row_state = (state.armed, state.in_air)
            if now_s - self._last_flush >= FLUSH_EVERY_S:
                self._flush_locked()

    # -- the loop -------------------------------------------------------------------------

    def snapshots(self) -> list[VehicleSnapshot]:
        with self._lock:
            now_s = self.now()
            return [
                replace(state.snapshot(now_s), out=self._out.get(vehicle))
                for vehicle, state in self.states.items()
            ]

    def poll(self) -> bool:
        """One tick: flush, ask newly heard vehicles for telemetry; True once all have landed."""
        with self._lock:
            if self.now() - self._last_flush >= FLUSH_EVERY_S:
                self._flush_locked()
            heard = [t for t in self.targets if self.states[t.vehicle].heard]
        self._request_streams(heard)
        return self.all_landed()

    def all_landed(self) -> bool:
        """Every vehicle with a mission has landed and disarmed, and its log shows it: a
        position on the ground after the disarm, or LAND_LOG_GRACE_S of waiting for one."""
        with self._lock:
            now_s = self.now()
            done = True
            for vehicle, state in self.states.items():
                if state.planned.empty or vehicle in self._out:
                    continue
                if not state.landed_and_disarmed:
                    self._landed_at.pop(vehicle, None)
                    done = False
                    continue
                since = self._landed_at.setdefault(vehicle, now_s)
                logged = self._logs[vehicle].last_row_state == (False, False)
                if not logged and now_s - since < LAND_LOG_GRACE_S:
                    done = False
            return done

    def _waiting_for_silent(self) -> bool:
        """Every vehicle still to land has been silent for give_up_silent_s (or never heard)."""
        with self._lock:
            now_s = self.now()
            waiting = [
                s
                for v, s in self.states.items()
                if not s.planned.empty and not s.landed_and_disarmed and v not in self._out
            ]
            if not waiting:
                return False
            return all(
                now_s - (s.last_heard_s if s.last_heard_s is not None else 0.0)
                > self.give_up_silent_s
                for s in waiting
            )

    def set_out(self, out: dict[int, str]) -> None:
        """Vehicles out of the mission (the re-planner's word): not waited for, data not
        counted."""
        with self._lock:
            self._out = dict(out)

    def replace_mission(self, vehicle: int, planned: PlannedVehicle) -> None:
        """A new mission, uploaded in flight, for ``vehicle`` to be followed on."""
        with self._lock:
            self.states[vehicle].new_mission(planned)

    def _request_streams(self, targets: Sequence[VehicleTarget]) -> None:
        if self._links is None:
            return
        for target in targets:
            if target.vehicle in self._requested:
                continue
            self._requested.add(target.vehicle)
            link = self._links.link(target)
            for message_id, hz in STREAM_RATES_HZ:
                request = encoder.command_long_encode(
                    target.sysid,
                    AUTOPILOT_COMPID,
                    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                    0,
                    float(message_id),
                    1e6 / hz,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                )
                # Fire and forget: a vehicle that ignores it still streams at its own rates.
                with contextlib.suppress(LinkError):
                    link.send(request)

    def run(self, timeout_s: float | None, view: bool = True) -> MonitorSummary:
        """Until every vehicle with a mission has landed and disarmed, or ``timeout_s``.

        Prints the live view (with ``view``) and then the summary to ``out``; Ctrl-C ends it
        cleanly, with everything logged so far on disk and the summary marked interrupted.
        """
        live = LiveView(self.out, self.plan) if view else None
        if self.replanner is not None:
            self.replanner.say = live.notice if live is not None else self._say
        started = self.now()
        timed_out = interrupted = gave_up = False
        try:
            while True:
                done = self.poll()
                if self.replanner is not None:
                    self.replanner.tick(self)
                    done = self.all_landed()
                self._tell_log_failure(live)
                if live is not None:
                    live.update(self.snapshots(), self.now())
                if done:
                    break
                if timeout_s is not None and self.now() - started >= timeout_s:
                    timed_out = True
                    break
                if self._waiting_for_silent():
                    gave_up = True
                    break
                self._sleep(TICK_S)
        except KeyboardInterrupt:
            interrupted = True
        summary = self.finish(timed_out=timed_out, interrupted=interrupted, gave_up=gave_up)
        self._tell_log_failure(live)
        if live is not None:
            live.close(self.snapshots(), self.now())
        print(format_summary(summary), file=self.out, flush=True)
        return summary

    def _say(self, text: str) -> None:
        print(text, file=self.out, flush=True)

    def _tell_log_failure(self, live: LiveView | None) -> None:
        """Once, as soon as the loop sees it: what stopped being logged, and from when."""
        failure = self.log_failure
        if failure is None or self._failure_told:
            return
        self._failure_told = True
        text = (
            f"warning: logging stopped: {failure.what} ({failure.why}); nothing is logged "
            f"from then on in {self.log_dir}/; the fleet is still followed on screen"
        )
        if live is not None:
            live.notice(text)
        else:
            print(text, file=self.out, flush=True)

    def summary(
        self, *, timed_out: bool = False, interrupted: bool = False, gave_up: bool = False
    ) -> MonitorSummary:
        snaps = self.snapshots()
        with self._lock:
            out = dict(self._out)
        problem = self.plan.problem
        ids = tuple(s.id for s in problem.sensors)
        total = fleet_data(snaps, problem.n)
        done = set(collected_sensors(total, problem.data))
        fraction = tuple(float(min(1.0, t / v)) for t, v in zip(total, problem.data, strict=True))
        vehicles = []
        silent = []
        for snap in snaps:
            own = [i for i in sorted(done) if snap.collected[i] > 0.0]
            vehicles.append(
                VehicleSummary(
                    vehicle=snap.vehicle,
                    sysid=snap.sysid,
                    counts=snap.counts,
                    heard=snap.heard,
                    planned_s=snap.planned_s,
                    flown_s=snap.flown_s,
                    items_done=snap.items_done,
                    items_total=snap.items_total,
                    reached=len(snap.reached),
                    landed=snap.landed_and_disarmed,
                    silent_s=snap.silent_s,
                    mode=snap.mode,
                    phase=str(snap.phase),
                    sensors=tuple(ids[i] for i in own),
                    expected_s=snap.expected_s,
                    lost=snap.lost,
                    gaps=tuple(self._silent_gap(g) for g in snap.gaps),
                    data_kept=snap.data_kept,
                )
            )
            quiet = snap.silent_s is None or snap.lost
            if snap.counts and not snap.landed_and_disarmed and quiet:
                silent.append(snap.vehicle)
        with self._lock:
            errors = tuple(self.errors)
            failure = self.log_failure
        events = tuple(self.replanner.replans) if self.replanner is not None else ()
        return MonitorSummary(
            vehicles=tuple(vehicles),
            sensor_ids=ids,
            fraction=fraction,
            collected=tuple(ids[i] for i in sorted(done)),
            missing=tuple(ids[i] for i in range(problem.n) if i not in done),
            all_landed=self.all_landed(),
            timed_out=timed_out,
            interrupted=interrupted,
            gave_up=gave_up,
            silent=tuple(silent),
            log_dir=str(self.log_dir),
            elapsed_s=self.now(),
            errors=errors,
            log_failure=failure,
            unlogged_s=0.0 if failure is None else max(0.0, self.now() - failure.at_s),
            replanning=self.replanner is not None,
            out=tuple(sorted(out.items())),
            replans=tuple(line for event in events for line in event.lines()),
            replan_events=events,
        )

    def _silent_gap(self, gap: LinkGap) -> SilentGap:
        return SilentGap(self._wall0 + gap.from_s, gap.seconds)

    def finish(
        self, *, timed_out: bool = False, interrupted: bool = False, gave_up: bool = False
    ) -> MonitorSummary:
        """The summary; the logs closed and ``summary.json`` written beside them."""
        with self._lock:
            # Written before the summary is made, so that it knows whether they failed.
            if not self._closed and self.log_failure is None:
                self._log_landing_rows()
            self._flush_locked()
        summary = self.summary(timed_out=timed_out, interrupted=interrupted, gave_up=gave_up)
        self.close()
        with contextlib.suppress(OSError):
            text = json.dumps(asdict(summary), indent=1, allow_nan=False) + "\n"
            (self.log_dir / "summary.json").write_text(text, encoding="utf-8")
        return summary


def _csv_row(state: VehicleState, wall_s: float, mono_s: float) -> list[str]:
    p = state.position
    assert p is not None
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
        state.mode,
        str(int(state.armed)),
        str(int(state.in_air)),
        "" if state.current_seq is None else str(state.current_seq),
    ]


# --- The command line --------------------------------------------------------------------------


def open_monitor(
    plan_dir: Path,
    targets: Sequence[VehicleTarget],
    links: FleetLinks,
    log_dir: Path | None = None,
    *,
    plan: PlannedFleet | None = None,
    lost_after_s: float | None = None,
) -> Monitor:
    """A monitor for the plan in ``plan_dir``, listening on ``links`` from now on; with
    ``lost_after_s``, re-planning for copters that drop out (telemetry/replanning.py).

    For ``ftpgcs plan --upload ... --start --watch``: open it before starting the missions,
    so that it sees the take-off, then ``run`` it once they are started.
    """
    from ftpgcs.telemetry.replanning import InFlightReplanner

    plan = plan if plan is not None else load_plan(plan_dir)
    monitor = Monitor(plan, targets, log_dir or default_log_dir(plan_dir), plan_dir=plan_dir)
    monitor.attach(links)
    if lost_after_s is not None:
        if not lost_after_s > 0:
            raise InputError(f"--lost-after {lost_after_s:g}: must be > 0 seconds")
        monitor.replanner = InFlightReplanner(plan, links, targets, lost_after_s=lost_after_s)
    return monitor


def run_monitor(args: argparse.Namespace) -> int:
    """``ftpgcs monitor --plan DIR URL... [--sysids 1,2] [--log DIR] [--timeout S]``.

    The options it reads, for the parser in cli.py::

        m = sub.add_parser("monitor", help="watch the fleet fly its missions; log telemetry")
        m.add_argument("urls", nargs="+", metavar="URL",
                       help="link URL(s): once per vehicle in order, or once for all")
        m.add_argument("--plan", required=True, help="the directory ftpgcs plan wrote")
        m.add_argument("--sysids", help="system ids of the vehicles in order, e.g. 1,2,3")
        m.add_argument("--log", help="log directory (default: PLAN/flight-YYYYMMDD-HHMMSS)")
        m.add_argument("--timeout", type=float, help="seconds (default: 2 x longest + 300)")
        m.add_argument("--signing-key", metavar="FILE", help="sign with this MAVLink 2 key")
        m.set_defaults(func=run_monitor)

    Exit status: 0 when every vehicle with a mission has landed and disarmed (with
    ``--replan``: every vehicle still in the mission, and every sensor's data on one landed at
    the base); 3 on timeout, when a vehicle went silent and never came back (the summary
    names it), or when data stays uncollected; 130 on Ctrl-C;
    2 for bad input, among it a log directory that cannot be written or lacks the room the
    flight needs (checked before the links are opened). Logs that stopped in flight (a full
    disk) leave the status as the flight's, and the summary says "log incomplete".
    An FtpgcsError is printed as one line, as ``ftpgcs.cli.main`` does.
    """
    try:
        plan_dir = Path(args.plan)
        plan = load_plan(plan_dir)
        targets = fleet_targets(args.urls, len(plan.vehicles), parse_sysids(args.sysids))
        log_dir = Path(args.log) if args.log else default_log_dir(plan_dir)
        timeout_s = args.timeout if args.timeout is not None else default_timeout_s(plan)
        if timeout_s <= 0:
            raise InputError(f"--timeout {timeout_s:g}: must be > 0 seconds")
        check_plan_log_dir(log_dir, plan)  # before a link is opened
        signing = signing_key_option(getattr(args, "signing_key", None))
        with FleetLinks(targets, signing=signing) as links:
            lost_after_s = args.lost_after if getattr(args, "replan", False) else None
            monitor = open_monitor(
                plan_dir, targets, links, log_dir, plan=plan, lost_after_s=lost_after_s
            )
            where = ", ".join(f"{t.vehicle}: sysid {t.sysid} on {t.url}" for t in targets)
            print(
                f"monitoring {len(targets)} vehicles ({where}); logging to {log_dir}/; "
                f"timeout {timeout_s:.0f} s; Ctrl-C ends",
                flush=True,
            )
            summary = monitor.run(timeout_s, view=True)
        return summary.exit_code
    except FtpgcsError as error:
        print(f"ftpgcs: error: {error}", file=sys.stderr)
        return error.exit_code


__all__ = [
    "CSV_COLUMNS",
    "LOGGED_TYPES",
    "LogFailure",
    "Monitor",
    "MonitorSummary",
    "SilentGap",
    "VehicleSummary",
    "check_log_dir",
    "check_plan_log_dir",
    "clock_text",
    "default_log_dir",
    "default_timeout_s",
    "format_summary",
    "load_plan",
    "log_bytes_needed",
    "message_json",
    "open_monitor",
    "run_monitor",
]
