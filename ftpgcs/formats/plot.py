"""plan.png: a map of a flight plan in local metres, for a person to check at a glance."""

from __future__ import annotations

import io
import itertools
import math
import os
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch, PathPatch
from matplotlib.path import Path as MplPath
from matplotlib.patheffects import withStroke
from matplotlib.transforms import Affine2D, ScaledTranslation

from ftpgcs.formats.atomic import write_bytes
from ftpgcs.formats.tracks import track_points, vehicle_colour
from ftpgcs.planning.plan import FlightPlan, Leg, LegKind, Point
from ftpgcs.planning.sorties import CAMPAIGN_SUFFIX
from ftpgcs.scenario import Scenario

__all__ = ["DPI", "LABELS_MAX", "render_plot", "write_plot"]

DPI = 100
_MAP_IN = 7.5  # the map's longer side in inches; the legends go beside it
_LEGEND_ROWS = 16  # vehicles per legend column, so 30 vehicles still fit beside the map
_DISK_FACE = "#e3eef8"
_DISK_EDGE = "#9dbbd9"
_KEY_GAP_IN = 0.2  # between the vehicles' legend and the key below it


LABELS_MAX = 300
"""Sensor ids and hover times are written beside their marks on fields up to this size."""


def render_plot(scenario: Scenario, plan: FlightPlan) -> bytes:
    """The PNG image of ``plan`` over ``scenario``'s field."""
    problem = scenario.problem
    m = len(plan.vehicles)
    cruise_alt_m = problem.fleet.cruise_alt_m
    r = problem.disk_radius_m
    xy = problem.xy_m
    extent = _extent(xy, r)
    # The map's longer side is _MAP_IN; the figure follows the field's shape, so a long thin
    # field does not float in white space. It stays tall enough for the legends.
    width_m, height_m = extent[1] - extent[0], extent[3] - extent[2]
    map_w_in = _MAP_IN * min(1.0, width_m / height_m)
    map_h_in = max(_MAP_IN * min(1.0, height_m / width_m), 4.5)
    columns = max(1, math.ceil(m / _LEGEND_ROWS))
    legend_in = 2.4 * columns  # a first guess, corrected once the legends are laid out
    figure = Figure(figsize=(map_w_in + 0.9 + legend_in, map_h_in + 0.9), dpi=DPI)
    figure.set_layout_engine("constrained")
    FigureCanvasAgg(figure)
    ax, legend_ax = figure.subplots(1, 2, width_ratios=[map_w_in, legend_in])
    legend_ax.set_axis_off()
    if scenario.terrain is not None:
        _contours(ax, scenario)

    # Every disk in one path: one artist to draw, whatever the field's size (an artist per
    # disk took most of a second at 1,000 sensors). Added as an artist, not a patch, because
    # the axes' limits are set below and finding a path of curves' extent is slow.
    ax.add_artist(
        PathPatch(
            _disks_path(xy, r), facecolor=_DISK_FACE, edgecolor=_DISK_EDGE, linewidth=0.8, zorder=1
        )
    )
    ax.scatter(xy[:, 0], xy[:, 1], s=12, color="black", zorder=5)
    # Ids are small and grey: they are for finding a sensor named in a report, not for reading.
    # On big fields they would be an unreadable grey carpet that takes a minute to draw.
    small = max(5.0, 7.5 - problem.n / 40)
    for s in problem.sensors if problem.n <= LABELS_MAX else ():
        ax.annotate(
            s.id,
            (s.east_m, s.north_m),
            xytext=(3, 3),
            textcoords="offset points",
            fontsize=small,
            color="#555555",
            zorder=6,
        )

    longest = max(range(m), key=lambda k: plan.vehicles[k].predicted_time_s) if m else -1
    vehicle_handles: list[Line2D] = []
    heads: list[tuple[float, float, float]] = []
    head_colours: list[str] = []
    for k, vehicle in enumerate(plan.vehicles, start=1):
        colour = vehicle_colour(k, m)
        points = np.array(track_points(vehicle.legs), dtype=float).reshape(-1, 3)
        label = _vehicle_label(k, plan, k - 1 == longest)
        (line,) = ax.plot(
            points[:, 0], points[:, 1], color=colour, linewidth=1.6, zorder=3, label=label
        )
        if not vehicle.legs:
            line.set_linestyle(":")
        vehicle_handles.append(line)
        vehicle_heads = _arrows(points)
        heads += vehicle_heads
        head_colours += [colour] * len(vehicle_heads)
        _stops(ax, vehicle.legs, colour, cruise_alt_m, labelled=problem.n <= LABELS_MAX)
        _number(ax, points, k, colour)

    _draw_arrows(ax, heads, head_colours)
    ax.scatter(
        [0.0], [0.0], marker="*", s=260, color="black", edgecolor="white", linewidth=0.8, zorder=7
    )

    _frame_axes(ax, extent)
    ax.set_title(_title(scenario, plan), fontsize=10.5)

    key = [
        Line2D([], [], marker="*", markersize=13, color="black", linestyle="", label="base"),
        Line2D([], [], marker="o", markersize=4, color="black", linestyle="", label="sensor"),
        Patch(facecolor=_DISK_FACE, edgecolor=_DISK_EDGE, label=f"disk, r = {r:.0f} m"),
        Line2D(
            [],
            [],
            marker="o",
            markersize=7,
            markerfacecolor="white",
            markeredgecolor="black",
            linestyle="",
            label=f"hover at cruise, {cruise_alt_m:.0f} m",
        ),
        Line2D(
            [],
            [],
            marker="v",
            markersize=8,
            markerfacecolor="black",
            markeredgecolor="white",
            linestyle="",
            label="dive (to altitude, hover)",
        ),
    ]
    vehicles_legend = legend_ax.legend(
        handles=vehicle_handles,
        loc="upper left",
        bbox_to_anchor=(0.0, 1.0),
        borderaxespad=0.0,
        fontsize=8,
        ncols=columns,
        title="predicted mission time",
        title_fontsize=8.5,
    )
    legend_ax.add_artist(vehicles_legend)
    key_legend = legend_ax.legend(
        handles=key, loc="upper left", borderaxespad=0.0, fontsize=8, title="key"
    )
    # A legend's size does not depend on where it is placed: measured now, the legend column is
    # made as wide as its widest legend and the key hangs just below the vehicles, so that the
    # figure is laid out and drawn once, when saved.
    vehicles_box = vehicles_legend.get_window_extent()
    widest_in = max(vehicles_box.width, key_legend.get_window_extent().width) / DPI
    legend_in = widest_in + 0.1
    gridspec = ax.get_gridspec()
    assert gridspec is not None  # made by subplots above
    gridspec.set_width_ratios([map_w_in, legend_in])
    figure.set_size_inches(map_w_in + 0.9 + legend_in, map_h_in + 0.9)
    below = ScaledTranslation(
        0.0, -(vehicles_box.height / DPI + _KEY_GAP_IN), figure.dpi_scale_trans
    )
    key_legend.set_bbox_to_anchor((0.0, 1.0), transform=legend_ax.transAxes + below)

    buffer = io.BytesIO()
    # No software/version stamp, so that two files differ only where their pictures do.
    figure.savefig(buffer, format="png", dpi=DPI, metadata={"Software": None})
    return buffer.getvalue()


