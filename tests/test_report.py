"""The flight report's picture and text, on log directories made here by hand: a flight flown
as planned, and one where a copter is lost and the others are given new missions."""

from __future__ import annotations

import csv
import itertools
import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import pytest
from matplotlib.axes import Axes
from matplotlib.collections import PathCollection
from matplotlib.text import Annotation
from matplotlib.transforms import Bbox

from ftpgcs.formats.bundle import write_outputs
from ftpgcs.formats.tracks import track_points
from ftpgcs.mission import Firmware, planning_problem, scenario_missions
from ftpgcs.planning.plan import FlightPlan
from ftpgcs.planning.solve import plan
from ftpgcs.scenario import Scenario, load_scenario
from ftpgcs.telemetry.events import ReplanEvent, clock_text
from ftpgcs.telemetry.logs import CSV_COLUMNS
from ftpgcs.telemetry.report import (
    FlightReport,
    flight_report,
    format_report,
    read_log,
    report_figure,
    write_report,
)

SPEED_M_S = 10.0
T0_WALL_S = 1.8e9
TAKE_OFF_WALL_S = T0_WALL_S + 1.0  # each log starts on the ground, a second before it
LOST = 2
LOST_AT_S = 120.0
REPLAN_AT_S = LOST_AT_S + 20.0
WHY = "silent for 20 s"

# Sensors close to the four corners of the map, where a legend inside the field would sit,
# and two in the middle so that every copter of three has work.
CORNERS_TOML = """
name = "corners"

[base]
lat = -35.363262
lon = 149.165237
alt_amsl_m = 584.0

[radio]
range_m = 100.0
bandwidth = 2.0
ref_snr_db = 80.0
path_loss_exponent = 3.0

[fleet]
vehicles = 3
cruise_alt_m = 60.0
min_alt_m = 10.0
horizontal_speed_m_s = 10.0
vertical_speed_m_s = 2.0
"""
SENSORS = [
    ("ne", 900.0, 900.0),
    ("nw", -900.0, 900.0),
    ("sw", -900.0, -900.0),
    ("se", 900.0, -900.0),
    ("mid_n", 0.0, 500.0),
    ("mid_s", 0.0, -500.0),
]


@dataclass(frozen=True)
class Field:
    plan_dir: Path
    scenario: Scenario
    plan: FlightPlan


@pytest.fixture(scope="module")
def field(tmp_path_factory: pytest.TempPathFactory) -> Field:
    tmp = tmp_path_factory.mktemp("corners")
    text = CORNERS_TOML + "".join(
        f'\n[[sensors]]\nid = "{i}"\neast_m = {e}\nnorth_m = {n}\ndata = 1.5\n'
        for i, e, n in SENSORS
    )
    (tmp / "corners.toml").write_text(text)
    scenario = load_scenario(tmp / "corners.toml")
    firmware = Firmware.ARDUPILOT
    flight_plan = plan(planning_problem(scenario, firmware), "ftpm")
    assert flight_plan.vehicles[LOST - 1].legs  # the lost copter has work to leave behind
    write_outputs(
        tmp / "plan", scenario, flight_plan, scenario_missions(scenario, flight_plan, firmware)
    )
    return Field(tmp / "plan", scenario, flight_plan)


def _path(points: np.ndarray, t_s: float) -> np.ndarray:
    """Where a copter flying ``points`` at SPEED_M_S is after t_s seconds."""
    left_m = t_s * SPEED_M_S
    for a, b in itertools.pairwise(points):
        step_m = float(np.linalg.norm(b - a))
        if left_m <= step_m and step_m > 0:
            return np.asarray(a + (b - a) * (left_m / step_m), dtype=float)
        left_m -= step_m
    return np.asarray(points[-1], dtype=float)


def _duration_s(points: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1))) / SPEED_M_S


