"""Reads a scenario TOML file (base station, radio, fleet, sensors) into a validated Scenario."""

from __future__ import annotations

import csv
import difflib
import io
import json
import math
import os
import reprlib
import tomllib
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ftpgcs.errors import ScenarioError
from ftpgcs.geodesy import LocalFrame, check_origin
from ftpgcs.planning.flight_time import OVERRIDABLE, AutopilotParams, with_overrides
from ftpgcs.planning.problem import Fleet, Problem, Radio, Sensor
from ftpgcs.planning.terrain import Terrain
from ftpgcs.planning.wind import STILL_AIR, Wind

_TOP_KEYS = (
    "name",
    "base",
    "radio",
    "fleet",
    "autopilot",
    "limits",
    "wind",
    "terrain",
    "sensors",
    "sensors_file",
)
_TERRAIN_KEYS = ("dem", "clearance_m", "dem_error_m")
DEFAULT_CLEARANCE_M = 20.0
DEFAULT_DEM_ERROR_M = 3.0
_WIND_KEYS = ("speed_m_s", "from_deg", "gust_m_s")
_LIMIT_KEYS = ("max_flight_time_s", "max_distance_m", "max_alt_m", "fence_polygon")
_BASE_KEYS = ("lat", "lon", "alt_amsl_m")
_RADIO_KEYS = ("range_m", "bandwidth", "ref_snr_db", "path_loss_exponent")
_FLEET_KEYS = (
    "vehicles",
    "cruise_alt_m",
    "min_alt_m",
    "horizontal_speed_m_s",
    "vertical_speed_m_s",
)
_CAMPAIGN_KEYS = ("battery_swap_s", "max_sorties")
"""Optional [fleet] keys: either one makes the scenario a campaign of sorties."""
DEFAULT_BATTERY_SWAP_S = 180.0
_LOCAL_KEYS = ("east_m", "north_m")
_GEO_KEYS = ("lat", "lon")
_SENSOR_KEYS = ("id", *_LOCAL_KEYS, *_GEO_KEYS, "data", "alt_amsl_m")

# Values in messages are shortened so that a whole table pasted in the wrong place stays readable.
_short = reprlib.Repr()
_short.maxstring = _short.maxother = 40
_repr = _short.repr


@dataclass(frozen=True)
class Base:
    """The base station s0: where every tour starts and ends, and the origin of the local frame."""

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float

    def __post_init__(self) -> None:
        check_origin(self.lat_deg, self.lon_deg, self.alt_amsl_m)


@dataclass(frozen=True)
class Limits:
    """Optional [limits]: what no mission may exceed (checked before anything is written or
    uploaded, see ftpgcs/limits.py). None: no limit."""

    max_flight_time_s: float | None = None
    """Per vehicle, against its expected flight time (battery endurance)."""
    max_distance_m: float | None = None
    """From the base, for every point a mission flies to."""
    max_alt_m: float | None = None
    """Above the base, for every point a mission flies to; over [terrain], above the ground
    under the copter, all along every leg (the sense of the rules that cap a drone's height)."""
    fence_polygon: tuple[tuple[float, float], ...] = ()
    """(lat, lon) corners of the area every mission must stay inside; () for none."""

    @property
    def any(self) -> bool:
        return bool(self.fence_polygon) or any(
            v is not None for v in (self.max_flight_time_s, self.max_distance_m, self.max_alt_m)
        )


@dataclass(frozen=True)
class Scenario:
    """A named planning problem together with the base station that anchors it on the Earth."""

    name: str
    base: Base
    problem: Problem
    frame: LocalFrame
    autopilot: Mapping[str, float] = field(default_factory=dict)
    """Optional [autopilot] overrides of the firmware's default parameters (accelerations,
    take-off and landing speeds) for the expected flight time; see planning/flight_time.py."""
    limits: Limits = field(default_factory=Limits)
    terrain: Terrain | None = None
    """Optional [terrain]: the ground under the field, from its DEM, in local metres; the
    problem's sensors then stand on their own ground and its plans are draped over it."""

    @property
    def wind(self) -> Wind:
        """Optional [wind]: what the plan and its expected times are made for (still air
        without one); kept on the problem, which every planner and time model reads."""
        return self.problem.wind


