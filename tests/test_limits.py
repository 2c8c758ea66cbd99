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
