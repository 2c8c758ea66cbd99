"""The command line as a user runs it: files written, tables printed, errors and exit codes."""

from __future__ import annotations

import json
import re
import struct
import subprocess
import sys
from pathlib import Path

import pytest

from ftpgcs.cli import build_parser, main
from ftpgcs.formats.plan_json import read_plan
from ftpgcs.planning.evaluate import evaluate
from ftpgcs.planning.wind import Wind
from ftpgcs.scenario import load_scenario

DATA = Path(__file__).parent / "data"


def test_plan_writes_plan_json_and_prints_a_table(tmp_path: Path, capsys) -> None:
    assert main(["plan", str(DATA / "small.toml"), "--out", str(tmp_path / "out")]) == 0
    printed = capsys.readouterr().out
    assert "scenario small: 4 sensors, 2 vehicles, algorithm vrp" in printed  # the default
    assert "longest mission" in printed
    doc = json.loads((tmp_path / "out" / "plan.json").read_text())
    assert len(doc["vehicles"]) == 2
    times = [v["predicted_time_s"] for v in doc["vehicles"]]
    assert doc["max_time_s"] == pytest.approx(max(times))
    assert doc["min_time_s"] == pytest.approx(min(times))
    assert 0 < doc["lower_bound_s"] <= doc["max_time_s"]
    for v in doc["vehicles"]:
        kinds = [leg["kind"] for leg in v["legs"]]
        assert kinds[0] == "takeoff" and kinds[-1] == "land"
        assert v["predicted_time_s"] == pytest.approx(sum(leg["duration_s"] for leg in v["legs"]))
    assert {s["id"] for s in doc["sensors"]} == {"s1", "s2", "s3", "s4"}
    assert all(s["collected"] >= s["data"] * (1 - 1e-9) for s in doc["sensors"])


def test_plan_json_read_back_passes_the_evaluator(tmp_path: Path) -> None:
    main(["plan", str(DATA / "small.toml"), "--out", str(tmp_path)])
    scenario = load_scenario(DATA / "small.toml")
    plan = read_plan(tmp_path / "plan.json", scenario.problem)
    result = evaluate(scenario.problem, plan)
    assert result.all_collected and result.violations == ()
    assert list(result.vehicle_time_s) == pytest.approx(
        [v.predicted_time_s for v in plan.vehicles], abs=1e-3
    )


def test_ftpsa_is_one_vehicle(tmp_path: Path) -> None:
    main(["plan", str(DATA / "small.toml"), "--out", str(tmp_path), "--algorithm", "ftpsa"])
    assert len(json.loads((tmp_path / "plan.json").read_text())["vehicles"]) == 1


