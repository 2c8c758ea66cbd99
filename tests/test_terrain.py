"""Fields that are not flat: DEMs read in any CRS, sensors on their own ground, plans draped
over hills, valleys and ridges with their clearance kept, and every bad input one error."""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import rasterio
from affine import Affine
from hypothesis import given, settings
from hypothesis import strategies as st
from pyproj import Transformer

from ftpgcs.cli import main
from ftpgcs.errors import ScenarioError
from ftpgcs.geodesy import LocalFrame
from ftpgcs.mission import Firmware, planning_problem, scenario_missions
from ftpgcs.planning.evaluate import evaluate
from ftpgcs.planning.plan import FlightPlan, Leg, LegKind, VehiclePlan
from ftpgcs.planning.problem import Fleet, Problem, Radio, Sensor
from ftpgcs.planning.route import Stop, legs_for
from ftpgcs.planning.solve import plan
from ftpgcs.planning.terrain import Terrain, drape_plan, leg_clearances
from ftpgcs.scenario import load_scenario

BASE = (-35.363262, 149.165237, 584.0)
FRAME = LocalFrame(*BASE)
Ground = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""Ground height above the base's altitude at local (east, north) metres."""


def write_dem(
    path: Path,
    ground: Ground,
    crs: str = "EPSG:4326",
    pixel_m: float = 10.0,
    box_m: tuple[float, float, float, float] = (-400.0, -400.0, 2400.0, 2400.0),
    nodata_box_m: tuple[float, float, float, float] | None = None,
) -> Path:
    """A GeoTIFF of ``ground`` (AMSL: plus the base's altitude) over ``box_m`` (west, south,
    east, north local metres) in ``crs``, at about ``pixel_m``."""
    to_crs = Transformer.from_crs("EPSG:4326", crs, always_xy=True)
    corners = [FRAME.on_field(e, n) for e in box_m[::2] for n in box_m[1::2]]
    xs, ys = zip(*(to_crs.transform(lon, lat) for lat, lon in corners), strict=True)
    if crs == "EPSG:4326":
        step_x = pixel_m / (111_320 * math.cos(math.radians(BASE[0])))
        step_y = pixel_m / 110_574
    else:
        step_x = step_y = pixel_m
    cols = math.ceil((max(xs) - min(xs)) / step_x)
    rows = math.ceil((max(ys) - min(ys)) / step_y)
    x = min(xs) + (np.arange(cols) + 0.5) * step_x
    y = max(ys) - (np.arange(rows) + 0.5) * step_y
    xx, yy = np.meshgrid(x, y)
    lon, lat = to_crs.transform(xx, yy, direction="INVERSE")
    east, north, _ = FRAME.to_local(lat, lon)
    z = ground(east, north) + BASE[2]
    if nodata_box_m is not None:
        w, s, e, n = nodata_box_m
        z = np.where((east > w) & (east < e) & (north > s) & (north < n), -9999.0, z)
    transform = Affine(step_x, 0.0, min(xs), 0.0, -step_y, max(ys))
    with rasterio.open(
        path, "w", driver="GTiff", height=rows, width=cols, count=1, dtype="float32",
        crs=crs, transform=transform, nodata=-9999.0,
    ) as dem:  # fmt: skip
        dem.write(z.astype("float32"), 1)
    return path


def hill(east: np.ndarray, north: np.ndarray) -> np.ndarray:
    """A 70 m hill at (900, 900), a 40 m deep valley at (1700, 300), a gentle slope."""
    bump = 70.0 * np.exp(-((east - 900) ** 2 + (north - 900) ** 2) / (2 * 250.0**2))
    dip = 40.0 * np.exp(-((east - 1700) ** 2 + (north - 300) ** 2) / (2 * 250.0**2))
    return np.asarray(bump - dip + 0.01 * north)


def ridge(east: np.ndarray, north: np.ndarray) -> np.ndarray:
    """A 90 m ridge running north-south at 800 m east, 60 m wide at half height."""
    return np.asarray(90.0 * np.exp(-((east - 800.0) ** 2) / (2 * 25.0**2)) + 0 * north)


HEAD = f"""name = "hills"
[base]
lat = {BASE[0]}
lon = {BASE[1]}
alt_amsl_m = {BASE[2]}
[radio]
range_m = 100.0
bandwidth = 2.0
ref_snr_db = 80.0
path_loss_exponent = 3.0
[fleet]
vehicles = 2
cruise_alt_m = 60.0
min_alt_m = 10.0
horizontal_speed_m_s = 10.0
vertical_speed_m_s = 2.0
"""
SENSORS = [("top", 900.0, 900.0), ("valley", 1700.0, 300.0), ("c", 300.0, 1500.0)]


