"""The monitor's summary as the user reads it, printed once ``Monitor.run`` has ended."""

from __future__ import annotations

import sys
from typing import TextIO

from ftpgcs.telemetry.events import Event, MonitorEnded, MonitorSummary, clock_text
from ftpgcs.telemetry.view import flown_text


class SummaryPrinter:
    """Prints ``format_summary`` at the end of ``Monitor.run`` (a bare ``finish`` is quiet)."""

    def __init__(self, out: TextIO | None = None) -> None:
        self.out = out if out is not None else sys.stdout

    def on_event(self, event: Event) -> None:
        if isinstance(event, MonitorEnded) and event.in_run:
            print(format_summary(event.summary), file=self.out, flush=True)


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
    if summary.signing:
        lines.append(
            f"signing: ignored {summary.ignored_unsigned} unsigned and "
            f"{summary.ignored_bad_signature} wrongly signed messages"
        )
    lines.append(f"log: {summary.log_dir}")
    return "\n".join(lines)


__all__ = ["SummaryPrinter", "format_summary"]
