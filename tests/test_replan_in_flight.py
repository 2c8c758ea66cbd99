"""Re-planning in flight on our simulated copters: one is lost mid-flight, the others take
over its sensors from where they are, with new missions uploaded while they fly."""

from __future__ import annotations

import io
import json
import math
import re
import threading
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path

import pytest

from ftpgcs.cli import main as cli_main
from ftpgcs.formats.waypoints import read_waypoints
from ftpgcs.items import MavCmd
from ftpgcs.link.fleet import FleetLinks, fleet_targets, upload_fleet
from ftpgcs.mission import Firmware
from ftpgcs.planning.plan import LegKind
from ftpgcs.sim.fleet import SimFleet
from ftpgcs.telemetry import session
from ftpgcs.telemetry.plan_dir import load_plan
from ftpgcs.telemetry.replanning import InFlightReplanner
from ftpgcs.telemetry.state import Phase, Position, VehicleSnapshot, fleet_data

ROOT = Path(__file__).resolve().parents[1]
SMALL = ROOT / "tests" / "data" / "small.toml"
HOVERING = ROOT / "sitl_tests" / "data" / "e2e.toml"
SPEEDUP = 20.0
HOME = (-35.363262, 149.165237, 584.0)


def _three_copters(
    tmp_path: Path, firmware: Firmware = Firmware.ARDUPILOT, field: Path = SMALL
) -> Path:
    text = field.read_text().replace("vehicles = 2", "vehicles = 3")
    scenario = tmp_path / "three.toml"
    scenario.write_text(text)
    out = tmp_path / "plan"
    plan = ["plan", str(scenario), "--out", str(out), "--algorithm", "ftpm", "--firmware", firmware]
    assert cli_main(plan) == 0
    return out


def _fly(
    plan_dir: Path,
    tmp_path: Path,
    lose: dict[int, float],
    firmware: Firmware,
    back_after_s: float | None = None,
    *,
    land: dict[int, float] | None = None,
    watch: Callable[[SimFleet, threading.Event], None] | None = None,
) -> tuple:  # type: ignore[type-arg]
    """Fly the plan on simulated copters with faults: ``lose`` {vehicle: simulated seconds
    from boot it goes silent}, ``land`` {vehicle: seconds into its flight it lands where it
    is}, ``watch`` a thread given the fleet while it flies (it stops when the event is set)."""
    plan = load_plan(plan_dir)
    m = len(plan.vehicles)
    fleet = SimFleet(m, HOME, firmware=firmware, speedup=SPEEDUP, free_ports=True)
    for vehicle, after_s in lose.items():
        fleet.vehicles[vehicle - 1].mute_after_s = after_s  # simulated seconds from boot
        fleet.vehicles[vehicle - 1].mute_for_s = back_after_s
    for vehicle, after_s in (land or {}).items():
        fleet.vehicles[vehicle - 1].land_in_flight_s = after_s
    missions = [
        read_waypoints(plan_dir / f"vehicle-{k}.waypoints", firmware, k) for k in range(1, m + 1)
    ]
    targets = fleet_targets(fleet.gcs_urls, m)
    out = io.StringIO()
    done = threading.Event()
    with fleet, FleetLinks(targets) as links:
        # Lost after 15 simulated seconds of silence: the default, on the simulation's clock.
        replanner = InFlightReplanner(
            plan, links, targets, lost_after_s=15.0 / SPEEDUP, clock_scale=SPEEDUP
        )
        monitor = session.watch(
            plan, targets, tmp_path / "log", plan_dir=plan_dir, out=out, replanner=replanner
        )
        monitor.attach(links)
        outcomes = upload_fleet(
            targets, missions, firmware, links=links, start=True, takeoff_alt_m=60.0
        )
        assert all(o.ok for o in outcomes), [o.error for o in outcomes]
        watcher = None if watch is None else threading.Thread(target=watch, args=(fleet, done))
        if watcher is not None:
            watcher.start()
        try:
            summary = monitor.run(timeout_s=120.0, view=True)
        finally:
            done.set()
            if watcher is not None:
                watcher.join()
        states = [v.state() for v in fleet.vehicles]
    return summary, out.getvalue(), states, plan


