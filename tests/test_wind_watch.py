"""The wind watch: measured WIND / WIND_COV against the plan's wind, in the logs and the view."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from ftpgcs.cli import main as cli_main
from ftpgcs.cli.options import DEFAULT_WIND_TOLERANCE_M_S
from ftpgcs.link.transport import Message, encoder
from ftpgcs.planning.wind import Wind
from ftpgcs.telemetry import wind_watch
from ftpgcs.telemetry.events import Event, MessageHeard, Notice, Tick
from ftpgcs.telemetry.plan_dir import load_plan
from ftpgcs.telemetry.planned import PlannedFleet
from ftpgcs.telemetry.state import MeasuredWind, measured_wind
from ftpgcs.telemetry.view import render
from tests.test_telemetry import DATA, _looping, _merged, flight, heard

DEPARTS = (
    "vehicle 1: measured wind 9.8 m/s from 245 deg departs from the planned 5 m/s from 250 deg "
    "by 4.8 m/s"
)
BACK = (
    "vehicle 1: measured wind 5.5 m/s from 252 deg is back within 3 m/s of the planned "
    "5 m/s from 250 deg (0.5 m/s off)"
)


@pytest.fixture(scope="module")
def windy_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    tmp = tmp_path_factory.mktemp("windy")
    scenario = tmp / "windy.toml"
    text = (DATA / "small.toml").read_text()
    scenario.write_text(text + "\n[wind]\nspeed_m_s = 5.0\nfrom_deg = 250\n")
    out = tmp / "plan"
    args = ["plan", str(scenario), "--out", str(out), "--algorithm", "ftpm"]
    assert cli_main(args) == 0
    return out


@pytest.fixture(scope="module")
def windy(windy_dir: Path) -> PlannedFleet:
    plan = load_plan(windy_dir)
    assert plan.problem.wind == Wind(5.0, 250.0)
    return plan


def wind(speed_m_s: float, direction_deg: float, sysid: int = 1) -> Message:
    """ArduPilot's WIND, as heard from ``sysid``."""
    return heard(encoder.wind_encode(direction_deg, speed_m_s, 0.0), sysid)


def wind_cov(north_m_s: float, east_m_s: float, sysid: int = 2) -> Message:
    """PX4's WIND_COV: the air's velocity north and east."""
    return heard(encoder.wind_cov_encode(0, north_m_s, east_m_s, 0.0, 0.1, 0.1, 30.0, 1, 1), sysid)


def test_wind_and_wind_cov_read_as_speed_and_where_it_blows_from() -> None:
    # ArduPilot's direction comes from atan2: -115 is 245.
    got = measured_wind(wind(9.8, -115.0))
    assert got is not None and got.text() == "9.8 m/s from 245 deg"
    # PX4's air moving south (north -5) is a wind from the north; moving east, from the west.
    north = measured_wind(wind_cov(-5.0, 0.0))
    west = measured_wind(wind_cov(0.0, 4.0))
    assert north is not None and (north.speed_m_s, north.from_deg) == (5.0, 0.0)
    assert west is not None and (west.speed_m_s, west.from_deg) == (4.0, 270.0)
    assert measured_wind(wind_cov(float("nan"), 0.0)) is None  # no estimate yet
    assert measured_wind(wind(0.0, -180.0)) is None  # ArduCopter without drag fusion


def _windy_stream(windy: PlannedFleet) -> list[tuple[float, Message]]:
    one, two = flight(windy, 1), flight(windy, 2)
    end = one[-1][0]
    winds = [
        (0.1 * end, wind(5.2, 248.0)),  # within: nothing said
        (0.3 * end, wind(9.8, 245.0)),  # 4.8 m/s off: said once
        (0.35 * end, wind(10.5, 243.0)),  # still off, larger: not said again
        (0.6 * end, wind(5.5, 252.0)),  # back within
        (0.2 * end, wind_cov(1.71, 4.70)),  # PX4-style, the plan's wind: nothing said
    ]
    return _merged(one, two, winds)


