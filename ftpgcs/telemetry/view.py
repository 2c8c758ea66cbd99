"""The fleet's live table in a terminal: render() makes the text, LiveView shows it.

``TerminalView`` is the monitor's subscriber (events.py) that drives a LiveView.
"""

from __future__ import annotations

import shutil
from collections.abc import Sequence
from typing import TextIO

from ftpgcs.telemetry.events import Event, FleetSnapshot, MonitorEnded, MonitorStarted, Notice
from ftpgcs.telemetry.planned import PlannedFleet, collected_sensors
from ftpgcs.telemetry.state import VehicleSnapshot, fleet_data

LIST_SENSORS_UP_TO = 12
"""Sensor ids are listed for fields this small; larger ones get counts only."""
TEXT_WIDTH = 40
REDRAW_S = 0.5
LINES_EVERY_S = 10.0
STATUS_SHOWN_S = 10.0
"""A vehicle's last STATUSTEXT is shown this long after it arrived (on the monitor's clock,
which a sped-up simulation does not speed up), or until a newer one comes; the logs keep all."""

_HEAD = (("veh", 3), ("sysid", 5), ("mode", 12), ("armed", 5), ("item", 7), ("phase", 22))
_TAIL = (("batt", 4), ("sensors", 16), ("wind", 8))
_TIMES_EXPECTED = (("flown/expected", 14), ("paper model", 11))
_TIMES_PAPER = (("flown/paper model", 17),)
"""For a plan that gives no expected flight time (an older plan.json)."""


def has_expected(plan: PlannedFleet) -> bool:
    """Every vehicle that flies has the expected flight time (plan.json
    expected_flight_time_s), which flown time is then compared with."""
    return all(v.expected_time_s is not None for v in plan.vehicles if not v.empty)


def _columns(plan: PlannedFleet) -> tuple[tuple[str, int], ...]:
    return (*_HEAD, *(_TIMES_EXPECTED if has_expected(plan) else _TIMES_PAPER), *_TAIL)


def flown_text(
    flown_s: float,
    expected_s: float | None,
    paper_s: float,
    *,
    landed: bool,
    decimals: int = 0,
    note: bool = False,
) -> str:
    """Flown time against the expected flight time (as the firmware flies it), with the
    paper model's time beside it; against the paper model when no expected time is known.

    >>> flown_text(401.2, 399.4, 368.4, landed=True)
    'flown 401 s, 100% of expected 399 s (paper model 368 s)'
    >>> flown_text(25.0, 399.4, 368.4, landed=False)
    'flown 25 s of 399 s expected (paper model 368 s)'
    >>> flown_text(401.2, None, 368.4, landed=True, decimals=1, note=True)
    'flown 401.2 s, 109% of paper model 368.4 s (plan.json gives no expected flight time)'
    """

    def sec(x: float) -> str:
        return f"{x:.{decimals}f} s"

    if expected_s is not None:
        reference, name, tail = expected_s, "expected", f" (paper model {sec(paper_s)})"
    else:
        reference, name = paper_s, "paper model"
        tail = " (plan.json gives no expected flight time)" if note else ""
    if landed and reference > 0:
        return f"flown {sec(flown_s)}, {flown_s / reference:.0%} of {name} {sec(reference)}{tail}"
    if expected_s is not None:
        return f"flown {sec(flown_s)} of {sec(reference)} expected{tail}"
    return f"flown {sec(flown_s)} of {sec(reference)} in the paper model{tail}"


def shown_text(snap: VehicleSnapshot, now_s: float) -> str:
    """The vehicle's last status text while it is fresh (STATUS_SHOWN_S), else ""."""
    if not snap.status:
        return ""
    last = snap.status[-1]
    return last.text if now_s - last.time_s < STATUS_SHOWN_S else ""


def _clip(text: str, width: int) -> str:
    return text if len(text) <= width else text[: max(0, width - 1)] + "~"


