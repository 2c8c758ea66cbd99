"""Planned against flown: a read log made into a FlightReport, and the report.json of one.

Flown time is compared with the expected flight time, the mission as the firmware flies it
(plan.json ``expected_flight_time_s``: corners, stops, its take-off and landing); the paper
model's time (``mission_time_s``, constant speeds) is given beside it. A plan that lacks the
expected time (an older one) is compared with the paper model, and says so.

A log that ends mid-flight says so per vehicle. Telemetry gaps (a link lost and found again)
are named with when and how long; the data estimate counts nothing over them (``MAX_GAP_S``).
A vehicle out of the mission keeps its data only if it landed at the base (``data_kept``).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from ftpgcs.telemetry.events import ReplanEvent
from ftpgcs.telemetry.planned import (
    LANDED_AWAY_M,
    MAX_GAP_S,
    DataTally,
    collected_sensors,
    data_kept,
)
from ftpgcs.telemetry.report_log import FlightLog, Sample

FORMAT = "ftpgcs-flight-report"
VERSION = 5
"""2: ``expected_s``, ``paper_model_s``, ``flown_over_expected``, ``flown_over_paper_model``
and ``compared_with`` per vehicle, in place of 1's ``flown_over_planned`` (against the paper
model); ``planned_s`` stays, the paper model's time as in 1. 3 adds, per vehicle, ``gaps``
(``from_wall_s``, ``seconds``) and ``ends_mid_flight``, and ``log_ended`` (how the monitor
ended its log: "cleanly", or why not). 4 adds, per vehicle, ``took_off_wall_s``,
``landed_wall_s``, ``landed_at_base`` and ``replanned``, per sensor ``by_vehicles`` and
``why_not``, and ``replan_events`` (summary.json's). 5 adds ``vehicle_clock_rate``."""


_SAME_CLOCK_WITHIN = 1.5
"""Clocks closer than this factor are the same to the reader (a link's jitter, a short log)."""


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
    clock_rate: float = 1.0
    """The vehicles' seconds per ground-station second (20 for a simulation run at 20x; 1 for
    real copters): the flown times are on the vehicles' clocks, the timelines on the ground
    station's."""

    @property
    def sped_up(self) -> bool:
        """The vehicles' clocks ran visibly faster or slower than the ground station's (a
        simulation sped up), so that the timelines' seconds are not the flown times'."""
        return abs(math.log(self.clock_rate)) > math.log(_SAME_CLOCK_WITHIN)

    @property
    def missing(self) -> tuple[str, ...]:
        return tuple(s.id for s in self.sensors if not s.complete)

    @property
    def all_collected(self) -> bool:
        return not self.missing

    @property
    def start_wall_s(self) -> float | None:
        """Where the timelines count from: the first take-off, else the first re-plan (None
        when neither happened)."""
        starts = [v.took_off_wall_s for v in self.vehicles if v.took_off_wall_s]
        if starts:
            return min(starts)
        return self.events[0].at_wall_s if self.events else None


def _clock_rate(logs: Sequence[Sequence[Sample]]) -> float:
    """The median over the vehicles of their clock's seconds per ground-station second, first
    sample to last (a vehicle whose clock went back, a reboot, or that gives none, is left
    out); 1 when no vehicle tells."""
    rates = []
    for samples in logs:
        timed = [s for s in samples if s.boot_s is not None]
        if len(timed) < 2:
            continue
        first, last = timed[0], timed[-1]
        assert first.boot_s is not None and last.boot_s is not None
        ground_s = last.mono_s - first.mono_s
        if ground_s >= 1.0 and last.boot_s > first.boot_s:
            rates.append((last.boot_s - first.boot_s) / ground_s)
    return float(np.median(rates)) if rates else 1.0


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
    """Each vehicle's flight against its plan, and each sensor's data as the fleet got it."""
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
        _clock_rate(log.samples),
    )


def report_json(report: FlightReport) -> dict[str, Any]:
    """report.json's document (format FORMAT, version VERSION)."""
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
        "vehicle_clock_rate": report.clock_rate,
    }