def scenario_file(
    directory: Path, terrain: str | None = 'dem = "field.tif"', sensors=SENSORS, extra=""
) -> Path:
    text = HEAD + ("" if terrain is None else f"[terrain]\n{terrain}\n")
    for sensor_id, east, north, *more in sensors:
        text += f'[[sensors]]\nid = "{sensor_id}"\neast_m = {east}\nnorth_m = {north}\n'
        text += "data = 2.0\n" + "".join(f"{line}\n" for line in more)
    path = directory / "scenario.toml"
    path.write_text(text + extra)
    return path


def refused(path: Path) -> ScenarioError:
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path)
    return caught.value


def planned(path: Path, firmware: Firmware = Firmware.ARDUPILOT):
    scenario = load_scenario(path)
    result = plan(planning_problem(scenario, firmware), "vrp")
    return scenario, result, scenario_missions(scenario, result, firmware)


# --- Reading ------------------------------------------------------------------------------------


@pytest.mark.parametrize("crs", ["EPSG:4326", "EPSG:32755"])
def test_sensors_take_the_dem_height_in_a_geographic_and_a_utm_crs(tmp_path, crs):
    write_dem(tmp_path / "field.tif", hill, crs)

    scenario = load_scenario(scenario_file(tmp_path))

    got = [s.ground_m for s in scenario.problem.sensors]
    want = hill(np.array([900.0, 1700.0, 300.0]), np.array([900.0, 300.0, 1500.0]))
    # Bilinear between 10 m pixels of a smooth field: well under the DEM's own 3 m error.
    assert got == pytest.approx(want.tolist(), abs=0.3)
    assert scenario.problem.draped
    assert scenario.terrain is not None and scenario.terrain.step_m == pytest.approx(10, rel=0.05)
    grid = scenario.terrain.ground_m(np.array([1234.0]), np.array([567.0]))
    assert float(grid[0]) == pytest.approx(float(hill(np.array(1234.0), np.array(567.0))), abs=0.3)


def test_alt_amsl_m_from_toml_csv_and_geojson_third_coordinate(tmp_path):
    write_dem(tmp_path / "field.tif", hill)
    mast = [("top", 900.0, 900.0, f"alt_amsl_m = {584.0 + 84.0}"), *SENSORS[1:]]

    toml = load_scenario(scenario_file(tmp_path, sensors=mast))
    assert toml.problem.sensors[0].ground_m == pytest.approx(84.0)  # 5 m above the DEM's

    (tmp_path / "s.csv").write_text(
        "id,east_m,north_m,data,alt_amsl_m\na,900,900,2,668\nb,300,1500,2,\n"
    )
    (tmp_path / "csv.toml").write_text(
        'sensors_file = "s.csv"\n' + HEAD + '[terrain]\ndem = "field.tif"\n'
    )
    csv = load_scenario(tmp_path / "csv.toml")
    # An empty cell: on the DEM's ground.
    assert [round(s.ground_m, 1) for s in csv.problem.sensors] == [
        84.0,
        round(float(hill(np.array(300.0), np.array(1500.0))), 1),
    ]

    lat, lon = FRAME.on_field(900.0, 900.0)
    (tmp_path / "s.geojson").write_text(
        '{"type": "FeatureCollection", "features": [{"type": "Feature", "properties": '
        f'{{"id": "g", "data": 2}}, "geometry": {{"type": "Point", "coordinates": [{lon}, '
        f"{lat}, 670.5]}}}}]}}"
    )
    (tmp_path / "geo.toml").write_text(
        'sensors_file = "s.geojson"\n' + HEAD + '[terrain]\ndem = "field.tif"\n'
    )
    geo = load_scenario(tmp_path / "geo.toml")
    assert geo.problem.sensors[0].ground_m == pytest.approx(86.5)


def test_no_heights_and_no_dem_is_todays_flat_field(tmp_path):
    flat = load_scenario(scenario_file(tmp_path, terrain=None))
    level = [(*s, f"alt_amsl_m = {BASE[2]}") for s in SENSORS]
    same = load_scenario(scenario_file(tmp_path, terrain=None, sensors=level))

    assert flat.terrain is None and same.terrain is None
    assert flat.problem == same.problem and not flat.problem.draped
    assert planning_problem(flat, Firmware.ARDUPILOT) == planning_problem(same, Firmware.ARDUPILOT)


