"""report.png: the flown tracks over the planned ones on the field, and the re-plans on a timeline.

The legends go in a column beside the map, never over it: a legend inside the field hides the
sensors under it. A re-plan is drawn where it happened (the lost copter's last position, and
where each copter that got a new mission was), when (the clock and the seconds from the first
take-off) and who, on the map and on the timeline below it.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PatchCollection
from matplotlib.figure import Figure
from matplotlib.legend import Legend
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch
from matplotlib.patheffects import withStroke

from ftpgcs.formats.tracks import track_points, vehicle_colour
from ftpgcs.telemetry.events import ReplanEvent, clock_text
from ftpgcs.telemetry.report_compare import FlightReport, FlownVehicle
from ftpgcs.telemetry.report_log import FlightLog

DPI = 100
_MAP_IN = 7.5  # the map's longer side in inches
_MAP_MIN_IN = 4.5  # its shorter side at least, so that the legends beside it fit
_LEGEND_ROWS = 16  # vehicles per legend column
_DONE_FACE, _DONE_EDGE = "#dcefdc", "#7fbf7f"
_SHORT_FACE, _SHORT_EDGE = "#f8dcdc", "#d98c8c"
_REPLAN_INK = "#b22222"
_LABEL_BOX = {"boxstyle": "round,pad=0.2", "facecolor": "white", "alpha": 0.85, "linewidth": 0}
# On the map a label is haloed, not boxed: a box would hide the sensors' labels under it.
_HALO = [withStroke(linewidth=2.5, foreground="white")]


@dataclass(frozen=True)
class ReportFigure:
    """The report's figure and its parts, for the PNG and for tests that measure it."""

    figure: Figure
    map: Axes
    legend_column: Axes
    """Beside the map: the vehicles' legend and the key (no data drawn there)."""
    legends: tuple[Legend, ...]
    timeline: Axes | None
    """Below the map when the flight was re-planned, else None."""


def render_report_png(log: FlightLog, report: FlightReport) -> bytes:
    """The PNG of ``report_figure``."""
    figure = report_figure(log, report).figure
    buffer = io.BytesIO()
    # No software/version stamp, so that two files differ only where their pictures do.
    figure.savefig(buffer, format="png", dpi=DPI, metadata={"Software": None})
    return buffer.getvalue()


def report_figure(log: FlightLog, report: FlightReport) -> ReportFigure:
    """Flown tracks (solid) over the planned ones (dashed), disks green when collected, the
    re-plans marked; the legends beside the map, the timeline below it."""
    m = len(log.plan.vehicles)
    extent = _extent(log, report)
    # The map keeps the field's shape (equal axes), its longer side _MAP_IN.
    width_m, height_m = extent[1] - extent[0], extent[3] - extent[2]
    map_w_in = _MAP_IN * min(1.0, width_m / height_m)
    map_h_in = max(_MAP_IN * min(1.0, height_m / width_m), _MAP_MIN_IN)
    timeline_h_in = 1.1 + 0.3 * m if report.events else 0.0
    legend_in = 3.5  # a first guess, corrected once the legends are laid out
    figure = Figure(figsize=(map_w_in + 1.0 + legend_in, map_h_in + 1.2 + timeline_h_in), dpi=DPI)
    figure.set_layout_engine("constrained")
    FigureCanvasAgg(figure)
    if report.events:
        grid = figure.add_gridspec(
            2, 2, width_ratios=(map_w_in, legend_in), height_ratios=(map_h_in, timeline_h_in)
        )
        timeline: Axes | None = figure.add_subplot(grid[1, :])
    else:
        grid = figure.add_gridspec(1, 2, width_ratios=(map_w_in, legend_in))
        timeline = None
    ax = figure.add_subplot(grid[0, 0])
    column = figure.add_subplot(grid[0, 1])
    column.set_axis_off()

    handles = _draw_map(ax, log, report, extent)
    legends = _legends(column, handles, _key(report), m)
    if timeline is not None:
        _draw_timeline(timeline, report, m)

    # The legends' sizes are known only once laid out: the column is then made as wide as the
    # widest, and the key goes just below the vehicles.
    figure.draw_without_rendering()
    legend_in = max(legend.get_window_extent().width for legend in legends) / DPI + 0.15
    grid.set_width_ratios((map_w_in, legend_in))
    figure.set_size_inches(map_w_in + 1.0 + legend_in, map_h_in + 1.2 + timeline_h_in)
    figure.draw_without_rendering()
    # The vehicles' legend starts level with the map's top (the column is as tall as the map's
    # cell, the map inside it shorter when the field is wide), the key just below it.
    to_column = column.transAxes.inverted()
    top = float(to_column.transform((0.0, ax.get_window_extent().y1))[1])
    legends[0].set_bbox_to_anchor((0.0, min(1.0, top)), transform=column.transAxes)
    figure.draw_without_rendering()
    vehicles_box = legends[0].get_window_extent().transformed(to_column)
    legends[1].set_bbox_to_anchor((0.0, vehicles_box.y0 - 0.03), transform=column.transAxes)
    return ReportFigure(figure, ax, column, legends, timeline)