MAX_FIELD_RADIUS_M = 100_000.0
"""How far from the base a sensor may be."""


def load_scenario(path: str | os.PathLike[str]) -> Scenario:
    """Read and check the scenario TOML file at ``path``.

    Every problem with the file raises one ScenarioError naming the field (``fleet.vehicles``,
    ``sensors[2].data``, counting sensors from 0) and, where known, the sensor; its ``source``
    is the file at fault (the sensors file for errors inside it, with ``:line`` for a CSV).
    Sensor ids may be strings or whole numbers, which become strings (``7`` becomes ``"7"``);
    a sensor without one is ``"sK"``, K counting from 1 in file order. Sensors given by lat/lon
    become east/north through the base's frame. A sensor stands at its ``alt_amsl_m``, or on
    the [terrain] DEM's ground, or (neither given) on a flat field at the base's altitude.
    """
    source = os.fspath(path)
    try:
        return _load(Path(source))
    except ScenarioError as error:
        if error.source is None:
            raise error.with_source(source) from None
        raise


def _load(path: Path) -> Scenario:
    doc = _read_toml(path)
    _check_keys(doc, _TOP_KEYS, "")

    name = doc.get("name", path.stem)
    if not isinstance(name, str) or not name:
        raise ScenarioError(f"must be a non-empty string, got {_repr(name)}", field="name")

    base_table = _table(doc, "base")
    _check_keys(base_table, _BASE_KEYS, "base.")
    base = Base(
        *(_number(_required(base_table, key, "base."), f"base.{key}") for key in _BASE_KEYS)
    )
    frame = LocalFrame(base.lat_deg, base.lon_deg, base.alt_amsl_m)

    radio_table = _table(doc, "radio")
    _check_keys(radio_table, _RADIO_KEYS, "radio.")
    radio = Radio(
        *(_number(_required(radio_table, k, "radio."), f"radio.{k}") for k in _RADIO_KEYS)
    )

    fleet_table = _table(doc, "fleet")
    _check_keys(fleet_table, (*_FLEET_KEYS, *_CAMPAIGN_KEYS), "fleet.")
    vehicles = _whole(_required(fleet_table, "vehicles", "fleet."), "fleet.vehicles")
    cruise, lowest, v_f, v_h = (
        _number(_required(fleet_table, key, "fleet."), f"fleet.{key}") for key in _FLEET_KEYS[1:]
    )
    fleet = Fleet(vehicles, cruise, lowest, v_f, v_h, *_campaign(fleet_table))

    wind = _wind(doc)
    entries, sensors_source = _sensor_entries(doc, path.parent)
    sensors = _sensors(entries, frame)
    terrain = None
    if "terrain" in doc or any(entry.alt_amsl_m is not None for entry in entries):
        sensors, terrain = _on_ground(doc, path.parent, entries, sensors, base, frame, radio)
    try:
        problem = Problem(
            radio, fleet, sensors, wind=wind, draped=terrain is not None, sight=terrain
        )
    except ScenarioError as error:
        # Duplicate ids, overlapping disks or no sensors at all are fixed in the sensors file.
        if sensors_source is not None and (error.sensor is not None or error.field == "sensors"):
            raise error.with_source(sensors_source) from None
        raise
    autopilot = _autopilot(doc)
    if "position_error_m" in autopilot:
        problem.with_position_error(autopilot["position_error_m"])  # at most r/2, by name
    limits = _limits(doc, base)
    if fleet.battery_swap_s is not None and limits.max_flight_time_s is None:
        given = next(key for key in _CAMPAIGN_KEYS if key in fleet_table)
        raise ScenarioError(
            "a campaign of sorties needs the endurance of one: give [limits] max_flight_time_s",
            field=f"fleet.{given}",
        )
    return Scenario(name, base, problem, frame, autopilot, limits, terrain)