# --- Bad input: one error naming what is wrong --------------------------------------------------


def test_a_sensor_outside_the_dem_is_named(tmp_path):
    write_dem(tmp_path / "field.tif", hill, box_m=(-400, -400, 1200, 2400))

    error = refused(scenario_file(tmp_path))

    assert error.sensor == "valley"
    assert "lies outside" in str(error) and "field.tif" in str(error)


def test_nodata_under_a_sensor_is_named(tmp_path):
    write_dem(tmp_path / "field.tif", hill, nodata_box_m=(250, 1450, 350, 1550))

    error = refused(scenario_file(tmp_path))

    assert error.sensor == "c" and "has no data under it" in str(error)


def test_nodata_under_a_leg_names_the_vehicle_and_leg(tmp_path):
    # A hole between the base and the sensor far north-west: no sensor stands in it.
    write_dem(tmp_path / "field.tif", hill, nodata_box_m=(100, 600, 250, 1000))

    with pytest.raises(ScenarioError, match=r"vehicle \d leg \d+ flies over .* has no height"):
        planned(scenario_file(tmp_path))


def test_a_dem_without_a_crs_a_file_that_is_no_dem_and_a_missing_file(tmp_path):
    with rasterio.open(
        tmp_path / "field.tif", "w", driver="GTiff", height=4, width=4, count=1, dtype="float32",
        transform=Affine(0.01, 0.0, 149.0, 0.0, -0.01, -35.0),
    ) as dem:  # fmt: skip
        dem.write(np.zeros((4, 4), dtype="float32"), 1)
    assert "has no coordinate reference system" in str(refused(scenario_file(tmp_path)))

    (tmp_path / "field.tif").write_text("not a tiff")
    assert "cannot be read as a DEM" in str(refused(scenario_file(tmp_path)))

    error = refused(scenario_file(tmp_path, terrain='dem = "nope.tif"'))
    assert error.field == "terrain.dem" and "file not found" in str(error)


def test_base_altitude_that_disagrees_with_the_dem(tmp_path):
    write_dem(tmp_path / "field.tif", lambda e, n: hill(e, n) + 5.0)

    error = refused(scenario_file(tmp_path))

    assert error.field == "base.alt_amsl_m" and "589.0 m under the base" in str(error)


def test_heights_without_a_dem_and_a_sensor_under_the_ground(tmp_path):
    high = [(*SENSORS[0], "alt_amsl_m = 600.0"), *SENSORS[1:]]
    error = refused(scenario_file(tmp_path, terrain=None, sensors=high))
    assert error.field == "terrain.dem" and "need [terrain] dem" in str(error)

    write_dem(tmp_path / "field.tif", hill)
    buried = [(*SENSORS[0], "alt_amsl_m = 600.0"), *SENSORS[1:]]
    error = refused(scenario_file(tmp_path, sensors=buried))
    assert error.sensor == "top" and "below the ground" in str(error)


def test_bad_terrain_keys_and_values(tmp_path):
    write_dem(tmp_path / "field.tif", hill)
    error = refused(scenario_file(tmp_path, terrain='dem = "field.tif"\nclearence_m = 5'))
    assert error.field == "terrain.clearence_m" and "did you mean 'clearance_m'" in str(error)
    error = refused(scenario_file(tmp_path, terrain='dem = "field.tif"\ndem_error_m = -1'))
    assert error.field == "terrain.dem_error_m"