def write_plot(path: str | os.PathLike[str], scenario: Scenario, plan: FlightPlan) -> None:
    """Write the PNG of ``plan`` to ``path``; on failure no file or temporary file is left."""
    write_bytes(Path(path), render_plot(scenario, plan))


def _campaign(plan: FlightPlan) -> bool:
    return plan.algorithm.endswith(CAMPAIGN_SUFFIX)


def _vehicle_label(k: int, plan: FlightPlan, longest: bool) -> str:
    vehicle = plan.vehicles[k - 1]
    what = "sortie" if _campaign(plan) else "vehicle"
    if not vehicle.legs:
        return f"{what} {k}: grounded"
    count = sum(1 for amount in vehicle.collected.values() if amount > 0)
    noun = "sensor" if count == 1 else "sensors"
    mark = " (longest)" if longest and len(plan.vehicles) > 1 else ""
    return f"{what} {k}: {vehicle.predicted_time_s:.0f} s, {count} {noun}{mark}"


def _title(scenario: Scenario, plan: FlightPlan) -> str:
    problem = scenario.problem
    m = len(plan.vehicles)
    first = (
        f"{scenario.name}: {plan.algorithm}, {problem.n} sensors, "
        f"{m} {'vehicle' if m == 1 else 'vehicles'}"
    )
    longest_s, bound_s = plan.max_time_s, plan.lower_bound_s
    if _campaign(plan):
        first = f"{scenario.name}: {plan.algorithm}, {problem.n} sensors, {m} sorties"
        return f"{first}\nlongest sortie {longest_s:.0f} s (plan.json: who flies which when)"
    second = f"longest mission {longest_s:.0f} s, lower bound {bound_s:.0f} s"
    if bound_s > 0:
        second += f" (x{longest_s / bound_s:.2f})"
    return f"{first}\n{second}"


