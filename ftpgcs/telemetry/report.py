"""ftpgcs report LOGDIR: flown against expected time, and each sensor's data as the flight got it.

Flown time is compared with the expected flight time, the mission as the firmware flies it
(plan.json ``expected_flight_time_s``: corners, stops, its take-off and landing); the paper
model's time (``mission_time_s``, constant speeds) is given beside it. A plan that lacks the
expected time (an older one) is compared with the paper model, and says so.

A log the monitor did not end (killed, or stopped by a full disk) is read up to its last
complete row, and the report says where it ends: mid-flight, and why when summary.json
knows. Telemetry gaps (a link lost and found again) are named with when and how long; the
data estimate counts nothing over them (``MAX_GAP_S``).
"""

from __future__ import annotations

import argparse
import csv
import io
import itertools
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PatchCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch

from ftpgcs.errors import FtpgcsError, InputError
from ftpgcs.formats.atomic import write_bytes, write_text
from ftpgcs.formats.plot import track_points, vehicle_colour
from ftpgcs.geodesy import LocalFrame
from ftpgcs.telemetry.listener import CSV_COLUMNS, clock_text, load_plan
from ftpgcs.telemetry.replanning import ReplanEvent
from ftpgcs.telemetry.state import (
    LANDED_AWAY_M,
    MAX_GAP_S,
    DataTally,
    PlannedFleet,
    collected_sensors,
    data_kept,
)

FORMAT = "ftpgcs-flight-report"
VERSION = 4
"""2: ``expected_s``, ``paper_model_s``, ``flown_over_expected``, ``flown_over_paper_model``
and ``compared_with`` per vehicle, in place of 1's ``flown_over_planned`` (against the paper
model); ``planned_s`` stays, the paper model's time as in 1. 3 adds, per vehicle, ``gaps``
(``from_wall_s``, ``seconds``) and ``ends_mid_flight``, and ``log_ended`` (how the monitor
ended its log: "cleanly", or why not). 4 adds, per vehicle, ``took_off_wall_s``,
``landed_wall_s``, ``landed_at_base`` and ``replanned``, per sensor ``by_vehicles`` and
``why_not``, and ``replan_events`` (summary.json's)."""
_DPI = 100
_DONE_FACE, _DONE_EDGE = "#dcefdc", "#7fbf7f"
_SHORT_FACE, _SHORT_EDGE = "#f8dcdc", "#d98c8c"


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


@dataclass(frozen=True)
class Gap:
    """Consecutive position samples further apart than MAX_GAP_S: nothing was heard then."""

    from_wall_s: float
    seconds: float
    """On the vehicle's clock where both samples give it, else on the ground station's."""


@dataclass(frozen=True)
class FlownVehicle:
    vehicle: int
    counts: bool
    """False for an empty mission."""
    samples: int
    planned_s: float
    """The paper model's time (plan.json mission_time_s)."""
    flown_s: float
    flew: bool
    landed: bool
    """Landed and disarmed after having flown, within the log."""
    clock: str
    """Which clock timed the flight: "vehicle" (time_boot_ms), "ground station", or ""."""
    distance_m: float
    collected: tuple[float, ...]
    """Data this vehicle's flown track collected from each sensor."""
    expected_s: float | None = None
    """As the firmware flies it (plan.json expected_flight_time_s); None: the plan lacks it."""
    gaps: tuple[Gap, ...] = ()
    last_wall_s: float | None = None
    """The time of its last sample."""
    took_off_wall_s: float | None = None
    landed_wall_s: float | None = None
    landed_at_base: bool = False
    """Landed within LANDED_AWAY_M of the base."""
    replanned: bool = False
    """Its mission was replaced in flight: ``expected_s`` and ``planned_s`` are the new
    mission's, from the take-off."""

    @property
    def ends_mid_flight(self) -> bool:
        """Its log ends with it in the air: flew, and no landing followed."""
        return self.flew and not self.landed

    @property
    def reference(self) -> tuple[str, float]:
        """What the flown time is compared with: ("expected", s), or ("paper model", s)."""
        if self.expected_s is not None:
            return "expected", self.expected_s
        return "paper model", self.planned_s

    def flown_over(self, seconds: float | None) -> float | None:
        """flown_s / seconds, when it flew and seconds is known and positive."""
        if seconds is None or seconds <= 0 or not self.flew:
            return None
        return self.flown_s / seconds