def _extent(log: FlightLog, report: FlightReport) -> list[float]:
    """(east min, east max, north min, north max): the disks, the base, what was flown and
    what the re-plans planned."""
    problem = log.plan.problem
    r = problem.disk_radius_m
    xy = problem.xy_m
    east = [xy[:, 0].min() - r, xy[:, 0].max() + r, 0.0]
    north = [xy[:, 1].min() - r, xy[:, 1].max() + r, 0.0]
    for points in log.tracks_m:
        if len(points):
            east += [points[:, 0].min(), points[:, 0].max()]
            north += [points[:, 1].min(), points[:, 1].max()]
    for event in report.events:
        for _, track in event.tracks_m:
            east += [e for e, _ in track]
            north += [n for _, n in track]
    extent = [float(min(east)), float(max(east)), float(min(north)), float(max(north))]
    pad = 0.04 * max(extent[1] - extent[0], extent[3] - extent[2], 1.0)
    return [extent[0] - pad, extent[1] + pad, extent[2] - pad, extent[3] + pad]


def _draw_map(ax: Axes, log: FlightLog, report: FlightReport, extent: list[float]) -> list[Line2D]:
    """The field, the tracks and the re-plans; the vehicles' legend handles."""
    plan = log.plan
    problem = plan.problem
    r = problem.disk_radius_m
    m = len(plan.vehicles)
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
    gone = dict(report.out)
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
        label = _vehicle_label(k, flown, gone)
        handles.append(Line2D([], [], color=colour, linewidth=1.8, label=label))
    zero = report.start_wall_s
    for number, event in enumerate(report.events, start=1):
        _draw_replan_on_map(ax, event, _replan_name(number, report), _when(event, zero), m)
    ax.scatter([0.0], [0.0], marker="*", s=220, color="black", edgecolor="white", zorder=7)
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    ax.set_xlabel("east of the base (m)")
    ax.set_ylabel("north of the base (m)")
    verdict = (
        "every sensor's data collected"
        if report.all_collected
        else f"not collected: {', '.join(report.missing)}"
    )
    ax.set_title(f"{report.scenario}: flown (solid) over planned (dashed)\n{verdict}", fontsize=10)
    return handles


def _vehicle_label(k: int, flown: FlownVehicle, gone: dict[int, str]) -> str:
    if not flown.counts:
        return f"vehicle {k}: empty mission"
    label = f"vehicle {k}: flown {flown.flown_s:.0f} s / "
    if flown.expected_s is not None:
        label += f"expected {flown.expected_s:.0f} s (paper model {flown.planned_s:.0f} s)"
    else:
        label += f"paper model {flown.planned_s:.0f} s"
    if flown.vehicle in gone:
        label += " (out of the mission)"
    elif flown.flew and not flown.landed:
        label += " (not landed)"
    elif flown.replanned:
        label += " (re-planned)"
    return label


def _replan_name(number: int, report: FlightReport) -> str:
    return "re-plan" if len(report.events) == 1 else f"re-plan {number}"


