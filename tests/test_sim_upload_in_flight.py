"""A mission uploaded while a copter flies one in AUTO: the simulator does what ArduCopter and
PX4 do (the item index carries over; PX4 takes the item the upload marks current), and the
in-flight re-planner's upload, retried, still has each copter fly its new mission once."""

from __future__ import annotations

import io
import time
from collections import defaultdict
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from ftpgcs.formats.waypoints import read_waypoints
from ftpgcs.link import mission_protocol
from ftpgcs.link.fleet import FleetLinks, fleet_targets, upload_fleet
from ftpgcs.link.transport import Message
from ftpgcs.mission import Firmware
from ftpgcs.sim.autopilot import Autopilot
from ftpgcs.sim.fleet import SimFleet
from ftpgcs.sim.kinematics import Behaviour, Copter, EventKind, Flavour, FlightParams, Item
from ftpgcs.sim.modes import CopterMode, Px4Mode
from ftpgcs.telemetry import session
from ftpgcs.telemetry.plan_dir import load_plan
from ftpgcs.telemetry.replanning import InFlightReplanner
from tests.test_replan_in_flight import HOME, SPEEDUP, _three_copters
from tests.test_sim_kinematics import HOME as KIN_HOME
from tests.test_sim_kinematics import PLANE, airborne, home_item, nav

WP = 16


def flying(flavour: Flavour, items: list[Item], until_seq: int) -> Autopilot:
    """An autopilot in its mission mode, flying ``items`` until ``until_seq`` is current."""
    params = FlightParams.for_flavour(flavour)
    ap = Autopilot(flavour, params, KIN_HOME)
    ap.copter = airborne(params)
    ap.mode = int(CopterMode.AUTO if flavour is Flavour.ARDUPILOT else Px4Mode.MISSION)
    ap.copter.set_mission(items)
    assert ap.copter.start_mission()
    for _ in range(4000):
        if ap.copter.current_seq == until_seq:
            return ap
        ap.copter.advance(0.1)
    raise AssertionError(f"item {until_seq} never became current")


def square(first: int, side_m: float, alt_m: float = 60.0) -> list[Item]:
    corners = [(side_m, 0.0), (side_m, side_m), (0.0, side_m), (0.0, 0.0)]
    return [nav(first + k, WP, e, n, alt_m) for k, (e, n) in enumerate(corners)]


def fly_on(copter: Copter, seconds: float) -> list[int]:
    """The items reached in ``seconds`` more of flight."""
    seqs: list[int] = []
    for _ in range(int(seconds * 10)):
        seqs += [
            e.seq for e in copter.advance(0.1) if e.kind is EventKind.REACHED and e.seq is not None
        ]
    return seqs


def local(item: Item) -> tuple[float, float]:
    return PLANE.to_local(item.x / 1e7, item.y / 1e7)


def near(copter: Copter, item: Item, within_m: float = 3.0) -> bool:
    east, north = local(item)
    x, y, _ = copter.position_m
    return abs(x - east) < within_m and abs(y - north) < within_m


def test_ardupilot_keeps_its_item_index_through_an_upload_and_flies_the_new_item_there() -> None:
    old = [home_item(), *square(1, 200.0)]
    ap = flying(Flavour.ARDUPILOT, old, until_seq=3)
    new = [home_item(), *square(1, -150.0)]
    ap.mission_uploaded(new)
    copter = ap.copter
    assert copter.current_seq == 3 and copter.behaviour is Behaviour.MISSION
    # Not a restart from item 1: it goes on from 3, now the new mission's (-150, -150)... then 4.
    assert fly_on(copter, 200.0) == [3, 4]
    assert near(copter, new[4]) and copter.mission_finished


def test_ardupilot_past_the_end_of_a_shorter_upload_finishes_its_item_and_ends() -> None:
    old = [home_item(), *square(1, 200.0)]
    ap = flying(Flavour.ARDUPILOT, old, until_seq=4)
    ap.mission_uploaded([home_item(), nav(1, WP, -300.0, 0.0, 60.0)])
    copter = ap.copter
    # Its restart fails (index 4 of 2 items): the item being flown is finished as it was.
    assert fly_on(copter, 200.0) == [4]
    assert near(copter, old[4]) and copter.mission_finished