def _on_ground(
    doc: Mapping[str, object],
    directory: Path,
    entries: list[_Entry],
    sensors: tuple[Sensor, ...],
    base: Base,
    frame: LocalFrame,
    radio: Radio,
) -> tuple[tuple[Sensor, ...], Terrain | None]:
    """The sensors on their own ground, and the terrain grid of the [terrain] DEM (None:
    no DEM, and every sensor at the base's altitude: the flat field)."""
    from ftpgcs.terrain import open_dem, terrain_grid

    if "terrain" not in doc:
        # Without a DEM a GeoJSON point's altitude is left alone, as before heights were read:
        # GIS tools write one (often 0, or a GPS fix's) whether or not it means the ground.
        given = [e.alt_amsl_m for e in entries if "coordinates" not in e.field_of("alt_amsl_m")]
        if all(alt == base.alt_amsl_m for alt in given if alt is not None):
            return sensors, None
        raise ScenarioError(
            "sensors at their own heights (alt_amsl_m) need [terrain] dem = a GeoTIFF of the "
            "ground: without it no leg between them can be kept clear of the ground",
            field="terrain.dem",
        )
    table = _table(doc, "terrain")
    _check_keys(table, _TERRAIN_KEYS, "terrain.")
    name = _required(table, "dem", "terrain.")
    if not isinstance(name, str) or not name:
        raise ScenarioError(f"must be a file name, got {_repr(name)}", field="terrain.dem")
    margins = {}
    defaults = {"clearance_m": DEFAULT_CLEARANCE_M, "dem_error_m": DEFAULT_DEM_ERROR_M}
    for key, default in defaults.items():
        margins[key] = _number(table.get(key, default), f"terrain.{key}")
        if margins[key] < 0:
            raise ScenarioError(f"must be >= 0, got {margins[key]:g}", field=f"terrain.{key}")
    dem = open_dem((directory / name).resolve())
    source = dem.raster.source
    error_m = margins["dem_error_m"]
    under_base, outside = dem.heights(np.array([base.lat_deg]), np.array([base.lon_deg]))
    if np.isnan(under_base[0]):
        why = "does not cover the base" if outside[0] else "has no data under the base"
        raise ScenarioError(f"{source} {why}", field="terrain.dem")
    if abs(float(under_base[0]) - base.alt_amsl_m) > error_m:
        raise ScenarioError(
            f"is {base.alt_amsl_m:g} m but {source} has {float(under_base[0]):.1f} m under the "
            f"base: more than terrain.dem_error_m ({error_m:g} m) apart (the same vertical "
            "datum for both?)",
            field="base.alt_amsl_m",
        )
    xy = np.array([(s.east_m, s.north_m) for s in sensors], dtype=float)
    lat, lon = frame.on_field(xy[:, 0], xy[:, 1])
    dem_m, outside = dem.heights(np.asarray(lat), np.asarray(lon))
    placed = []
    for k, (sensor, entry) in enumerate(zip(sensors, entries, strict=True)):
        if np.isnan(dem_m[k]):
            why = f"lies outside {source}" if outside[k] else f"{source} has no data under it"
            raise ScenarioError(why, sensor=entry.id, source=entry.source)
        alt = float(dem_m[k]) if entry.alt_amsl_m is None else entry.alt_amsl_m
        if alt < dem_m[k] - error_m:
            raise ScenarioError(
                f"is {alt:g} m, {float(dem_m[k]) - alt:.1f} m below the ground of {source} "
                f"there: more than terrain.dem_error_m ({error_m:g} m)",
                field=entry.field_of("alt_amsl_m"),
                sensor=entry.id,
                source=entry.source,
            )
        placed.append(replace(sensor, ground_m=alt - base.alt_amsl_m))
    points = np.vstack([np.zeros((1, 2)), xy])
    terrain = terrain_grid(dem, frame, points, radio.range_m, **margins)
    return tuple(placed), terrain


def _campaign(table: Mapping[str, object]) -> tuple[float | None, int | None]:
    """[fleet] battery_swap_s and max_sorties: (None, None) when neither is given (no
    campaign); the swap defaults to DEFAULT_BATTERY_SWAP_S, the sorties to no limit."""
    if not any(key in table for key in _CAMPAIGN_KEYS):
        return None, None
    swap = DEFAULT_BATTERY_SWAP_S
    if "battery_swap_s" in table:
        swap = _number(table["battery_swap_s"], "fleet.battery_swap_s")
    sorties = None
    if "max_sorties" in table:
        sorties = _whole(table["max_sorties"], "fleet.max_sorties")
    return swap, sorties


