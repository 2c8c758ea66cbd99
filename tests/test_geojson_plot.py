"""plan.geojson and plan.png: valid, placed where the frame says, and written atomically."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import struct
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ftpgcs.errors import FtpgcsError
from ftpgcs.formats import atomic, plot
from ftpgcs.formats.geojson import DISK_VERTICES, geojson_text, plan_geojson, write_geojson
from ftpgcs.formats.plan_files import PlanFilesProcess, plan_only_files
from ftpgcs.formats.plot import render_plot, write_plot
from ftpgcs.formats.tracks import PALETTE, track_points, vehicle_colour
from ftpgcs.planning.plan import FlightPlan, Leg, LegKind, VehiclePlan
from ftpgcs.planning.solve import plan
from ftpgcs.scenario import Scenario, load_scenario

DATA = Path(__file__).parent / "data"
FIG7 = Path(__file__).parents[1] / "missions" / "fig7-n30-m5.toml"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="session")
def small() -> tuple[Scenario, FlightPlan]:
    scenario = load_scenario(DATA / "small.toml")
    return scenario, plan(scenario.problem, "ftpm")


@pytest.fixture(scope="session")
def fig7() -> tuple[Scenario, FlightPlan]:
    scenario = load_scenario(FIG7)
    return scenario, plan(scenario.problem, "ftpm")


@pytest.fixture(scope="session")
def crafted(small: tuple[Scenario, FlightPlan]) -> tuple[Scenario, FlightPlan]:
    """small.toml with a hand-made plan: a dive at s2, a hover at s1, and a grounded vehicle."""
    scenario, _ = small
    s1, s2 = scenario.problem.sensors[:2]
    legs = (
        Leg(LegKind.TAKEOFF, (0.0, 0.0, 0.0), (0.0, 0.0, 60.0)),
        Leg(LegKind.TRANSIT, (0.0, 0.0, 60.0), (s2.east_m, s2.north_m, 60.0)),
        Leg(LegKind.DIVE, (s2.east_m, s2.north_m, 60.0), (s2.east_m, s2.north_m, 10.0), sensor=1),
        Leg(
            LegKind.HOVER,
            (s2.east_m, s2.north_m, 10.0),
            (s2.east_m, s2.north_m, 10.0),
            hover_s=12.5,
            sensor=1,
        ),
        Leg(LegKind.CLIMB, (s2.east_m, s2.north_m, 10.0), (s2.east_m, s2.north_m, 60.0), sensor=1),
        Leg(LegKind.TRANSIT, (s2.east_m, s2.north_m, 60.0), (s1.east_m, s1.north_m, 60.0)),
        Leg(
            LegKind.HOVER,
            (s1.east_m, s1.north_m, 60.0),
            (s1.east_m, s1.north_m, 60.0),
            hover_s=3.0,
            sensor=0,
        ),
        Leg(LegKind.RETURN, (s1.east_m, s1.north_m, 60.0), (0.0, 0.0, 60.0)),
        Leg(LegKind.LAND, (0.0, 0.0, 60.0), (0.0, 0.0, 0.0)),
    )
    flown = VehiclePlan(legs, 400.0, {0: 1.74, 1: 2.5})
    grounded = VehiclePlan((), 0.0, {})
    return scenario, FlightPlan("hand", (flown, grounded), 300.0, 200.0)


def _features(doc: dict[str, Any], kind: str) -> list[dict[str, Any]]:
    return [f for f in doc["features"] if f["properties"]["kind"] == kind]


def _local(scenario: Scenario, positions: list[list[float]]) -> np.ndarray:
    """(east_m, north_m) of [lon, lat, ...] positions, through the scenario's frame."""
    lon_lat = np.array([p[:2] for p in positions], dtype=float)
    east, north, _ = scenario.frame.to_local(lon_lat[:, 1], lon_lat[:, 0])
    return np.column_stack([east, north])


def _signed_area(ring: list[list[float]]) -> float:
    x = np.array([p[0] for p in ring])
    y = np.array([p[1] for p in ring])
    return float(np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]) / 2)


def _check_position(position: object) -> None:
    assert isinstance(position, list) and len(position) in (2, 3)
    assert all(isinstance(c, float | int) and math.isfinite(c) for c in position)
    assert -180.0 <= position[0] <= 180.0 and -90.0 <= position[1] <= 90.0


# --- GeoJSON -----------------------------------------------------------------------------------


