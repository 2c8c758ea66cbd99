"""Which subscribers watch a flight: the one place a monitor is put together with them.

A monitor (monitor.py) publishes; here it is given its subscribers, in the order they hear
each event: the log files (logs.py), the re-planner when asked for (replanning.py), the
wind watch (wind_watch.py), the terminal (view.py) and the summary printed at the end
(summary.py), and the web map when asked for (web_feed.py). A new subscriber (the receipts
ledger) is one new file, subscribed here.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

from ftpgcs.errors import InputError
from ftpgcs.link.fleet import FleetLinks, VehicleTarget
from ftpgcs.link.transport import Clock
from ftpgcs.telemetry.events import Publisher
from ftpgcs.telemetry.logs import FlightLogs, default_log_dir
from ftpgcs.telemetry.monitor import GIVE_UP_SILENT_S, Monitor
from ftpgcs.telemetry.plan_dir import load_plan
from ftpgcs.telemetry.planned import PlannedFleet
from ftpgcs.telemetry.replanning import InFlightReplanner
from ftpgcs.telemetry.state import SILENT_S
from ftpgcs.telemetry.summary import SummaryPrinter
from ftpgcs.telemetry.view import TerminalView
from ftpgcs.telemetry.wind_watch import DEFAULT_WIND_TOLERANCE_M_S, WindWatch

if TYPE_CHECKING:
    from ftpgcs.web.live import LiveMap


def watch(
    plan: PlannedFleet,
    targets: Sequence[VehicleTarget],
    log_dir: Path,
    *,
    plan_dir: Path | None = None,
    replanner: InFlightReplanner | None = None,
    out: TextIO | None = None,
    clock: Clock | None = None,
    wall_clock: Callable[[], float] = time.time,
    sleep: Callable[[float], None] = time.sleep,
    silent_after_s: float = SILENT_S,
    give_up_silent_s: float = GIVE_UP_SILENT_S,
    wind_tolerance_m_s: float = DEFAULT_WIND_TOLERANCE_M_S,
    web: LiveMap | None = None,
) -> Monitor:
    """A monitor of ``plan`` that logs to ``log_dir`` (with copies of ``plan_dir``'s files),
    shows the flight and its summary on ``out`` (default: stdout) while it ``run``s, says when
    a vehicle's measured wind departs from the plan's by more than ``wind_tolerance_m_s``, and,
    with ``replanner``, re-plans for the copters that drop out, and with ``web`` keeps that
    web map's state (ftpgcs.web) up to date. Not yet listening: ``attach`` it.

    InputError for a ``log_dir`` that cannot be written or already holds a flight log, or a
    tolerance that is not > 0.
    """
    out = out if out is not None else sys.stdout
    publisher = Publisher()
    # Before the monitor, which makes the log directory: a bad tolerance leaves no trace.
    wind_watch = WindWatch(plan.problem.wind, publisher.publish, wind_tolerance_m_s, fleet=plan)
    monitor = Monitor(
        plan,
        targets,
        publisher=publisher,
        log_dir=log_dir,
        replanning=replanner is not None,
        clock=clock,
        wall_clock=wall_clock,
        sleep=sleep,
        silent_after_s=silent_after_s,
        give_up_silent_s=give_up_silent_s,
    )
    logs = FlightLogs(log_dir, monitor.states, publisher.publish, plan_dir=plan_dir)
    publisher.subscribe(logs)
    if replanner is not None:
        replanner.attach(monitor, publisher)
        wind_watch.on_breach = replanner.wind_breach
        replanner.wind_tolerance_m_s = wind_watch.tolerance_m_s
    # Landings are predicted for the mission on board, a re-planned one included.
    wind_watch.planned_of = lambda vehicle: monitor.states[vehicle].planned
    publisher.subscribe(wind_watch)
    publisher.subscribe(TerminalView(out, plan))
    publisher.subscribe(SummaryPrinter(out))
    if web is not None:
        from ftpgcs.telemetry.web_feed import WebFeed  # only a web map pays for it

        publisher.subscribe(WebFeed(plan, web, monitor.states, [t.sysid for t in targets]))
    return monitor


def open_monitor(
    plan_dir: Path,
    targets: Sequence[VehicleTarget],
    links: FleetLinks,
    log_dir: Path | None = None,
    *,
    plan: PlannedFleet | None = None,
    lost_after_s: float | None = None,
    clock_scale: float = 1.0,
    wind_tolerance_m_s: float = DEFAULT_WIND_TOLERANCE_M_S,
    web: LiveMap | None = None,
) -> Monitor:
    """A monitor for the plan in ``plan_dir``, listening on ``links`` from now on; with
    ``lost_after_s``, re-planning for copters that drop out (``clock_scale``: the vehicles'
    seconds per ground-station second, for what the re-planner says).

    For ``ftpgcs plan --upload ... --start --watch``: open it before starting the missions,
    so that it sees the take-off, then ``run`` it once they are started.
    """
    plan = plan if plan is not None else load_plan(plan_dir)
    replanner = None
    if lost_after_s is not None:
        if not lost_after_s > 0:
            raise InputError(f"--lost-after {lost_after_s:g}: must be > 0 seconds")
        replanner = InFlightReplanner(
            plan, links, targets, lost_after_s=lost_after_s, clock_scale=clock_scale
        )
    log_dir = log_dir or default_log_dir(plan_dir)
    monitor = watch(
        plan,
        targets,
        log_dir,
        plan_dir=plan_dir,
        replanner=replanner,
        wind_tolerance_m_s=wind_tolerance_m_s,
        web=web,
    )
    monitor.attach(links)
    return monitor


__all__ = ["open_monitor", "watch"]