def test_a_departure_and_the_return_are_one_notice_each(
    windy: PlannedFleet, tmp_path: Path
) -> None:
    monitor, _, out = _looping(windy, tmp_path / "log", _windy_stream(windy))
    notices: list[str] = []

    def keep(event: Event) -> None:
        if isinstance(event, Notice) and "wind" in event.text:
            notices.append(event.text)

    monitor.publisher.subscribe(keep)
    summary = monitor.run(timeout_s=10_000, view=False)
    assert summary.all_landed
    largest = (
        "wind: the largest departure from the planned 5 m/s from 250 deg was 5.6 m/s "
        "(vehicle 1 measured 10.5 m/s from 243 deg; tolerance 3 m/s)"
    )
    # The departure comes with the landing predicted in the measured wind: later than the
    # plan's (a 9.8 m/s wind is near the copter's 10.3 m/s: it crawls upwind); small.toml
    # has no endurance limit to say.
    assert notices[0] == DEPARTS and notices[2:] == [BACK, largest]
    found = re.fullmatch(
        r"vehicle 1: in the measured wind 9\.8 m/s from 245 deg it would land at T\+(\d+) s, "
        r"(\d+) s after the plan's",
        notices[1],
    )
    assert found, notices[1]
    planned_s = windy.vehicles[0].expected_time_s
    assert planned_s is not None
    assert int(found[1]) - int(found[2]) == pytest.approx(planned_s, abs=1.0)
    assert int(found[2]) > 60
    printed = out.getvalue().splitlines()
    assert [line for line in printed if "wind" in line] == notices


def test_the_jsonl_keeps_the_wind_and_the_view_shows_it(
    windy: PlannedFleet, tmp_path: Path
) -> None:
    stream = _windy_stream(windy)
    log_dir = tmp_path / "log"
    monitor, clock, _ = _looping(windy, log_dir, [])
    for t, message in stream:
        clock.t = t
        monitor.handle(message)
        if message.get_type() == "WIND" and message.speed == pytest.approx(9.8):
            text = render(monitor.snapshots(), windy, now_s=t)
            header, one, two = text.splitlines()[:3]
            assert header.split()[-3:] == ["wind", "last", "status"]
            assert "9.8@245" in one.split()
            # Vehicle 2 has sent its WIND_COV by now (the plan's wind); the view says so.
            assert "5.0@250" in two.split()
    monitor.finish()
    rows = [json.loads(x) for x in (log_dir / "vehicle-1.jsonl").read_text().splitlines()]
    winds = [(r["fields"]["speed"], r["fields"]["direction"]) for r in rows if r["type"] == "WIND"]
    assert [(round(s, 3), d) for s, d in winds] == [(5.2, 248), (9.8, 245), (10.5, 243), (5.5, 252)]
    rows = [json.loads(x) for x in (log_dir / "vehicle-2.jsonl").read_text().splitlines()]
    assert [r["fields"]["wind_y"] for r in rows if r["type"] == "WIND_COV"] == pytest.approx([4.7])