@pytest.mark.parametrize("case", ["small", "fig7", "crafted"])
def test_geojson_is_a_valid_feature_collection(case: str, request: pytest.FixtureRequest) -> None:
    scenario, flight = request.getfixturevalue(case)
    doc = plan_geojson(scenario, flight)
    # Through JSON and back: nothing in it needs Python to read (no NaN, no tuples, no numpy).
    doc = json.loads(json.dumps(doc, allow_nan=False))
    assert doc["type"] == "FeatureCollection"
    assert "crs" not in doc  # RFC 7946 drops it: WGS84 is the only datum
    for feature in doc["features"]:
        assert feature["type"] == "Feature"
        assert isinstance(feature["properties"], dict)
        geometry = feature["geometry"]
        if geometry is None:
            continue
        kind = geometry["type"]
        if kind == "Point":
            _check_position(geometry["coordinates"])
        elif kind == "LineString":
            assert len(geometry["coordinates"]) >= 2
            for position in geometry["coordinates"]:
                _check_position(position)
        else:
            assert kind == "Polygon"
            (ring,) = geometry["coordinates"]
            assert len(ring) >= 4
            assert ring[0] == ring[-1], "rings are closed"
            assert _signed_area(ring) > 0, "the outer ring runs counter-clockwise"
            for position in ring:
                _check_position(position)


def test_geojson_counts_features_of_each_kind(fig7: tuple[Scenario, FlightPlan]) -> None:
    scenario, flight = fig7
    doc = plan_geojson(scenario, flight)
    counts = Counter(f["properties"]["kind"] for f in doc["features"])
    hovers = sum(len(v.hovers()) for v in flight.vehicles)
    n, m = scenario.problem.n, len(flight.vehicles)
    assert counts == {"sensor": n, "disk": n, "track": m, "hover": hovers, "base": 1}
    assert doc["ftpgcs"]["scenario"] == "fig7-n30-m5"
    assert doc["ftpgcs"]["algorithm"] == "ftpm"
    assert doc["ftpgcs"]["max_time_s"] == pytest.approx(flight.max_time_s)
    assert doc["ftpgcs"]["lower_bound_s"] == pytest.approx(flight.lower_bound_s)


def test_sensors_and_base_are_where_the_frame_puts_them(fig7: tuple[Scenario, FlightPlan]) -> None:
    scenario, flight = fig7
    doc = plan_geojson(scenario, flight)
    sensors = _features(doc, "sensor")
    assert [f["properties"]["id"] for f in sensors] == [s.id for s in scenario.problem.sensors]
    back = _local(scenario, [f["geometry"]["coordinates"] for f in sensors])
    # 9 decimals of a degree round to 0.1 mm; 1 cm leaves room for the frame's own round trip.
    np.testing.assert_allclose(back, scenario.problem.xy_m, atol=0.01)
    lat_deg, lon_deg = scenario.frame.on_field(*scenario.problem.xy_m.T)
    lon_lat = np.array([f["geometry"]["coordinates"] for f in sensors])
    # At least 7 decimals of a degree (1 cm): the file keeps 9.
    np.testing.assert_allclose(lon_lat, np.column_stack([lon_deg, lat_deg]), rtol=0, atol=1e-9)

    (base,) = _features(doc, "base")
    assert base["geometry"]["coordinates"] == [
        scenario.base.lon_deg,
        scenario.base.lat_deg,
        scenario.base.alt_amsl_m,
    ]


def test_sensor_properties_sum_what_the_vehicles_collect(
    fig7: tuple[Scenario, FlightPlan],
) -> None:
    scenario, flight = fig7
    sensors = _features(plan_geojson(scenario, flight), "sensor")
    for i, (feature, sensor) in enumerate(zip(sensors, scenario.problem.sensors, strict=True)):
        properties = feature["properties"]
        assert properties["data"] == sensor.data
        collected = sum(v.collected.get(i, 0.0) for v in flight.vehicles)
        assert properties["collected"] == pytest.approx(collected, rel=1e-9)
        serving = [k for k, v in enumerate(flight.vehicles, start=1) if v.collected.get(i, 0) > 0]
        assert properties["vehicles"] == serving
        assert serving, f"sensor {sensor.id} is served by some vehicle"


def test_disk_vertices_are_r_metres_from_their_sensor(fig7: tuple[Scenario, FlightPlan]) -> None:
    scenario, flight = fig7
    r = scenario.problem.disk_radius_m
    disks = _features(plan_geojson(scenario, flight), "disk")
    assert [f["properties"]["id"] for f in disks] == [s.id for s in scenario.problem.sensors]
    for feature, sensor in zip(disks, scenario.problem.sensors, strict=True):
        assert feature["properties"]["radius_m"] == pytest.approx(r)
        (ring,) = feature["geometry"]["coordinates"]
        assert len(ring) == DISK_VERTICES + 1
        back = _local(scenario, ring)
        distance = np.hypot(back[:, 0] - sensor.east_m, back[:, 1] - sensor.north_m)
        np.testing.assert_allclose(distance, r, atol=0.01)
        # Evenly spaced around the circle: every side of a regular 72-gon is 2 r sin(pi/72).
        sides = np.hypot(*np.diff(back, axis=0).T)
        np.testing.assert_allclose(sides, 2 * r * math.sin(math.pi / DISK_VERTICES), atol=0.01)


