"""[limits] in a scenario: a plan that breaks one is refused, saying what would fix it."""

from __future__ import annotations

from pathlib import Path

import pytest

from ftpgcs.cli import main
from ftpgcs.errors import ScenarioError
from ftpgcs.scenario import load_scenario

SMALL = Path(__file__).parent / "data" / "small.toml"


def _with_limits(tmp_path: Path, limits: str) -> Path:
    path = tmp_path / "limited.toml"
    text = SMALL.read_text()
    at = text.index("[[sensors]]")
    path.write_text(text[:at] + "[limits]\n" + limits + "\n\n" + text[at:])
    return path


def _plan(path: Path, out: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    code = main(["plan", str(path), "--out", str(out)])
    return code, capsys.readouterr().err


def test_a_vehicle_over_its_endurance_is_refused_naming_the_fleet_that_would_do(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["plan", str(SMALL), "--out", str(tmp_path / "free")]) == 0
    printed = capsys.readouterr().out
    # small.toml's two vehicles need about 410 s and 360 s as ArduPilot flies them.
    scenario = _with_limits(tmp_path, "max_flight_time_s = 400.0")
    code, err = _plan(scenario, tmp_path / "out", capsys)
    assert code == 2
    assert "limits.max_flight_time_s: vehicle 1 needs" in err and "limit 400 s" in err
    assert "3 vehicles would do" in err
    assert not (tmp_path / "out").exists()  # nothing written
    assert "expected flight times" in printed


@pytest.mark.parametrize(
    ("limits", "words"),
    [
        ("max_alt_m = 50.0", "flies at 60 m, limit 50 m: lower fleet.cruise_alt_m"),
        ("max_distance_m = 300.0", "limit 300 m: sensors beyond it: s1"),
        (
            "fence_polygon = [[-35.3600, 149.1620], [-35.3600, 149.1700], "
            "[-35.3670, 149.1700], [-35.3670, 149.1620]]",
            "is outside the fence: sensors outside it:",
        ),
    ],
)
def test_a_mission_out_of_bounds_is_refused_before_anything_is_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], limits: str, words: str
) -> None:
    code, err = _plan(_with_limits(tmp_path, limits), tmp_path / "out", capsys)
    assert code == 2
    assert words in err
    assert not (tmp_path / "out").exists()


def test_a_leg_across_a_notch_of_the_fence_is_refused_though_its_ends_are_inside(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # A U-shaped fence: every sensor's disk and the base inside, a notch cut up from the south
    # between s4 (west) and s3 (east), which one copter flies between in a straight line.
    frame = load_scenario(SMALL).frame
    corners_m = [(-900, -1000), (-200, -1000), (-200, -300), (300, -300), (300, -1000)]
    corners_m += [(1000, -1000), (1000, 1300), (-900, 1300)]
    corners = ", ".join(
        f"[{float(lat):.6f}, {float(lon):.6f}]"
        for lat, lon in (frame.on_field(*c) for c in corners_m)
    )
    scenario = _with_limits(tmp_path, f"fence_polygon = [{corners}]")
    scenario.write_text(scenario.read_text().replace("vehicles = 2", "vehicles = 1"))
    code, err = _plan(scenario, tmp_path / "out", capsys)
    assert code == 2 and not (tmp_path / "out").exists()
    assert "limits.fence_polygon: vehicle 1's leg from item " in err
    assert "leaves the fence near (" in err and "widen the fence there" in err
    # Where it leaves: in the notch, south of its top edge and between its sides.
    lat, lon = (float(x) for x in err.split("leaves the fence near (")[1].split(")")[0].split(","))
    east, north, _ = frame.to_local(lat, lon)
    assert -200.5 <= east <= 300.5 and north <= -299.5


def test_limits_the_plan_keeps_to_pass_and_travel_with_the_plan(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scenario = _with_limits(tmp_path, "max_flight_time_s = 900.0\nmax_alt_m = 120.0")
    code, _ = _plan(scenario, tmp_path / "out", capsys)
    assert code == 0
    written = load_scenario(tmp_path / "out" / "scenario.toml")
    assert (written.limits.max_flight_time_s, written.limits.max_alt_m) == (900.0, 120.0)


@pytest.mark.parametrize(
    ("limits", "field", "words"),
    [
        ("max_alt_m = -1.0", "limits.max_alt_m", "must be > 0"),
        ("max_speed = 3.0", "limits.max_speed", "unknown key"),
        ("fence_polygon = [[1.0, 2.0], [3.0, 4.0]]", "limits.fence_polygon", "at least 3"),
        (
            "fence_polygon = [[0.0, 0.0], [0.0, 1.0], [1.0, 1.0]]",
            "limits.fence_polygon",
            "the base is outside the fence",
        ),
    ],
)
def test_bad_limits_name_the_field(tmp_path: Path, limits: str, field: str, words: str) -> None:
    with pytest.raises(ScenarioError) as error:
        load_scenario(_with_limits(tmp_path, limits))
    assert error.value.field == field and words in str(error.value)