def test_px4_flies_the_item_the_upload_marks_current_or_else_keeps_its_index() -> None:
    ap = flying(Flavour.PX4, square(0, 200.0), until_seq=2)
    marked = square(0, -150.0)
    marked[1] = replace(marked[1], current=1)
    ap.mission_uploaded(marked)
    assert ap.copter.current_seq == 1
    assert fly_on(ap.copter, 300.0) == [1, 2, 3]

    ap = flying(Flavour.PX4, square(0, 200.0), until_seq=3)
    ap.mission_uploaded(square(0, -150.0)[:2])  # unmarked, shorter: its index, clamped
    assert ap.copter.current_seq == 1
    assert fly_on(ap.copter, 300.0) == [1]


def test_on_the_ground_an_upload_still_makes_item_0_current() -> None:
    for flavour in Flavour:
        params = FlightParams.for_flavour(flavour)
        ap = Autopilot(flavour, params, KIN_HOME)
        ap.copter.set_mission(square(0, 100.0))
        ap.copter.set_current(2)
        ap.mission_uploaded(square(0, 50.0))
        assert ap.copter.current_seq == 0


def slow_first_replan_read_back(
    monkeypatch: pytest.MonkeyPatch, sleep_s: float
) -> tuple[dict[int, int], dict[int, float]]:
    """Each copter's second mission read-back (the first of its re-plan) takes ``sleep_s`` more
    and differs (its last item dropped), once. Returns the read-backs so far by sysid and, by
    sysid, when that slow read-back had come in (before its sleep)."""
    real_download = mission_protocol.download
    downloads: dict[int, int] = defaultdict(int)
    replan_started: dict[int, float] = {}

    def flaky_download(link: Any, *args: Any, **kwargs: Any) -> Any:
        read = real_download(link, *args, **kwargs)
        downloads[link.sysid] += 1
        if downloads[link.sysid] == 2:  # the first read-back of its re-plan
            replan_started[link.sysid] = time.monotonic()
            time.sleep(sleep_s)
            return read[:-1]
        return read

    monkeypatch.setattr(mission_protocol, "download", flaky_download)
    return downloads, replan_started


@pytest.mark.parametrize("firmware", list(Firmware))
def test_a_retried_re_plan_upload_is_flown_once(
    tmp_path: Path, firmware: Firmware, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Copter 2 is lost; the re-plan's read-back of each other copter differs once and takes
    8 s (160 s of flight at 20x), so every new mission is uploaded twice while flown."""
    plan_dir = _three_copters(tmp_path, firmware)
    plan = load_plan(plan_dir)
    downloads, replan_started = slow_first_replan_read_back(monkeypatch, 8.0)
    m = len(plan.vehicles)
    fleet = SimFleet(m, HOME, firmware=firmware, speedup=SPEEDUP, free_ports=True)
    fleet.vehicles[1].mute_after_s = 60.0
    missions = [
        read_waypoints(plan_dir / f"vehicle-{k}.waypoints", firmware, k) for k in range(1, m + 1)
    ]
    targets = fleet_targets(fleet.gcs_urls, m)
    heard: dict[int, list[tuple[float, int]]] = defaultdict(list)

    def hear(message: Message) -> None:
        if message.get_type() == "MISSION_ITEM_REACHED":
            heard[message.get_srcSystem()].append((time.monotonic(), int(message.seq)))

    out = io.StringIO()
    with fleet, FleetLinks(targets) as links:
        for connection in links.connections():
            connection.add_listener(hear)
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
        summary = monitor.run(timeout_s=150.0, view=True)
        states = [v.state() for v in fleet.vehicles]
    text = out.getvalue()
    assert summary.exit_code == 0, text
    assert downloads[1] >= 3 and downloads[3] >= 3, dict(downloads)  # each upload retried
    (event,) = [e for e in replanner.replans if e.failed == ()]
    expected = dict(event.expected_flight_s)
    for vehicle in (1, 3):
        sysid = targets[vehicle - 1].sysid
        # Reported after its first upload had gone out and its new first item was current.
        after = [seq for t, seq in heard[sysid] if t > replan_started[sysid]]
        # Each item of the new mission reported reached once, in order: not flown again.
        assert after == sorted(set(after)) and after, (vehicle, after)
        flown = states[vehicle - 1].flown_s
        assert flown < expected[vehicle] * 1.05, (vehicle, flown, expected[vehicle], text)