@dataclass(frozen=True)
class SensorOutcome:
    id: str
    data: float
    collected: float
    fraction: float
    complete: bool
    by: tuple[int, ...] = ()
    """The vehicles whose counted data from it is in ``collected``."""
    why: str = ""
    """For one not complete, what a re-plan said of it ("" when none did)."""


@dataclass(frozen=True)
class FlightReport:
    log_dir: str
    scenario: str
    vehicles: tuple[FlownVehicle, ...]
    sensors: tuple[SensorOutcome, ...]
    ended: str = "cleanly"
    out: tuple[tuple[int, str], ...] = ()
    """Vehicles declared out of the mission in flight, and why (their data is not counted)."""
    replans: tuple[str, ...] = ()
    """What each re-plan did, as the monitor said it."""
    events: tuple[ReplanEvent, ...] = ()

    @property
    def missing(self) -> tuple[str, ...]:
        return tuple(s.id for s in self.sensors if not s.complete)

    @property
    def all_collected(self) -> bool:
        return not self.missing


# --- Reading a log directory -------------------------------------------------------------------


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


def _gaps(samples: Sequence[Sample]) -> tuple[Gap, ...]:
    gaps = []
    for a, b in itertools.pairwise(samples):
        # The vehicle's clock where both give it, as the tally: a sped-up simulation's gaps
        # are its vehicles' (a reboot, its clock going back, falls to the ground station's).
        if a.boot_s is not None and b.boot_s is not None and b.boot_s >= a.boot_s:
            dt = b.boot_s - a.boot_s
        else:
            dt = b.mono_s - a.mono_s
        if dt > MAX_GAP_S:
            gaps.append(Gap(a.wall_s, dt))
    return tuple(gaps)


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


@dataclass(frozen=True)
class _Flight:
    flown_s: float = 0.0
    flew: bool = False
    landed: bool = False
    clock: str = ""
    took_off_wall_s: float | None = None
    landed_wall_s: float | None = None


def _flight(samples: Sequence[Sample]) -> _Flight:
    """First armed sample in the air to the first one after it that is down and disarmed
    (or to the last sample, if it never landed)."""
    start = next((k for k, s in enumerate(samples) if s.armed and s.in_air), None)
    if start is None:
        return _Flight()
    end = next(
        (
            k
            for k in range(start + 1, len(samples))
            if not samples[k].armed and not samples[k].in_air
        ),
        None,
    )
    last = samples[end if end is not None else -1]
    first = samples[start]
    landed_wall = last.wall_s if end is not None else None
    if first.boot_s is not None and last.boot_s is not None and last.boot_s >= first.boot_s:
        flown, clock = last.boot_s - first.boot_s, "vehicle"
    else:
        flown, clock = max(0.0, last.mono_s - first.mono_s), "ground station"
    return _Flight(flown, True, end is not None, clock, first.wall_s, landed_wall)