@pytest.mark.parametrize("firmware", list(Firmware))
def test_a_copter_lost_mid_flight_leaves_its_sensors_to_the_others(
    tmp_path: Path, firmware: Firmware
) -> None:
    plan_dir = _three_copters(tmp_path, firmware)
    plan = load_plan(plan_dir)
    lost_sensors = plan.vehicles[1].sensors
    assert lost_sensors  # vehicle 2 has work to leave behind
    summary, text, states, _ = _fly(plan_dir, tmp_path, {2: 60.0}, firmware)

    assert summary.exit_code == 0, text
    assert summary.out == ((2, summary.out[0][1]),) and "silent for" in summary.out[0][1]
    assert summary.missing == () and len(summary.collected) == plan.problem.n
    assert "re-plan: vehicle 2 (silent for" in text and "out of the mission" in text
    ids = [plan.problem.sensors[i].id for i in lost_sensors]
    taken = " ".join(line for line in text.splitlines() if "takes over" in line)
    assert all(i in taken for i in ids), text
    assert "expected landings: vehicle 1 in" in text
    # The others landed at the base, without landing in between (one flight each).
    one, _, three = states
    assert not one.armed and not three.armed
    assert abs(one.relative_alt_m) < 1.0 and abs(three.relative_alt_m) < 1.0
    assert "out of the mission (silent for" in text.split("monitor ended")[1]
    assert "vehicles landed, 1 out of the mission" in text  # the live fleet line