def _limits(doc: Mapping[str, object], base: Base) -> Limits:
    if "limits" not in doc:
        return Limits()
    table = _table(doc, "limits")
    _check_keys(table, _LIMIT_KEYS, "limits.")
    values: dict[str, float] = {}
    for key in _LIMIT_KEYS[:3]:
        if key in table:
            values[key] = _number(table[key], f"limits.{key}")
            if values[key] <= 0:
                raise ScenarioError(f"must be > 0, got {values[key]:g}", field=f"limits.{key}")
    fence: tuple[tuple[float, float], ...] = ()
    if "fence_polygon" in table:
        fence = _fence(table["fence_polygon"], base)
    return Limits(
        values.get("max_flight_time_s"),
        values.get("max_distance_m"),
        values.get("max_alt_m"),
        fence,
    )


def _fence(value: object, base: Base) -> tuple[tuple[float, float], ...]:
    from shapely.geometry import Point, Polygon

    where = "limits.fence_polygon"
    if not isinstance(value, list) or len(value) < 3:
        raise ScenarioError("must be a list of at least 3 [lat, lon] corners", field=where)
    corners = []
    for k, corner in enumerate(value, start=1):
        if not isinstance(corner, list) or len(corner) != 2:
            raise ScenarioError(f"corner {k} must be [lat, lon], got {_repr(corner)}", field=where)
        lat, lon = (_number(v, f"{where}[{k}]") for v in corner)
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise ScenarioError(f"corner {k} ({lat:g}, {lon:g}) is not a position", field=where)
        corners.append((lat, lon))
    polygon = Polygon([(lon, lat) for lat, lon in corners])
    if not polygon.is_valid:
        raise ScenarioError("the polygon crosses itself", field=where)
    if not polygon.contains(Point(base.lon_deg, base.lat_deg)):
        raise ScenarioError("the base is outside the fence", field=where)
    return tuple(corners)


def _wind(doc: Mapping[str, object]) -> Wind:
    if "wind" not in doc:
        return STILL_AIR
    table = _table(doc, "wind")
    _check_keys(table, _WIND_KEYS, "wind.")
    speed = _number(_required(table, "speed_m_s", "wind."), "wind.speed_m_s")
    # Still air needs no direction; any other wind does (a forecast always gives one).
    direction = table.get("from_deg", 0.0) if speed == 0 else _required(table, "from_deg", "wind.")
    gust = table.get("gust_m_s")
    wind = Wind(
        speed,
        _number(direction, "wind.from_deg"),
        None if gust is None else _number(gust, "wind.gust_m_s"),
    )
    # speed 0 with no gust is still air, whatever direction is written: the same plan and files.
    return STILL_AIR if wind.calm and wind.gust_m_s is None else wind


# Any valid parameters: the overrides are checked by putting them in place.
_ANY_PARAMS = AutopilotParams(1.0, 1.0, None, None, None, 1.0, 1.0, None, 0.0, 0.0)


def _autopilot(doc: Mapping[str, object]) -> dict[str, float]:
    if "autopilot" not in doc:
        return {}
    table = _table(doc, "autopilot")
    _check_keys(table, OVERRIDABLE, "autopilot.")
    values = {key: _number(value, f"autopilot.{key}") for key, value in table.items()}
    with_overrides(_ANY_PARAMS, values)  # validates each value, naming the field
    return values


# --- Reading files -----------------------------------------------------------------------------


def _read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise ScenarioError("file not found") from None
    except IsADirectoryError:
        raise ScenarioError("is a directory, not a file") from None
    except OSError as error:
        raise ScenarioError(f"cannot read the file: {error.strerror or error}") from None


def _read_text(path: Path) -> str:
    # utf-8-sig: spreadsheet programs often start CSV exports with a byte-order mark.
    try:
        return _read_bytes(path).decode("utf-8-sig")
    except UnicodeDecodeError as error:
        raise ScenarioError(f"is not UTF-8 text: {error}") from None


