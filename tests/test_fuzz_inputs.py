"""Fuzzed scenario files, sensor CSVs and GeoJSON through `ftpgcs plan`, as a user would run it:
a plan, or one clear error (exit 2, one line naming what is wrong), never a traceback and never
a half-written output directory."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ftpgcs.cli import main

DATA = Path(__file__).parent / "data"

# Values a hand-edited file gets wrong: not numbers, out of range, the wrong type.
_TOML_VALUES = st.sampled_from(
    [
        "nan",
        "inf",
        "-inf",
        "-1",
        "0",
        "1e400",
        "1e-300",
        "65536",
        '"x"',
        '""',
        "true",
        "[]",
        "[1, 2]",
        "[[1, 2], [3, 4]]",
        "{}",
        "{ a = 1 }",
        "2026-12-16",
        "= =",
        '"nan"',
        "[[-35.36, 149.16], [-35.36, 149.17], [-35.37, 149.17]]",
    ]
)

_LIMITS = """[limits]
max_flight_time_s = 3000.0
max_distance_m = 5000.0
max_alt_m = 200.0
fence_polygon = [[-35.34, 149.14], [-35.34, 149.19], [-35.39, 149.19], [-35.39, 149.14]]

"""


def _scenario_text(sensors_file: str | None = None) -> str:
    text = (DATA / "small.toml").read_text()
    at = text.index("[[sensors]]")
    if sensors_file is None:
        return text[:at] + _LIMITS + text[at:]
    # A top-level key: before the first table.
    head = text[:at].replace(
        'name = "small"\n', f'name = "small"\nsensors_file = "{sensors_file}"\n'
    )
    return head + _LIMITS


def _plan(scenario: Path, out: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Plan; assert what a user sees: success, or one error line and no output directory."""
    capsys.readouterr()
    code = main(["plan", str(scenario), "--out", str(out)])
    err = capsys.readouterr().err
    if code == 0:
        assert (out / "plan.json").exists() and (out / "vehicle-1.waypoints").exists()
        return
    assert code == 2, err
    lines = [line for line in err.splitlines() if line.startswith("ftpgcs: error:")]
    assert len(lines) == 1 and "Traceback" not in err, err
    assert not out.exists(), f"partial output left behind for: {lines[0]}"


@settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(line=st.integers(0, 200), value=_TOML_VALUES, drop=st.booleans())
def test_fuzzed_scenarios_plan_or_give_one_clear_error(
    tmp_path_factory: pytest.TempPathFactory,
    capsys: pytest.CaptureFixture[str],
    line: int,
    value: str,
    drop: bool,
) -> None:
    lines = _scenario_text().splitlines()
    assignments = [k for k, text in enumerate(lines) if re.match(r"^\w+ = ", text)]
    k = assignments[line % len(assignments)]
    key = lines[k].split(" = ")[0]
    lines[k] = "" if drop else f"{key} = {value}"
    tmp = tmp_path_factory.mktemp("toml")
    scenario = tmp / "fuzzed.toml"
    scenario.write_text("\n".join(lines) + "\n")
    _plan(scenario, tmp / "out", capsys)


_CELLS = st.sampled_from(
    ["", "nan", "inf", "-1", "0", "1e400", "x", "91", "-181", "s1", '"', "1,2", " ", "\x00"]
)


@settings(
    max_examples=30,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(row=st.integers(0, 4), column=st.integers(0, 3), cell=_CELLS, cut=st.booleans())
def test_fuzzed_sensor_csvs_plan_or_give_one_clear_error(
    tmp_path_factory: pytest.TempPathFactory,
    capsys: pytest.CaptureFixture[str],
    row: int,
    column: int,
    cell: str,
    cut: bool,
) -> None:
    rows = [r.split(",") for r in (DATA / "small_geo.csv").read_text().splitlines()]
    if cut:
        rows[row] = rows[row][:column]  # a short row (or an empty header)
    else:
        rows[row][column] = cell
    tmp = tmp_path_factory.mktemp("csv")
    (tmp / "sensors.csv").write_text("\n".join(",".join(r) for r in rows) + "\n")
    scenario = tmp / "fuzzed.toml"
    scenario.write_text(_scenario_text("sensors.csv"))
    _plan(scenario, tmp / "out", capsys)


_JSON_VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**40), 2**40),
    st.floats(allow_nan=False, allow_infinity=False),
    st.sampled_from(["nan", "", "Point", "Feature", "FeatureCollection"]),
    st.lists(st.floats(-200, 200), max_size=4),
    st.dictionaries(st.sampled_from(["type", "id", "data", "coordinates"]), st.integers()),
)


def _places(node: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    """Every key or index of a JSON document, depth first."""
    out = [path] if path else []
    children = (
        node.items()
        if isinstance(node, dict)
        else enumerate(node)
        if isinstance(node, list)
        else []
    )
    for key, child in children:
        out += _places(child, (*path, key))
    return out


@settings(
    max_examples=40,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(where=st.integers(0, 10_000), value=_JSON_VALUES, drop=st.booleans())
def test_fuzzed_geojson_plans_or_gives_one_clear_error(
    tmp_path_factory: pytest.TempPathFactory,
    capsys: pytest.CaptureFixture[str],
    where: int,
    value: object,
    drop: bool,
) -> None:
    doc = json.loads((DATA / "small.geojson").read_text())
    places = _places(doc)
    path = places[where % len(places)]
    parent = doc
    for key in path[:-1]:
        parent = parent[key]
    if drop:
        del parent[path[-1]]
    else:
        parent[path[-1]] = value
    tmp = tmp_path_factory.mktemp("geojson")
    (tmp / "sensors.geojson").write_text(json.dumps(doc))
    scenario = tmp / "fuzzed.toml"
    scenario.write_text(_scenario_text("sensors.geojson"))
    _plan(scenario, tmp / "out", capsys)


def test_the_unfuzzed_inputs_plan(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # The fuzz starts from files that plan: otherwise every example would be an error.
    for name, text in [
        ("toml", _scenario_text()),
        ("csv", _scenario_text(str(DATA / "small_geo.csv"))),
        ("geojson", _scenario_text(str(DATA / "small.geojson"))),
    ]:
        scenario = tmp_path / f"{name}.toml"
        scenario.write_text(text)
        assert main(["plan", str(scenario), "--out", str(tmp_path / name)]) == 0