def flight_report(log: FlightLog) -> FlightReport:
    problem = log.plan.problem
    vehicles = []
    for planned, samples, points in zip(log.plan.vehicles, log.samples, log.tracks_m, strict=True):
        tally = DataTally(problem)
        for s, p in zip(samples, points, strict=True):
            tally.add(p, s.boot_s, s.mono_s)
        flight = _flight(samples)
        distance = float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1)))
        at_base = flight.landed and math.hypot(*points[-1, :2]) <= LANDED_AWAY_M
        # The last re-plan that gave it a new mission sets what its flight is compared with.
        planned_s, expected_s = planned.planned_time_s, planned.expected_time_s
        replanned = False
        for event in log.events:
            paper, expected = dict(event.paper_flight_s), dict(event.expected_flight_s)
            if planned.vehicle in expected:
                planned_s, expected_s = paper[planned.vehicle], expected[planned.vehicle]
                replanned = True
        vehicles.append(
            FlownVehicle(
                vehicle=planned.vehicle,
                counts=not planned.empty,
                samples=len(samples),
                planned_s=planned_s,
                flown_s=flight.flown_s,
                flew=flight.flew,
                landed=flight.landed,
                clock=flight.clock,
                distance_m=distance,
                collected=tuple(float(x) for x in tally.collected),
                expected_s=expected_s,
                gaps=_gaps(samples),
                last_wall_s=samples[-1].wall_s if samples else None,
                took_off_wall_s=flight.took_off_wall_s,
                landed_wall_s=flight.landed_wall_s,
                landed_at_base=bool(at_base),
                replanned=replanned,
            )
        )
    gone = {v for v, _ in log.out}
    kept = [v for v in vehicles if data_kept(v.vehicle in gone, v.landed_at_base)]
    total = np.sum([v.collected for v in kept], axis=0) if kept else np.zeros(problem.n)
    done = set(collected_sensors(total, problem.data))
    said = {i: why for e in log.events for i, why in e.unreachable}
    sensors = tuple(
        SensorOutcome(
            s.id,
            float(s.data),
            float(total[i]),
            float(min(1.0, total[i] / s.data)),
            i in done,
            tuple(v.vehicle for v in kept if v.collected[i] > 0.0),
            "" if i in done else said.get(s.id, ""),
        )
        for i, s in enumerate(problem.sensors)
    )
    return FlightReport(
        str(log.log_dir),
        log.plan.scenario.name,
        tuple(vehicles),
        sensors,
        log.ended,
        log.out,
        log.replans,
        log.events,
    )


def report_json(report: FlightReport) -> dict[str, Any]:
    ids = [s.id for s in report.sensors]
    return {
        "format": FORMAT,
        "version": VERSION,
        "log_dir": report.log_dir,
        "scenario": report.scenario,
        "estimate": "the rate model integrated along the flown position samples",
        "vehicles": [
            {
                "vehicle": v.vehicle,
                "empty_mission": not v.counts,
                "samples": v.samples,
                "flown_s": v.flown_s,
                "expected_s": v.expected_s,
                "paper_model_s": v.planned_s,
                "planned_s": v.planned_s,
                "compared_with": v.reference[0],
                "flown_over_expected": v.flown_over(v.expected_s),
                "flown_over_paper_model": v.flown_over(v.planned_s),
                "flew": v.flew,
                "landed": v.landed,
                "clock": v.clock,
                "distance_m": v.distance_m,
                "collected": {ids[i]: a for i, a in enumerate(v.collected) if a > 0.0},
                "gaps": [{"from_wall_s": g.from_wall_s, "seconds": g.seconds} for g in v.gaps],
                "ends_mid_flight": v.ends_mid_flight,
                "took_off_wall_s": v.took_off_wall_s,
                "landed_wall_s": v.landed_wall_s,
                "landed_at_base": v.landed_at_base,
                "replanned": v.replanned,
            }
            for v in report.vehicles
        ],
        "sensors": [
            {
                "id": s.id,
                "data": s.data,
                "collected": s.collected,
                "fraction": s.fraction,
                "complete": s.complete,
                "by_vehicles": list(s.by),
                "why_not": s.why,
            }
            for s in report.sensors
        ],
        "all_collected": report.all_collected,
        "missing": list(report.missing),
        "log_ended": report.ended,
        "out_of_mission": [{"vehicle": v, "why": why} for v, why in report.out],
        "replans": list(report.replans),
        "replan_events": [asdict(e) for e in report.events],
    }