def _phase(snap: VehicleSnapshot) -> str:
    if not snap.heard:
        return "never heard"
    if snap.out is not None:
        return f"out of the mission ({snap.phase})"
    if snap.lost:
        return f"lost {snap.silent_s or 0.0:.0f} s ({snap.phase})"
    return str(snap.phase)


def lost_text(snap: VehicleSnapshot) -> str:
    """'vehicle 2 lost 12 s' while it is lost, else ''.

    While lost, everything else shown of it is what it last said: the phase, item and time.
    """
    return f"vehicle {snap.vehicle} lost {snap.silent_s or 0.0:.0f} s" if snap.lost else ""


def _sensors(snap: VehicleSnapshot, done: set[int], ids: Sequence[str]) -> str:
    mine = [i for i in snap.planned_sensors if i in done]
    text = f"{len(mine)}/{len(snap.planned_sensors)}"
    if len(ids) <= LIST_SENSORS_UP_TO and mine:
        text += " " + " ".join(ids[i] for i in mine)
    return text


def wind_cell(snap: VehicleSnapshot) -> str:
    """Its latest wind estimate as 'speed@from' ('9.8@245': m/s, from degrees), '' before one."""
    wind = snap.wind
    return "" if wind is None else f"{wind.speed_m_s:.1f}@{wind.from_deg:.0f}"


def _cells(snap: VehicleSnapshot, done: set[int], ids: Sequence[str], expected: bool) -> list[str]:
    if not snap.counts:
        return [str(snap.vehicle), str(snap.sysid), "", "", "", "empty mission"]
    item = f"{snap.item if snap.item is not None else '-'}/{snap.items_total}"
    battery = "-" if snap.battery_pct is None else f"{snap.battery_pct}%"
    if expected and snap.expected_s is not None:
        times = [f"{snap.flown_s:.0f}/{snap.expected_s:.0f} s", f"{snap.planned_s:.0f} s"]
    else:
        times = [f"{snap.flown_s:.0f}/{snap.planned_s:.0f} s"]
    return [
        str(snap.vehicle),
        str(snap.sysid),
        snap.mode or "-",
        "yes" if snap.armed else "no",
        item,
        _phase(snap),
        *times,
        battery,
        _sensors(snap, done, ids),
        wind_cell(snap),
    ]


def fleet_line(states: Sequence[VehicleSnapshot], plan: PlannedFleet) -> str:
    """How many sensors' data the fleet has collected, and which are still to come."""
    problem = plan.problem
    total = fleet_data(states, problem.n)
    done = set(collected_sensors(total, problem.data))
    line = f"fleet: {len(done)}/{problem.n} sensors collected"
    missing = [i for i in range(problem.n) if i not in done]
    if missing and problem.n <= LIST_SENSORS_UP_TO:
        line += "; still to come: " + " ".join(
            f"{problem.sensors[i].id} ({min(1.0, total[i] / problem.data[i]):.0%})" for i in missing
        )
    landed = sum(1 for s in states if s.counts and s.landed_and_disarmed and s.out is None)
    flying = sum(1 for s in states if s.counts and s.out is None)
    line += f"; {landed}/{flying} vehicles landed"
    out = sum(1 for s in states if s.out is not None)
    return line + (f", {out} out of the mission" if out else "")