def _write_csv(
    path: Path, scenario: Scenario, points: np.ndarray, until_s: float | None, rate: float
) -> None:
    """vehicle-K.csv of a copter that flies ``points`` and lands, or is last heard in the air
    at ``until_s`` (on its clock, which runs ``rate`` times the ground station's)."""
    end_s = _duration_s(points)
    last_s = end_s if until_s is None else until_s
    rows = [(0.0, points[0], False)]
    rows += [(t, _path(points, t), True) for t in np.arange(1.0, last_s, 1.0)]
    if until_s is None:
        rows.append((end_s, points[-1], False))
    with path.open("w", newline="") as out:
        writer = csv.writer(out)
        writer.writerow(CSV_COLUMNS)
        for t, (east, north, up), flying in rows:
            lat, lon, _ = scenario.frame.to_geodetic(float(east), float(north), float(up))
            on = "1" if flying else "0"
            writer.writerow(
                [
                    *(T0_WALL_S + t / rate, t / rate, t),
                    *(lat, lon, up, east, north, up, SPEED_M_S, "AUTO", on, on, 0),
                ]
            )


def _log_dir(
    field: Field, tmp: Path, replan: bool, rate: float = 1.0
) -> tuple[Path, ReplanEvent | None]:
    """A log directory as ``ftpgcs monitor`` leaves it; with ``replan``, vehicle LOST goes
    silent at LOST_AT_S and the others get new missions at REPLAN_AT_S (on the vehicles'
    clocks, which run ``rate`` times the ground station's, as in a simulation sped up)."""
    log = tmp / "log"
    log.mkdir()
    for name in ("plan.json", "scenario.toml", *(f"vehicle-{k}.waypoints" for k in (1, 2, 3))):
        (log / name).write_bytes((field.plan_dir / name).read_bytes())
    tracks = [np.array(track_points(v.legs), dtype=float) for v in field.plan.vehicles]
    for k, points in enumerate(tracks, start=1):
        until = LOST_AT_S if replan and k == LOST else None
        _write_csv(log / f"vehicle-{k}.csv", field.scenario, points, until, rate)
    if not replan:
        (log / "summary.json").write_text(json.dumps({"out": [], "replans": []}))
        return log, None
    spot = _path(tracks[LOST - 1], LOST_AT_S)
    left = tuple(
        field.scenario.problem.sensors[i].id
        for i, amount in field.plan.vehicles[LOST - 1].collected.items()
        if amount > 0
    )
    takers = [k for k in (1, 2, 3) if k != LOST]
    starts = {k: _path(tracks[k - 1], REPLAN_AT_S) for k in takers}
    event = ReplanEvent(
        at_s=REPLAN_AT_S / rate,
        at_wall_s=T0_WALL_S + REPLAN_AT_S / rate,
        lost=(LOST,),
        reasons=(WHY,),
        lost_at_m=((float(spot[0]), float(spot[1])),),
        seconds=0.5,
        moved=((takers[0], left), (takers[1], ())),
        routes=tuple((k, ()) for k in takers),
        expected_s=tuple((k, 300.0) for k in takers),
        expected_flight_s=tuple((k, 600.0) for k in takers),
        paper_flight_s=tuple((k, 550.0) for k in takers),
        tracks_m=tuple(
            (k, ((float(starts[k][0]), float(starts[k][1])), (0.0, 0.0))) for k in takers
        ),
    )
    summary = {"out": [[LOST, WHY]], "replans": event.lines(), "replan_events": [asdict(event)]}
    (log / "summary.json").write_text(json.dumps(summary))
    return log, event


def _overlaps(a: Bbox, b: Bbox) -> bool:
    return bool(a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1)


@pytest.mark.parametrize("replan", [False, True], ids=["as planned", "re-planned"])
def test_the_legends_are_beside_the_field_and_cover_no_sensor(
    field: Field, tmp_path: Path, replan: bool
) -> None:
    log_dir, _ = _log_dir(field, tmp_path, replan)
    log = read_log(log_dir)
    picture = report_figure(log, flight_report(log))
    figure = picture.figure
    figure.draw_without_rendering()
    field_box = picture.map.get_window_extent()
    r = field.scenario.problem.disk_radius_m
    disks = [
        Bbox(
            picture.map.transData.transform(
                [(s.east_m - r, s.north_m - r), (s.east_m + r, s.north_m + r)]
            )
        )
        for s in field.scenario.problem.sensors
    ]
    # Every disk is drawn whole inside the map.
    assert all(field_box.x0 <= d.x0 and d.x1 <= field_box.x1 for d in disks)
    assert all(field_box.y0 <= d.y0 and d.y1 <= field_box.y1 for d in disks)
    assert len(picture.legends) == 2
    for legend in picture.legends:
        box = legend.get_window_extent()
        assert not _overlaps(box, field_box), (box, field_box)
        assert not any(_overlaps(box, d) for d in disks)
        # Inside the picture, not cut off at its edge.
        assert figure.bbox.x0 <= box.x0 and box.x1 <= figure.bbox.x1
        assert figure.bbox.y0 <= box.y0 and box.y1 <= figure.bbox.y1
        if picture.timeline is not None:
            assert not _overlaps(box, picture.timeline.get_window_extent())
    assert not picture.map.get_legend()
    assert (picture.timeline is not None) == replan


