"""Tests for reading scenario files: the good ones load, every bad one gives one clear error."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from pyproj import Geod

from ftpgcs.errors import ScenarioError
from ftpgcs.geodesy import LocalFrame
from ftpgcs.planning.problem import Fleet, Radio, Sensor
from ftpgcs.scenario import Base, Scenario, load_scenario

DATA = Path(__file__).parent / "data"
SMALL = (DATA / "small.toml").read_text()
# small.toml without its [[sensors]] tables, for scenarios whose sensors come from elsewhere.
HEAD = SMALL[: SMALL.index("[[sensors]]")]
SMALL_SENSORS = (
    Sensor("s1", 536.9, 1124.9, 1.74),
    Sensor("s2", -300.0, 250.0, 2.5),
    Sensor("s3", 800.0, -400.0, 0.9),
    Sensor("s4", -650.0, -720.0, 3.2),
)


def write(directory: Path, text: str, name: str = "scenario.toml") -> Path:
    path = directory / name
    path.write_text(text)
    return path


def with_sensors_file(directory: Path, sensors_file: Path | str) -> Path:
    return write(directory, f'sensors_file = "{sensors_file}"\n' + HEAD)


def refused(path: Path) -> ScenarioError:
    with pytest.raises(ScenarioError) as caught:
        load_scenario(path)
    return caught.value


def assert_close_to_small(scenario: Scenario, tolerance_m: float) -> None:
    assert [s.id for s in scenario.problem.sensors] == ["s1", "s2", "s3", "s4"]
    for got, want in zip(scenario.problem.sensors, SMALL_SENSORS, strict=True):
        assert math.dist((got.east_m, got.north_m), (want.east_m, want.north_m)) < tolerance_m
        assert got.data == want.data


# --- Good files ---------------------------------------------------------------------------------


def test_small_scenario_loads_with_its_numbers():
    scenario = load_scenario(DATA / "small.toml")

    assert scenario.name == "small"
    assert scenario.base == Base(-35.363262, 149.165237, 584.0)
    assert scenario.frame == LocalFrame(-35.363262, 149.165237, 584.0)
    assert scenario.problem.radio == Radio(100.0, 2.0, 80.0, 3.0)
    assert scenario.problem.fleet == Fleet(2, 60.0, 10.0, 10.0, 2.0)
    assert scenario.problem.sensors == SMALL_SENSORS
    assert scenario.problem.disk_radius_m == pytest.approx(80.0)


def test_source_may_be_a_string_and_name_defaults_to_the_file_stem(tmp_path):
    path = write(tmp_path, SMALL.replace('name = "small"\n', ""), "field-7.toml")

    assert load_scenario(str(path)).name == "field-7"


def test_whole_numbers_are_accepted_where_reals_are_expected(tmp_path):
    path = write(tmp_path, SMALL.replace("range_m = 100.0", "range_m = 100"))

    radio = load_scenario(path).problem.radio

    assert radio.range_m == 100.0
    assert isinstance(radio.range_m, float)


def test_sensor_ids_are_optional_and_whole_number_ids_become_strings(tmp_path):
    text = SMALL.replace('id = "s1"\n', "").replace('id = "s3"', "id = 30")

    ids = [s.id for s in load_scenario(write(tmp_path, text)).problem.sensors]

    assert ids == ["s1", "s2", "30", "s4"]


def test_lat_lon_sensors_land_at_the_right_east_north(tmp_path):
    # The expected positions come from pyproj's geodesics, independently of LocalFrame. At
    # height 0 the ellipsoid and the tangent plane agree to well under a millimetre at 1 km.
    geod = Geod(ellps="WGS84")
    base_lat, base_lon = 10.0, 20.0
    tables = []
    expected = []
    for k, azimuth_deg in enumerate((0.0, 90.0, 225.0, 300.0)):
        lon, lat, _ = geod.fwd(base_lon, base_lat, azimuth_deg, 1000.0)
        tables.append(f"[[sensors]]\nlat = {lat!r}\nlon = {lon!r}\ndata = {k + 1}\n")
        angle = math.radians(azimuth_deg)
        expected.append((1000.0 * math.sin(angle), 1000.0 * math.cos(angle)))
    text = (
        HEAD.replace("lat = -35.363262", f"lat = {base_lat}")
        .replace("lon = 149.165237", f"lon = {base_lon}")
        .replace("alt_amsl_m = 584.0", "alt_amsl_m = 0.0")
    )

    scenario = load_scenario(write(tmp_path, text + "\n".join(tables)))

    for sensor, (east_m, north_m) in zip(scenario.problem.sensors, expected, strict=True):
        assert sensor.east_m == pytest.approx(east_m, abs=1e-3)
        assert sensor.north_m == pytest.approx(north_m, abs=1e-3)


def test_lat_lon_and_east_north_sensors_may_be_mixed_across_sensors(tmp_path):
    frame = LocalFrame(-35.363262, 149.165237, 584.0)
    lat, lon, _ = frame.to_geodetic(-300.0, 250.0)
    text = SMALL.replace("east_m = -300.0\nnorth_m = 250.0", f"lat = {lat!r}\nlon = {lon!r}")

    scenario = load_scenario(write(tmp_path, text))

    # The field is at the base's altitude, 7 mm below the tangent plane's (e, n, 0) at 390 m:
    # the horizontal difference that makes is a few micrometres.
    assert_close_to_small(scenario, tolerance_m=1e-4)


def test_csv_with_lat_lon_next_to_the_toml(tmp_path):
    scenario = load_scenario(DATA / "small_geo.toml")

    assert scenario.name == "small from a lat/lon CSV"
    assert_close_to_small(scenario, tolerance_m=1e-3)


def test_csv_with_east_north(tmp_path):
    scenario = load_scenario(with_sensors_file(tmp_path, DATA / "small_local.csv"))

    assert scenario.problem.sensors == SMALL_SENSORS


def test_geojson_points_with_and_without_altitude_and_ids(tmp_path):
    scenario = load_scenario(with_sensors_file(tmp_path, DATA / "small.geojson"))

    # Feature 2 has no id (so it is "s2"), an altitude to ignore and an extra property.
    assert_close_to_small(scenario, tolerance_m=1e-3)


def test_sensors_file_is_relative_to_the_toml_not_the_working_directory(tmp_path, monkeypatch):
    (tmp_path / "fields").mkdir()
    (tmp_path / "fields" / "s.csv").write_text((DATA / "small_local.csv").read_text())
    path = with_sensors_file(tmp_path / "fields", "s.csv")
    monkeypatch.chdir(DATA)

    assert load_scenario(path).problem.sensors == SMALL_SENSORS


def test_csv_tolerates_a_byte_order_mark_spaces_blank_lines_and_no_id_column(tmp_path):
    (tmp_path / "s.csv").write_text(
        "\ufeffeast_m, north_m ,data\n536.9, 1124.9,1.74\n-300,250,2.5\n\n", encoding="utf-8"
    )

    sensors = load_scenario(with_sensors_file(tmp_path, "s.csv")).problem.sensors

    assert sensors == SMALL_SENSORS[:2]


def test_csv_ids_stay_as_written(tmp_path):
    (tmp_path / "s.csv").write_text("id,east_m,north_m,data\n007,0,0,1\n7,500,0,1\n")

    sensors = load_scenario(with_sensors_file(tmp_path, "s.csv")).problem.sensors

    assert [s.id for s in sensors] == ["007", "7"]


def test_a_large_lat_lon_csv_loads(tmp_path):
    frame = LocalFrame(-35.363262, 149.165237, 584.0)
    rows = ["id,lat,lon,data"]
    for i in range(50):
        for j in range(40):
            lat, lon, _ = frame.to_geodetic(200.0 * i, 200.0 * j)
            rows.append(f"g{i}_{j},{lat!r},{lon!r},1.0")
    (tmp_path / "grid.csv").write_text("\n".join(rows))

    problem = load_scenario(with_sensors_file(tmp_path, "grid.csv")).problem

    assert problem.n == 2000
    last = problem.sensors[-1]
    assert (last.id, last.east_m, last.north_m) == (
        "g49_39",
        pytest.approx(9800.0, abs=0.05),
        pytest.approx(7800.0, abs=0.05),
    )


# --- Bad TOML values: one error naming the field, located in the file --------------------------

BAD_TOML = [
    # (replace this, with this, the field named, words in the message)
    ('name = "small"', "name = 5", "name", "must be a non-empty string"),
    ("lat = -35.363262", "lat = -95.0", "base.lat", "[-90, 90]"),
    ("lat = -35.363262", 'lat = "-35.36"', "base.lat", "must be a number, got '-35.36'"),
    ("lon = 149.165237", "lon = 190.0", "base.lon", "[-180, 180]"),
    ("alt_amsl_m = 584.0", "alt_amsl_m = nan", "base.alt_amsl_m", "finite"),
    ("alt_amsl_m = 584.0\n", "", "base.alt_amsl_m", "missing required key"),
    ("range_m = 100.0", 'range_m = "100"', "radio.range_m", "must be a number, got '100'"),
    ("range_m = 100.0", "range_m = nan", "radio.range_m", "finite"),
    ("range_m = 100.0", "range_m = -5.0", "radio.range_m", "must be > 0"),
    ("bandwidth = 2.0", "bandwidth = inf", "radio.bandwidth", "finite"),
    ("ref_snr_db = 80.0", "ref_snr_db = -inf", "radio.ref_snr_db", "finite"),
    ("ref_snr_db = 80.0", "ref_snr_db = [80.0]", "radio.ref_snr_db", "must be a number"),
    ("path_loss_exponent = 3.0", "path_loss_exponent = 4.0", "radio.path_loss_exponent", "[2, 4)"),
    (
        "path_loss_exponent = 3.0",
        "path_loss_exponen = 3.0",
        "radio.path_loss_exponen",
        "did you mean 'path_loss_exponent'?",
    ),
    ("vehicles = 2", "vehicles = 2.0", "fleet.vehicles", "must be a whole number, got 2.0"),
    ("vehicles = 2", 'vehicles = "2"', "fleet.vehicles", "must be a whole number, got '2'"),
    ("vehicles = 2", "vehicles = true", "fleet.vehicles", "must be a whole number, got True"),
    ("vehicles = 2", "vehicles = 0", "fleet.vehicles", "must be >= 1"),
    ("vehicles = 2", "vehicels = 2", "fleet.vehicels", "unknown key; did you mean 'vehicles'?"),
    ("vehicles = 2\n", "", "fleet.vehicles", "missing required key"),
    ("vehicles = 2", "vehicles = 2\ncolour = 'red'", "fleet.colour", "known keys: vehicles,"),
    ("cruise_alt_m = 60.0", "cruise_alt_m = 100.0", "fleet.cruise_alt_m", "below radio.range_m"),
    ("min_alt_m = 10.0", "min_alt_m = 70.0", "fleet.min_alt_m", "below fleet.cruise_alt_m"),
    (
        "horizontal_speed_m_s = 10.0",
        "horizontal_speed_m_s = 0",
        "fleet.horizontal_speed_m_s",
        "must be in [0.1, 20] m/s, got 0",
    ),
    (
        "vertical_speed_m_s = 2.0",
        "vertical_speed_m_s = 25",
        "fleet.vertical_speed_m_s",
        "must be in [0.1, 20] m/s, got 25",
    ),
    ("ref_snr_db = 80.0", "ref_snr_db = 400", "radio.ref_snr_db", "must be in [-100, 300] dB"),
    (
        "vertical_speed_m_s = 2.0",
        "vertical_speed_m_s = false",
        "fleet.vertical_speed_m_s",
        "must be a number, got False",
    ),
    ("[radio]", "[radios]", "radios", "did you mean 'radio'?"),
    ('name = "small"', 'name = "small"\nsensors_file = "s.csv"', "sensors_file", "not both"),
    (
        "east_m = 800.0\nnorth_m = -400.0",
        "east_m = -250.0\nnorth_m = 250.0",
        "sensors",
        "disks of sensors 's2' and 's3' overlap: they are 50.00 m apart",
    ),
]

BAD_SENSOR = [
    # (replace this, with this, the sensor, the field named, words in the message)
    ("data = 1.74", "data = -1.0", "s1", "sensors[0].data", "must be > 0, got -1.0"),
    ("data = 2.5", 'data = "lots"', "s2", "sensors[1].data", "must be a number, got 'lots'"),
    ("data = 0.9", "data = inf", "s3", "sensors[2].data", "finite"),
    ("data = 0.9\n", "", "s3", "sensors[2].data", "missing required key"),
    ("north_m = 250.0", "nort_m = 250.0", None, "sensors[1].nort_m", "did you mean 'north_m'?"),
    ("north_m = 1124.9\n", "", "s1", "sensors[0].north_m", "missing required key"),
    (
        "east_m = 536.9\nnorth_m = 1124.9\n",
        "",
        "s1",
        "sensors[0].east_m",
        "a sensor needs east_m and north_m, or lat and lon",
    ),
    ("east_m = 800.0", "lat = -35.36", "s3", "sensors[2].lat", "not both"),
    (
        "east_m = 536.9\nnorth_m = 1124.9",
        "lat = 100.0\nlon = 149.0",
        "s1",
        "sensors[0].lat",
        "must be in [-90, 90] degrees, got 100.0",
    ),
    (
        "east_m = 536.9\nnorth_m = 1124.9",
        "lat = -35.0\nlon = -200.0",
        "s1",
        "sensors[0].lon",
        "must be in [-180, 180] degrees, got -200.0",
    ),
    (
        "east_m = 536.9\nnorth_m = 1124.9",
        "lat = nan\nlon = 149.0",
        "s1",
        "sensors[0].lat",
        "finite",
    ),
    ('id = "s3"', "id = 3.5", None, "sensors[2].id", "must be a non-empty string or a whole"),
    ('id = "s3"', 'id = ""', None, "sensors[2].id", "must be a non-empty string"),
    ('id = "s3"', 'id = "s1"', "s1", None, "the id is used twice"),
]


@pytest.mark.parametrize(("old", "new", "field", "words"), BAD_TOML)
def test_bad_toml_value_names_the_field(tmp_path, old, new, field, words):
    assert old in SMALL
    path = write(tmp_path, SMALL.replace(old, new, 1))

    error = refused(path)

    assert error.field == field
    assert error.source == str(path)
    assert words in error.problem
    assert str(error).startswith(f"{path}: {field}: ")


@pytest.mark.parametrize(("old", "new", "sensor", "field", "words"), BAD_SENSOR)
def test_bad_sensor_names_the_sensor_and_field(tmp_path, old, new, sensor, field, words):
    assert old in SMALL
    path = write(tmp_path, SMALL.replace(old, new, 1))

    error = refused(path)

    assert (error.sensor, error.field, error.source) == (sensor, field, str(path))
    assert words in error.problem


def test_a_missing_file(tmp_path):
    error = refused(tmp_path / "nope.toml")

    assert str(error) == f"{tmp_path / 'nope.toml'}: file not found"


def test_a_directory(tmp_path):
    assert "is a directory" in str(refused(tmp_path))


def test_invalid_toml_says_the_line(tmp_path):
    line = SMALL.splitlines().index("vehicles = 2") + 1
    path = write(tmp_path, SMALL.replace("vehicles = 2", "vehicles = = 2"))

    error = refused(path)

    assert error.source == str(path)
    assert error.problem.startswith("not valid TOML: ")
    assert f"line {line}," in error.problem


def test_a_key_given_twice_is_invalid_toml(tmp_path):
    path = write(tmp_path, SMALL.replace("vehicles = 2", "vehicles = 2\nvehicles = 3"))

    assert "not valid TOML" in str(refused(path))


def test_not_utf8(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes(SMALL.replace('"small"', '"caf\xe9"').encode("latin-1"))

    assert "is not UTF-8 text" in str(refused(path))


def test_a_missing_section(tmp_path):
    start = SMALL.index("[radio]")
    path = write(tmp_path, SMALL[:start] + SMALL[SMALL.index("[fleet]") :])

    error = refused(path)

    assert (error.field, error.problem) == ("radio", "missing required key")


def test_a_section_that_is_not_a_table(tmp_path):
    fleet = SMALL[SMALL.index("[fleet]") : SMALL.index("[[sensors]]")]
    path = write(tmp_path, "fleet = 3\n" + SMALL.replace(fleet, ""))

    error = refused(path)

    assert (error.field, error.problem) == ("fleet", "must be a table [fleet], got 3")


def test_neither_sensors_nor_sensors_file(tmp_path):
    error = refused(write(tmp_path, HEAD))

    assert error.field == "sensors"
    assert "give [[sensors]] tables or sensors_file" in error.problem


@pytest.mark.parametrize(
    ("sensors", "field", "words"),
    [
        ("sensors = 5", "sensors", "must be an array of tables"),
        ("sensors = [1, 2]", "sensors[0]", "must be a table, got 1"),
        ("sensors = []", "sensors", "there are no sensors"),
        ("sensors_file = 5", "sensors_file", "must be a file name, got 5"),
        ('sensors_file = "s.xlsx"', "sensors_file", "must end in .csv, .geojson or .json"),
    ],
)
def test_bad_sensors_key(tmp_path, sensors, field, words):
    path = write(tmp_path, sensors + "\n" + HEAD)

    error = refused(path)

    assert (error.field, error.source) == (field, str(path))
    assert words in error.problem


def test_a_missing_sensors_file_is_reported_in_the_toml(tmp_path):
    path = with_sensors_file(tmp_path, "gone.csv")

    error = refused(path)

    assert (error.field, error.source) == ("sensors_file", str(path))
    assert error.problem == f"{tmp_path / 'gone.csv'}: file not found"


# --- Bad CSV files: the error is located in the CSV, at its line --------------------------------

BAD_CSV = [
    # (the CSV, the line, the sensor, the field, words in the message)
    ("", None, None, None, "the file is empty; expected a header such as id,lat,lon,data"),
    ("id,lat,data\ns1,-35.36,1\n", 1, None, "header", "missing column 'lon'"),
    ("id,north_m,data\ns1,0,1\n", 1, None, "header", "missing column 'east_m'"),
    ("id,lat,lon\ns1,-35.36,149.17\n", 1, None, "header", "missing column 'data'"),
    ("id,data\ns1,1\n", 1, None, "header", "missing column 'east_m'"),
    ("id,lat,lng,data\n", 1, None, "header", "unknown column 'lng'; did you mean 'lon'?"),
    ("id,lat,lon,data,data\n", 1, None, "header", "column 'data' appears twice"),
    ("id,lat,lon,east_m,north_m,data\n", 1, None, "header", "has both east_m/north_m and lat/lon"),
    (
        "id,east_m,north_m,data\ns1,0,0,1\ns2,500,0,abc\n",
        3,
        "s2",
        "data",
        "must be a number, got 'abc'",
    ),
    ("id,east_m,north_m,data\ns1,0,0,1\ns2,,0,1\n", 3, "s2", "east_m", "must be a number, got ''"),
    ("id,east_m,north_m,data\ns1,0,0,1\ns2,500,0\n", 3, None, None, "has 3 cells but the header"),
    ("id,east_m,north_m,data\ns1,0,0,nan\n", 2, "s1", "data", "finite"),
    ("id,east_m,north_m,data\ns1,0,0,0\n", 2, "s1", "data", "must be > 0"),
    ("id,east_m,north_m,data\n,0,0,1\n", 2, None, "id", "must be a non-empty string"),
    (
        "id,lat,lon,data\ns1,-35.36,149.17,1\ns2,149.17,-35.36,1\n",
        3,
        "s2",
        "lat",
        "must be in [-90, 90] degrees, got 149.17",
    ),
]


@pytest.mark.parametrize(("csv_text", "line", "sensor", "field", "words"), BAD_CSV)
def test_bad_csv_names_the_line(tmp_path, csv_text, line, sensor, field, words):
    (tmp_path / "s.csv").write_text(csv_text)

    error = refused(with_sensors_file(tmp_path, "s.csv"))

    at_line = "" if line is None else f":{line}"
    assert error.source == f"{tmp_path / 's.csv'}{at_line}"
    assert (error.sensor, error.field) == (sensor, field)
    assert words in error.problem


@pytest.mark.parametrize(
    ("csv_text", "sensor", "words"),
    [
        ("id,east_m,north_m,data\na,0,0,1\na,500,0,1\n", "a", "the id is used twice"),
        ("id,east_m,north_m,data\na,0,0,1\nb,100,0,1\n", None, "overlap"),
        ("id,east_m,north_m,data\n", None, "there are no sensors"),
    ],
)
def test_problems_across_csv_rows_are_located_in_the_csv(tmp_path, csv_text, sensor, words):
    (tmp_path / "s.csv").write_text(csv_text)

    error = refused(with_sensors_file(tmp_path, "s.csv"))

    assert (error.source, error.sensor) == (str(tmp_path / "s.csv"), sensor)
    assert words in error.problem


# --- Bad GeoJSON files ----------------------------------------------------------------------------


def point(lon: object, lat: object, **properties: object) -> dict[str, object]:
    return {
        "type": "Feature",
        "geometry": {"type": "Point", "coordinates": [lon, lat]},
        "properties": properties,
    }


def collection(*features: object) -> dict[str, object]:
    return {"type": "FeatureCollection", "features": list(features)}


GOOD = point(149.1711, -35.3531, id="a", data=1.0)
LINE = {"type": "Feature", "geometry": {"type": "LineString", "coordinates": [[0, 0], [1, 1]]}}

BAD_GEOJSON = [
    # (the document, the sensor, the field, words in the message)
    (GOOD, None, "type", "must be a GeoJSON FeatureCollection, got 'Feature'"),
    ([GOOD], None, "type", "must be a GeoJSON FeatureCollection"),
    ({"type": "FeatureCollection"}, None, "features", "must be an array of features, got None"),
    (
        collection(GOOD, LINE),
        None,
        "features[1].geometry.type",
        "must be a Point, got 'LineString'",
    ),
    (collection(GOOD, {"geometry": None}), None, "features[1]", "must be a GeoJSON Feature"),
    (
        collection({**GOOD, "geometry": None}),
        None,
        "features[0].geometry.type",
        "must be a Point, got None",
    ),
    (
        collection({**GOOD, "geometry": {"type": "Point", "coordinates": [149.0]}}),
        None,
        "features[0].geometry.coordinates",
        "must be [lon, lat] or [lon, lat, alt]",
    ),
    (
        collection({**GOOD, "properties": None}),
        "s1",
        "features[0].properties.data",
        "missing required key",
    ),
    (collection({**GOOD, "properties": [1]}), None, "features[0].properties", "must be an object"),
    (
        collection(GOOD, point(149.16, -35.36, data="2")),
        "s2",
        "features[1].properties.data",
        "must be a number, got '2'",
    ),
    (
        collection(point(200.0, -35.36, data=1.0)),
        "s1",
        "features[0].geometry.coordinates[0] (lon)",
        "must be in [-180, 180] degrees, got 200.0",
    ),
    (
        collection(point(-35.36, 149.17, data=1.0)),
        "s1",
        "features[0].geometry.coordinates[1] (lat)",
        "must be in [-90, 90] degrees, got 149.17",
    ),
    (
        collection(point(149.17, "x", data=1.0)),
        "s1",
        "features[0].geometry.coordinates[1] (lat)",
        "must be a number, got 'x'",
    ),
    (
        collection(point(149.17, -35.36, id=True, data=1.0)),
        None,
        "features[0].properties.id",
        "must be a non-empty string or a whole number",
    ),
    (
        collection(point(149.17, -35.36, id="s\x1b[2J", data=1.0)),
        None,
        "features[0].properties.id",
        "must hold no control characters",
    ),
]


@pytest.mark.parametrize(("document", "sensor", "field", "words"), BAD_GEOJSON)
def test_bad_geojson_names_the_feature(tmp_path, document, sensor, field, words):
    (tmp_path / "s.geojson").write_text(json.dumps(document))

    error = refused(with_sensors_file(tmp_path, "s.geojson"))

    assert (error.source, error.sensor, error.field) == (str(tmp_path / "s.geojson"), sensor, field)
    assert words in error.problem


def test_geojson_nan_data_is_refused(tmp_path):
    (tmp_path / "s.json").write_text(
        '{"type": "FeatureCollection", "features": [{"type": '
        '"Feature", "geometry": {"type": "Point", "coordinates": '
        '[149.17, -35.36]}, "properties": {"data": NaN}}]}'
    )

    error = refused(with_sensors_file(tmp_path, "s.json"))

    assert (error.sensor, error.field) == ("s1", "features[0].properties.data")
    assert "finite" in error.problem


def test_invalid_json_says_the_line(tmp_path):
    (tmp_path / "s.geojson").write_text('{"type": "FeatureCollection",\n "features": [}')

    error = refused(with_sensors_file(tmp_path, "s.geojson"))

    assert error.source == str(tmp_path / "s.geojson")
    assert error.problem.startswith("not valid JSON: ")
    assert "line 2" in error.problem


def test_geojson_feature_id_beside_the_properties_is_used(tmp_path):
    feature = {**point(149.1711, -35.3531, data=1.0), "id": 17}
    (tmp_path / "s.geojson").write_text(json.dumps(collection(feature)))

    sensors = load_scenario(with_sensors_file(tmp_path, "s.geojson")).problem.sensors

    assert [s.id for s in sensors] == ["17"]


def test_a_sensor_far_from_the_base_is_refused_as_a_likely_sign_slip(tmp_path):
    # lon -149 instead of 149: the sensor would sit on the other side of the Earth.
    path = write(
        tmp_path, HEAD + "[[sensors]]\nid = 'far'\nlat = -35.36\nlon = -149.16\ndata = 1\n"
    )
    error = refused(path)
    assert error.sensor == "far"
    assert "km from the base" in str(error) and "signs of lat and lon" in str(error)


@pytest.mark.parametrize(
    ("old", "new", "sensor", "words"),
    [
        # A hover no mission can hold, or data the evaluator cannot tell from none.
        ("bandwidth = 2.0", "bandwidth = 1e-300", "s4", "needs 3.85e+299 s of hover"),
        ("data = 1.74", "data = 1e-300", "s1", "its data takes 6.02e-302 s to send"),
    ],
)
def test_data_no_mission_can_collect_names_the_sensor(
    tmp_path: Path, old: str, new: str, sensor: str, words: str
) -> None:
    error = refused(write(tmp_path, SMALL.replace(old, new, 1)))
    assert (error.sensor, error.field) == (sensor, "data")
    assert words in error.problem


# --- [wind] ---------------------------------------------------------------------------------------


def with_wind(directory: Path, table: str) -> Path:
    return write(directory, HEAD + f"[wind]\n{table}\n\n" + SMALL[SMALL.index("[[sensors]]") :])


def test_a_wind_loads_as_forecasts_give_it(tmp_path):
    from ftpgcs.planning.wind import Wind
    from ftpgcs.scenario import scenario_toml

    path = with_wind(tmp_path, "speed_m_s = 8\nfrom_deg = 270\ngust_m_s = 11.5")
    scenario = load_scenario(path)
    assert scenario.wind == Wind(8.0, 270.0, 11.5)
    assert scenario.problem.wind == scenario.wind  # the planners and time models read it there
    # Written beside the plan, and read back the same.
    copy = write(tmp_path, scenario_toml(scenario), "copy.toml")
    assert load_scenario(copy).wind == scenario.wind


def test_no_wind_or_a_still_one_is_still_air_to_the_byte(tmp_path):
    from ftpgcs.planning.wind import STILL_AIR
    from ftpgcs.scenario import scenario_toml

    today = load_scenario(DATA / "small.toml")
    assert today.wind == STILL_AIR
    for table in ("speed_m_s = 0", "speed_m_s = 0.0\nfrom_deg = 135"):
        still = load_scenario(with_wind(tmp_path, table))
        assert still.wind == STILL_AIR
        assert still.problem == today.problem
        assert scenario_toml(still) == scenario_toml(today)  # no [wind] written


@pytest.mark.parametrize(
    ("table", "field", "words"),
    [
        ("speed_m_s = -2\nfrom_deg = 90", "wind.speed_m_s", "must be >= 0"),
        ('speed_m_s = "8"\nfrom_deg = 90', "wind.speed_m_s", "must be a number"),
        ("speed_m_s = 8\nfrom_deg = 360", "wind.from_deg", "must be in [0, 360)"),
        ("speed_m_s = 8\nfrom_deg = -10", "wind.from_deg", "must be in [0, 360)"),
        ("speed_m_s = 8", "wind.from_deg", "missing required key"),
        ("from_deg = 90", "wind.speed_m_s", "missing required key"),
        ("speed_m_s = 8\nfrom_deg = 90\ngust_m_s = 5", "wind.gust_m_s", "must be >= wind.speed"),
        ("speed_m_s = 8\ndirection = 90", "wind.direction", "unknown key"),
    ],
)
def test_a_bad_wind_is_one_error_naming_the_field(tmp_path, table, field, words):
    error = refused(with_wind(tmp_path, table))
    assert error.field == field
    assert words in error.problem


def test_a_bad_wind_exits_2_through_ftpgcs_plan_and_writes_nothing(tmp_path, capsys):
    from ftpgcs.cli import main

    path = with_wind(tmp_path, "speed_m_s = 8\nfrom_deg = 400")
    out = tmp_path / "out"
    assert main(["plan", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "wind.from_deg: must be in [0, 360)" in err
    assert not out.exists()