def render(states: Sequence[VehicleSnapshot], plan: PlannedFleet, *, now_s: float) -> str:
    """The table: one row per vehicle, then the fleet's line. Pure: the same input, the same text.

    Columns: vehicle, sysid, mode, armed, item k/N, phase ("lost N s (phase)" when the
    vehicle has not been heard for a while: the rest of its row is what it last said), time
    flown / expected as the firmware flies it, the paper model's time (a plan without
    expected times: flown / paper model), battery, the sensors of its plan whose data is in
    (count, and ids for small fields), its latest wind estimate (blank before it sent one:
    ``wind_cell``), and its last status text while it is fresh:
    ``now_s`` is the monitor's clock, as the snapshots'.
    """
    problem = plan.problem
    ids = [s.id for s in problem.sensors]
    total = fleet_data(states, problem.n)
    done = set(collected_sensors(total, problem.data))
    columns = _columns(plan)
    expected = has_expected(plan)
    header = "  ".join(f"{name:<{width}}" for name, width in columns) + "  last status"
    lines = [header.rstrip()]
    for snap in states:
        cells = _cells(snap, done, ids, expected)  # an empty mission has fewer cells
        widths = [width for _, width in columns]
        row = "  ".join(
            f"{_clip(cell, width):<{width}}" for cell, width in zip(cells, widths, strict=False)
        )
        text = shown_text(snap, now_s)
        if snap.counts and text:
            row += "  " + _clip(text, TEXT_WIDTH)
        lines.append(row.rstrip())
    lines.append(fleet_line(states, plan))
    return "\n".join(lines)


def status_line(
    snap: VehicleSnapshot,
    plan: PlannedFleet,
    collected: set[int] | None = None,
    *,
    now_s: float,
) -> str:
    """One vehicle on one line, for logs and pipes; ``collected``: sensors the fleet has done
    (by default, what this vehicle alone has); ``now_s``: the monitor's clock, to show the
    last status text only while it is fresh."""
    ids = [s.id for s in plan.problem.sensors]
    if not snap.counts:
        return f"vehicle {snap.vehicle}: empty mission"
    if not snap.heard:
        return f"vehicle {snap.vehicle} (sysid {snap.sysid}): never heard"
    if collected is None:
        collected = set(collected_sensors(snap.collected, plan.problem.data))
    done = [i for i in snap.planned_sensors if i in collected]
    head = f"{lost_text(snap)}, last heard: " if snap.lost else f"vehicle {snap.vehicle}: "
    line = (
        head + f"{snap.mode or '-'} {'armed' if snap.armed else 'disarmed'}, "
        f"item {snap.item if snap.item is not None else '-'}/{snap.items_total}, "
        f"{snap.phase}, "
        + flown_text(snap.flown_s, snap.expected_s, snap.planned_s, landed=snap.landed_and_disarmed)
    )
    if snap.battery_pct is not None:
        line += f", battery {snap.battery_pct}%"
    if snap.planned_sensors:
        line += f", sensors collected {len(done)}/{len(snap.planned_sensors)}"
        if len(ids) <= LIST_SENSORS_UP_TO and done:
            line += " (" + " ".join(ids[i] for i in done) + ")"
    if snap.wind is not None:
        line += f", wind {snap.wind.text()}"
    text = shown_text(snap, now_s)
    if text:
        line += f" | {_clip(text, TEXT_WIDTH)}"
    return line


