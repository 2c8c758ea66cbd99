"""The fleet's live table in a terminal: render() makes the text, LiveView shows it."""

from __future__ import annotations

import shutil
from collections.abc import Sequence
from typing import TextIO

from ftpgcs.telemetry.state import (
    SILENT_S,
    PlannedFleet,
    VehicleSnapshot,
    collected_sensors,
    fleet_collected,
)

LIST_SENSORS_UP_TO = 12
"""Sensor ids are listed for fields this small; larger ones get counts only."""
TEXT_WIDTH = 40
REDRAW_S = 0.5
LINES_EVERY_S = 10.0

_COLUMNS = (
    ("veh", 3),
    ("sysid", 5),
    ("mode", 12),
    ("armed", 5),
    ("item", 7),
    ("phase", 22),
    ("flown/planned", 14),
    ("batt", 4),
    ("sensors", 16),
)


def _clip(text: str, width: int) -> str:
    return text if len(text) <= width else text[: max(0, width - 1)] + "~"


def _phase(snap: VehicleSnapshot) -> str:
    if not snap.heard:
        return "never heard"
    if snap.silent_s is not None and snap.silent_s > SILENT_S:
        return f"{snap.phase} (silent {snap.silent_s:.0f} s)"
    return str(snap.phase)


def _sensors(snap: VehicleSnapshot, done: set[int], ids: Sequence[str]) -> str:
    mine = [i for i in snap.planned_sensors if i in done]
    text = f"{len(mine)}/{len(snap.planned_sensors)}"
    if len(ids) <= LIST_SENSORS_UP_TO and mine:
        text += " " + " ".join(ids[i] for i in mine)
    return text


def _cells(snap: VehicleSnapshot, done: set[int], ids: Sequence[str]) -> list[str]:
    if not snap.counts:
        return [str(snap.vehicle), str(snap.sysid), "", "", "", "empty mission"]
    item = f"{snap.item if snap.item is not None else '-'}/{snap.items_total}"
    battery = "-" if snap.battery_pct is None else f"{snap.battery_pct}%"
    return [
        str(snap.vehicle),
        str(snap.sysid),
        snap.mode or "-",
        "yes" if snap.armed else "no",
        item,
        _phase(snap),
        f"{snap.flown_s:.0f}/{snap.planned_s:.0f} s",
        battery,
        _sensors(snap, done, ids),
    ]


def fleet_line(states: Sequence[VehicleSnapshot], plan: PlannedFleet) -> str:
    """How many sensors' data the fleet has collected, and which are still to come."""
    problem = plan.problem
    total = fleet_collected((s.collected for s in states), problem.n)
    done = set(collected_sensors(total, problem.data))
    line = f"fleet: {len(done)}/{problem.n} sensors collected"
    missing = [i for i in range(problem.n) if i not in done]
    if missing and problem.n <= LIST_SENSORS_UP_TO:
        line += "; still to come: " + " ".join(
            f"{problem.sensors[i].id} ({min(1.0, total[i] / problem.data[i]):.0%})" for i in missing
        )
    landed = sum(1 for s in states if s.counts and s.landed_and_disarmed)
    flying = sum(1 for s in states if s.counts)
    return line + f"; {landed}/{flying} vehicles landed"


def render(states: Sequence[VehicleSnapshot], plan: PlannedFleet) -> str:
    """The table: one row per vehicle, then the fleet's line. Pure: the same input, the same text.

    Columns: vehicle, sysid, mode, armed, item k/N, phase (with "silent N s" when the vehicle
    has not been heard for a while), time flown / planned, battery, the sensors of its plan
    whose data is in (count, and ids for small fields), and its last status text.
    """
    problem = plan.problem
    ids = [s.id for s in problem.sensors]
    total = fleet_collected((s.collected for s in states), problem.n)
    done = set(collected_sensors(total, problem.data))
    header = "  ".join(f"{name:<{width}}" for name, width in _COLUMNS) + "  last status"
    lines = [header.rstrip()]
    for snap in states:
        cells = _cells(snap, done, ids)  # an empty mission has fewer cells than columns
        widths = [width for _, width in _COLUMNS]
        row = "  ".join(
            f"{_clip(cell, width):<{width}}" for cell, width in zip(cells, widths, strict=False)
        )
        if snap.counts and snap.last_text:
            row += "  " + _clip(snap.last_text, TEXT_WIDTH)
        lines.append(row.rstrip())
    lines.append(fleet_line(states, plan))
    return "\n".join(lines)


