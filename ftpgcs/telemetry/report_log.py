"""Reading a monitor's log directory for the report: the plan's copies, each vehicle's samples.

Besides the CSV samples, summary.json says how the log ended (cleanly, or why not) and what
re-plans happened in flight. A log the monitor did not end (killed, or stopped by a full
disk) is read up to its last complete row.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ftpgcs.errors import InputError
from ftpgcs.geodesy import LocalFrame
from ftpgcs.telemetry.events import ReplanEvent, clock_text
from ftpgcs.telemetry.logs import CSV_COLUMNS
from ftpgcs.telemetry.plan_dir import load_plan
from ftpgcs.telemetry.planned import PlannedFleet


@dataclass(frozen=True)
class Sample:
    """One row of vehicle-K.csv, as the report needs it."""

    wall_s: float
    mono_s: float
    boot_s: float | None
    lat_deg: float
    lon_deg: float
    alt_rel_m: float
    armed: bool
    in_air: bool


@dataclass(frozen=True)
class FlightLog:
    log_dir: Path
    plan: PlannedFleet
    samples: tuple[tuple[Sample, ...], ...]
    """Per vehicle, in plan order."""
    tracks_m: tuple[np.ndarray, ...]
    """Per vehicle, the samples' (east, north, up) metres as a (k, 3) array."""
    ended: str = "cleanly"
    """How the monitor ended the log: "cleanly", or why not (from summary.json)."""
    out: tuple[tuple[int, str], ...] = ()
    replans: tuple[str, ...] = ()
    """The re-plans in flight, from summary.json (``--replan``)."""
    events: tuple[ReplanEvent, ...] = ()
    """The same, as data."""


def _float(text: str, path: Path, line: int, column: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise InputError(f"{path}: line {line}: {column} {text!r} is not a number") from None
    if not math.isfinite(value):
        raise InputError(f"{path}: line {line}: {column} {text!r} is not finite")
    return value


def read_samples(path: Path) -> tuple[Sample, ...]:
    """The position samples of one vehicle-K.csv, as ``ftpgcs monitor`` wrote them."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(
            f"{path.parent}: no {path.name}; not a log written by ftpgcs monitor"
        ) from None
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(f"{path}: cannot read: {error}") from None
    rows = list(csv.reader(io.StringIO(text)))
    if not rows or tuple(rows[0]) != CSV_COLUMNS:
        raise InputError(f"{path}: line 1: expected the header {','.join(CSV_COLUMNS)}")
    col = {name: k for k, name in enumerate(CSV_COLUMNS)}
    samples = []
    for line, row in enumerate(rows[1:], start=2):
        if len(row) != len(CSV_COLUMNS):
            if line == len(rows) and len(row) < len(CSV_COLUMNS):
                break  # the last row cut short by an interrupted write
            raise InputError(f"{path}: line {line}: expected {len(CSV_COLUMNS)} fields")
        boot = row[col["boot_s"]]
        samples.append(
            Sample(
                wall_s=_float(row[col["wall_s"]], path, line, "wall_s"),
                mono_s=_float(row[col["mono_s"]], path, line, "mono_s"),
                boot_s=None if boot == "" else _float(boot, path, line, "boot_s"),
                lat_deg=_float(row[col["lat_deg"]], path, line, "lat_deg"),
                lon_deg=_float(row[col["lon_deg"]], path, line, "lon_deg"),
                alt_rel_m=_float(row[col["alt_rel_m"]], path, line, "alt_rel_m"),
                armed=row[col["armed"]] == "1",
                in_air=row[col["in_air"]] == "1",
            )
        )
    return tuple(samples)


def read_log(log_dir: Path) -> FlightLog:
    """A log directory: the plan's copies and every vehicle's samples; InputError if not one."""
    if not log_dir.is_dir():
        raise InputError(f"{log_dir}: not a directory (expected a log written by ftpgcs monitor)")
    plan = load_plan(log_dir)
    samples = tuple(read_samples(log_dir / f"vehicle-{v.vehicle}.csv") for v in plan.vehicles)
    tracks = tuple(_local(plan.frame, s) for s in samples)
    summary = log_dir / "summary.json"
    out, replans, events = _replans(summary)
    return FlightLog(log_dir, plan, samples, tracks, _how_it_ended(summary), out, replans, events)


def _replans(
    path: Path,
) -> tuple[tuple[tuple[int, str], ...], tuple[str, ...], tuple[ReplanEvent, ...]]:
    """summary.json's vehicles out of the mission, re-plan lines and events (none if it has
    none; the events alone are dropped from one too old or damaged to have them whole)."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
        out = tuple((int(v), str(why)) for v, why in doc.get("out", []))
        lines = tuple(str(line) for line in doc.get("replans", []))
    except (OSError, UnicodeDecodeError, ValueError, TypeError, AttributeError):
        return (), (), ()
    try:
        events = tuple(ReplanEvent.from_json(e) for e in doc.get("replan_events", []))
    except (KeyError, ValueError, TypeError, AttributeError, IndexError):
        events = ()
    return out, lines, events


def _how_it_ended(path: Path) -> str:
    """What summary.json says of the log's end: "cleanly", or why it ends early."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return "the monitor did not end it (no summary.json: killed, or the machine stopped)"
    except (OSError, UnicodeDecodeError, ValueError):
        return "its summary.json cannot be read"
    failure = doc.get("log_failure") if isinstance(doc, dict) else None
    if isinstance(failure, dict):
        what = "disk full" if failure.get("disk_full") else "a log write failed"
        at = failure.get("at_wall_s")
        when = f" at {clock_text(at)}" if isinstance(at, int | float) else ""
        return f"logging stopped early: {what}{when} ({failure.get('error', '?')})"
    if not isinstance(doc, dict):
        return "its summary.json cannot be read"
    if doc.get("interrupted"):
        return "the monitor was interrupted (Ctrl-C)"
    if doc.get("timed_out"):
        return "the monitor timed out"
    if doc.get("gave_up"):
        return "the monitor gave up waiting for silent vehicles"
    return "cleanly"


def _local(frame: LocalFrame, samples: Sequence[Sample]) -> np.ndarray:
    """(k, 3) east/north/up of the samples, converted one by one as the monitor did, so the
    numbers are the monitor's to the last bit (the CSV's east/north are rounded to mm)."""
    if not samples:
        return np.zeros((0, 3))
    points = []
    for s in samples:
        east, north, _ = frame.to_local(s.lat_deg, s.lon_deg)
        points.append((east, north, s.alt_rel_m))
    return np.array(points, dtype=float)