def test_the_report_shows_the_re_plan_and_counts_no_data_of_the_lost_copter(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plan_dir = _three_copters(tmp_path)
    summary, _, _, _ = _fly(plan_dir, tmp_path, {2: 60.0}, Firmware.ARDUPILOT)
    assert summary.exit_code == 0
    capsys.readouterr()
    assert cli_main(["report", str(tmp_path / "log")]) == 0
    report = capsys.readouterr().out
    assert "out of the mission (silent for" in report and "its data lost with it" in report
    assert "re-plan: vehicle 2" in report and "takes over" in report
    assert "sensors' data collected" in report
    assert "the log ends mid-flight" not in report  # the lost one is accounted for
    # The timeline: take-offs, the re-plan, the landings, in order.
    timeline = report.split("timeline (wall-clock seconds from the first take-off):\n")[1]
    events = [line.split(" s  ", 1)[1] for line in timeline.splitlines() if " s  " in line]
    # The three take off together: which the listener hears first is the scheduler's choice.
    assert sorted(events[:3]) == [f"vehicle {k} takes off" for k in (1, 2, 3)]
    assert events[3].startswith("re-plan: vehicle 2 (silent for ")
    assert sorted(events[4:]) == ["vehicle 1 lands at the base", "vehicle 3 lands at the base"]
    doc = json.loads((tmp_path / "log" / "report.json").read_text())
    [event] = doc["replan_events"]
    assert event["lost"] == [2] and len(event["lost_at_m"][0]) == 2
    # Where vehicle 2 was last heard: some way out from the base, on its way.
    assert 100.0 < math.hypot(*event["lost_at_m"][0]) < 1500.0
    tracks = dict((v, t) for v, t in event["tracks_m"])
    assert sorted(tracks) == [1, 3] and all(t[-1] == [0.0, 0.0] for t in tracks.values())
    # The re-planned copters are compared with their new missions' expected times.
    by_vehicle = {v["vehicle"]: v for v in doc["vehicles"]}
    for v, expected in event["expected_flight_s"]:
        assert by_vehicle[v]["replanned"] and by_vehicle[v]["expected_s"] == expected
        assert 0.9 < by_vehicle[v]["flown_over_expected"] < 1.1
    assert not by_vehicle[2]["landed_at_base"] and by_vehicle[1]["landed_at_base"]
    # Who collected what: vehicle 2's sensors by the others, none by vehicle 2.
    for sensor in doc["sensors"]:
        assert sensor["complete"] and sensor["by_vehicles"] and 2 not in sensor["by_vehicles"]
    png = (tmp_path / "log" / "report.png").read_bytes()
    assert png.startswith(b"\x89PNG") and len(png) > 20_000


def test_without_a_copter_left_to_take_over_the_flight_ends_with_exit_3(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plan_dir = _three_copters(tmp_path)
    everyone = {1: 40.0, 2: 40.0, 3: 40.0}
    summary, text, _, plan = _fly(plan_dir, tmp_path, everyone, Firmware.ARDUPILOT)
    assert summary.exit_code == 3
    assert [v for v, _ in summary.out] == [1, 2, 3]
    assert len(summary.missing) == plan.problem.n  # every copter's data is lost with it
    assert "no copter is left in the mission to take over" in text
    assert cli_main(["report", str(tmp_path / "log")]) == 1
    report = capsys.readouterr().out
    assert "not collected: " in report and "no copter is left in the mission" in report


def test_a_copter_back_after_it_was_declared_out_is_told_to_return_to_the_base(
    tmp_path: Path,
) -> None:
    plan_dir = _three_copters(tmp_path)
    plan = load_plan(plan_dir)
    fleet_lose = {2: 60.0}
    # Silent from 60 s to 100 s of its flight: declared out after 15 s of it, then heard.
    summary, text, states, _ = _fly(plan_dir, tmp_path, fleet_lose, Firmware.ARDUPILOT, 40.0)
    assert summary.exit_code == 0, text
    assert "vehicle 2 is heard again after it was declared out: told to return" in text
    assert states[1].behaviour.name in ("RETURN", "LAND", "GROUNDED", "IDLE") or not states[1].armed
    assert summary.missing == () and len(summary.collected) == plan.problem.n


def _snapshot(**changes: object) -> VehicleSnapshot:
    base = VehicleSnapshot(
        vehicle=1,
        sysid=1,
        heard=True,
        mode="AUTO",
        armed=True,
        landed_state=2,
        seq=3,
        item=3,
        items_total=7,
        items_done=2,
        reached=(1, 2),
        phase=Phase.TRANSIT,
        flown_s=40.0,
        planned_s=200.0,
        flew=True,
        landed_and_disarmed=False,
        counts=True,
        battery_pct=90,
        voltage_v=12.0,
        position=Position(-35.36, 149.16, 60.0, 300.0, 400.0, 60.0, 10.0, 0.0, 40.0),
        collected=(0.0,) * 4,
        status=(),
        last_heard_s=10.0,
        silent_s=0.2,
        planned_sensors=(0,),
    )
    return replace(base, **changes)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("changes", "words"),
    [
        ({}, None),
        ({"silent_s": 16.0}, "silent for 16 s"),
        ({"mode": "RTL"}, "switched to RTL on its own at item 3/7"),
        ({"mode": "LAND", "item": 7}, None),  # its own landing item: the mission's end
        ({"landed_and_disarmed": True, "armed": False}, "landed 500 m from the base"),
        (
            {
                "landed_and_disarmed": True,
                "position": Position(-35.36, 149.16, 0.0, 3.0, 4.0, 0.0, 0.0, 0.0, 40.0),
            },
            None,
        ),
        ({"flew": False, "silent_s": 100.0}, None),  # never took off: not in the mission yet
    ],
)
def test_when_a_copter_is_out_of_the_mission(
    tmp_path: Path, changes: dict[str, object], words: str | None
) -> None:
    plan = load_plan(_three_copters(tmp_path))
    replanner = InFlightReplanner(plan, None, [], lost_after_s=15.0)  # type: ignore[arg-type]
    assert replanner.reason_out(_snapshot(**changes)) == words


def test_the_demo_loses_a_copter_on_cue_and_the_others_collect_everything(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    text = (ROOT / "tests" / "data" / "small.toml").read_text()
    scenario = tmp_path / "three.toml"
    scenario.write_text(text.replace("vehicles = 2", "vehicles = 3"))
    out = tmp_path / "demo"
    code = cli_main(
        ["demo", str(scenario), "--out", str(out), "--lose-vehicle", "2", "--after", "40"]
    )
    printed = capsys.readouterr().out
    assert code == 0, printed[-3000:]
    assert "vehicle 2 will be lost 40 s into its flight" in printed
    assert "re-plan: vehicle 2 (silent for" in printed and "takes over" in printed
    assert "sensors collected: all 4" in printed


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--lose-vehicle", "2"], "--lose-vehicle K and --after S go together"),
        (["--lose-vehicle", "7", "--after", "10"], "the fleet has vehicles 1 to 2"),
        (["--lose-vehicle", "1", "--after", "10", "--autopilot", "px4"], "only our simulated"),
    ],
)
def test_demo_loss_options_are_checked(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str], words: str
) -> None:
    small = ROOT / "tests" / "data" / "small.toml"
    code = cli_main(["demo", str(small), "--out", str(tmp_path / "d"), *args])
    assert code == 2 and words in capsys.readouterr().err
    assert not (tmp_path / "d").exists()


