"""The flight report as text: the table of vehicles, gaps and re-plans, the timeline, sensors."""

from __future__ import annotations

from ftpgcs.telemetry.events import ReplanEvent, clock_text
from ftpgcs.telemetry.report_compare import FlightReport


def format_report(report: FlightReport) -> str:
    """What ``ftpgcs report`` prints: every vehicle's flight, then every sensor's data."""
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


def _where(xy_m: tuple[float, float]) -> str:
    """'40 m east, 812 m north of the base'."""
    east_m, north_m = xy_m
    return (
        f"{abs(east_m):.0f} m {'east' if east_m >= 0 else 'west'}, "
        f"{abs(north_m):.0f} m {'north' if north_m >= 0 else 'south'} of the base"
    )


def _replan_details(e: ReplanEvent) -> list[str]:
    """When (the clock), where each lost copter was last heard, and where each copter given a
    new mission was then and what it took over: what the picture marks, in words."""
    lines = []
    for vehicle, spot in zip(e.lost, e.lost_at_m, strict=True):
        heard = "never heard in flight" if spot is None else f"last heard {_where(spot)}"
        lines.append(f"vehicle {vehicle} {heard}")
    when = f"at {clock_text(e.at_wall_s)}"
    lines = [f"{when}: {lines[0]}", *lines[1:]] if lines else [when]
    moved = dict(e.moved)
    for vehicle, track in e.tracks_m:
        if not track:
            continue
        taken = moved.get(vehicle, ())
        what = f", takes over {', '.join(taken)}" if taken else ""
        lines.append(f"vehicle {vehicle} given its new mission at {_where(track[0])}{what}")
    return lines


def _events(report: FlightReport) -> list[tuple[float, str, list[str]]]:
    """(wall time, what happened, its details) for the timeline: take-offs, re-plans,
    landings."""
    events: list[tuple[float, str, list[str]]] = []
    for v in report.vehicles:
        if v.took_off_wall_s is not None:
            events.append((v.took_off_wall_s, f"vehicle {v.vehicle} takes off", []))
        if v.landed_wall_s is not None:
            where = "at the base" if v.landed_at_base else "away from the base"
            events.append((v.landed_wall_s, f"vehicle {v.vehicle} lands {where}", []))
    for e in report.events:
        lost = ", ".join(f"vehicle {v} ({why})" for v, why in zip(e.lost, e.reasons, strict=True))
        took = "; ".join(f"vehicle {v} takes {len(ids)}" for v, ids in e.moved if ids)
        head = e.cause or f"{lost} out"  # a re-plan for the wind loses no copter
        what = f"re-plan: {head}" + (f"; {took}" if took else "")
        events.append((e.at_wall_s, what, _replan_details(e)))
    return sorted(events, key=lambda e: e[0])


def timeline(report: FlightReport) -> list[str]:
    """The flight's events, in seconds from the first take-off (empty without a re-plan:
    the table above says it all then)."""
    if not report.events:
        return []
    zero = report.start_wall_s
    assert zero is not None  # there is a re-plan
    lines = ["timeline (wall-clock seconds from the first take-off):"]
    if report.sped_up:
        lines.append(
            f"  (the vehicles' clocks ran {report.clock_rate:.3g}x the ground station's, a "
            "simulation sped up: the flown times above are on their clocks)"
        )
    for t, what, details in _events(report):
        lines.append(f"  {t - zero:>7.0f} s  {what}")
        # Indented under the event's text, and without the "N s" column, so that a reader
        # (or a script) taking one event per timed line still does.
        lines += [f"{'':13}{detail}" for detail in details]
    return lines