@pytest.mark.parametrize("case", ["small", "fig7", "crafted"])
def test_tracks_follow_the_legs(case: str, request: pytest.FixtureRequest) -> None:
    scenario, flight = request.getfixturevalue(case)
    tracks = _features(plan_geojson(scenario, flight), "track")
    m = len(flight.vehicles)
    assert [f["properties"]["vehicle"] for f in tracks] == list(range(1, m + 1))
    for feature, vehicle in zip(tracks, flight.vehicles, strict=True):
        properties = feature["properties"]
        assert properties["predicted_time_s"] == pytest.approx(vehicle.predicted_time_s)
        assert properties["colour"] == vehicle_colour(properties["vehicle"], m)
        if not vehicle.legs:
            assert feature["geometry"] is None
            continue
        expected = np.array(track_points(vehicle.legs))
        coordinates = feature["geometry"]["coordinates"]
        assert len(coordinates) == len(expected)
        np.testing.assert_allclose(_local(scenario, coordinates), expected[:, :2], atol=0.01)
        alt = np.array([c[2] for c in coordinates])
        np.testing.assert_allclose(alt, scenario.base.alt_amsl_m + expected[:, 2], atol=1e-3)
        # Every leg but the hovers is a segment of the track, in order.
        segments = list(zip(expected[:-1].tolist(), expected[1:].tolist(), strict=True))
        flown = [
            (list(leg.start), list(leg.end)) for leg in vehicle.legs if leg.kind != LegKind.HOVER
        ]
        assert segments == [s for s in flown if s[0] != s[1]]


def test_track_keeps_verticals_and_skips_hovers(crafted: tuple[Scenario, FlightPlan]) -> None:
    scenario, flight = crafted
    doc = plan_geojson(scenario, flight)
    track = _features(doc, "track")[0]["geometry"]["coordinates"]
    base_alt = scenario.base.alt_amsl_m
    # Take-off, transit, dive, climb, transit, return, land: 8 points; the hovers add none.
    assert len(track) == 8
    assert track[0][:2] == track[1][:2] and (track[0][2], track[1][2]) == (base_alt, base_alt + 60)
    assert track[2][:2] == track[3][:2] == track[4][:2]
    assert [p[2] - base_alt for p in track[2:5]] == [60.0, 10.0, 60.0]
    assert track[-2][:2] == track[-1][:2] and track[-1][2] == base_alt

    hovers = _features(doc, "hover")
    assert [h["properties"] for h in hovers] == [
        {"kind": "hover", "vehicle": 1, "sensor": "s2", "hover_s": 12.5, "alt_agl_m": 10.0},
        {"kind": "hover", "vehicle": 1, "sensor": "s1", "hover_s": 3.0, "alt_agl_m": 60.0},
    ]
    assert hovers[0]["geometry"]["coordinates"] == track[3]
    assert hovers[1]["geometry"]["coordinates"] == track[5]


def test_vehicle_colours_are_distinct_hex_and_start_with_tab10() -> None:
    assert vehicle_colour(1, 1) == "#1f77b4"
    for m in (1, 5, 10, 20, 30, 60):
        colours = [vehicle_colour(k, m) for k in range(1, m + 1)]
        assert all(re.fullmatch(r"#[0-9a-f]{6}", c) for c in colours)
        assert len(set(colours)) == m
    # A vehicle keeps its colour whatever the size of its fleet.
    assert vehicle_colour(3, 5) == vehicle_colour(3, 30)
    with pytest.raises(ValueError, match="vehicle"):
        vehicle_colour(0, 5)
    with pytest.raises(ValueError, match="vehicle"):
        vehicle_colour(6, 5)


def test_the_written_out_palette_is_matplotlibs() -> None:
    # formats/tracks.py spells the colours out so that the GeoJSON needs no plotting library.
    from matplotlib import colormaps
    from matplotlib.colors import to_hex

    expected = []
    for name, group in (("tab20", 2), ("tab20b", 4), ("tab20c", 4)):
        table = [to_hex(c) for c in colormaps[name](np.arange(20))]
        for shade in range(group):
            expected.extend(table[shade::group])
    assert list(PALETTE) == expected


def test_write_geojson_writes_what_plan_geojson_returns(
    small: tuple[Scenario, FlightPlan], tmp_path: Path
) -> None:
    scenario, flight = small
    path = tmp_path / "out" / "plan.geojson"
    write_geojson(path, scenario, flight)
    text = path.read_text(encoding="utf-8")
    assert json.loads(text) == plan_geojson(scenario, flight)
    # One feature a line, so that a diff between two plans shows which features changed.
    assert len(text.splitlines()) == len(json.loads(text)["features"]) + 2
    assert os.listdir(path.parent) == ["plan.geojson"]


