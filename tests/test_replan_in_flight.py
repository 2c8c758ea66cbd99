"""Re-planning in flight on our simulated copters: one is lost mid-flight, the others take
over its sensors from where they are, with new missions uploaded while they fly."""

from __future__ import annotations

import io
from dataclasses import replace
from pathlib import Path

import pytest

from ftpgcs.cli import main as cli_main
from ftpgcs.formats.waypoints import read_waypoints
from ftpgcs.link.fleet import FleetLinks, fleet_targets, upload_fleet
from ftpgcs.mission import Firmware
from ftpgcs.sim.fleet import SimFleet
from ftpgcs.telemetry.listener import Monitor, load_plan
from ftpgcs.telemetry.replanning import InFlightReplanner
from ftpgcs.telemetry.state import Phase, Position, VehicleSnapshot

ROOT = Path(__file__).resolve().parents[1]
SPEEDUP = 20.0
HOME = (-35.363262, 149.165237, 584.0)


def _three_copters(tmp_path: Path, firmware: Firmware = Firmware.ARDUPILOT) -> Path:
    text = (
        (ROOT / "tests" / "data" / "small.toml").read_text().replace("vehicles = 2", "vehicles = 3")
    )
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
) -> tuple:  # type: ignore[type-arg]
    plan = load_plan(plan_dir)
    m = len(plan.vehicles)
    fleet = SimFleet(m, HOME, firmware=firmware, speedup=SPEEDUP, free_ports=True)
    for vehicle, after_s in lose.items():
        fleet.vehicles[vehicle - 1].mute_after_s = after_s  # simulated seconds from boot
        fleet.vehicles[vehicle - 1].mute_for_s = back_after_s
    missions = [
        read_waypoints(plan_dir / f"vehicle-{k}.waypoints", firmware, k) for k in range(1, m + 1)
    ]
    targets = fleet_targets(fleet.gcs_urls, m)
    out = io.StringIO()
    with fleet, FleetLinks(targets) as links:
        monitor = Monitor(plan, targets, tmp_path / "log", plan_dir=plan_dir, out=out)
        monitor.attach(links)
        # Lost after 15 simulated seconds of silence: the default, on the simulation's clock.
        monitor.replanner = InFlightReplanner(plan, links, targets, lost_after_s=15.0 / SPEEDUP)
        outcomes = upload_fleet(
            targets, missions, firmware, links=links, start=True, takeoff_alt_m=60.0
        )
        assert all(o.ok for o in outcomes), [o.error for o in outcomes]
        summary = monitor.run(timeout_s=120.0, view=True)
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


def test_without_a_copter_left_to_take_over_the_flight_ends_with_exit_3(tmp_path: Path) -> None:
    plan_dir = _three_copters(tmp_path)
    everyone = {1: 40.0, 2: 40.0, 3: 40.0}
    summary, text, _, plan = _fly(plan_dir, tmp_path, everyone, Firmware.ARDUPILOT)
    assert summary.exit_code == 3
    assert [v for v, _ in summary.out] == [1, 2, 3]
    assert len(summary.missing) == plan.problem.n  # every copter's data is lost with it
    assert "no copter is left in the mission to take over" in text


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