def _annotations(ax: Axes) -> dict[str, tuple[float, float]]:
    return {
        t.get_text(): (float(t.xy[0]), float(t.xy[1]))
        for t in ax.texts
        if isinstance(t, Annotation)
    }


def _marks(ax: Axes) -> list[tuple[float, float]]:
    return [
        (float(x), float(y))
        for c in ax.collections
        if isinstance(c, PathCollection)
        for x, y in np.asarray(c.get_offsets(), dtype=float).tolist()
    ]


def _near(a: tuple[float, float], b: tuple[float, float]) -> bool:
    return math.dist(a, b) < 1e-6


def test_the_picture_marks_where_when_and_who_of_a_re_plan(field: Field, tmp_path: Path) -> None:
    log_dir, event = _log_dir(field, tmp_path, replan=True)
    assert event is not None
    log = read_log(log_dir)
    report = flight_report(log)
    picture = report_figure(log, report)
    assert report.start_wall_s == TAKE_OFF_WALL_S
    t = event.at_wall_s - TAKE_OFF_WALL_S
    when = f"{clock_text(event.at_wall_s)} (+{t:.0f} s)"

    # On the map: where the lost one was last heard, and where each other one was when it was
    # given its new mission, marked and labelled with who and when.
    notes = _annotations(picture.map)
    marks = _marks(picture.map)
    spot = event.lost_at_m[0]
    assert spot is not None
    assert _near(notes[f"vehicle {LOST} lost\nre-plan {when}"], spot)
    assert any(_near(m, spot) for m in marks)
    moved = dict(event.moved)
    for vehicle, track in event.tracks_m:
        taken = f": takes over {', '.join(moved[vehicle])}" if moved[vehicle] else ""
        assert _near(notes[f"vehicle {vehicle} new mission{taken}"], track[0])
        assert any(_near(m, track[0]) for m in marks)

    # On the timeline: the re-plan's line at its time, who was lost and who got what on its row.
    timeline = picture.timeline
    assert timeline is not None
    assert any(list(line.get_xdata()) == [t, t] for line in timeline.lines)  # type: ignore[arg-type]
    rows = _annotations(timeline)
    assert rows[f"re-plan {when}"][0] == t
    assert rows[f"vehicle {LOST} lost ({WHY})"] == (t, LOST)
    for vehicle, _ in event.tracks_m:
        taken = f": takes over {', '.join(moved[vehicle])}" if moved[vehicle] else ""
        assert rows[f"new mission{taken}"] == (t, vehicle)
        assert (t, vehicle) in _marks(timeline)
    assert (t, LOST) in _marks(timeline)
    # The lost copter's silence: from its last sample to the decision.
    last = report.vehicles[LOST - 1].last_wall_s
    assert last is not None
    silent = [line for line in timeline.lines if list(line.get_ydata()) == [LOST, LOST]]  # type: ignore[arg-type]
    assert [list(line.get_xdata()) for line in silent] == [[last - TAKE_OFF_WALL_S, t]]  # type: ignore[arg-type]


def test_two_re_plans_are_numbered_on_the_map_and_the_timeline(
    field: Field, tmp_path: Path
) -> None:
    log_dir, event = _log_dir(field, tmp_path, replan=True)
    assert event is not None
    log = read_log(log_dir)
    report = flight_report(log)
    later = ReplanEvent(
        at_s=event.at_s + 60.0,
        at_wall_s=event.at_wall_s + 60.0,
        lost=(1,),
        reasons=("landed away from the base",),
        lost_at_m=((10.0, 20.0),),
        seconds=0.4,
    )
    twice = FlightReport(
        report.log_dir,
        report.scenario,
        report.vehicles,
        report.sensors,
        report.ended,
        report.out,
        report.replans,
        (event, later),
    )
    picture = report_figure(log, twice)
    notes = _annotations(picture.map)
    rows = _annotations(picture.timeline) if picture.timeline is not None else {}
    for number, e in enumerate((event, later), start=1):
        when = f"{clock_text(e.at_wall_s)} (+{e.at_wall_s - TAKE_OFF_WALL_S:.0f} s)"
        assert f"re-plan {number} {when}" in rows
        assert any(text.endswith(f"re-plan {number} {when}") for text in notes)