def format_report(report: FlightReport) -> str:
    lines = [
        f"flight log {report.log_dir} (scenario {report.scenario}, {len(report.vehicles)} "
        f"vehicles, {len(report.sensors)} sensors)",
        f"{'vehicle':>7}  {'flown_s':>9}  {'expected_s':>10}  {'paper_model_s':>13}  "
        f"{'flown is':<22}  {'samples':>7}  landed",
    ]
    older = []
    gone = dict(report.out)
    for v in report.vehicles:
        if not v.counts:
            lines.append(f"{v.vehicle:>7}  empty mission")
            continue
        name, seconds = v.reference
        ratio = v.flown_over(seconds)
        compared = "-" if ratio is None else f"{ratio:.1%} of {name}"
        landed = (
            "yes"
            if v.landed
            else ("no (not landed by the end of the log)" if v.flew else "never flew")
        )
        if v.vehicle in gone:
            fate = (
                "landed at the base with its data" if v.landed_at_base else "its data lost with it"
            )
            landed = f"out of the mission ({gone[v.vehicle]}): {fate}"
        elif v.replanned:
            landed += " (re-planned in flight: expected is the new mission's)"
        expected = "-" if v.expected_s is None else f"{v.expected_s:.1f}"
        times = f"{v.flown_s:>9.1f}  {expected:>10}  {v.planned_s:>13.1f}"
        lines.append(f"{v.vehicle:>7}  {times}  {compared:<22}  {v.samples:>7}  {landed}")
        if v.expected_s is None:
            older.append(str(v.vehicle))
    lines.append(
        "expected: as the firmware flies the mission (braking, take-off, landing); "
        "paper model: constant speeds"
    )
    if older:
        lines.append(
            f"vehicle {', '.join(older)}: plan.json gives no expected flight time (an older "
            "plan); compared with the paper model"
        )
    for v in report.vehicles:
        for g in v.gaps:
            lines.append(
                f"vehicle {v.vehicle}: no telemetry for {g.seconds:.0f} s from "
                f"{clock_text(g.from_wall_s)} (link lost, then heard again): nothing is "
                "counted over the gap"
            )
    lines.extend(report.replans)
    lines.extend(timeline(report))
    cut = [v for v in report.vehicles if v.ends_mid_flight and v.vehicle not in gone]
    if cut:
        last = max(v.last_wall_s or 0.0 for v in cut)
        which = ", ".join(str(v.vehicle) for v in cut)
        why = "the monitor ended before the landing" if report.ended == "cleanly" else report.ended
        lines.append(
            f"the log ends mid-flight (vehicle {which} in the air at the last sample, "
            f"{clock_text(last)}): {why}"
        )
    elif report.ended != "cleanly":
        lines.append(f"the log ends early: {report.ended}")
    width = max(6, *(len(s.id) for s in report.sensors))
    lines.append(f"{'sensor':<{width}}  {'data':>10}  {'collected':>10}  fraction  by vehicle")
    for s in report.sensors:
        mark = "" if s.complete else "  SHORT" + (f": {s.why}" if s.why else "")
        by = "+".join(map(str, s.by)) or "-"
        lines.append(
            f"{s.id:<{width}}  {s.data:>10.4g}  {s.collected:>10.4g}  {s.fraction:>8.1%}  "
            f"{by:<10}{mark}"
        )
    if report.all_collected:
        lines.append(
            f"all {len(report.sensors)} sensors' data collected (estimated along the flown tracks)"
        )
    else:
        short = ", ".join(
            f"{s.id} ({s.fraction:.1%}{': ' + s.why if s.why else ''})"
            for s in report.sensors
            if not s.complete
        )
        lines.append(f"not collected: {short}")
    return "\n".join(lines)


def _events(report: FlightReport) -> list[tuple[float, str]]:
    """(wall time, what happened) for the timeline: take-offs, re-plans, landings."""
    events: list[tuple[float, str]] = []
    for v in report.vehicles:
        if v.took_off_wall_s is not None:
            events.append((v.took_off_wall_s, f"vehicle {v.vehicle} takes off"))
        if v.landed_wall_s is not None:
            where = "at the base" if v.landed_at_base else "away from the base"
            events.append((v.landed_wall_s, f"vehicle {v.vehicle} lands {where}"))
    for e in report.events:
        lost = ", ".join(f"vehicle {v} ({why})" for v, why in zip(e.lost, e.reasons, strict=True))
        took = "; ".join(f"vehicle {v} takes {len(ids)}" for v, ids in e.moved if ids)
        events.append((e.at_wall_s, f"re-plan: {lost} out" + (f"; {took}" if took else "")))
    return sorted(events, key=lambda e: e[0])


def timeline(report: FlightReport) -> list[str]:
    """The flight's events, in seconds from the first take-off (empty without a re-plan:
    the table above says it all then)."""
    if not report.events:
        return []
    events = _events(report)
    start = min((v.took_off_wall_s for v in report.vehicles if v.took_off_wall_s), default=None)
    zero = start if start is not None else events[0][0]
    lines = ["timeline (wall-clock seconds from the first take-off):"]
    lines += [f"  {t - zero:>7.0f} s  {what}" for t, what in events]
    return lines