def _arrows(points: np.ndarray) -> list[tuple[float, float, float]]:
    """(east, north, heading in radians) of one small arrowhead halfway along each long
    horizontal leg: it shows which way the leg is flown, which the line alone does not; short
    legs would only add clutter."""
    span_m = float(np.ptp(points[:, :2], axis=0).max()) if len(points) else 0.0
    heads = []
    for a, b in itertools.pairwise(points):
        length_m = math.hypot(b[0] - a[0], b[1] - a[1])
        if length_m < max(1.0, 0.08 * span_m):
            continue
        heads.append(
            (float(a[0] + b[0]) / 2, float(a[1] + b[1]) / 2, math.atan2(b[1] - a[1], b[0] - a[0]))
        )
    return heads


_HEAD_LENGTH_PT = 5.6
_HEAD_HALF_WIDTH_PT = 2.8


def _draw_arrows(ax: Axes, heads: list[tuple[float, float, float]], colours: list[str]) -> None:
    """Every arrowhead as one collection: triangles sized in points, placed in metres (the map's
    aspect is equal, so a heading in metres is the heading on the page)."""
    if not heads:
        return
    shape = np.array(
        [
            [0.0, 0.0],
            [-_HEAD_LENGTH_PT, _HEAD_HALF_WIDTH_PT],
            [-_HEAD_LENGTH_PT, -_HEAD_HALF_WIDTH_PT],
        ]
    )
    triangles = []
    for _, _, heading in heads:
        c, s = math.cos(heading), math.sin(heading)
        triangles.append(shape @ np.array([[c, s], [-s, c]]))
    # The tip at the leg's middle.
    ax.add_collection(
        PolyCollection(
            triangles,
            offsets=[(east, north) for east, north, _ in heads],
            offset_transform=ax.transData,
            transform=Affine2D().scale(DPI / 72.0),
            facecolors=colours,
            edgecolors="none",
            zorder=3,
        ),
        autolim=False,
    )


def _stops(
    ax: Axes, legs: tuple[Leg, ...], colour: str, cruise_alt_m: float, labelled: bool
) -> None:
    """Mark where the vehicle stops to listen: hovers at the cruise altitude, and dives;
    with ``labelled``, say how long (and how deep) beside each."""
    hovers: list[tuple[Point, float]] = []
    dives: list[tuple[Point, float]] = []
    for j, leg in enumerate(legs):
        after = legs[j + 1] if j + 1 < len(legs) else None
        if leg.kind is LegKind.DIVE:
            # A dive is marked even with a 0 s hover: the descent and climb gather the data.
            held = after.hover_s if after is not None and after.kind is LegKind.HOVER else 0.0
            dives.append((leg.end, held))
            continue
        # A hover after a dive is marked with the dive (1 mm below cruise is rounding). A 0 s
        # hover is only a place the plan keeps in case one is needed, the data having come in
        # flight: marking it would show a stop that is not flown.
        at_cruise = leg.start[2] >= cruise_alt_m - 1e-3
        if leg.kind is LegKind.HOVER and leg.hover_s > 0 and at_cruise:
            hovers.append((leg.start, leg.hover_s))
    if hovers:
        ax.scatter(
            [p[0] for p, _ in hovers],
            [p[1] for p, _ in hovers],
            s=38,
            marker="o",
            facecolor="white",
            edgecolor=colour,
            linewidth=1.6,
            zorder=4,
        )
    if dives:
        ax.scatter(
            [p[0] for p, _ in dives],
            [p[1] for p, _ in dives],
            s=60,
            marker="v",
            color=colour,
            edgecolor="black",
            linewidth=0.7,
            zorder=4,
        )
    if not labelled:
        return
    # A rounded "0.0 s" next to a marker would read as a mistake, so short hovers say nothing.
    labels = [(p, _seconds(held_s)) for p, held_s in hovers if held_s >= 0.05]
    for p, held_s in dives:
        labels.append((p, f"{p[2]:.0f} m" + (f", {_seconds(held_s)}" if held_s >= 0.05 else "")))
    for p, text in labels:
        ax.annotate(
            text,
            (p[0], p[1]),
            xytext=(6, -10),
            textcoords="offset points",
            fontsize=6.5,
            color="#333333",
            path_effects=[withStroke(linewidth=2.0, foreground="white")],
            zorder=8,
        )