def test_replan_needs_watch(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    small = ROOT / "tests" / "data" / "small.toml"
    code = cli_main(
        [
            "plan",
            str(small),
            "--out",
            str(tmp_path / "p"),
            "--upload",
            "udpout:127.0.0.1:9",
            "--replan",
        ]
    )
    assert code == 2 and "--replan acts on what --watch sees" in capsys.readouterr().err


def test_a_copter_lost_during_its_hover_leaves_that_sensor_to_the_others(tmp_path: Path) -> None:
    plan_dir = _three_copters(tmp_path, field=HOVERING)
    plan = load_plan(plan_dir)
    hover = {
        k: leg
        for k, v in enumerate(plan.plan.vehicles, start=1)
        for leg in v.legs
        if leg.kind is LegKind.HOVER and leg.hover_s > 5.0
    }
    vehicle, leg = next(iter(hover.items()))
    sensor = plan.problem.sensors[leg.sensor].id
    mission = read_waypoints(plan_dir / f"vehicle-{vehicle}.waypoints", Firmware.ARDUPILOT, vehicle)
    loiter = next(i for i in mission.flight_items if i.command == MavCmd.NAV_LOITER_TIME)
    muted_at: list[float] = []

    def mute_mid_hover(fleet: SimFleet, done: threading.Event) -> None:
        copter = fleet.vehicles[vehicle - 1]
        while not done.wait(0.01):
            state = copter.state()
            if state.current_seq == loiter.seq and abs(state.relative_alt_m - loiter.z) < 0.3:
                done.wait(1.0)  # 20 simulated seconds into its hover
                copter.mute()
                muted_at.append(state.relative_alt_m)
                return

    summary, text, _, _ = _fly(plan_dir, tmp_path, {}, Firmware.ARDUPILOT, watch=mute_mid_hover)
    assert muted_at, "the copter never hovered"
    assert summary.exit_code == 0, text
    assert [v for v, _ in summary.out] == [vehicle]
    # The half-hovered sensor's data went down with the copter: another hovers it again
    # (FTPM may have split that hover, so it may have been ahead of another one already).
    others = [line for line in text.splitlines() if " now collects " in line]
    assert any(sensor in line.split(" now collects ")[1] for line in others), text
    # Said on the simulation's clock: 15 s of it (and up to a monitor tick at 20x), not the
    # 0.75 s of the ground station's.
    assert re.search(rf"vehicle {vehicle} \(silent for (1[5-9]|2[0-9]) s\)", text), text
    assert summary.missing == () and len(summary.collected) == plan.problem.n


def test_a_copter_that_lands_early_is_out_and_its_data_with_it(tmp_path: Path) -> None:
    plan_dir = _three_copters(tmp_path)
    plan = load_plan(plan_dir)
    summary, text, states, _ = _fly(plan_dir, tmp_path, {}, Firmware.ARDUPILOT, land={2: 60.0})
    assert summary.exit_code == 0, text
    [(vehicle, why)] = summary.out
    assert vehicle == 2 and why.startswith("switched to LAND on its own at item "), why
    # A landing of its own (a battery failsafe) is left to it: not told to return.
    assert "told to return" not in text
    assert "vehicle 2 (sysid 2): out of the mission" in text, text
    assert "its data is lost with it" in text
    assert not states[1].armed and states[1].relative_alt_m < 1.0  # down, away from the base
    assert summary.missing == () and len(summary.collected) == plan.problem.n


def test_two_copters_lost_one_after_the_other_leave_everything_to_the_third(
    tmp_path: Path,
) -> None:
    plan_dir = _three_copters(tmp_path)
    plan = load_plan(plan_dir)
    summary, text, states, _ = _fly(plan_dir, tmp_path, {2: 50.0, 3: 110.0}, Firmware.ARDUPILOT)
    assert summary.exit_code == 0, text
    assert [v for v, _ in summary.out] == [2, 3]
    heads = [line for line in summary.replans if line.startswith("re-plan: ")]
    assert [h.split(" (")[0] for h in heads] == ["re-plan: vehicle 2", "re-plan: vehicle 3"]
    assert summary.missing == () and len(summary.collected) == plan.problem.n
    # Vehicle 1 alone landed at the base with every sensor's data.
    one = summary.vehicles[0]
    assert one.landed and sorted(one.sensors) == sorted(s.id for s in plan.problem.sensors)
    assert not states[0].armed


def test_a_copter_that_cannot_take_its_new_mission_is_sent_home_and_re_planned_for(
    tmp_path: Path,
) -> None:
    plan_dir = _three_copters(tmp_path)
    plan = load_plan(plan_dir)
    # Vehicle 3 goes silent just before vehicle 2 is declared out: its re-plan's upload fails.
    summary, text, _, _ = _fly(plan_dir, tmp_path, {2: 50.0, 3: 60.0}, Firmware.ARDUPILOT)
    assert summary.exit_code == 0, text
    assert [v for v, _ in summary.out] == [2, 3]
    assert dict(summary.out)[3] == "its new mission could not be put on board", text
    assert any(line.startswith("  FAILED: vehicle 3: ") for line in summary.replans)
    heads = [line for line in summary.replans if line.startswith("re-plan: ")]
    assert len(heads) == 2 and heads[1].startswith("re-plan: vehicle 3 (its new mission"), heads
    assert summary.missing == () and len(summary.collected) == plan.problem.n


def test_data_counts_on_a_copter_in_the_mission_or_landed_at_the_base() -> None:
    flying = _snapshot(collected=(1.0, 0.0, 0.0, 0.0))
    at_base = Position(-35.36, 149.16, 0.0, 3.0, 4.0, 0.0, 0.0, 0.0, 40.0)
    home = _snapshot(
        vehicle=2,
        collected=(0.0, 2.0, 0.0, 0.0),
        out="switched to RTL on its own at item 3/7",
        landed_and_disarmed=True,
        armed=False,
        position=at_base,
    )
    lost = _snapshot(vehicle=3, collected=(0.0, 0.0, 3.0, 0.0), out="silent for 20 s")
    away = _snapshot(
        vehicle=4,
        collected=(0.0, 0.0, 0.0, 4.0),
        out="switched to LAND on its own at item 3/7",
        landed_and_disarmed=True,
        armed=False,
    )
    assert [s.data_kept for s in (flying, home, lost, away)] == [True, True, False, False]
    assert list(fleet_data([flying, home, lost, away], 4)) == [1.0, 2.0, 0.0, 0.0]