def status_line(
    snap: VehicleSnapshot, plan: PlannedFleet, collected: set[int] | None = None
) -> str:
    """One vehicle on one line, for logs and pipes; ``collected``: sensors the fleet has done
    (by default, what this vehicle alone has)."""
    ids = [s.id for s in plan.problem.sensors]
    if not snap.counts:
        return f"vehicle {snap.vehicle}: empty mission"
    if not snap.heard:
        return f"vehicle {snap.vehicle} (sysid {snap.sysid}): never heard"
    if collected is None:
        collected = set(collected_sensors(snap.collected, plan.problem.data))
    done = [i for i in snap.planned_sensors if i in collected]
    line = (
        f"vehicle {snap.vehicle}: {snap.mode or '-'} {'armed' if snap.armed else 'disarmed'}, "
        f"item {snap.item if snap.item is not None else '-'}/{snap.items_total}, {_phase(snap)}, "
        f"{snap.flown_s:.0f}/{snap.planned_s:.0f} s"
    )
    if snap.battery_pct is not None:
        line += f", battery {snap.battery_pct}%"
    if snap.planned_sensors:
        line += f", sensors collected {len(done)}/{len(snap.planned_sensors)}"
        if len(ids) <= LIST_SENSORS_UP_TO and done:
            line += " (" + " ".join(ids[i] for i in done) + ")"
    if snap.last_text:
        line += f" | {_clip(snap.last_text, TEXT_WIDTH)}"
    return line


class LiveView:
    """On a terminal, the table redrawn in place at about 2 Hz; into a pipe or a file, one line
    per vehicle when its phase, mode or armed state changes, and all of them every 10 s."""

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

    def update(self, states: Sequence[VehicleSnapshot], now_s: float) -> None:
        if self.tty:
            if self._last_draw_s is None or now_s - self._last_draw_s >= self.redraw_s:
                self._draw(states)
                self._last_draw_s = now_s
            return
        everyone = self._last_all_s is None or now_s - self._last_all_s >= self.lines_every_s
        if everyone:
            self._last_all_s = now_s
        problem = self.plan.problem
        total = fleet_collected((s.collected for s in states), problem.n)
        done = set(collected_sensors(total, problem.data))
        for snap in states:
            key = (snap.phase, snap.mode, snap.armed, snap.heard, snap.landed_and_disarmed)
            if everyone or self._last_key.get(snap.vehicle) != key:
                print(status_line(snap, self.plan, done), file=self.out)
            self._last_key[snap.vehicle] = key
        if everyone:
            print(fleet_line(states, self.plan), file=self.out)
        self.out.flush()

    def close(self, states: Sequence[VehicleSnapshot], now_s: float) -> None:
        """The last state stays on screen above the summary."""
        if self.tty:
            self._draw(states)

    def _draw(self, states: Sequence[VehicleSnapshot]) -> None:
        # Lines longer than the terminal would wrap and break the cursor-up count.
        width = shutil.get_terminal_size((120, 24)).columns
        lines = [_clip(line, width - 1) for line in render(states, self.plan).split("\n")]
        if self._drawn_lines:
            self.out.write(f"\x1b[{self._drawn_lines}F\x1b[J")
        self.out.write("\n".join(lines) + "\n")
        self.out.flush()
        self._drawn_lines = len(lines)