def test_a_bad_scenario_exits_2_with_one_line_and_writes_nothing(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text((DATA / "small.toml").read_text().replace("vehicles = 2", "vehicles = 0"))
    out = tmp_path / "out"
    run = subprocess.run(
        [sys.executable, "-m", "ftpgcs", "plan", str(bad), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 2
    assert run.stderr.strip().count("\n") == 0
    assert "fleet.vehicles" in run.stderr and "Traceback" not in run.stderr
    assert not out.exists()


def test_an_unknown_algorithm_is_refused(capsys) -> None:
    with pytest.raises(SystemExit) as caught:
        main(["plan", str(DATA / "small.toml"), "--out", "x", "--algorithm", "nope"])
    assert caught.value.code == 2


def test_plan_writes_every_vehicles_mission_files(tmp_path: Path, capsys) -> None:
    out = tmp_path / "out"
    assert main(["plan", str(DATA / "small.toml"), "--out", str(out), "--firmware", "px4"]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == sorted(
        ["plan.json", "plan.geojson", "plan.png", "scenario.toml"]
        + [f"vehicle-{k}.{ext}" for k in (1, 2) for ext in ("waypoints", "plan")]
    )
    doc = json.loads((out / "plan.json").read_text())
    assert doc["firmware"] == "px4"
    for v in doc["vehicles"]:
        # Each of the 4 hovers at most PX4's shortest held hover (1.5 s) longer than planned.
        assert v["mission_time_s"] == pytest.approx(v["predicted_time_s"], abs=1.5 * 4)
    assert "px4 missions as written" in capsys.readouterr().out
    assert not list(out.glob(".*.tmp"))  # nothing half-written left behind
    # The directory says what was planned: its scenario.toml is the scenario.
    assert (
        load_scenario(out / "scenario.toml").problem == load_scenario(DATA / "small.toml").problem
    )


def test_plan_whose_picture_fails_says_so_and_writes_nothing(
    tmp_path: Path, capsys, monkeypatch: pytest.MonkeyPatch
) -> None:
    from ftpgcs.formats import plot

    def broken(scenario: object, plan: object) -> bytes:
        raise MemoryError("out of memory")

    monkeypatch.setattr(plot, "render_plot", broken)  # the drawing child inherits it
    out = tmp_path / "out"
    assert main(["plan", str(DATA / "small.toml"), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert "ftpgcs: error: plan.png and plan.geojson could not be made: MemoryError" in err
    assert not out.exists()  # no file at all, not the missions without their picture


WIND_LINE = re.compile(
    r"^wind: 8 m/s from 250 deg \(gusts 9 m/s\): longest mission (\d+\.\d) s expected; in "
    r"still air (\d+\.\d) s; from the worst direction \((\d+) deg\) (\d+\.\d) s(.*)$",
    re.MULTILINE,
)


def _windy(tmp_path: Path, tables: str) -> Path:
    head, tail = (DATA / "small.toml").read_text().split("[[sensors]]", 1)
    path = tmp_path / "windy.toml"
    path.write_text(head + tables + "\n\n[[sensors]]" + tail)
    return path


def _longest_expected_s(out: Path, wind: Wind) -> float:
    """The missions as written in ``out``, read back and flown by expected_time_s."""
    from ftpgcs.autopilots import autopilot
    from ftpgcs.formats.waypoints import read_waypoints
    from ftpgcs.items import Firmware
    from ftpgcs.mission import mission_legs
    from ftpgcs.planning.flight_time import expected_time_s

    scenario = load_scenario(out / "scenario.toml")
    fleet, ids = scenario.problem.fleet, [s.id for s in scenario.problem.sensors]
    times = []
    for k in (1, 2):
        mission = read_waypoints(out / f"vehicle-{k}.waypoints", Firmware.ARDUPILOT, k)
        legs = mission_legs(mission, scenario.frame, scenario.problem).legs
        p, v, h = (
            autopilot("ardupilot").defaults,
            fleet.horizontal_speed_m_s,
            fleet.vertical_speed_m_s,
        )
        times.append(expected_time_s(legs, p, v, h, wind, ids))
    return max(times)


def test_plan_prints_the_wind_and_the_time_in_still_air_and_from_the_worst_direction(
    tmp_path: Path, capsys
) -> None:
    wind = Wind(8.0, 250.0, 9.0)
    path = _windy(tmp_path, "[wind]\nspeed_m_s = 8\nfrom_deg = 250\ngust_m_s = 9")
    out = tmp_path / "out"
    assert main(["plan", str(path), "--out", str(out)]) == 0
    found = WIND_LINE.search(capsys.readouterr().out)
    assert found is not None
    planned, still, worst_deg, worst = (float(g) for g in found.groups()[:4])
    # Each number is the missions as written, flown by expected_time_s in that wind.
    assert planned == round(_longest_expected_s(out, wind), 1)
    assert still == round(_longest_expected_s(out, Wind()), 1)
    assert worst == round(_longest_expected_s(out, Wind(8.0, worst_deg, 9.0)), 1)
    assert worst_deg % 10 == 0 and found.group(5) == ""
    assert still < planned <= worst
    # No direction on the 10-degree round is worse than the one named.
    for deg in range(0, 360, 10):
        assert _longest_expected_s(out, Wind(8.0, float(deg), 9.0)) <= worst + 0.05
    doc = json.loads((out / "plan.json").read_text())
    assert max(v["expected_flight_time_s"] for v in doc["vehicles"]) == pytest.approx(
        planned, abs=0.05
    )
    section = doc["wind"]
    assert (section["speed_m_s"], section["from_deg"], section["gust_m_s"]) == (8.0, 250.0, 9.0)
    assert section["worst_from_deg"] == worst_deg
    assert section["worst_longest_expected_flight_time_s"] == pytest.approx(worst, abs=0.05)
    assert section["still_air_longest_expected_flight_time_s"] == pytest.approx(still, abs=0.05)
    assert len(section["by_direction"]) == 36  # 250 is on the 10-degree round


def test_plan_says_when_the_worst_direction_breaks_the_endurance(tmp_path: Path, capsys) -> None:
    # Planned 628.2 s in the wind from 250 deg, 914.1 s from the worst direction (350 deg).
    tables = (
        "[wind]\nspeed_m_s = 8\nfrom_deg = 250\ngust_m_s = 9\n\n[limits]\nmax_flight_time_s = 800"
    )
    assert main(["plan", str(_windy(tmp_path, tables)), "--out", str(tmp_path / "out")]) == 0
    found = WIND_LINE.search(capsys.readouterr().out)
    assert found is not None and float(found.group(4)) > 800
    assert found.group(5) == ", beyond limits.max_flight_time_s (800 s)"


def test_plan_without_a_wind_prints_no_wind_and_writes_none(tmp_path: Path, capsys) -> None:
    printed = []
    for name, tables in (("none", ""), ("calm", "[wind]\nspeed_m_s = 0")):
        out = tmp_path / name
        assert main(["plan", str(_windy(tmp_path, tables)), "--out", str(out)]) == 0
        printed.append(capsys.readouterr().out.replace(str(out), "OUT"))
        assert "wind" not in json.loads((out / "plan.json").read_text())
    assert not any(line.startswith("wind") for line in printed[0].splitlines())
    assert printed[1] == printed[0]


def test_check_says_whether_mission_files_collect_everything(tmp_path: Path, capsys) -> None:
    main(["plan", str(DATA / "small.toml"), "--out", str(tmp_path)])
    capsys.readouterr()
    files = [str(tmp_path / f"vehicle-{k}.waypoints") for k in (1, 2)]
    assert main(["check", str(DATA / "small.toml"), *files]) == 0
    assert "all 4 sensors' data collected" in capsys.readouterr().out
    # One vehicle's file alone leaves the other vehicle's sensors short: exit 1, named.
    assert main(["check", str(DATA / "small.toml"), files[0]]) == 1
    printed = capsys.readouterr().out
    assert "short: sensor" in printed and "do not collect" in printed
    plans = [str(tmp_path / f"vehicle-{k}.plan") for k in (1, 2)]
    assert main(["check", str(DATA / "small.toml"), *plans]) == 0


def test_check_refuses_a_file_it_cannot_read(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "x.waypoints"
    bad.write_text("QGC WPL 110\n0 1 0 16\n")
    assert main(["check", str(DATA / "small.toml"), str(bad)]) == 2
    assert "line 2" in capsys.readouterr().err


def test_plan_loads_neither_the_link_nor_the_watcher_nor_the_simulator(tmp_path: Path) -> None:
    # Each is seconds of a user's wait at start-up; plan without --upload needs none of them.
    code = (
        "import sys\n"
        "from ftpgcs.cli import main\n"
        f"assert main(['plan', {str(DATA / 'small.toml')!r}, '--out', {str(tmp_path)!r}]) == 0\n"
        "print(' '.join(sorted(sys.modules)))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = done.stdout.splitlines()[-1].split()
    banned = ("pymavlink", "mavsdk", "grpc", "ftpgcs.link", "ftpgcs.telemetry", "ftpgcs.sim")
    assert [m for m in loaded if m.startswith((*banned, "ftpgcs.bench"))] == []
    # and it did draw, in a process of its own: what the user gets is the picture.
    png = (tmp_path / "plan.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and png[12:16] == b"IHDR"
    width, height = struct.unpack(">II", png[16:24])
    assert 800 <= width <= 2000 and 400 <= height <= 1400


def test_help_loads_no_numerical_or_link_library() -> None:
    # `ftpgcs --help` and a mistyped option answer at once: SciPy, PROJ and matplotlib are
    # loaded by the commands that use them, when they run.
    code = (
        "import sys\n"
        "from ftpgcs.cli import build_parser\n"
        "build_parser().format_help()\n"
        "print(' '.join(sorted(sys.modules)))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = done.stdout.split()
    heavy = ("numpy", "scipy", "pyproj", "matplotlib", "shapely", "pymavlink", "mavsdk")
    assert [m for m in loaded if m.split(".")[0] in heavy] == []


def test_the_algorithm_choices_are_the_planners() -> None:
    from ftpgcs.cli.options import ALGORITHM_NAMES, DEFAULT_ALGORITHM
    from ftpgcs.planning.solve import ALGORITHMS
    from ftpgcs.planning.solve import DEFAULT_ALGORITHM as PLANNERS_DEFAULT

    assert tuple(sorted(ALGORITHMS)) == ALGORITHM_NAMES
    assert DEFAULT_ALGORITHM == PLANNERS_DEFAULT
    for command in (["plan", "s.toml", "--out", "o"], ["demo"]):
        assert build_parser().parse_args(command).algorithm == PLANNERS_DEFAULT


def test_the_lost_after_default_is_the_re_planners() -> None:
    from ftpgcs.cli.options import DEFAULT_LOST_AFTER_S
    from ftpgcs.telemetry import LOST_AFTER_S

    assert DEFAULT_LOST_AFTER_S == LOST_AFTER_S
    args = build_parser().parse_args(["monitor", "--plan", "p", "udpin:127.0.0.1:1"])
    assert args.lost_after == LOST_AFTER_S


def test_every_command_is_there_and_python_m_ftpgcs_runs_it() -> None:
    parser = build_parser()
    for argv in (
        ["report", "d"],
        ["sim", "--home", "1,2,3"],
        ["bench", "scale"],
        ["check", "a", "b"],
    ):
        assert callable(parser.parse_args(argv).func)
    done = subprocess.run(
        [sys.executable, "-m", "ftpgcs", "--help"], capture_output=True, text=True, check=True
    )
    for command in ("plan", "monitor", "setup-signing", "demo", "sim", "report", "upload", "check"):
        assert f"    {command} " in done.stdout