def _when(event: ReplanEvent, zero: float | None) -> str:
    """The re-plan's time as the timeline gives it: the clock, and seconds from its zero."""
    after = "" if zero is None else f" (+{event.at_wall_s - zero:.0f} s)"
    return f"{clock_text(event.at_wall_s)}{after}"


def _new_missions(event: ReplanEvent) -> list[tuple[int, tuple[str, ...]]]:
    """(vehicle, sensor ids it took over) for each vehicle the re-plan gave a new mission."""
    moved = dict(event.moved)
    return [(v, moved.get(v, ())) for v, _ in event.tracks_m]


def _draw_replan_on_map(ax: Axes, event: ReplanEvent, name: str, when: str, m: int) -> None:
    """Where each lost copter was last heard (X), where each copter given a new mission was
    then (diamond) and the new missions' tracks (wide and pale, under the flown ones)."""
    for number, track in event.tracks_m:
        xy_m = np.array(track, dtype=float).reshape(-1, 2)
        ax.plot(
            *xy_m.T,
            color=vehicle_colour(number, m),
            linewidth=5.0,
            alpha=0.3,
            solid_capstyle="round",
            zorder=2,
        )
    for number, spot in zip(event.lost, event.lost_at_m, strict=True):
        if spot is None:
            continue
        _mark(ax, spot, vehicle_colour(number, m), lost=True)
        ax.annotate(
            f"vehicle {number} lost\n{name} {when}",
            spot,
            xytext=(8, -6),
            textcoords="offset points",
            va="top",
            fontsize=7.5,
            color=_REPLAN_INK,
            path_effects=_HALO,
            zorder=9,
        )
    for number, taken in _new_missions(event):
        track = dict(event.tracks_m)[number]
        if not track:
            continue
        start = track[0]
        _mark(ax, start, vehicle_colour(number, m), lost=False)
        what = f": takes over {', '.join(taken)}" if taken else ""
        ax.annotate(
            f"vehicle {number} new mission{what}",
            start,
            xytext=(7, 4),
            textcoords="offset points",
            fontsize=7,
            color=_REPLAN_INK,
            path_effects=_HALO,
            zorder=9,
        )


def _mark(ax: Axes, at: tuple[float, float], colour: str, *, lost: bool) -> None:
    """A lost copter's X, or the diamond of one given a new mission (the key shows both)."""
    ax.scatter(
        [at[0]],
        [at[1]],
        marker="X" if lost else "D",
        s=140 if lost else 55,
        color=colour,
        edgecolor="black",
        linewidth=0.8,
        zorder=8,
    )


def _key(report: FlightReport) -> list[Line2D | Patch]:
    key: list[Line2D | Patch] = [
        Line2D([], [], color="grey", linewidth=1.8, label="flown"),
        Line2D([], [], color="grey", linewidth=1.0, linestyle="--", label="planned"),
        Patch(facecolor=_DONE_FACE, edgecolor=_DONE_EDGE, label="collected"),
        Patch(facecolor=_SHORT_FACE, edgecolor=_SHORT_EDGE, label="short"),
    ]
    if report.events:
        key += [
            Line2D(
                [],
                [],
                color="grey",
                linewidth=5.0,
                alpha=0.3,
                label="new mission from a re-plan in flight",
            ),
            Line2D(
                [],
                [],
                color="grey",
                marker="X",
                markersize=9,
                linestyle="",
                markeredgecolor="black",
                label="lost: last heard here (out of the mission)",
            ),
            Line2D(
                [],
                [],
                color="grey",
                marker="D",
                markersize=6,
                linestyle="",
                markeredgecolor="black",
                label="given a new mission here",
            ),
            Line2D(
                [],
                [],
                color="grey",
                linewidth=1.5,
                linestyle=":",
                label="timeline: silent until declared lost",
            ),
        ]
    return key


