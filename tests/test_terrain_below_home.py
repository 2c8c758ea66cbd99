"""Missions below home over terrain: judged by the ground under each item, not by the sign of
its altitude; without terrain (and `ftpgcs upload` without `--scenario`) today's rule."""

from __future__ import annotations

from pathlib import Path

import pytest

from ftpgcs.cli import main
from ftpgcs.errors import InputError
from ftpgcs.formats.mission_files import read_mission_file
from ftpgcs.mission import Ground
from ftpgcs.scenario import load_scenario

EXAMPLE = Path(__file__).resolve().parents[1] / "missions" / "terrain" / "field.toml"


@pytest.fixture(scope="module")
def planned_example(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("terrain") / "plan"
    assert main(["plan", str(EXAMPLE), "--out", str(out)]) == 0
    return out


def _rows(path: Path) -> list[list[str]]:
    return [line.split("\t") for line in path.read_text().splitlines()[1:]]


def _lowest(out: Path) -> tuple[Path, int, float]:
    """The file, line and altitude of the lowest relative item of the plan's missions."""
    found = []
    for path in sorted(out.glob("vehicle-*.waypoints")):
        for n, row in enumerate(_rows(path)):
            if row[2] == "3" and row[3] != "21":  # relative frame, not NAV_LAND
                found.append((float(row[10]), n, path))
    z, n, path = min(found)
    return path, n, z


def test_the_example_valley_is_68_m_below_the_base_and_flown_below_home(planned_example):
    scenario = load_scenario(EXAMPLE)
    valley = next(s for s in scenario.problem.sensors if s.id == "valley")
    assert valley.ground_m == pytest.approx(-68.0, abs=0.5)
    _, _, z = _lowest(planned_example)
    # h = 60 m above a ground 68 m down: the copter is 8 m below home there.
    assert z == pytest.approx(-8.0, abs=0.5)


def test_check_accepts_the_missions_below_home_over_the_dem(planned_example, capsys):
    files = sorted(str(p) for p in planned_example.glob("vehicle-*.waypoints"))
    assert main(["check", str(EXAMPLE), *files]) == 0
    printed = capsys.readouterr().out
    assert "all 12 sensors' data collected" in printed
    least = float(printed.split("least clearance ")[1].split(" m")[0])
    assert least >= 23.0


def test_without_the_scenario_an_item_below_home_keeps_todays_message(planned_example):
    path, _, z = _lowest(planned_example)
    with pytest.raises(InputError) as caught:
        read_mission_file(path, 1)
    assert f"altitude (z) is {z:g} m below home" in str(caught.value)
    assert "nothing was sent" in str(caught.value)


def _lowered(planned_example: Path, tmp_path: Path, by_m: float) -> tuple[Path, Path, int]:
    """The plan's files, the lowest item of one lowered by ``by_m``."""
    path, n, z = _lowest(planned_example)
    rows = _rows(path)
    rows[n][10] = f"{z - by_m:.6f}"
    bad = tmp_path / path.name
    head = path.read_text().splitlines()[0]
    bad.write_text("\n".join([head, *("\t".join(r) for r in rows)]) + "\n")
    others = [p for p in planned_example.glob("vehicle-*.waypoints") if p.name != path.name]
    return bad, others[0], n


def test_an_item_below_home_too_close_to_the_ground_is_refused_naming_it(planned_example, tmp_path):
    scenario = load_scenario(EXAMPLE)
    assert scenario.terrain is not None
    ground = Ground(scenario.terrain, scenario.frame)
    bad, _, n = _lowered(planned_example, tmp_path, 40.0)
    row = _rows(bad)[n]
    z, lat, lon = float(row[10]), float(row[8]), float(row[9])
    above_m = z - ground.above_home_m(lat, lon, 584.0)
    assert 0 < above_m < 23.0

    with pytest.raises(InputError) as caught:
        read_mission_file(bad, 1, None, ground)
    message = str(caught.value)
    assert f"item {n} (NAV_WAYPOINT): altitude (z) is {z:g} m below home" in message
    assert f"{above_m:.1f} m above the ground under it" in message
    assert "under the 23 m it must keep" in message


def test_upload_refuses_below_home_without_the_scenario_and_low_legs_with_it(
    planned_example, tmp_path, capsys
):
    files = sorted(str(p) for p in planned_example.glob("vehicle-*.waypoints"))
    to = ["--to", "udpout:127.0.0.1:9", "--to", "udpout:127.0.0.1:9"]

    assert main(["upload", *files, *to]) == 2
    assert "m below home; nothing was sent" in capsys.readouterr().err

    # Over the hilltop (96 m up) an item put at 100 m above home is within 4 m of the ground:
    # above home, so only the legs' check over the DEM sees it.
    path = planned_example / "vehicle-1.waypoints"
    rows = _rows(path)
    top = max(range(len(rows)), key=lambda n: float(rows[n][10]) if rows[n][2] == "3" else 0)
    rows[top][10] = "100.0"
    bad = tmp_path / path.name
    bad.write_text("\n".join([path.read_text().splitlines()[0], *map("\t".join, rows)]) + "\n")
    code = main(["upload", str(bad), files[1], *to, "--scenario", str(EXAMPLE)])
    err = capsys.readouterr().err
    assert code == 2
    assert "vehicle 1's mission: leg " in err
    assert f"(to item {top}) comes within " in err
    assert "m of the ground, under the 23 m it must keep" in err
    assert "nothing was sent" in err

    # The missions as planned pass both checks: only then is a link opened (none answers).
    assert main(["upload", *files, *to, "--scenario", str(EXAMPLE), "--connect-timeout", "1"]) == 3
    assert "below home" not in capsys.readouterr().err