# --- The picture -------------------------------------------------------------------------------


def render_report_png(log: FlightLog, report: FlightReport) -> bytes:
    """Flown tracks (solid) over the planned ones (dashed), disks green when collected."""
    plan = log.plan
    problem = plan.problem
    r = problem.disk_radius_m
    m = len(plan.vehicles)
    events = report.events
    figure = Figure(figsize=(9.0, 9.5 if events else 7.5), dpi=_DPI)
    figure.set_layout_engine("constrained")
    FigureCanvasAgg(figure)
    if events:
        ax, when = figure.subplots(2, 1, height_ratios=(4.0, 1.0))
        _draw_timeline(when, report, m)
    else:
        ax = figure.add_subplot()
    faces = [_DONE_FACE if s.complete else _SHORT_FACE for s in report.sensors]
    edges = [_DONE_EDGE if s.complete else _SHORT_EDGE for s in report.sensors]
    ax.add_collection(
        PatchCollection(
            [Circle((s.east_m, s.north_m), r) for s in problem.sensors],
            facecolor=faces,
            edgecolor=edges,
            linewidth=0.8,
            zorder=1,
        )
    )
    xy = problem.xy_m
    ax.scatter(xy[:, 0], xy[:, 1], s=10, color="black", zorder=5)
    for s, outcome in zip(problem.sensors, report.sensors, strict=True):
        ax.annotate(
            f"{s.id} {outcome.fraction:.0%}",
            (s.east_m, s.north_m),
            xytext=(3, 3),
            textcoords="offset points",
            fontsize=7,
            color="#444444",
            zorder=6,
        )
    handles: list[Line2D] = []
    extent = [xy[:, 0].min() - r, xy[:, 0].max() + r, xy[:, 1].min() - r, xy[:, 1].max() + r]
    for k, (vehicle, flown, points) in enumerate(
        zip(plan.plan.vehicles, report.vehicles, log.tracks_m, strict=True), start=1
    ):
        colour = vehicle_colour(k, m)
        planned = np.array(track_points(vehicle.legs), dtype=float).reshape(-1, 3)
        ax.plot(
            planned[:, 0],
            planned[:, 1],
            color=colour,
            linewidth=1.0,
            linestyle="--",
            alpha=0.7,
            zorder=2,
        )
        if len(points):
            ax.plot(points[:, 0], points[:, 1], color=colour, linewidth=1.8, zorder=3)
            extent = [
                min(extent[0], float(points[:, 0].min())),
                max(extent[1], float(points[:, 0].max())),
                min(extent[2], float(points[:, 1].min())),
                max(extent[3], float(points[:, 1].max())),
            ]
        if flown.counts:
            label = f"vehicle {k}: flown {flown.flown_s:.0f} s / "
            if flown.expected_s is not None:
                label += f"expected {flown.expected_s:.0f} s (paper model {flown.planned_s:.0f} s)"
            else:
                label += f"paper model {flown.planned_s:.0f} s"
            if flown.vehicle in dict(report.out):
                label += " (out of the mission)"
            elif flown.flew and not flown.landed:
                label += " (not landed)"
        else:
            label = f"vehicle {k}: empty mission"
        handles.append(Line2D([], [], color=colour, linewidth=1.8, label=label))
    for event in events:
        for number, track in event.tracks_m:
            xy_m = np.array(track, dtype=float).reshape(-1, 2)
            ax.plot(
                *xy_m.T, color=vehicle_colour(number, m), linewidth=1.4, linestyle=":", zorder=4
            )
        for number, spot in zip(event.lost, event.lost_at_m, strict=True):
            if spot is None:
                continue
            ax.scatter(
                [spot[0]],
                [spot[1]],
                marker="X",
                s=140,
                color=vehicle_colour(number, m),
                edgecolor="black",
                zorder=8,
            )
            ax.annotate(
                f"vehicle {number} out",
                spot,
                xytext=(6, -10),
                textcoords="offset points",
                fontsize=8,
                zorder=8,
            )
    ax.scatter([0.0], [0.0], marker="*", s=220, color="black", edgecolor="white", zorder=7)
    pad = 0.04 * max(extent[1] - extent[0], extent[3] - extent[2], 1.0)
    ax.set_xlim(extent[0] - pad, extent[1] + pad)
    ax.set_ylim(extent[2] - pad, extent[3] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("east of the base (m)")
    ax.set_ylabel("north of the base (m)")
    verdict = (
        "every sensor's data collected"
        if report.all_collected
        else f"not collected: {', '.join(report.missing)}"
    )
    ax.set_title(f"{report.scenario}: flown (solid) over planned (dashed)\n{verdict}", fontsize=10)
    key = [
        Line2D([], [], color="grey", linewidth=1.8, label="flown"),
        Line2D([], [], color="grey", linewidth=1.0, linestyle="--", label="planned"),
        Patch(facecolor=_DONE_FACE, edgecolor=_DONE_EDGE, label="collected"),
        Patch(facecolor=_SHORT_FACE, edgecolor=_SHORT_EDGE, label="short"),
    ]
    if events:
        key += [
            Line2D(
                [], [], color="grey", linewidth=1.4, linestyle=":", label="re-planned in flight"
            ),
            Line2D(
                [],
                [],
                color="grey",
                marker="X",
                linestyle="",
                markeredgecolor="black",
                label="out of the mission",
            ),
        ]
    ax.legend(handles=[*handles, *key], fontsize=7.5, loc="best")
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=_DPI, metadata={"Software": None})
    return buffer.getvalue()