def _read_toml(path: Path) -> dict[str, object]:
    text = _read_text(path)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ScenarioError(f"not valid TOML: {error}") from None


# --- Checking keys and values ------------------------------------------------------------------


def _check_keys(table: Mapping[str, object], known: Collection[str], prefix: str) -> None:
    # Unknown keys are reported before missing ones: a typo causes both, and the unknown key
    # is the one that tells the user what to fix.
    for key in table:
        if key not in known:
            close = difflib.get_close_matches(key, known, n=1)
            hint = f"did you mean {close[0]!r}?" if close else f"known keys: {', '.join(known)}"
            raise ScenarioError(f"unknown key; {hint}", field=f"{prefix}{key}")


def _required(table: Mapping[str, object], key: str, prefix: str) -> object:
    if key not in table:
        raise ScenarioError("missing required key", field=f"{prefix}{key}")
    return table[key]


def _table(doc: Mapping[str, object], key: str) -> Mapping[str, object]:
    value = _required(doc, key, "")
    if not isinstance(value, dict):
        raise ScenarioError(f"must be a table [{key}], got {_repr(value)}", field=key)
    return value


def _number(value: object, field: str) -> float:
    # bool is an int in Python, but `vehicles = true` is a mistake, not the number 1.
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ScenarioError(f"must be a number, got {_repr(value)}", field=field)
    if not math.isfinite(value):
        raise ScenarioError(f"must be a finite number, got {value!r}", field=field)
    return float(value)


