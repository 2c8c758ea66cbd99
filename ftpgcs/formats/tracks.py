"""What plan.png, plan.geojson and report.png share without a plotting library: colours, tracks."""

from __future__ import annotations

from ftpgcs.planning.plan import Leg, LegKind, Point

# matplotlib's tab20 by shade (its dark shades are exactly tab10), then tab20b and tab20c by
# shade: small fleets get tab10 and adjacent vehicles never share a hue, and a vehicle keeps its
# colour whatever the fleet size. Written out rather than read from matplotlib so that the
# GeoJSON needs no plotting library (loading it is most of a second); a test holds the two equal.
PALETTE: tuple[str, ...] = (
    *("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b"),
    *("#e377c2", "#7f7f7f", "#bcbd22", "#17becf", "#aec7e8", "#ffbb78"),
    *("#98df8a", "#ff9896", "#c5b0d5", "#c49c94", "#f7b6d2", "#c7c7c7"),
    *("#dbdb8d", "#9edae5", "#393b79", "#637939", "#8c6d31", "#843c39"),
    *("#7b4173", "#5254a3", "#8ca252", "#bd9e39", "#ad494a", "#a55194"),
    *("#6b6ecf", "#b5cf6b", "#e7ba52", "#d6616b", "#ce6dbd", "#9c9ede"),
    *("#cedb9c", "#e7cb94", "#e7969c", "#de9ed6", "#3182bd", "#e6550d"),
    *("#31a354", "#756bb1", "#636363", "#6baed6", "#fd8d3c", "#74c476"),
    *("#9e9ac8", "#969696", "#9ecae1", "#fdae6b", "#a1d99b", "#bcbddc"),
    *("#bdbdbd", "#c6dbef", "#fdd0a2", "#c7e9c0", "#dadaeb", "#d9d9d9"),
)


def vehicle_colour(k: int, m: int) -> str:
    """The "#rrggbb" colour of vehicle k (1-based) of m, the same in plan.png and the GeoJSON.

    >>> vehicle_colour(1, 5), vehicle_colour(2, 5), vehicle_colour(11, 30)
    ('#1f77b4', '#ff7f0e', '#aec7e8')
    """
    if not 1 <= k <= m:
        raise ValueError(f"vehicle must be in [1, {m}], got {k}")
    # Beyond 60 vehicles colours repeat; the track labels still tell them apart.
    return PALETTE[(k - 1) % len(PALETTE)]


def track_points(legs: tuple[Leg, ...] | list[Leg]) -> list[Point]:
    """The points a vehicle flies through, in order: hovers add nothing, repeats are dropped.

    Vertical legs (take-off, dive, climb, land) stay as two points with the same east/north.

    >>> from ftpgcs.planning.plan import Leg, LegKind
    >>> track_points([Leg(LegKind.TAKEOFF, (0, 0, 0), (0, 0, 60)),
    ...               Leg(LegKind.HOVER, (0, 0, 60), (0, 0, 60), hover_s=3.0),
    ...               Leg(LegKind.TRANSIT, (0, 0, 60), (5, 0, 60))])
    [(0, 0, 0), (0, 0, 60), (5, 0, 60)]
    """
    points: list[Point] = []
    for leg in legs:
        if leg.kind is LegKind.HOVER:
            continue
        for point in (leg.start, leg.end):
            if not points or points[-1] != point:
                points.append(point)
    return points