def test_the_view_has_a_blank_wind_before_any_is_heard(windy: PlannedFleet, tmp_path: Path) -> None:
    monitor, clock, _ = _looping(windy, tmp_path / "log", [])
    stream = flight(windy, 1)
    for t, message in stream[: len(stream) // 2]:
        clock.t = t
        monitor.handle(message)
    row = render(monitor.snapshots(), windy, now_s=clock.t).splitlines()[1]
    assert "@" not in row
    monitor.finish()


def test_still_air_plan_and_a_measured_breeze(tmp_path: Path) -> None:
    events: list[Event] = []
    watch = wind_watch.WindWatch(Wind(), events.append, tolerance_m_s=2.0)
    for speed in (1.5, 2.5):
        watch.on_event(MessageHeard(wind(speed, 90.0), None, 3, 0.0, 0.0))
    assert events == []  # said on the monitor's thread, at its next round
    watch.on_event(Tick(1.0, 1.7e9))
    assert events == [
        Notice(
            "vehicle 3: measured wind 2.5 m/s from 90 deg departs from the planned still air "
            "by 2.5 m/s"
        )
    ]


@pytest.mark.parametrize("tolerance", ["0", "-1", "nan"])
def test_a_bad_wind_tolerance_is_one_error_exit_2(
    windy_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str], tolerance: str
) -> None:
    log_dir = tmp_path / "log"
    args = ["monitor", "udpin:127.0.0.1:14999", "--plan", str(windy_dir), "--log", str(log_dir)]
    assert cli_main([*args, f"--wind-tolerance={tolerance}"]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err == f"ftpgcs: error: --wind-tolerance {tolerance}: must be > 0 m/s\n"
    assert not log_dir.exists()


def test_the_default_tolerance_is_the_watchers() -> None:
    # Repeated in cli/options.py so that building the parser does not import the watcher.
    assert DEFAULT_WIND_TOLERANCE_M_S == wind_watch.DEFAULT_WIND_TOLERANCE_M_S == 3.0


def test_the_landing_is_predicted_from_where_the_copter_is_and_a_wind_too_strong_is_said(
    windy: PlannedFleet, tmp_path: Path
) -> None:
    monitor, clock, _ = _looping(windy, tmp_path / "log", [])
    stream = flight(windy, 1)
    for t, message in stream[: len(stream) // 2]:
        clock.t = t
        monitor.handle(message)
    snap = monitor.snapshots()[0]
    planned = windy.vehicles[0]
    calm = wind_watch.predict_landing(windy, planned, snap, MeasuredWind(0.1, 250.0))
    planned_wind = wind_watch.predict_landing(windy, planned, snap, MeasuredWind(5.0, 250.0))
    strong = wind_watch.predict_landing(windy, planned, snap, MeasuredWind(9.0, 250.0))
    assert calm and planned_wind and strong
    assert calm.landing_s and planned_wind.landing_s and strong.landing_s
    # From halfway, the rest of the mission: more wind, a later landing; all after the time
    # already flown, and none an endurance breach (small.toml has no [limits]).
    assert snap.flown_s < calm.landing_s < planned_wind.landing_s < strong.landing_s
    assert not strong.breaks_endurance and strong.endurance_s is None
    # 14 m/s is beyond ArduCopter's 10.3 m/s: it could not finish, which breaks any endurance.
    beyond = wind_watch.predict_landing(windy, planned, snap, MeasuredWind(14.0, 250.0))
    assert beyond is not None and beyond.landing_s is None and beyond.breaks_endurance
    assert beyond.text().startswith(
        "vehicle 1: in the measured wind 14.0 m/s from 250 deg it could not finish its mission: "
    )
    assert "holds at most 10.3 m/s airspeed" in beyond.text()
    monitor.finish()


def test_a_prediction_says_the_endurance_kept_or_broken() -> None:
    measured = MeasuredWind(9.8, 245.0)
    kept = wind_watch.Prediction(1, measured, 812.4, 717.0, 900.0)
    broken = wind_watch.Prediction(2, measured, 951.0, 717.0, 900.0)
    assert kept.text() == (
        "vehicle 1: in the measured wind 9.8 m/s from 245 deg it would land at T+812 s, 95 s "
        "after the plan's; endurance 900 s, kept"
    )
    assert broken.text().endswith("; endurance 900 s, broken by 51 s") and broken.breaks_endurance
    assert not kept.breaks_endurance


def test_a_wind_that_drifts_from_the_one_predicted_in_is_predicted_again(
    windy: PlannedFleet, tmp_path: Path
) -> None:
    one, two = flight(windy, 1), flight(windy, 2)
    end = one[-1][0]
    winds = [
        (0.3 * end, wind(9.8, 245.0)),  # departs: predicted in it
        (0.35 * end, wind(10.5, 243.0)),  # 0.8 m/s from it: not again
        (0.45 * end, wind(9.0, 330.0)),  # still departed, 12.6 m/s from 9.8 from 245: again
        (0.5 * end, wind(9.5, 332.0)),  # within the tolerance of the new one: not again
    ]
    monitor, _, _ = _looping(windy, tmp_path / "log", _merged(one, two, winds))
    notices: list[str] = []

    def keep(event: Event) -> None:
        if isinstance(event, Notice) and "wind" in event.text:
            notices.append(event.text)

    monitor.publisher.subscribe(keep)
    assert monitor.run(timeout_s=10_000, view=False).all_landed
    predicted = [n for n in notices if "it would land at" in n or "could not finish" in n]
    assert [p.split(" it ")[0] for p in predicted] == [
        "vehicle 1: in the measured wind 9.8 m/s from 245 deg",
        "vehicle 1: in the measured wind 9.0 m/s from 330 deg",
    ], notices
    drift = [n for n in notices if "drifted" in n]
    assert drift == [
        "vehicle 1: measured wind 9.0 m/s from 330 deg has drifted by 12.7 m/s from the "
        "9.8 m/s from 245 deg its landing was predicted in"
    ], notices