def _whole(value: object, field: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ScenarioError(f"must be a whole number, got {_repr(value)}", field=field)
    return value


def _sensor_id(value: object, field: str) -> str:
    if isinstance(value, int) and not isinstance(value, bool):
        return str(value)
    if not isinstance(value, str) or not value:
        raise ScenarioError(
            f"must be a non-empty string or a whole number, got {_repr(value)}", field=field
        )
    if not value.isprintable():
        # It is shown on screen, in logs and pictures, and written into CSV and JSON files.
        raise ScenarioError(f"must hold no control characters, got {_repr(value)}", field=field)
    return value


# --- Sensors -----------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Entry:
    """One sensor as written, before a lat/lon becomes east/north, and where it was written."""

    id: str
    position: tuple[float, float]  # (east_m, north_m), or (lat_deg, lon_deg) when geographic
    geographic: bool
    data: float
    alt_amsl_m: float | None  # None: on the DEM's ground, or the flat field's
    source: str | None  # None: the scenario file itself
    field_of: Callable[[str], str]  # a key's name in error messages, e.g. "sensors[2].data"


def _sensor_entries(doc: Mapping[str, object], directory: Path) -> tuple[list[_Entry], str | None]:
    """The sensors as written, and the sensors file they came from (None: the TOML itself)."""
    if "sensors" in doc and "sensors_file" in doc:
        raise ScenarioError(
            "give either [[sensors]] tables or sensors_file, not both", field="sensors_file"
        )
    if "sensors" in doc:
        return _toml_entries(doc["sensors"]), None
    if "sensors_file" not in doc:
        raise ScenarioError(
            "missing: give [[sensors]] tables or sensors_file = a .csv or .geojson file",
            field="sensors",
        )
    name = doc["sensors_file"]
    if not isinstance(name, str) or not name:
        raise ScenarioError(f"must be a file name, got {_repr(name)}", field="sensors_file")
    path = directory / name
    suffix = path.suffix.lower()
    if suffix not in (".csv", ".geojson", ".json"):
        raise ScenarioError(
            f"must end in .csv, .geojson or .json, got {name!r}", field="sensors_file"
        )
    try:
        text = _read_text(path)
    except ScenarioError as error:
        raise ScenarioError(f"{path}: {error.problem}", field="sensors_file") from None
    if suffix == ".csv":
        return _csv_entries(text, str(path)), str(path)
    return _geojson_entries(text, str(path)), str(path)


def _entry(
    item: Mapping[str, object],
    position: int,
    source: str | None,
    field_of: Callable[[str], str],
) -> _Entry:
    """Check one sensor's keys and values; ``position`` counts from 1 and names unnamed sensors."""
    sensor_id = None
    try:
        sensor_id = _sensor_id(item["id"], field_of("id")) if "id" in item else f"s{position}"
        local = [key for key in _LOCAL_KEYS if key in item]
        geo = [key for key in _GEO_KEYS if key in item]
        if local and geo:
            raise ScenarioError(
                "give either east_m and north_m or lat and lon, not both", field=field_of(geo[0])
            )
        if not local and not geo:
            raise ScenarioError(
                "missing; a sensor needs east_m and north_m, or lat and lon",
                field=field_of("east_m"),
            )
        keys = _GEO_KEYS if geo else _LOCAL_KEYS
        for key in (*keys, "data"):
            if key not in item:
                raise ScenarioError("missing required key", field=field_of(key))
        first, second, data = (_number(item[key], field_of(key)) for key in (*keys, "data"))
        alt = None
        if "alt_amsl_m" in item:
            alt = _number(item["alt_amsl_m"], field_of("alt_amsl_m"))
        if geo and not -90.0 <= first <= 90.0:
            raise ScenarioError(
                f"must be in [-90, 90] degrees, got {first!r}", field=field_of("lat")
            )
        if geo and not -180.0 <= second <= 180.0:
            raise ScenarioError(
                f"must be in [-180, 180] degrees, got {second!r}", field=field_of("lon")
            )
    except ScenarioError as error:
        raise ScenarioError(
            error.problem, field=error.field, sensor=sensor_id, source=source
        ) from None
    return _Entry(sensor_id, (first, second), bool(geo), data, alt, source, field_of)


def _sensors(entries: list[_Entry], frame: LocalFrame) -> tuple[Sensor, ...]:
    xy = np.array([entry.position for entry in entries], dtype=float).reshape(-1, 2)
    geo = np.array([entry.geographic for entry in entries], dtype=bool)
    if geo.any():
        # One vectorised call: a field of many thousand sensors converts in milliseconds.
        east, north, _ = frame.to_local(xy[geo, 0], xy[geo, 1])
        xy[geo] = np.column_stack([east, north])
    sensors = []
    for entry, (east_m, north_m) in zip(entries, xy, strict=True):
        distance_m = float(np.hypot(east_m, north_m))
        if distance_m > MAX_FIELD_RADIUS_M:
            # A local frame (and a copter's range) stop making sense far out; this is most
            # often a sign slip in lat/lon.
            raise ScenarioError(
                f"is {distance_m / 1000:.0f} km from the base; fields reach at most "
                f"{MAX_FIELD_RADIUS_M / 1000:.0f} km (check the signs of lat and lon)",
                sensor=entry.id,
                source=entry.source,
            )
        try:
            sensors.append(Sensor(entry.id, float(east_m), float(north_m), entry.data))
        except ScenarioError as error:
            field = entry.field_of(error.field) if error.field else None
            raise ScenarioError(
                error.problem, field=field, sensor=entry.id, source=entry.source
            ) from None
    return tuple(sensors)


def _toml_entries(value: object) -> list[_Entry]:
    if not isinstance(value, list):
        raise ScenarioError(
            f"must be an array of tables ([[sensors]]), got {_repr(value)}", field="sensors"
        )
    entries = []
    for index, item in enumerate(value):
        prefix = f"sensors[{index}]."
        if not isinstance(item, dict):
            raise ScenarioError(f"must be a table, got {_repr(item)}", field=prefix[:-1])
        _check_keys(item, _SENSOR_KEYS, prefix)
        entries.append(_entry(item, index + 1, None, _prefixed(prefix)))
    return entries


def _prefixed(prefix: str) -> Callable[[str], str]:
    return lambda key: prefix + key


def _csv_entries(text: str, source: str) -> list[_Entry]:
    reader = csv.reader(io.StringIO(text, newline=""))
    header = next(reader, None)
    if header is None:
        raise ScenarioError(
            "the file is empty; expected a header such as id,lat,lon,data", source=source
        )
    columns = [cell.strip() for cell in header]
    _check_columns(columns, f"{source}:1")
    entries: list[_Entry] = []
    for row in reader:
        if not any(cell.strip() for cell in row):
            continue  # blank lines, often one at the end of the file
        where = f"{source}:{reader.line_num}"
        if len(row) != len(columns):
            raise ScenarioError(
                f"has {len(row)} cells but the header has {len(columns)} columns", source=where
            )
        cells = {column: cell.strip() for column, cell in zip(columns, row, strict=True)}
        sensor = cells.get("id") or f"s{len(entries) + 1}"
        item: dict[str, object] = {
            column: cell if column == "id" else _csv_number(cell, column, sensor, where)
            for column, cell in cells.items()
            if column != "alt_amsl_m" or cell  # an empty height: on the DEM's ground
        }
        entries.append(_entry(item, len(entries) + 1, where, lambda key: key))
    return entries


def _check_columns(columns: list[str], where: str) -> None:
    for column in columns:
        if columns.count(column) > 1:
            raise ScenarioError(f"column {column!r} appears twice", field="header", source=where)
        if column not in _SENSOR_KEYS:
            close = difflib.get_close_matches(column, _SENSOR_KEYS, n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise ScenarioError(f"unknown column {column!r}{hint}", field="header", source=where)
    expected = "expected id,lat,lon,data or id,east_m,north_m,data (id is optional)"
    local = [c for c in _LOCAL_KEYS if c in columns]
    geo = [c for c in _GEO_KEYS if c in columns]
    if local and geo:
        raise ScenarioError(
            f"has both east_m/north_m and lat/lon columns; {expected}", field="header", source=where
        )
    for column in (*(_GEO_KEYS if geo else _LOCAL_KEYS), "data"):
        if column not in columns:
            raise ScenarioError(
                f"missing column {column!r}; {expected}", field="header", source=where
            )


def _csv_number(cell: str, column: str, sensor: str, where: str) -> float:
    try:
        return float(cell)
    except ValueError:
        raise ScenarioError(
            f"must be a number, got {_repr(cell)}", field=column, sensor=sensor, source=where
        ) from None


def _geojson_entries(text: str, source: str) -> list[_Entry]:
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as error:
        raise ScenarioError(
            f"not valid JSON: {error.msg} (at line {error.lineno}, column {error.colno})",
            source=source,
        ) from None
    if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection":
        kind = doc.get("type") if isinstance(doc, dict) else doc
        raise ScenarioError(
            f"must be a GeoJSON FeatureCollection, got {_repr(kind)}", field="type", source=source
        )
    features = doc.get("features")
    if not isinstance(features, list):
        raise ScenarioError(
            f"must be an array of features, got {_repr(features)}", field="features", source=source
        )
    return [_geojson_entry(feature, index, source) for index, feature in enumerate(features)]


def _geojson_entry(feature: object, index: int, source: str) -> _Entry:
    at = f"features[{index}]"

    def fail(problem: str, field: str) -> ScenarioError:
        return ScenarioError(problem, field=f"{at}.{field}", source=source)

    if not isinstance(feature, dict) or feature.get("type") != "Feature":
        raise ScenarioError(
            f"must be a GeoJSON Feature, got {_repr(feature)}", field=at, source=source
        )
    geometry = feature.get("geometry")
    if not isinstance(geometry, dict) or geometry.get("type") != "Point":
        kind = geometry.get("type") if isinstance(geometry, dict) else geometry
        raise fail(f"must be a Point, got {_repr(kind)}", "geometry.type")
    coordinates = geometry.get("coordinates")
    if not isinstance(coordinates, list) or len(coordinates) not in (2, 3):
        raise fail(
            f"must be [lon, lat] or [lon, lat, alt], got {_repr(coordinates)}",
            "geometry.coordinates",
        )
    properties = feature.get("properties")
    if properties is None:
        properties = {}
    if not isinstance(properties, dict):
        raise fail(f"must be an object, got {_repr(properties)}", "properties")
    # Other properties are left alone: GIS tools export many. The third coordinate is the
    # sensor's alt_amsl_m. RFC 7946 puts a feature's id beside its properties, many tools put
    # it inside; both are read.
    item: dict[str, object] = {"lon": coordinates[0], "lat": coordinates[1]}
    if len(coordinates) == 3:
        item["alt_amsl_m"] = coordinates[2]
    if "data" in properties:
        item["data"] = properties["data"]
    if "id" in properties or "id" in feature:
        item["id"] = properties.get("id", feature.get("id"))

    def field_of(key: str) -> str:
        index_of = {"lon": 0, "lat": 1, "alt_amsl_m": 2}
        if key in index_of:
            return f"{at}.geometry.coordinates[{index_of[key]}] ({key})"
        return f"{at}.properties.{key}"

    return _entry(item, index + 1, source, field_of)


# --- Writing ------------------------------------------------------------------------------------


def _toml_string(text: str) -> str:
    return json.dumps(text)  # a JSON string is a valid TOML basic string


def scenario_toml(scenario: Scenario) -> str:
    """The scenario as a self-contained TOML file (sensors in east/north metres, full precision).

    ``ftpgcs plan`` writes it beside the missions, so that the plan directory alone says what
    was planned, whatever became of the original sensors file.
    """
    p = scenario.problem
    lines = [
        f"name = {_toml_string(scenario.name)}",
        "",
        "[base]",
        f"lat = {scenario.base.lat_deg!r}",
        f"lon = {scenario.base.lon_deg!r}",
        f"alt_amsl_m = {scenario.base.alt_amsl_m!r}",
        "",
        "[radio]",
        *(f"{key} = {float(getattr(p.radio, key))!r}" for key in _RADIO_KEYS),
        "",
        "[fleet]",
        f"vehicles = {p.fleet.vehicles}",
        *(f"{key} = {float(getattr(p.fleet, key))!r}" for key in _FLEET_KEYS[1:]),
    ]
    if p.fleet.battery_swap_s is not None:  # a campaign; without, today's file to the byte
        lines.append(f"battery_swap_s = {float(p.fleet.battery_swap_s)!r}")
    if p.fleet.max_sorties is not None:
        lines.append(f"max_sorties = {p.fleet.max_sorties}")
    if scenario.autopilot:
        lines += ["", "[autopilot]"]
        lines += [f"{key} = {float(value)!r}" for key, value in scenario.autopilot.items()]
    wind = scenario.wind
    if wind != STILL_AIR:
        # Still air is written as no [wind] at all: the plan directory is today's to the byte.
        lines += ["", "[wind]", f"speed_m_s = {float(wind.speed_m_s)!r}"]
        lines.append(f"from_deg = {float(wind.from_deg)!r}")
        if wind.gust_m_s is not None:
            lines.append(f"gust_m_s = {float(wind.gust_m_s)!r}")
    limits = scenario.limits
    if limits.any:
        lines += ["", "[limits]"]
        for key in _LIMIT_KEYS[:3]:
            value = getattr(limits, key)
            if value is not None:
                lines.append(f"{key} = {float(value)!r}")
        if limits.fence_polygon:
            corners = ", ".join(f"[{lat!r}, {lon!r}]" for lat, lon in limits.fence_polygon)
            lines.append(f"fence_polygon = [{corners}]")
    terrain = scenario.terrain
    if terrain is not None:
        # The DEM by its full path: the plan directory is read from elsewhere.
        lines += ["", "[terrain]", f"dem = {_toml_string(str(Path(terrain.source).resolve()))}"]
        lines.append(f"clearance_m = {float(terrain.clearance_m)!r}")
        lines.append(f"dem_error_m = {float(terrain.dem_error_m)!r}")
    for s in p.sensors:
        lines += [
            "",
            "[[sensors]]",
            f"id = {_toml_string(s.id)}",
            f"east_m = {float(s.east_m)!r}",
            f"north_m = {float(s.north_m)!r}",
            f"data = {float(s.data)!r}",
        ]
        if terrain is not None:
            lines.append(f"alt_amsl_m = {float(scenario.base.alt_amsl_m + s.ground_m)!r}")
    return "\n".join(lines) + "\n"