def _where(xy: tuple[float, float]) -> str:
    east, north = xy
    return (
        f"{abs(east):.0f} m {'east' if east >= 0 else 'west'}, "
        f"{abs(north):.0f} m {'north' if north >= 0 else 'south'} of the base"
    )


def test_the_text_timeline_says_when_where_and_who_of_a_re_plan(
    field: Field, tmp_path: Path
) -> None:
    log_dir, event = _log_dir(field, tmp_path, replan=True)
    assert event is not None
    report = write_report(log_dir)
    text = format_report(report)
    lines = text.split("timeline (wall-clock seconds from the first take-off):\n")[1].splitlines()
    moved = [(v, ids) for v, ids in event.moved if ids]
    took = "; ".join(f"vehicle {v} takes {len(ids)}" for v, ids in moved)
    at = REPLAN_AT_S - 1.0
    row = lines.index(f"  {at:>7.0f} s  re-plan: vehicle {LOST} ({WHY}) out; {took}")
    # Under it, when by the clock, where the lost one was last heard, and where each copter
    # was given its new mission and what it took over.
    spot = event.lost_at_m[0]
    assert spot is not None
    details = [f"at {clock_text(event.at_wall_s)}: vehicle {LOST} last heard {_where(spot)}"]
    for vehicle, track in event.tracks_m:
        taken = dict(event.moved)[vehicle]
        what = f", takes over {', '.join(taken)}" if taken else ""
        details.append(f"vehicle {vehicle} given its new mission at {_where(track[0])}{what}")
    assert lines[row + 1 : row + 1 + len(details)] == [" " * 13 + d for d in details]
    assert " s  " not in "".join(details)  # one timed line per event, as before
    assert "clocks ran" not in text  # the vehicles' clocks are the ground station's here
    assert f"out of the mission ({WHY}): its data lost with it" in text
    assert (log_dir / "report.png").read_bytes().startswith(b"\x89PNG")
    doc = json.loads((log_dir / "report.json").read_text())
    assert [e["lost"] for e in doc["replan_events"]] == [[LOST]]
    assert doc["vehicle_clock_rate"] == pytest.approx(1.0)


def test_a_sped_up_simulation_says_its_timeline_is_on_another_clock(
    field: Field, tmp_path: Path
) -> None:
    rate = 20.0
    log_dir, event = _log_dir(field, tmp_path, replan=True, rate=rate)
    assert event is not None
    log = read_log(log_dir)
    report = flight_report(log)
    assert report.clock_rate == pytest.approx(rate)
    # Flown times on the vehicles' clocks, as the table says; the timeline on the ground's.
    track = np.array(track_points(field.plan.vehicles[0].legs), dtype=float)
    assert report.vehicles[0].flown_s == pytest.approx(_duration_s(track) - 1.0, abs=1.0)
    text = format_report(report)
    assert "(the vehicles' clocks ran 20x the ground station's, a simulation sped up" in text
    at = (REPLAN_AT_S - 1.0) / rate
    assert f"  {at:>7.0f} s  re-plan: vehicle {LOST} ({WHY}) out" in text
    picture = report_figure(log, report)
    assert picture.timeline is not None
    assert "the vehicles' clocks ran 20x" in picture.timeline.get_xlabel()


def test_the_report_module_keeps_its_public_names() -> None:
    import ftpgcs.telemetry.report as report

    for name in ("write_report", "format_report", "read_log", "flight_report", "report_json"):
        assert callable(getattr(report, name))
    assert isinstance(report.FlightReport, type)
    assert set(report.__all__) <= set(dir(report))
    assert not hasattr(report, "run_report")  # the command line's part lives in the CLI