class LiveView:
    """On a terminal, the table redrawn in place at about 2 Hz; into a pipe or a file, one line
    per vehicle when its phase, mode or armed state changes, it is lost or found again, or a
    status text comes, and all of them every 10 s. A status text is shown for STATUS_SHOWN_S
    after it came. Events that must stay readable after the fact (a vehicle lost or found
    again, ``notice``) are printed as lines of their own, above the table on a terminal."""

    def __init__(
        self,
        out: TextIO,
        plan: PlannedFleet,
        *,
        tty: bool | None = None,
        redraw_s: float = REDRAW_S,
        lines_every_s: float = LINES_EVERY_S,
    ) -> None:
        self.out = out
        self.plan = plan
        self.tty = out.isatty() if tty is None else tty
        self.redraw_s = redraw_s
        self.lines_every_s = lines_every_s
        self._drawn_lines = 0
        self._last_draw_s: float | None = None
        self._last_all_s: float | None = None
        self._last_key: dict[int, tuple[object, ...]] = {}
        self._was_lost: dict[int, bool] = {}
        self._gaps_seen: dict[int, int] = {}

    def notice(self, text: str) -> None:
        """One line that stays: on a terminal it goes above the table, which is drawn anew."""
        if self.tty and self._drawn_lines:
            self.out.write(f"\x1b[{self._drawn_lines}F\x1b[J")
            self._drawn_lines = 0
            self._last_draw_s = None
        print(text, file=self.out, flush=True)

    def _link_events(self, states: Sequence[VehicleSnapshot]) -> None:
        for snap in states:
            was_lost = self._was_lost.get(snap.vehicle, False)
            seen = self._gaps_seen.get(snap.vehicle, 0)
            if len(snap.gaps) > seen:
                gap = snap.gaps[-1]
                self.notice(f"vehicle {snap.vehicle} heard again after {gap.seconds:.0f} s lost")
            elif snap.lost and not was_lost and self.tty:
                # Into a pipe the vehicle's own line says it, at once (its key changes).
                self.notice(f"{lost_text(snap)}: not heard since it was in {snap.phase}")
            self._was_lost[snap.vehicle] = snap.lost
            self._gaps_seen[snap.vehicle] = len(snap.gaps)

    def update(self, states: Sequence[VehicleSnapshot], now_s: float) -> None:
        self._link_events(states)
        if self.tty:
            if self._last_draw_s is None or now_s - self._last_draw_s >= self.redraw_s:
                self._draw(states, now_s)
                self._last_draw_s = now_s
            return
        everyone = self._last_all_s is None or now_s - self._last_all_s >= self.lines_every_s
        if everyone:
            self._last_all_s = now_s
        problem = self.plan.problem
        total = fleet_data(states, problem.n)
        done = set(collected_sensors(total, problem.data))
        for snap in states:
            last_status = snap.status[-1] if snap.status else None
            key = (
                snap.phase,
                snap.mode,
                snap.armed,
                snap.heard,
                snap.landed_and_disarmed,
                last_status,
                snap.lost,
            )
            if everyone or self._last_key.get(snap.vehicle) != key:
                print(status_line(snap, self.plan, done, now_s=now_s), file=self.out)
            self._last_key[snap.vehicle] = key
        if everyone:
            print(fleet_line(states, self.plan), file=self.out)
        self.out.flush()

    def close(self, states: Sequence[VehicleSnapshot], now_s: float) -> None:
        """The last state stays on screen above the summary."""
        if self.tty:
            self._draw(states, now_s)

    def _draw(self, states: Sequence[VehicleSnapshot], now_s: float) -> None:
        # Lines longer than the terminal would wrap and break the cursor-up count.
        width = shutil.get_terminal_size((120, 24)).columns
        text = render(states, self.plan, now_s=now_s)
        lines = [_clip(line, width - 1) for line in text.split("\n")]
        if self._drawn_lines:
            self.out.write(f"\x1b[{self._drawn_lines}F\x1b[J")
        self.out.write("\n".join(lines) + "\n")
        self.out.flush()
        self._drawn_lines = len(lines)


class TerminalView:
    """The subscriber that shows the flight while ``Monitor.run`` runs: the live view, or
    (asked for none) the notices as plain lines. Silent outside a run."""

    def __init__(self, out: TextIO, plan: PlannedFleet) -> None:
        self.out = out
        self.plan = plan
        self._live: LiveView | None = None
        self._running = False

    def on_event(self, event: Event) -> None:
        if isinstance(event, MonitorStarted):
            self._running = True
            self._live = LiveView(self.out, self.plan) if event.live_view else None
        elif not self._running:
            return
        elif isinstance(event, Notice):
            if self._live is not None:
                self._live.notice(event.text)
            else:
                print(event.text, file=self.out, flush=True)
        elif isinstance(event, FleetSnapshot) and self._live is not None:
            self._live.update(event.vehicles, event.at_s)
        elif isinstance(event, MonitorEnded):
            if self._live is not None:
                self._live.close(event.vehicles, event.at_s)
            self._running = False
