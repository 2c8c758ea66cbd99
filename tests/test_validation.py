"""Every mission is checked before it is written or sent (issue 10, first part)."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ftpgcs.cli import main
from ftpgcs.errors import InputError
from ftpgcs.formats.mission_files import read_mission_file

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """vehicle-1.waypoints of small.toml's FTPM plan (it hovers): a mission that passes."""
    out = tmp_path_factory.mktemp("plan")
    args = ["plan", str(DATA / "small.toml"), "--out", str(out), "--algorithm", "ftpm"]
    assert main(args) == 0
    return out / "vehicle-1.waypoints"


def _lines(path: Path) -> list[list[str]]:
    return [line.split("\t") for line in path.read_text().splitlines()]


def _write(path: Path, lines: list[list[str]]) -> Path:
    path.write_text("\n".join("\t".join(fields) for fields in lines) + "\n")
    return path


def _first(lines: list[list[str]], command: int) -> int:
    """The line of the first flight item (not line 1, the home) with this command."""
    return next(k for k, fields in enumerate(lines) if k > 1 and fields[3] == str(command))


def _unused_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.parametrize(
    ("command", "field", "value", "words"),
    [
        (16, 10, "nan", "altitude (z) is nan"),
        (19, 4, "-30", "hover time (param1) is -30 s"),
        (16, 8, "0.0", "lat = lon = 0"),
        (178, 5, "250", "speed (param2) is 250 m/s"),
        (16, 10, "-5", "below home"),
    ],
)
def test_an_unsafe_file_is_refused_by_check_and_upload_before_any_link(
    good: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    command: int,
    field: int,
    value: str,
    words: str,
) -> None:
    lines = _lines(good)
    row = _first(lines, command)
    lines[row][field] = value
    if value == "0.0":
        lines[row][9] = "0.0"  # lat and lon both 0
    bad = _write(tmp_path / "bad.waypoints", lines)
    scenario = str(DATA / "small.toml")
    assert main(["check", scenario, str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and f"item {row - 1}" in err and words in err  # line 2 is item 1
    # Upload to a port nobody listens on: refused before connecting, not after a timeout.
    url = f"udpout:127.0.0.1:{_unused_port()}"
    assert main(["upload", str(bad), "--to", url, "--connect-timeout", "30"]) == 2
    err = capsys.readouterr().err
    assert words in err and "nothing was sent" in err


def test_a_mission_that_does_not_land_at_the_base_is_refused(good: Path, tmp_path: Path) -> None:
    lines = _lines(good)
    land = _first(lines, 21)
    with pytest.raises(InputError, match="does not end landed at the base"):
        read_mission_file(_write(tmp_path / "a.waypoints", lines[:land]), 1)
    lines[land][8] = f"{float(lines[land][8]) + 0.01:.7f}"  # 1.1 km north
    with pytest.raises(InputError, match=r"lands 1,11\d m from the base"):
        read_mission_file(_write(tmp_path / "b.waypoints", lines), 1)


def test_a_plan_file_missing_a_key_says_which_not_a_python_repr(tmp_path: Path) -> None:
    plan = tmp_path / "x.plan"
    plan.write_text(
        '{"fileType": "Plan", "mission": {"plannedHomePosition": [-35, 149, 584], '
        '"items": [{"type": "SimpleItem", "command": 16, "frame": 3}]}}'
    )
    with pytest.raises(InputError) as error:
        read_mission_file(plan, 1)
    assert "no 'params' where one is needed" in str(error.value)
    assert "KeyError" not in str(error.value)


def test_a_home_that_is_not_a_position_is_refused(good: Path, tmp_path: Path) -> None:
    lines = _lines(good)
    lines[1][10] = "nan"
    with pytest.raises(InputError, match=r"home .* is not a position"):
        read_mission_file(_write(tmp_path / "h.waypoints", lines), 1)


def test_our_own_missions_pass(good: Path) -> None:
    for path in sorted(good.parent.glob("vehicle-*.*")):
        read_mission_file(path, 1)  # raises if unsafe


_NUMBERS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from(["nan", "inf", "-inf", "1e400", "", "x", "-0", "65536"]),
)


@settings(max_examples=200, deadline=None)
@given(row=st.integers(1, 40), field=st.integers(0, 11), value=_NUMBERS)
def test_fuzzed_waypoints_give_a_mission_that_validates_or_one_clear_error(
    good: Path, tmp_path_factory: pytest.TempPathFactory, row: int, field: int, value: object
) -> None:
    lines = _lines(good)
    row = 1 + row % (len(lines) - 1)
    lines[row][field] = str(value)
    path = _write(tmp_path_factory.mktemp("fuzz") / "f.waypoints", lines)
    try:
        read_mission_file(path, 1)
    except InputError as error:
        assert str(path) in str(error)  # one line naming the file; no traceback


_JSON_VALUES = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**40), 2**40),
    st.floats(allow_nan=False, allow_infinity=False),
    st.text(max_size=5),
    st.lists(st.integers(-3, 3), max_size=8),
    st.dictionaries(st.text(max_size=3), st.integers(), max_size=2),
)


def _paths(doc: object, at: tuple[object, ...] = ()) -> list[tuple[object, ...]]:
    """Every place in a JSON document where a value could be replaced."""
    out = [at]
    if isinstance(doc, dict):
        for key, value in doc.items():
            out += _paths(value, (*at, key))
    elif isinstance(doc, list):
        for k, value in enumerate(doc):
            out += _paths(value, (*at, k))
    return out


@settings(max_examples=300, deadline=None)
@given(where=st.integers(0, 10_000), value=_JSON_VALUES, drop=st.booleans())
def test_fuzzed_plan_files_give_a_mission_that_validates_or_one_clear_error(
    good: Path, tmp_path_factory: pytest.TempPathFactory, where: int, value: object, drop: bool
) -> None:
    import json

    doc = json.loads(good.with_suffix(".plan").read_text())
    places = _paths(doc)[1:]
    at = places[where % len(places)]
    parent = doc
    for key in at[:-1]:
        parent = parent[key]  # type: ignore[index]
    if drop and isinstance(parent, dict):
        del parent[at[-1]]
    else:
        parent[at[-1]] = value  # type: ignore[index]
    path = tmp_path_factory.mktemp("fuzz") / "f.plan"
    path.write_text(json.dumps(doc))
    try:
        read_mission_file(path, 1)
    except InputError as error:
        assert str(path) in str(error) and "Error(" not in str(error)  # no Python repr