def test_cruise_too_low_for_the_clearance_exits_2(tmp_path, capsys):
    write_dem(tmp_path / "field.tif", hill)
    path = scenario_file(tmp_path, terrain='dem = "field.tif"\nclearance_m = 58')

    assert main(["plan", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "fleet.cruise_alt_m" in err and "61 m" in err
    assert not (tmp_path / "out").exists()


# --- Planning and flight over the ground --------------------------------------------------------


def test_hills_and_valley_collected_in_3d_with_the_clearance_kept(tmp_path):
    write_dem(tmp_path / "field.tif", hill)
    scenario, _, missions = planned(scenario_file(tmp_path))
    terrain = scenario.terrain
    assert terrain is not None

    assert missions.robust.all_collected and missions.evaluation.all_collected
    lows = leg_clearances(terrain, missions.legs)
    assert min(low.clearance_m for low in lows) >= 23.0 - 0.01
    # Each visit is flown level at h above its own sensor's ground: the valley's 40 m below.
    valley = scenario.problem.sensors[1].ground_m
    assert valley < -35
    heights = {round(p[2], 1) for legs in missions.legs for leg in legs for p in (leg.end,)}
    assert any(abs(z - (valley + 60.0)) < 0.1 for z in heights)


def test_a_ridge_between_base_and_sensor_gets_the_fewest_waypoints_over_it(tmp_path):
    write_dem(tmp_path / "field.tif", ridge)
    sensors = [("beyond", 1500.0, 0.0)]
    scenario, _, missions = planned(scenario_file(tmp_path, sensors=sensors))
    assert scenario.terrain is not None

    lows = leg_clearances(scenario.terrain, missions.legs)
    assert min(low.clearance_m for low in lows) >= 23.0 - 0.01
    # Out and back: each crossing of the ridge adds the waypoints at its crest, no more
    # than two (the ridge's two flanks) each way.
    over = [leg for leg in missions.legs[0] if leg.kind == "transit" and leg.end[2] > 100]
    assert 1 <= len(over) <= 4
    # The crest is 90 m up: the copter crosses it at least 23 m above, at most h above.
    assert 113.0 <= max(leg.end[2] for leg in missions.legs[0]) <= 150.5


def test_a_flat_plan_judged_on_the_ground_loses_sensors_and_hits_the_ridge(tmp_path, capsys):
    write_dem(tmp_path / "field.tif", hill)
    flat_dir = tmp_path / "flat"
    flat_dir.mkdir()
    assert main(["plan", str(scenario_file(flat_dir, terrain=None)), "--out", str(flat_dir)]) == 0
    files = sorted(str(p) for p in flat_dir.glob("vehicle-*.waypoints"))
    capsys.readouterr()

    assert main(["check", str(scenario_file(tmp_path)), *files]) == 1

    out = capsys.readouterr().out
    assert "short: sensor 'top'" in out  # 70 m up the hill: above the flat copter's cylinder
    too_low = r"too low: vehicle \d leg \d+ \(transit, to item \d+\) is -?\d+\.\d m above"
    assert re.search(too_low, out)


def test_check_passes_the_draped_missions_and_names_the_least_clearance(tmp_path, capsys):
    write_dem(tmp_path / "field.tif", hill)
    path = scenario_file(tmp_path)
    assert main(["plan", str(path), "--out", str(tmp_path / "out")]) == 0
    files = sorted(str(p) for p in (tmp_path / "out").glob("vehicle-*.waypoints"))
    capsys.readouterr()

    assert main(["check", str(path), *files]) == 0

    out = capsys.readouterr().out
    assert "least clearance" in out and "23 m required" in out
    assert "all 3 sensors' data collected" in out


def test_the_plan_directory_scenario_reloads_with_the_same_ground(tmp_path):
    write_dem(tmp_path / "field.tif", hill)
    path = scenario_file(tmp_path)
    assert main(["plan", str(path), "--out", str(tmp_path / "out")]) == 0

    again = load_scenario(tmp_path / "out" / "scenario.toml")
    first = load_scenario(path)

    assert [s.ground_m for s in again.problem.sensors] == pytest.approx(
        [s.ground_m for s in first.problem.sensors], abs=1e-9
    )


def test_px4_missions_over_the_hills_too(tmp_path):
    write_dem(tmp_path / "field.tif", hill, "EPSG:32755")
    _, _, missions = planned(scenario_file(tmp_path), Firmware.PX4)

    assert missions.robust.all_collected
    assert all(item.frame == 3 for m in missions.missions for item in m.items if item.z != 0)


def test_the_evaluator_measures_from_the_sensors_ground(tmp_path):
    write_dem(tmp_path / "field.tif", hill)
    scenario = load_scenario(scenario_file(tmp_path))
    problem = scenario.problem
    top = problem.sensors[0]
    # A hover straight above the hilltop sensor at 60 m above its ground: in the cylinder;
    # the same hover 60 m above the base is under its ground and gathers nothing.
    over = top.ground_m + 60.0
    legs = [
        [Leg(LegKind.HOVER, (top.east_m, top.north_m, z), (top.east_m, top.north_m, z), 30.0, 0)]
        for z in (over, 60.0)
    ]
    result = evaluate(problem, legs)
    assert result.collected[0, 0] > 0 and result.collected[1, 0] == 0


def test_the_bundled_example_plans_clear_of_its_hills(tmp_path, capsys):
    example = Path(__file__).resolve().parents[1] / "missions" / "terrain" / "field.toml"
    out = tmp_path / "out"

    assert main(["plan", str(example), "--out", str(out)]) == 0

    printed = capsys.readouterr().out
    assert "every sensor's data collected" in printed
    scenario = load_scenario(example)
    assert scenario.terrain is not None
    grounds = [s.ground_m for s in scenario.problem.sensors]
    assert min(grounds) < -45 and max(grounds) > 90
    files = sorted(str(p) for p in out.glob("vehicle-*.waypoints"))
    assert main(["check", str(example), *files]) == 0
    printed = capsys.readouterr().out
    least = float(printed.split("least clearance ")[1].split(" m")[0])
    assert least >= 23.0
    doc = json.loads((out / "plan.geojson").read_text())
    sensors = [f for f in doc["features"] if f["properties"]["kind"] == "sensor"]
    assert sensors[0]["geometry"]["coordinates"][2] == pytest.approx(584.0 + grounds[0], abs=1e-3)
    tracks = [f for f in doc["features"] if f["properties"]["kind"] == "track"]
    alts = [p[2] for f in tracks for p in f["geometry"]["coordinates"]]
    assert max(alts) - min(alts) >= 30.0 + 60.0  # the hilltop's visit to the base's take-off
    plan_doc = json.loads((out / "plan.json").read_text())
    assert [s["ground_m"] for s in plan_doc["sensors"]] == pytest.approx(grounds)


def test_max_alt_holds_above_the_ground_under_the_copter(tmp_path, capsys):
    write_dem(tmp_path / "field.tif", hill)
    # The hilltop's visit is 139 m above the base but 60 m above the ground there.
    path = scenario_file(tmp_path, extra="[limits]\nmax_alt_m = 75.0\n")
    assert main(["plan", str(path), "--out", str(tmp_path / "ok")]) == 0

    path = scenario_file(tmp_path, extra="[limits]\nmax_alt_m = 50.0\n")
    assert main(["plan", str(path), "--out", str(tmp_path / "no")]) == 2
    err = capsys.readouterr().err
    assert "limits.max_alt_m" in err and "above the ground under it" in err


@settings(max_examples=40, deadline=None)
@given(
    hills=st.lists(
        st.tuples(
            st.floats(-200, 1800), st.floats(-200, 1800), st.floats(-60, 120), st.floats(30, 400)
        ),
        min_size=1,
        max_size=4,
    ),
    stops=st.lists(st.tuples(st.floats(0, 1600), st.floats(0, 1600)), min_size=1, max_size=5),
)
def test_any_draped_route_keeps_its_clearance(hills, stops):
    east = -400.0 + 10.0 * np.arange(261)
    ee, nn = np.meshgrid(east, east)
    ground = sum(
        h * np.exp(-((ee - e0) ** 2 + (nn - n0) ** 2) / (2 * w**2)) for e0, n0, h, w in hills
    )
    ground = ground - float(
        sum(h * np.exp(-(e0**2 + n0**2) / (2 * w**2)) for e0, n0, h, w in hills)
    )  # the base on the ground
    terrain = Terrain(-400.0, -400.0, 10.0, ground)
    problem = Problem(
        Radio(100.0, 2.0, 80.0, 3.0),
        Fleet(1, 60.0, 23.0, 10.0, 2.0),
        (Sensor("far", 5000.0, 5000.0, 1.0),),
    )
    legs = legs_for([Stop(e, n) for e, n in stops], problem.fleet)
    flat = FlightPlan("test", (VehiclePlan(legs, 0.0),), 0.0, 0.0)

    draped = drape_plan(flat, replace(problem, draped=True), terrain, ceiling_m=120.0)

    lows = leg_clearances(terrain, [draped.vehicles[0].legs])
    assert min((low.clearance_m for low in lows), default=math.inf) >= terrain.margin_m - 1e-6
    for leg in draped.vehicles[0].legs:
        t, under = terrain.profile(leg.start, leg.end)
        if leg.kind not in (LegKind.TAKEOFF, LegKind.LAND):
            assert (leg.start[2] + t * (leg.end[2] - leg.start[2]) - under).max() <= 120 + 1e-6
    # The route's own points are h above the ground, in order.
    ends = [leg.end for leg in draped.vehicles[0].legs if leg.kind is LegKind.TRANSIT]
    for e, n in stops:
        if math.hypot(e, n) > 1:
            near = min(ends, key=lambda p: math.hypot(p[0] - e, p[1] - n))
            assert math.hypot(near[0] - e, near[1] - n) < 1e-6
            assert near[2] == pytest.approx(float(terrain.ground_m(e, n)) + 60.0)