def _legends(
    column: Axes, vehicles: list[Line2D], key: list[Line2D | Patch], m: int
) -> tuple[Legend, Legend]:
    """The vehicles' legend at the top of the column beside the map, the key below it."""
    first = column.legend(
        handles=vehicles,
        loc="upper left",
        bbox_to_anchor=(0.0, 1.0),
        borderaxespad=0.0,
        fontsize=7.5,
        ncols=max(1, math.ceil(m / _LEGEND_ROWS)),
        title="vehicles",
        title_fontsize=8,
    )
    column.add_artist(first)
    second = column.legend(
        handles=key, loc="upper left", borderaxespad=0.0, fontsize=7.5, title="key"
    )
    return first, second


def _draw_timeline(ax: Axes, report: FlightReport, m: int) -> None:
    """Each vehicle's flight as a bar from take-off to landing; each re-plan across them, with
    who was lost (X) and who got a new mission (diamond)."""
    zero = report.start_wall_s
    assert zero is not None  # drawn only with a re-plan
    ends = [zero]
    for k, v in enumerate(report.vehicles, start=1):
        if v.took_off_wall_s is None:
            continue
        end = v.landed_wall_s if v.landed_wall_s is not None else v.last_wall_s
        width = max(0.0, (end or v.took_off_wall_s) - v.took_off_wall_s)
        ax.barh(k, width, left=v.took_off_wall_s - zero, height=0.5, color=vehicle_colour(k, m))
        ends.append(v.took_off_wall_s + width)
    ends += [e.at_wall_s for e in report.events]
    span_s = max(max(ends) - zero, 1.0)
    by_number = {v.vehicle: v for v in report.vehicles}
    for number, event in enumerate(report.events, start=1):
        t = event.at_wall_s - zero
        # Labels go right of the line, or left of it near the end, so that they stay inside.
        side, ha = (6, "left") if t < 0.6 * span_s else (-6, "right")
        ax.axvline(t, color=_REPLAN_INK, linewidth=1.0, linestyle="--", zorder=1)
        ax.annotate(
            f"{_replan_name(number, report)} {_when(event, zero)}",
            (t, 0.3),
            xytext=(side // 2, -2),
            textcoords="offset points",
            ha=ha,
            va="top",
            fontsize=7.5,
            color=_REPLAN_INK,
            zorder=6,
        )
        for vehicle, why in zip(event.lost, event.reasons, strict=True):
            flown = by_number.get(vehicle)
            last = None if flown is None else flown.last_wall_s
            if last is not None and last < event.at_wall_s:
                # From the last sample heard to the decision: the wait before it was declared.
                ax.plot(
                    [last - zero, t],
                    [vehicle, vehicle],
                    color="grey",
                    linestyle=":",
                    linewidth=1.5,
                    zorder=2,
                )
            _mark(ax, (t, vehicle), vehicle_colour(vehicle, m), lost=True)
            _row_label(ax, t, vehicle, f"vehicle {vehicle} lost ({why})", side, ha)
        for vehicle, taken in _new_missions(event):
            _mark(ax, (t, vehicle), vehicle_colour(vehicle, m), lost=False)
            what = f": takes over {', '.join(taken)}" if taken else ""
            _row_label(ax, t, vehicle, f"new mission{what}", side, ha)
    ax.set_xlim(-0.02 * span_s, 1.03 * span_s)
    ax.set_yticks(range(1, m + 1), [f"vehicle {k}" for k in range(1, m + 1)], fontsize=7.5)
    ax.set_ylim(m + 0.7, -0.4)  # room above vehicle 1 for the re-plans' labels
    clock = "ground station clock"
    if report.sped_up:
        # The legend's flown times are on the vehicles' clocks: say why the bars are shorter.
        clock += f"; the vehicles' clocks ran {report.clock_rate:.3g}x, a simulation sped up"
    ax.set_xlabel(f"seconds from the first take-off ({clock})")
    ax.set_title("timeline", fontsize=9)


def _row_label(ax: Axes, t: float, row: int, text: str, side: int, ha: str) -> None:
    ax.annotate(
        text,
        (t, row),
        xytext=(side, 0),
        textcoords="offset points",
        ha=ha,
        va="center",
        fontsize=7,
        color=_REPLAN_INK,
        bbox=_LABEL_BOX,
        zorder=6,
    )