def _draw_timeline(ax: Any, report: FlightReport, m: int) -> None:
    """Each vehicle's flight as a bar from take-off to landing, the re-plans across them."""
    starts = [v.took_off_wall_s for v in report.vehicles if v.took_off_wall_s is not None]
    zero = min(starts, default=report.events[0].at_wall_s)
    for k, v in enumerate(report.vehicles, start=1):
        if v.took_off_wall_s is None:
            continue
        end = v.landed_wall_s if v.landed_wall_s is not None else v.last_wall_s
        width = max(0.0, (end or v.took_off_wall_s) - v.took_off_wall_s)
        ax.barh(k, width, left=v.took_off_wall_s - zero, height=0.5, color=vehicle_colour(k, m))
    for event in report.events:
        t = event.at_wall_s - zero
        ax.axvline(t, color="#b22222", linewidth=1.0, linestyle="--")
        ax.scatter([t] * len(event.lost), event.lost, marker="X", s=90, color="#b22222", zorder=5)
        ax.annotate(
            "re-plan", (t, m + 0.45), xytext=(3, 0), textcoords="offset points", fontsize=7.5
        )
    ax.set_yticks(range(1, m + 1), [f"vehicle {k}" for k in range(1, m + 1)], fontsize=7.5)
    ax.set_ylim(m + 0.8, 0.3)
    ax.set_xlabel("seconds from the first take-off (ground station clock)")


# --- The command line --------------------------------------------------------------------------


def write_report(log_dir: Path) -> FlightReport:
    """Read a log directory, write its report.json and report.png, and return the report."""
    log = read_log(log_dir)
    report = flight_report(log)
    text = json.dumps(report_json(report), indent=1, allow_nan=False) + "\n"
    png = render_report_png(log, report)
    try:
        write_text(log_dir / "report.json", text)
        write_bytes(log_dir / "report.png", png)
    except OSError as error:
        raise InputError(f"{log_dir}: cannot write the report: {error}") from None
    return report


def run_report(args: argparse.Namespace) -> int:
    """``ftpgcs report LOGDIR``: one positional argument, ``logdir``::

        r = sub.add_parser("report", help="planned against flown, from a monitor's log dir")
        r.add_argument("logdir", help="the directory ftpgcs monitor logged to")
        r.set_defaults(func=run_report)

    Prints the table, writes LOGDIR/report.json and LOGDIR/report.png. Exit status: 0 when
    every sensor's data was collected, 1 when not (they are named), 2 for a bad log directory
    (one line on stderr, as ``ftpgcs.cli.main`` prints errors).
    """
    try:
        log_dir = Path(args.logdir)
        report = write_report(log_dir)
    except FtpgcsError as error:
        print(f"ftpgcs: error: {error}", file=sys.stderr)
        return error.exit_code
    print(format_report(report))
    print(f"wrote {log_dir / 'report.json'} and {log_dir / 'report.png'}")
    return 0 if report.all_collected else 1