# --- PNG ---------------------------------------------------------------------------------------


def _png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == PNG_SIGNATURE
    assert data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    return width, height


def test_plot_is_a_png_of_a_sensible_size(
    fig7: tuple[Scenario, FlightPlan], tmp_path: Path
) -> None:
    scenario, flight = fig7
    path = tmp_path / "plan.png"
    write_plot(path, scenario, flight)
    data = path.read_bytes()
    width, height = _png_size(data)
    assert 800 <= width <= 2000 and 600 <= height <= 1400
    assert len(data) < 300_000
    assert os.listdir(tmp_path) == ["plan.png"]


def test_plot_is_reproducible(small: tuple[Scenario, FlightPlan]) -> None:
    scenario, flight = small
    assert render_plot(scenario, flight) == render_plot(scenario, flight)


def test_plot_handles_dives_grounded_vehicles_and_a_big_fleet(
    crafted: tuple[Scenario, FlightPlan], fig7: tuple[Scenario, FlightPlan]
) -> None:
    scenario, flight = crafted
    _png_size(render_plot(scenario, flight))
    scenario, _ = fig7
    problem = scenario.problem.with_vehicles(30)
    big = plan(problem, "ftpm")
    width, height = _png_size(render_plot(dataclasses.replace(scenario, problem=problem), big))
    # Two columns of 15 vehicles beside the map, and still a picture, not a poster.
    assert width <= 2200 and height <= 1400


@pytest.mark.parametrize("writer", [write_plot, write_geojson])
def test_writing_to_a_directory_fails_and_leaves_nothing_behind(
    writer: Any, small: tuple[Scenario, FlightPlan], tmp_path: Path
) -> None:
    scenario, flight = small
    target = tmp_path / "plan.out"
    target.mkdir()
    with pytest.raises(OSError):
        writer(target, scenario, flight)
    assert os.listdir(tmp_path) == ["plan.out"]
    assert os.listdir(target) == []


@pytest.mark.parametrize("writer", [write_plot, write_geojson])
def test_a_failed_write_keeps_the_old_file(
    writer: Any,
    small: tuple[Scenario, FlightPlan],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    scenario, flight = small
    path = tmp_path / "plan.out"
    path.write_bytes(b"old")

    def fail(src: object, dst: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(atomic.os, "replace", fail)
    with pytest.raises(OSError, match="No space"):
        writer(path, scenario, flight)
    assert path.read_bytes() == b"old"
    assert os.listdir(tmp_path) == ["plan.out"]


# --- made in a child process -------------------------------------------------------------------


def _forks(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """The pids os.fork returns from now on (the children this test starts)."""
    pids: list[int] = []
    fork = os.fork

    def recording_fork() -> int:
        pid = fork()
        if pid:
            pids.append(pid)
        return pid

    monkeypatch.setattr(os, "fork", recording_fork)
    return pids


def _gone(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return True
    return False


def test_the_child_makes_the_same_files_as_this_process(
    fig7: tuple[Scenario, FlightPlan], monkeypatch: pytest.MonkeyPatch
) -> None:
    scenario, flight = fig7
    pids = _forks(monkeypatch)
    with PlanFilesProcess() as child:
        child.send(scenario, flight)
        files = child.files()
    assert len(pids) == 1 and _gone(pids[0])  # it ran, and it has been waited for
    assert files == plan_only_files(scenario, flight)
    assert files["plan.geojson"] == geojson_text(scenario, flight).encode("utf-8")
    assert _png_size(files["plan.png"]) == _png_size(render_plot(scenario, flight))


def test_a_failure_in_the_child_is_raised_in_the_parent(
    small: tuple[Scenario, FlightPlan], monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken(scenario: Scenario, plan: FlightPlan) -> bytes:
        raise RuntimeError("no ink")

    monkeypatch.setattr(plot, "render_plot", broken)  # the forked child inherits it
    with PlanFilesProcess() as child:
        child.send(*small)
        with pytest.raises(
            FtpgcsError, match=re.escape("plan.geojson could not be made: RuntimeError: no ink")
        ):
            child.files()


def test_a_child_never_sent_a_plan_is_stopped_and_waited_for(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    pids = _forks(monkeypatch)
    with pytest.raises(KeyError), PlanFilesProcess():
        raise KeyError("the command failed before it had a plan")
    assert len(pids) == 1 and _gone(pids[0])


def test_without_fork_the_files_are_made_here(
    small: tuple[Scenario, FlightPlan], monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delattr(os, "fork")
    with PlanFilesProcess() as child:
        child.send(*small)
        assert child.files() == plan_only_files(*small)