def _seconds(duration_s: float) -> str:
    return f"{duration_s:.0f} s" if duration_s >= 10 else f"{duration_s:.1f} s"


def _number(ax: Axes, points: np.ndarray, k: int, colour: str) -> None:
    # The vehicle's number at its farthest point from the base, where tracks have spread
    # apart: with many vehicles colours alone are hard to match with the legend.
    if len(points) < 2:
        return
    far = points[int(np.argmax(np.hypot(points[:, 0], points[:, 1])))]
    red, green, blue = (int(colour[i : i + 2], 16) for i in (1, 3, 5))
    # Dark text on light colours and white on dark ones, by the colour's luma (Rec. 601).
    ink = "black" if 0.299 * red + 0.587 * green + 0.114 * blue > 150 else "white"
    ax.annotate(
        str(k),
        (float(far[0]), float(far[1])),
        xytext=(0, 9),
        textcoords="offset points",
        ha="center",
        va="bottom",
        fontsize=7,
        fontweight="bold",
        color=ink,
        bbox={"boxstyle": "round,pad=0.2", "facecolor": colour, "edgecolor": "none"},
        zorder=8,
    )


def _contours(ax: Axes, scenario: Scenario) -> None:
    """The [terrain] ground as labelled contour lines of its altitude (AMSL), under the rest."""
    terrain = scenario.terrain
    assert terrain is not None
    rows, cols = terrain.heights_m.shape
    east = terrain.east0_m + terrain.step_m * np.arange(cols)
    north = terrain.north0_m + terrain.step_m * np.arange(rows)
    heights = terrain.heights_m + scenario.base.alt_amsl_m
    if not np.isfinite(heights).any() or np.nanmax(heights) - np.nanmin(heights) < 1.0:
        return  # flat ground: no line to draw
    lines = ax.contour(east, north, heights, levels=10, colors="#9a8c7a", linewidths=0.6, zorder=0)
    ax.clabel(lines, fontsize=6, fmt="%.0f m")


def _disks_path(xy: np.ndarray, r: float) -> MplPath:
    """One path of every sensor's disk of radius ``r``, in metres."""
    circle = MplPath.circle((0.0, 0.0), r)
    count = len(xy)
    vertices = (np.asarray(circle.vertices, dtype=float)[None] + xy[:, None, :2]).reshape(-1, 2)
    assert circle.codes is not None  # a circle is curves, so it has codes
    codes = np.tile(circle.codes, count)
    return MplPath(vertices, codes)


def _extent(xy: np.ndarray, r: float) -> tuple[float, float, float, float]:
    """(east min, east max, north min, north max) of the map: base and disks, with a margin."""
    east = np.append(xy[:, 0], 0.0)
    north = np.append(xy[:, 1], 0.0)
    margin = r * 1.25
    return (
        float(east.min()) - margin,
        float(east.max()) + margin,
        float(north.min()) - margin,
        float(north.max()) + margin,
    )


def _frame_axes(ax: Axes, extent: tuple[float, float, float, float]) -> None:
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("east of the base (m)")
    ax.set_ylabel("north of the base (m)")
    ax.grid(True, color="#eeeeee", linewidth=0.6, zorder=0)
    ax.set_axisbelow(True)
