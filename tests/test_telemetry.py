"""Telemetry on synthetic message streams: vehicle state, the monitor's logs, view and report."""

from __future__ import annotations

import io
import itertools
import json
import math
import os
import re
import shutil
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pytest

from ftpgcs.autopilots import mode_name
from ftpgcs.cli import main as cli_main
from ftpgcs.geodesy import LocalFrame
from ftpgcs.link.connection import LinkUrl
from ftpgcs.link.fleet import VehicleTarget
from ftpgcs.link.transport import Message, encoder, mavlink
from ftpgcs.mission import Firmware, MavCmd, MavFrame, Mission, MissionItem, deg_e7
from ftpgcs.planning.radio import leg_data
from ftpgcs.telemetry.logs import CSV_COLUMNS
from ftpgcs.telemetry.monitor import GIVE_UP_SILENT_S, STREAM_RATES_HZ, Monitor
from ftpgcs.telemetry.plan_dir import load_plan
from ftpgcs.telemetry.planned import ALT_TOLERANCE_M, DataTally, PlannedFleet, PlannedVehicle
from ftpgcs.telemetry.session import watch
from ftpgcs.telemetry.state import Phase, VehicleState
from ftpgcs.telemetry.view import STATUS_SHOWN_S, LiveView, render, status_line

DATA = Path(__file__).parent / "data"
ARDU = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
PX4 = mavlink.MAV_AUTOPILOT_PX4
PX4_MISSION = (4 << 16) | (4 << 24)
COPTER_AUTO = 3
ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
DISARMED = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


# --- Plans ---------------------------------------------------------------------------------------


def _plan_dir(tmp: Path, firmware: str = "ardupilot", scenario: Path = DATA / "small.toml") -> Path:
    # FTPM's plan of small.toml: the phase sequences below are those of its two hovers.
    args = ["plan", str(scenario), "--out", str(tmp), "--firmware", firmware, "--algorithm", "ftpm"]
    assert cli_main(args) == 0
    return tmp


@pytest.fixture(scope="module")
def ardu_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _plan_dir(tmp_path_factory.mktemp("ardu"))


@pytest.fixture(scope="module")
def px4_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _plan_dir(tmp_path_factory.mktemp("px4"), "px4")


@pytest.fixture(scope="module")
def ardu(ardu_dir: Path) -> PlannedFleet:
    return load_plan(ardu_dir)


@pytest.fixture(scope="module")
def px4(px4_dir: Path) -> PlannedFleet:
    return load_plan(px4_dir)


def _rewrite_times(src: Path, dst: Path, expected: bool) -> Path:
    """A copy of the plan in ``src`` whose plan.json says the firmware flies each mission in
    the time the synthetic Flyer takes (its mission_time_s), the paper model 12 % faster
    than that: flown time matches the expected one and not the paper model's, as in a real
    flight. ``expected`` False: an older plan.json, without expected_flight_time_s."""
    shutil.copytree(src, dst)
    doc = json.loads((dst / "plan.json").read_text())
    for v in doc["vehicles"]:
        flown_like = v["mission_time_s"]
        v["mission_time_s"] = round(0.88 * flown_like, 3)
        if expected:
            v["expected_flight_time_s"] = flown_like
        else:
            del v["expected_flight_time_s"]
    (dst / "plan.json").write_text(json.dumps(doc, indent=1))
    return dst


@pytest.fixture(scope="module")
def flown_like_dir(ardu_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _rewrite_times(ardu_dir, tmp_path_factory.mktemp("like") / "plan", expected=True)


@pytest.fixture(scope="module")
def old_plan_dir(ardu_dir: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _rewrite_times(ardu_dir, tmp_path_factory.mktemp("old") / "plan", expected=False)


def _plan_times(plan_dir: Path) -> list[tuple[float | None, float]]:
    """Per vehicle (expected_flight_time_s or None, mission_time_s) as plan.json gives them."""
    doc = json.loads((plan_dir / "plan.json").read_text())
    return [(v.get("expected_flight_time_s"), v["mission_time_s"]) for v in doc["vehicles"]]


def _state(plan: PlannedFleet, vehicle: int = 1, sysid: int | None = None) -> VehicleState:
    planned = plan.vehicles[vehicle - 1]
    return VehicleState(planned, plan.problem, plan.frame, sysid or vehicle)


# --- A synthetic vehicle -------------------------------------------------------------------------


def heard(message: Message, sysid: int, compid: int = 1) -> Message:
    """``message`` as a link would hand it over: packed by system ``sysid``, then parsed."""
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    return mav.decode(bytearray(message.pack(mav)))


def heartbeat(autopilot: int, custom_mode: int, armed: bool) -> Message:
    return encoder.heartbeat_encode(
        mavlink.MAV_TYPE_QUADROTOR,
        autopilot,
        ARMED if armed else DISARMED,
        custom_mode,
        mavlink.MAV_STATE_ACTIVE,
    )


@dataclass
class Flyer:
    """Flies a mission in straight lines at constant speeds, as its autopilot would report it.

    GLOBAL_POSITION_INT at ``rate_hz`` and at every corner, HEARTBEAT every second, progress
    with MISSION_CURRENT and MISSION_ITEM_REACHED (PX4: each repeated every second for 10 s).
    """

    planned: PlannedVehicle
    frame: LocalFrame
    sysid: int
    autopilot: int = ARDU
    rate_hz: float = 4.0
    speed_m_s: float = 10.0
    climb_m_s: float = 2.0
    t: float = 0.0
    here: tuple[float, float, float] = (0.0, 0.0, 0.0)
    armed: bool = False
    landed: int = mavlink.MAV_LANDED_STATE_ON_GROUND
    skip_reached: frozenset[int] = frozenset()
    events: list[tuple[float, int, Message]] = field(default_factory=list)
    _last_beat: float = -10.0

    @property
    def auto(self) -> int:
        return COPTER_AUTO if self.autopilot == ARDU else PX4_MISSION

    def emit(self, message: Message, at: float | None = None) -> None:
        self.events.append((self.t if at is None else at, len(self.events), message))

    def beat(self, force: bool = False) -> None:
        if force or self.t - self._last_beat >= 1.0:
            self.emit(heartbeat(self.autopilot, self.auto, self.armed))
            self.emit(encoder.extended_sys_state_encode(0, self.landed))
            self.emit(encoder.sys_status_encode(0, 0, 0, 0, 15800, 0, 87, 0, 0, 0, 0, 0, 0))
            self._last_beat = self.t

    def sample(self) -> None:
        e, n, u = self.here
        lat, lon, _ = self.frame.to_geodetic(e, n, 0.0)
        self.emit(
            encoder.global_position_int_encode(
                round(self.t * 1000) + 5000,  # the vehicle booted 5 s before our t = 0
                deg_e7(lat),
                deg_e7(lon),
                round(u * 1000) + 584000,
                round(u * 1000),
                0,
                0,
                0,
                65535,
            )
        )
        self.beat()

    def move(self, to: tuple[float, float, float]) -> None:
        dh = math.hypot(to[0] - self.here[0], to[1] - self.here[1])
        dz = abs(to[2] - self.here[2])
        duration = max(dh / self.speed_m_s, dz / self.climb_m_s)
        if duration == 0.0:
            return
        start, t0 = np.array(self.here), self.t
        steps = max(1, math.ceil(duration * self.rate_hz))
        for k in range(1, steps + 1):
            f = k / steps
            self.t = t0 + f * duration
            self.here = tuple(float(x) for x in start + f * (np.array(to) - start))  # type: ignore[assignment]
            self.sample()

    def hover(self, seconds: float) -> None:
        t0 = self.t
        steps = max(1, math.ceil(seconds * self.rate_hz))
        for k in range(1, steps + 1):
            self.t = t0 + seconds * k / steps
            self.sample()

    def reached(self, seq: int) -> None:
        if seq in self.skip_reached:
            return
        repeats = range(11) if self.autopilot == PX4 else range(1)
        for r in repeats:
            self.emit(encoder.mission_item_reached_encode(seq), at=self.t + r)

    def fly(self, *, land: bool = True) -> list[tuple[float, Message]]:
        self.beat(force=True)
        self.sample()
        self.t += 1.0
        self.armed = True
        self.beat(force=True)
        for item in self.planned.flight_items:
            self.emit(encoder.mission_current_encode(item.seq))
            target = self.planned.targets.get(item.seq)
            if target is None:
                continue  # DO items pass in an instant
            if item.command == MavCmd.NAV_TAKEOFF:
                self.landed = mavlink.MAV_LANDED_STATE_TAKEOFF
                self.beat(force=True)
                self.move((self.here[0], self.here[1], target[2]))
                self.landed = mavlink.MAV_LANDED_STATE_IN_AIR
                self.move(target)
            elif item.command == MavCmd.NAV_LAND:
                if not land:
                    return self.stream()
                self.move((target[0], target[1], self.here[2]))
                self.landed = mavlink.MAV_LANDED_STATE_LANDING
                self.beat(force=True)
                self.move((target[0], target[1], 0.0))
                self.landed = mavlink.MAV_LANDED_STATE_ON_GROUND
                self.beat(force=True)
            else:
                self.move(target)
                if item.command == MavCmd.NAV_LOITER_TIME:
                    self.hover(item.param1)
            self.reached(item.seq)
        self.t += 2.0
        self.armed = False
        self.beat(force=True)
        self.sample()
        return self.stream()

    def stream(self) -> list[tuple[float, Message]]:
        return [(t, heard(m, self.sysid)) for t, _, m in sorted(self.events, key=lambda e: e[:2])]


def flight(plan: PlannedFleet, vehicle: int, **kwargs: object) -> list[tuple[float, Message]]:
    sysid = int(kwargs.pop("sysid", vehicle))  # type: ignore[call-overload]
    return Flyer(plan.vehicles[vehicle - 1], plan.frame, sysid, **kwargs).fly()  # type: ignore[arg-type]


def feed(state: VehicleState, stream: list[tuple[float, Message]]) -> Iterator[VehicleState]:
    for t, message in stream:
        state.handle(message, t)
        yield state


# --- Modes, armed --------------------------------------------------------------------------------


def test_mode_names_per_autopilot() -> None:
    names = {k: mode_name(ARDU, k) for k in (0, 3, 4, 5, 6, 9, 16, 21)}
    assert names == {
        0: "STABILIZE",
        3: "AUTO",
        4: "GUIDED",
        5: "LOITER",
        6: "RTL",
        9: "LAND",
        16: "POSHOLD",
        21: "SMART_RTL",
    }
    px4 = {(main, sub): mode_name(PX4, (main << 16) | (sub << 24)) for main, sub in [
        (4, 4), (4, 5), (4, 6), (4, 3), (4, 2), (3, 0), (3, 1), (1, 0), (6, 0), (2, 0)
    ]}  # fmt: skip
    assert px4 == {
        (4, 4): "AUTO.MISSION",
        (4, 5): "AUTO.RTL",
        (4, 6): "AUTO.LAND",
        (4, 3): "AUTO.LOITER",
        (4, 2): "AUTO.TAKEOFF",
        (3, 0): "POSCTL",
        (3, 1): "POSCTL.ORBIT",
        (1, 0): "MANUAL",
        (6, 0): "OFFBOARD",
        (2, 0): "ALTCTL",
    }
    assert mode_name(ARDU, 77) == "MODE 77"
    assert mode_name(PX4, 99 << 16) == f"MODE {99 << 16}"
    assert mode_name(mavlink.MAV_AUTOPILOT_GENERIC, 3) == "MODE 3"


def test_heartbeat_gives_mode_and_armed_and_gcs_heartbeats_are_ignored(ardu: PlannedFleet) -> None:
    state = _state(ardu)
    state.handle(heard(heartbeat(ARDU, 4, armed=True), 1), 1.0)
    assert (state.mode, state.armed, state.heard) == ("GUIDED", True, True)
    state.handle(heard(heartbeat(ARDU, 3, armed=False), 1), 2.0)
    assert (state.mode, state.armed) == ("AUTO", False)
    gcs = encoder.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    state.handle(heard(gcs, 1), 3.0)
    assert (state.mode, state.armed, state.last_heard_s) == ("AUTO", False, 2.0)

    px4_state = _state(ardu)
    px4_state.handle(heard(heartbeat(PX4, (4 << 16) | (5 << 24), armed=True), 1), 1.0)
    assert (px4_state.mode, px4_state.armed) == ("AUTO.RTL", True)


def test_battery_statustext_and_landed_state(ardu: PlannedFleet) -> None:
    state = _state(ardu)
    state.handle(heard(encoder.sys_status_encode(0, 0, 0, 0, 15800, 0, 64, 0, 0, 0, 0, 0, 0), 1), 0)
    assert (state.battery_pct, state.voltage_v) == (64, 15.8)
    cells = [4000, 4000, 4000, 4000] + [65535] * 6
    battery = encoder.battery_status_encode(0, 0, 0, 0, cells, 0, 0, 0, 55)
    state.handle(heard(battery, 1), 1)
    assert (state.battery_pct, state.voltage_v) == (55, 16.0)
    state.handle(heard(encoder.sys_status_encode(0, 0, 0, 0, 65535, 0, -1, 0, 0, 0, 0, 0, 0), 1), 2)
    assert (state.battery_pct, state.voltage_v) == (55, 16.0)  # unknowns keep the last known
    for k in range(7):
        state.handle(heard(encoder.statustext_encode(6, f"text {k}".encode(), 0, 0), 1), 3 + k)
    assert [s.text for s in state.status] == [f"text {k}" for k in range(2, 7)]
    # A long text in 50-character chunks that share an id.
    long = "x" * 50 + "y" * 10
    state.handle(heard(encoder.statustext_encode(4, long[:50].encode(), 7, 0), 1), 10)
    assert state.status[-1].text == "text 6"
    state.handle(heard(encoder.statustext_encode(4, long[50:].encode(), 7, 1), 1), 10)
    assert state.status[-1].text == long
    state.handle(heard(encoder.extended_sys_state_encode(0, 2), 1), 11)
    assert state.landed_state == mavlink.MAV_LANDED_STATE_IN_AIR and state.in_air


# --- Phases, progress ----------------------------------------------------------------------------


def _phases(state: VehicleState, stream: list[tuple[float, Message]]) -> list[Phase]:
    seen: list[Phase] = []
    for s in feed(state, stream):
        if not seen or seen[-1] != s.phase:
            seen.append(s.phase)
    return seen


def test_phases_through_the_small_plan(ardu: PlannedFleet) -> None:
    state = _state(ardu)
    assert state.phase is Phase.UNKNOWN
    phases = _phases(state, flight(ardu, 1))
    hover, transit = Phase.HOVER, Phase.TRANSIT
    assert phases == [
        Phase.ON_GROUND,
        Phase.TAKEOFF,
        transit,
        hover,
        transit,
        hover,
        Phase.RETURN,
        Phase.LAND,
        Phase.ON_GROUND,
    ]
    n = len(ardu.vehicles[0].flight_items)
    assert (state.item_number, len(state.done_seqs), state.landed_and_disarmed) == (n, n, True)


def _dive_mission(frame: LocalFrame) -> Mission:
    """Take off, fly to a sensor, dive to 20 m, hover 5 s, climb, come back, land."""

    def at(e: float, n: float, up: float, command: int, p1: float = 0.0) -> MissionItem:
        lat, lon, _ = frame.to_geodetic(e, n, 0.0)
        rel = MavFrame.GLOBAL_RELATIVE_ALT
        return MissionItem(0, rel, command, param1=p1, x=deg_e7(lat), y=deg_e7(lon), z=up)

    e, n = -300.0, 250.0  # sensor s2 of small.toml
    items = [
        MissionItem(0, MavFrame.GLOBAL, MavCmd.NAV_WAYPOINT, current=1, z=584.0),
        MissionItem(0, MavFrame.MISSION, MavCmd.DO_CHANGE_SPEED, param1=1, param2=10, param3=-1),
        at(0, 0, 60, MavCmd.NAV_TAKEOFF),
        at(e, n, 60, MavCmd.NAV_WAYPOINT),
        at(e, n, 20, MavCmd.NAV_WAYPOINT),
        at(e, n, 20, MavCmd.NAV_LOITER_TIME, 5.0),
        at(e, n, 60, MavCmd.NAV_WAYPOINT),
        at(0, 0, 60, MavCmd.NAV_WAYPOINT),
        at(0, 0, 0, MavCmd.NAV_LAND),
    ]
    items = [replace(item, seq=k) for k, item in enumerate(items)]
    return Mission(1, Firmware.ARDUPILOT, frame.lat_deg, frame.lon_deg, 584.0, tuple(items))


def test_dive_hover_climb_phases(ardu: PlannedFleet) -> None:
    planned = PlannedVehicle.from_mission(_dive_mission(ardu.frame), ardu.frame, 200.0, [1])
    state = VehicleState(planned, ardu.problem, ardu.frame, 1)
    phases = _phases(state, Flyer(planned, ardu.frame, 1).fly())
    assert phases == [
        Phase.ON_GROUND,
        Phase.TAKEOFF,
        Phase.TRANSIT,
        Phase.DIVE,
        Phase.HOVER,
        Phase.CLIMB,
        Phase.RETURN,
        Phase.LAND,
        Phase.ON_GROUND,
    ]
    assert state.tally.collected[1] >= ardu.problem.data[1]


def test_modes_outside_the_mission_set_the_phase(ardu: PlannedFleet) -> None:
    state = _state(ardu)
    state.handle(heard(encoder.extended_sys_state_encode(0, 2), 1), 0)
    for custom, phase in [(4, Phase.TAKEOFF), (3, None), (6, Phase.RETURN), (9, Phase.LAND)]:
        state.handle(heard(heartbeat(ARDU, custom, armed=True), 1), 1)
        if phase is not None:
            assert state.phase is phase
    state.handle(heard(heartbeat(ARDU, 5, armed=True), 1), 2)
    assert state.phase is Phase.OFF_MISSION  # LOITER in the air does not fly the mission
    state.handle(heard(heartbeat(ARDU, 4, armed=True), 1), 3)
    assert state.phase is Phase.OFF_MISSION  # GUIDED after AUTO is not the take-off any more


def test_px4_repeated_item_reached_is_counted_once(px4: PlannedFleet) -> None:
    planned = px4.vehicles[0]
    assert planned.flight_items[0].seq == 0  # PX4: no home item
    state = _state(px4)
    stream = flight(px4, 1, autopilot=PX4)
    repeats = sum(1 for _, m in stream if m.get_type() == "MISSION_ITEM_REACHED")
    for _ in feed(state, stream):
        pass
    nav = [item.seq for item in planned.flight_items if item.seq in planned.targets]
    assert repeats == 11 * len(nav)
    assert state.reached_order == nav
    assert len(state.done_seqs) == len(planned.flight_items)
    assert state.mode == "AUTO.MISSION" and state.landed_and_disarmed


def test_progress_survives_missed_and_merged_reports(px4: PlannedFleet) -> None:
    planned = px4.vehicles[0]
    nav = [item.seq for item in planned.flight_items if item.seq in planned.targets]
    missed = frozenset(nav[1:3])
    state = _state(px4)
    stream = Flyer(planned, px4.frame, 1, autopilot=PX4, skip_reached=missed).fly(land=False)
    for _ in feed(state, stream):
        pass
    assert not missed & set(state.reached)
    # Still flying towards the last items: everything before the current one is done.
    assert state.done_seqs == {item.seq for item in planned.flight_items if item.seq < nav[-1]}
    assert state.item_number == len(planned.flight_items)
    assert state.in_air and not state.landed_and_disarmed


# --- Data collected along the track --------------------------------------------------------------


def test_collected_rises_through_a_disk_and_a_hover_as_leg_data_says(ardu: PlannedFleet) -> None:
    problem = ardu.problem
    i = 1  # s2 at (-300, 250)
    sx, sy = problem.xy_m[i]
    state = _state(ardu)
    state.handle(heard(heartbeat(ARDU, COPTER_AUTO, armed=True), 1), 0.0)
    points: list[tuple[float, float, float, float]] = []
    amounts: list[float] = []
    t = 0.0
    # 16 s of straight flight at 10 m/s into the sensor's disk, then a 3 s hover inside it.
    track = [(sx - 100.0 + 10.0 * k / 4, sy, 60.0) for k in range(0, 4 * 16 + 1)]
    track += [track[-1]] * 12
    for k, (e, n, u) in enumerate(track):
        t = k / 4
        lat, lon, _ = ardu.frame.to_geodetic(e, n, 0.0)
        gpi = encoder.global_position_int_encode(
            int(t * 1000) + 1000, deg_e7(lat), deg_e7(lon), 0, round(u * 1000), 0, 0, 0, 0
        )
        state.handle(heard(gpi, 1), t)
        p = state.position
        assert p is not None
        points.append((p.boot_s or 0.0, p.east_m, p.north_m, p.up_m))
        amounts.append(float(state.tally.collected[i]))
    assert all(b >= a for a, b in itertools.pairwise(amounts))
    r = problem.disk_radius_m
    outside = [k for k, (_, e, n, _) in enumerate(points) if math.hypot(e - sx, n - sy) > r + 1]
    assert amounts[max(k for k in outside if k < 40)] == 0.0  # nothing before the disk
    assert amounts[-13] > 0.0 and amounts[-1] > amounts[-13]  # the hover adds more
    # The same numbers, straight from the rate model.
    direct = 0.0
    h0 = problem.fleet.min_alt_m - ALT_TOLERANCE_M
    h = problem.fleet.cruise_alt_m + ALT_TOLERANCE_M
    for (t0, *a), (t1, *b) in itertools.pairwise(points):
        got = leg_data(a, b, t1 - t0, problem.xy_m[i : i + 1], problem.radio, r, h0, h)
        direct += float(got[0])
    assert amounts[-1] == pytest.approx(direct, rel=1e-12)
    hover_rate = leg_data(points[-1][1:], points[-1][1:], 1.0, problem.xy_m[i : i + 1],
                          problem.radio, r, h0, h)[0]  # fmt: skip
    assert amounts[-1] - amounts[-13] == pytest.approx(3.0 * hover_rate, rel=1e-9)
    assert not np.any(np.delete(state.tally.collected, i))


def test_tally_skips_gaps_repeats_and_reboots(ardu: PlannedFleet) -> None:
    problem = ardu.problem
    sx, sy = problem.xy_m[1]
    tally = DataTally(problem)
    tally.add((sx, sy, 60.0), 10.0, 0.0)
    tally.add((sx, sy, 60.0), 11.0, 1.0)
    one = float(tally.collected[1])
    assert one > 0
    tally.add((sx, sy, 60.0), 11.0, 1.1)  # the same sample again
    tally.add((sx, sy, 60.0), 30.0, 20.0)  # 19 s without news
    tally.add((sx, sy, 60.0), 2.0, 21.0)  # rebooted
    assert tally.collected[1] == one and tally.gap_s == 19.0
    tally.add((sx, sy, 60.0), None, 22.0)  # the clock changes: not counted
    tally.add((sx, sy, 60.0), None, 23.0)
    assert tally.collected[1] == pytest.approx(2 * one)


def test_flown_time_is_on_the_vehicle_clock(ardu: PlannedFleet) -> None:
    state = _state(ardu)
    stream = flight(ardu, 1)
    # The ground station hears it all at a tenth of the vehicle's pace (a sped-up simulation).
    for t, message in stream:
        state.handle(message, t / 10)
    boot = [m.time_boot_ms / 1000 for _, m in stream if m.get_type() == "GLOBAL_POSITION_INT"]
    # The vehicle's time at an event is its last position report's: within a sample of it.
    assert state.flown_s(0.0) == pytest.approx(boot[-1] - boot[1], abs=1.0)
    assert state.flown_s(0.0) == pytest.approx(ardu.vehicles[0].planned_time_s, rel=0.05)


# --- The end condition ---------------------------------------------------------------------------


def test_landed_and_disarmed_only_after_having_flown(ardu: PlannedFleet) -> None:
    state = _state(ardu)
    state.handle(heard(heartbeat(ARDU, COPTER_AUTO, armed=False), 1), 0.0)
    state.handle(heard(encoder.extended_sys_state_encode(0, 1), 1), 0.0)
    assert not state.landed_and_disarmed and not state.flew
    stream = flight(ardu, 1)
    for _ in feed(state, stream):
        if not state.armed and state.flew:
            break
    assert state.landed_and_disarmed and state.flight_end_s is not None


def test_monitor_ends_when_all_that_fly_have_landed(tmp_path: Path) -> None:
    scenario = tmp_path / "three.toml"
    text = (DATA / "small.toml").read_text().replace("vehicles = 2", "vehicles = 3")
    scenario.write_text(text.split("[[sensors]]")[0] + "[[sensors]]" + text.split("[[sensors]]")[2])
    plan_dir = _plan_dir(tmp_path / "plan", scenario=scenario)
    plan = load_plan(plan_dir)
    empty = [v.vehicle for v in plan.vehicles if v.empty]
    assert empty, "the planner gave every vehicle a sensor; the test needs an idle one"
    monitor = watch(plan, _targets(plan), tmp_path / "log", plan_dir=plan_dir, clock=FakeClock())
    assert not monitor.poll()
    for v in plan.vehicles:
        if v.empty:
            continue
        for _, message in flight(plan, v.vehicle):
            monitor.handle(message)
        assert monitor.poll() == all(
            monitor.states[k.vehicle].landed_and_disarmed for k in plan.vehicles if not k.empty
        )
    assert monitor.poll()
    monitor.close()


# --- The monitor: routing, files, loop -----------------------------------------------------------


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t


URL = LinkUrl.parse("udpin:127.0.0.1:14550")


def _targets(plan: PlannedFleet, url: LinkUrl = URL) -> list[VehicleTarget]:
    return [VehicleTarget(v.vehicle, v.vehicle, url) for v in plan.vehicles]


def _merged(*streams: list[tuple[float, Message]]) -> list[tuple[float, Message]]:
    return sorted((e for s in streams for e in s), key=lambda e: e[0])


def _fly_monitor(
    plan: PlannedFleet,
    plan_dir: Path,
    log_dir: Path,
    stream: list[tuple[float, Message]],
    out: io.StringIO | None = None,
) -> Monitor:
    clock = FakeClock()
    monitor = watch(
        plan,
        _targets(plan),
        log_dir,
        plan_dir=plan_dir,
        clock=clock,
        wall_clock=lambda: 1.7e9,
        out=out,
    )
    for t, message in stream:
        clock.t = t
        monitor.handle(message, URL)
    return monitor


def test_monitor_routes_by_sysid_and_autopilot_component(
    ardu: PlannedFleet, tmp_path: Path
) -> None:
    monitor = watch(ardu, _targets(ardu), tmp_path / "log", clock=FakeClock())
    monitor.handle(heard(heartbeat(ARDU, 4, armed=True), 2))
    monitor.handle(heard(heartbeat(ARDU, 6, armed=True), 2, compid=191))  # not the autopilot
    monitor.handle(heard(heartbeat(ARDU, 9, armed=True), 7))  # not in the fleet
    monitor.handle(heard(heartbeat(ARDU, 5, armed=True), 2), LinkUrl.parse("udpin:0.0.0.0:1"))
    assert (monitor.states[1].heard, monitor.states[2].mode) == (False, "GUIDED")
    monitor.close()
    lines = (tmp_path / "log" / "vehicle-2.jsonl").read_text().splitlines()
    assert len(lines) == 1 and json.loads(lines[0])["fields"]["custom_mode"] == 4
    assert (tmp_path / "log" / "vehicle-1.jsonl").read_text() == ""


def test_monitor_tells_vehicles_apart_by_link_when_sysids_repeat(
    ardu: PlannedFleet, tmp_path: Path
) -> None:
    a, b = LinkUrl.parse("tcp:127.0.0.1:5760"), LinkUrl.parse("tcp:127.0.0.1:5770")
    targets = [VehicleTarget(1, 1, a), VehicleTarget(2, 1, b)]
    monitor = watch(ardu, targets, tmp_path / "log", clock=FakeClock())
    monitor.handle(heard(heartbeat(ARDU, 4, armed=True), 1), a)
    monitor.handle(heard(heartbeat(ARDU, 6, armed=True), 1), b)
    assert (monitor.states[1].mode, monitor.states[2].mode) == ("GUIDED", "RTL")
    monitor.close()


def test_monitor_never_raises_on_the_reader_thread(ardu: PlannedFleet, tmp_path: Path) -> None:
    monitor = watch(ardu, _targets(ardu), tmp_path / "log", clock=FakeClock())

    class Broken:
        def get_type(self) -> str:
            return "HEARTBEAT"

    monitor.handle(Broken())
    assert len(monitor.errors) == 1 and "HEARTBEAT" in monitor.errors[0]
    monitor.close()


def test_monitor_writes_jsonl_csv_and_a_tlog_pymavlink_reads(
    ardu: PlannedFleet, ardu_dir: Path, tmp_path: Path
) -> None:
    stream = _merged(flight(ardu, 1), flight(ardu, 2))
    stranger = heard(heartbeat(ARDU, 0, armed=False), 9)
    log_dir = tmp_path / "log"
    monitor = _fly_monitor(ardu, ardu_dir, log_dir, [*stream, (stream[-1][0], stranger)])
    # Flushed while running: the files hold what was heard before anything is closed.
    monitor.poll()
    assert len((log_dir / "vehicle-1.csv").read_text().splitlines()) > 100
    summary = monitor.finish()
    assert summary.all_landed and summary.exit_code == 0 and not summary.missing

    for name in ("plan.json", "scenario.toml", "vehicle-1.waypoints", "vehicle-2.waypoints"):
        assert (log_dir / name).read_bytes() == (ardu_dir / name).read_bytes()
    for k in (1, 2):
        mine = [m for _, m in stream if m.get_srcSystem() == k]
        lines = [json.loads(x) for x in (log_dir / f"vehicle-{k}.jsonl").read_text().splitlines()]
        assert [x["type"] for x in lines] == [m.get_type() for m in mine]
        assert {x["sysid"] for x in lines} == {k} and lines[0]["wall_s"] == 1.7e9
        gpi = [m for m in mine if m.get_type() == "GLOBAL_POSITION_INT"]
        first = next(x for x in lines if x["type"] == "GLOBAL_POSITION_INT")
        assert first["fields"]["lat"] == gpi[0].lat and first["mono_s"] >= 0
        rows = (log_dir / f"vehicle-{k}.csv").read_text().splitlines()
        assert tuple(rows[0].split(",")) == CSV_COLUMNS
        assert len(rows) - 1 == len(gpi)
        row = dict(zip(CSV_COLUMNS, rows[-1].split(","), strict=True))
        assert row["lat_deg"] == f"{gpi[-1].lat / 1e7:.7f}"
        assert (row["armed"], row["in_air"], row["mode"]) == ("0", "0", "AUTO")
        assert float(row["boot_s"]) == gpi[-1].time_boot_ms / 1000

    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(log_dir / "telemetry.tlog"))
    read = []
    while (message := log.recv_match()) is not None:
        read.append((message.get_srcSystem(), message.get_type()))
    log.close()
    assert read == [(m.get_srcSystem(), m.get_type()) for _, m in stream] + [(9, "HEARTBEAT")]
    saved = json.loads((log_dir / "summary.json").read_text())
    assert saved["all_landed"] is True and saved["vehicles"][0]["landed"] is True


def _looping(
    plan: PlannedFleet, log_dir: Path, stream: list[tuple[float, Message]]
) -> tuple[Monitor, FakeClock, io.StringIO]:
    """A monitor whose sleep advances a fake clock and hands over what was sent meanwhile."""
    clock = FakeClock()
    out = io.StringIO()
    pending = list(stream)
    monitors: list[Monitor] = []

    def sleep(seconds: float) -> None:
        clock.t += seconds
        while pending and pending[0][0] <= clock.t:
            monitors[0].handle(pending.pop(0)[1], URL)

    monitor = watch(plan, _targets(plan), log_dir, clock=clock, sleep=sleep, out=out)
    monitors.append(monitor)
    return monitor, clock, out


def test_run_ends_when_landed_on_a_fake_clock(ardu: PlannedFleet, tmp_path: Path) -> None:
    stream = _merged(flight(ardu, 1), flight(ardu, 2))
    monitor, clock, out = _looping(ardu, tmp_path / "log", stream)
    summary = monitor.run(timeout_s=10_000, view=True)
    assert summary.all_landed and not summary.timed_out and summary.exit_code == 0
    assert clock.t == pytest.approx(stream[-1][0], abs=1.0)
    text = out.getvalue()
    assert "vehicle 1: AUTO armed" in text and "transit" in text and "hover" in text
    assert "every vehicle has landed" in text and "sensors collected: all 4" in text
    for v in summary.vehicles:
        assert v.landed and v.items_done == v.items_total
        assert v.flown_s == pytest.approx(v.planned_s, rel=0.05)


def test_run_times_out_and_names_the_silent_vehicle(ardu: PlannedFleet, tmp_path: Path) -> None:
    lost = [e for e in flight(ardu, 1) if e[0] < 60.0]  # vehicle 1 is lost in flight
    monitor, _, out = _looping(ardu, tmp_path / "log", lost)
    summary = monitor.run(timeout_s=50.0, view=False)
    assert summary.timed_out and summary.exit_code == 3 and summary.silent == (2,)
    assert "vehicle 2 (sysid 2): never heard" in out.getvalue()

    monitor, clock, out = _looping(ardu, tmp_path / "log2", lost)
    summary = monitor.run(timeout_s=None, view=False)  # ends once all have gone quiet
    assert not summary.timed_out and summary.gave_up and summary.exit_code == 3
    assert summary.silent == (1, 2) and "gave up waiting for silent vehicles" in out.getvalue()
    assert 60.0 + GIVE_UP_SILENT_S <= clock.t <= 62.0 + GIVE_UP_SILENT_S
    assert "silent or never heard, not landed: vehicle 1, 2" in out.getvalue()
    assert "vehicle 1 (sysid 1): not landed (transit, AUTO), silent for" in out.getvalue()


def test_ctrl_c_closes_the_files_and_marks_the_summary(
    ardu: PlannedFleet, ardu_dir: Path, tmp_path: Path
) -> None:
    out = io.StringIO()
    stream = flight(ardu, 1)[:200]
    monitor = _fly_monitor(ardu, ardu_dir, tmp_path / "log", stream, out)

    def interrupt(seconds: float) -> None:
        raise KeyboardInterrupt

    monitor._sleep = interrupt
    summary = monitor.run(timeout_s=100.0, view=False)
    assert summary.interrupted and summary.exit_code == 130
    assert "interrupted" in out.getvalue()
    rows = (tmp_path / "log" / "vehicle-1.csv").read_text().splitlines()
    assert len(rows) - 1 == sum(1 for _, m in stream if m.get_type() == "GLOBAL_POSITION_INT")
    assert json.loads((tmp_path / "log" / "summary.json").read_text())["interrupted"] is True
    monitor.handle(stream[0][1])  # after closing: ignored, no error
    assert monitor.errors == []


def test_a_log_dir_is_never_overwritten(ardu: PlannedFleet, tmp_path: Path) -> None:
    watch(ardu, _targets(ardu), tmp_path / "log", clock=FakeClock()).close()
    from ftpgcs.errors import InputError

    with pytest.raises(InputError, match="already holds a flight log"):
        watch(ardu, _targets(ardu), tmp_path / "log", clock=FakeClock())


# --- The view ------------------------------------------------------------------------------------


def test_render_shows_each_vehicle_and_the_fleet(ardu: PlannedFleet) -> None:
    one, two = _state(ardu, 1), _state(ardu, 2)
    stream = flight(ardu, 1)
    for t, message in stream[: len(stream) // 2]:
        one.handle(message, t)
    now = stream[len(stream) // 2][0]
    one.handle(heard(encoder.statustext_encode(6, b"Reached command #5", 0, 0), 1), now)
    text = render([one.snapshot(now), two.snapshot(now)], ardu, now_s=now)
    lines = text.splitlines()
    assert lines[0].split()[:4] == ["veh", "sysid", "mode", "armed"]
    assert "flown/expected" in lines[0] and "paper model" in lines[0]
    row = lines[1].split()
    assert row[:4] == ["1", "1", "AUTO", "yes"]
    assert f"/{len(ardu.vehicles[0].flight_items)}" in row[4]
    # Flown time over the expected flight time, then the paper model's time.
    planned = ardu.vehicles[0]
    assert planned.expected_time_s is not None
    times = [f"{one.flown_s(now):.0f}/{planned.expected_time_s:.0f}", "s"]
    assert row[6:10] == [*times, f"{planned.planned_time_s:.0f}", "s"]
    assert "Reached command #5" in lines[1]
    assert "never heard" in lines[2]
    assert lines[3].startswith("fleet: ") and "0/2 vehicles landed" in lines[3]
    assert render([one.snapshot(now), two.snapshot(now)], ardu, now_s=now) == text


def test_a_status_text_is_shown_for_a_while_then_dropped(ardu: PlannedFleet) -> None:
    state = _state(ardu)
    state.handle(heard(heartbeat(ARDU, 4, armed=True), 1), 0.0)
    state.handle(heard(encoder.statustext_encode(6, b"Arming motors", 0, 0), 1), 5.0)

    def shown(now: float) -> tuple[bool, bool]:
        snap = state.snapshot(now)
        in_table = "Arming motors" in render([snap], ardu, now_s=now).splitlines()[1]
        in_line = "| Arming motors" in status_line(snap, ardu, now_s=now)
        return in_table, in_line

    assert shown(5.0) == shown(5.0 + STATUS_SHOWN_S - 0.1) == (True, True)
    assert shown(5.0 + STATUS_SHOWN_S + 0.1) == shown(300.0) == (False, False)
    # A newer text takes its place at once; the state keeps both (as the logs do).
    state.handle(heard(encoder.statustext_encode(6, b"Mission: 1 Takeoff", 0, 0), 1), 8.0)
    line = status_line(state.snapshot(9.0), ardu, now_s=9.0)
    assert line.endswith("| Mission: 1 Takeoff") and "Arming" not in line
    assert [s.text for s in state.status] == ["Arming motors", "Mission: 1 Takeoff"]


def test_the_live_view_drops_the_arming_text_after_take_off(
    ardu: PlannedFleet, tmp_path: Path
) -> None:
    """Through the monitor's loop, into a pipe: "Arming motors" on the lines of the first
    seconds only, not on every line of the flight; the log keeps it."""
    stream = flight(ardu, 1)
    armed_at = next(t for t, m in stream if m.get_type() == "HEARTBEAT" and m.base_mode & 128)
    arming = heard(encoder.statustext_encode(6, b"Arming motors", 0, 0), 1)
    stream = _merged(stream, [(armed_at, arming)], flight(ardu, 2))
    monitor, _, out = _looping(ardu, tmp_path / "log", stream)
    summary = monitor.run(timeout_s=10_000, view=True)
    assert summary.all_landed
    lines = [x for x in out.getvalue().splitlines() if x.startswith("vehicle 1: ")]
    with_text = [k for k, x in enumerate(lines) if x.endswith("| Arming motors")]
    # Shown at once (a new text is worth a line), then on the lines of the next 10 s only:
    # the take-off's and at most one of the every-10-s lines.
    assert with_text and with_text == list(range(with_text[0], with_text[0] + len(with_text)))
    assert len(with_text) <= 3 and len(lines) > 30
    assert not any("Arming motors" in x for x in lines[with_text[-1] + 1 :])
    logged = [
        json.loads(x) for x in (tmp_path / "log" / "vehicle-1.jsonl").read_text().splitlines()
    ]
    assert [x["fields"]["text"] for x in logged if x["type"] == "STATUSTEXT"] == ["Arming motors"]


def test_live_view_redraws_on_a_tty_and_prints_changes_into_a_pipe(ardu: PlannedFleet) -> None:
    state = _state(ardu)
    tty, pipe = io.StringIO(), io.StringIO()
    on_tty = LiveView(tty, ardu, tty=True)
    in_pipe = LiveView(pipe, ardu, tty=False, lines_every_s=1e9)
    phases = set()
    for t, message in flight(ardu, 1):
        state.handle(message, t)
        on_tty.update([state.snapshot(t)], t)
        in_pipe.update([state.snapshot(t)], t)
        phases.add(state.phase)
    assert tty.getvalue().count("\x1b[") > 100 and "veh" in tty.getvalue()
    printed = [line for line in pipe.getvalue().splitlines() if line.startswith("vehicle 1")]
    # Once at the start, then once per change of phase, mode or armed: not per message.
    assert len(phases) <= len(printed) <= 2 * len(phases) + 2


# --- Flown time against the expected flight time ------------------------------------------------


def test_summary_and_live_view_compare_flown_time_with_the_expected_flight_time(
    flown_like_dir: Path, tmp_path: Path
) -> None:
    plan = load_plan(flown_like_dir)
    stream = _merged(flight(plan, 1), flight(plan, 2))
    monitor, _, out = _looping(plan, tmp_path / "log", stream)
    summary = monitor.run(timeout_s=10_000, view=True)
    text = out.getvalue()
    saved = json.loads((tmp_path / "log" / "summary.json").read_text())
    for k, (v, (expected, paper)) in enumerate(
        zip(summary.vehicles, _plan_times(flown_like_dir), strict=True), start=1
    ):
        assert expected is not None and v.landed
        # The flight matched the firmware's expected time; the paper model is 12 % shorter.
        assert 0.98 < v.flown_s / expected < 1.02 and v.flown_s / paper > 1.1
        assert (v.expected_s, v.planned_s) == (expected, paper)
        assert (
            f"vehicle {k} (sysid {k}): landed; flown {v.flown_s:.1f} s, "
            f"{v.flown_s / expected:.0%} of expected {expected:.1f} s "
            f"(paper model {paper:.1f} s); items"
        ) in text
        # The live lines: flown against the expected time while flying, the ratio once down.
        assert f" s of {expected:.0f} s expected (paper model {paper:.0f} s)" in text
        assert (
            f"flown {v.flown_s:.0f} s, {v.flown_s / expected:.0%} of expected {expected:.0f} s "
            f"(paper model {paper:.0f} s)"
        ) in text
        assert saved["vehicles"][k - 1]["expected_s"] == expected
        assert saved["vehicles"][k - 1]["planned_s"] == paper
    assert "of plan" not in text and "planned" not in text


def test_report_compares_flown_time_with_the_expected_flight_time(
    flown_like_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plan = load_plan(flown_like_dir)
    stream = _merged(flight(plan, 1), flight(plan, 2))
    _fly_monitor(plan, flown_like_dir, tmp_path / "log", stream).finish()
    code, out, _ = _report(tmp_path / "log", capsys)
    assert code == 0
    doc = json.loads((tmp_path / "log" / "report.json").read_text())
    for k, (v, (expected, paper)) in enumerate(
        zip(doc["vehicles"], _plan_times(flown_like_dir), strict=True), start=1
    ):
        flown = v["flown_s"]
        assert (v["expected_s"], v["paper_model_s"], v["planned_s"]) == (expected, paper, paper)
        assert v["compared_with"] == "expected"
        assert v["flown_over_expected"] == pytest.approx(flown / expected, rel=1e-12)
        assert v["flown_over_paper_model"] == pytest.approx(flown / paper, rel=1e-12)
        assert 0.98 < v["flown_over_expected"] < 1.02
        row = f"{k:>7}  {flown:>9.1f}  {expected:>10.1f}  {paper:>13.1f}  "
        assert row + f"{flown / expected:.1%} of expected " in out
    header = out.splitlines()[1].split()
    assert header[:5] == ["vehicle", "flown_s", "expected_s", "paper_model_s", "flown"]
    assert "planned" not in out and "no expected flight time" not in out


def test_a_plan_without_expected_times_is_compared_with_the_paper_model(
    old_plan_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    plan = load_plan(old_plan_dir)
    assert all(v.expected_time_s is None for v in plan.vehicles)
    stream = _merged(flight(plan, 1), flight(plan, 2))
    monitor, clock, out = _looping(plan, tmp_path / "log", stream)
    summary = monitor.run(timeout_s=10_000, view=True)
    text = out.getvalue()
    shown = [x for x in text.splitlines() if not x.startswith("log: ")]
    assert not any("expected" in x.replace("no expected flight time", "") for x in shown)
    header = render(monitor.snapshots(), plan, now_s=clock.t).splitlines()[0]
    assert "flown/paper model" in header and "flown/expected" not in header
    times = _plan_times(old_plan_dir)
    for k, (v, (_, paper)) in enumerate(zip(summary.vehicles, times, strict=True), start=1):
        assert (
            f"vehicle {k} (sysid {k}): landed; flown {v.flown_s:.1f} s, "
            f"{v.flown_s / paper:.0%} of paper model {paper:.1f} s "
            "(plan.json gives no expected flight time); items"
        ) in text

    _fly_monitor(plan, old_plan_dir, tmp_path / "log2", stream).finish()
    code, report, _ = _report(tmp_path / "log2", capsys)
    assert code == 0
    doc = json.loads((tmp_path / "log2" / "report.json").read_text())
    for k, (v, (_, paper)) in enumerate(zip(doc["vehicles"], times, strict=True), start=1):
        assert (v["expected_s"], v["flown_over_expected"]) == (None, None)
        assert (v["compared_with"], v["paper_model_s"]) == ("paper model", paper)
        row = f"{k:>7}  {v['flown_s']:>9.1f}  {'-':>10}  {paper:>13.1f}  "
        assert row + f"{v['flown_s'] / paper:.1%} of paper model" in report
    assert "vehicle 1, 2: plan.json gives no expected flight time" in report


def test_a_plan_json_time_that_is_not_a_number_is_refused(
    flown_like_dir: Path, tmp_path: Path
) -> None:
    from ftpgcs.errors import InputError

    bad = tmp_path / "plan"
    shutil.copytree(flown_like_dir, bad)
    doc = json.loads((bad / "plan.json").read_text())
    doc["vehicles"][1]["expected_flight_time_s"] = "soon"
    (bad / "plan.json").write_text(json.dumps(doc))
    with pytest.raises(InputError, match="vehicle 2: expected_flight_time_s 'soon' is not a time"):
        load_plan(bad)


def test_demo_prints_the_closing_summary_once_against_the_expected_time(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """The whole demo on the small field, simulated at 100x: a few seconds."""
    out_dir = tmp_path / "demo"
    args = ["demo", str(DATA / "small.toml"), "--out", str(out_dir), "--speedup", "50"]
    assert cli_main(args) == 0
    out = capsys.readouterr().out
    assert out.count("monitor ended after") == 1
    assert out.count("sensors collected: all 4") == 1
    assert out.count(f"log: {out_dir / 'flight'}") == 1
    times = _plan_times(out_dir / "plan")
    for k, (expected, paper) in enumerate(times, start=1):
        assert expected is not None
        lines = [x for x in out.splitlines() if x.startswith(f"vehicle {k} (sysid {k}): ")]
        assert len(lines) == 1, lines
        found = re.search(
            r"landed; flown ([\d.]+) s, (\d+)% of expected ([\d.]+) s \(paper model ([\d.]+) s\)",
            lines[0],
        )
        assert found, lines[0]
        flown, percent = float(found[1]), int(found[2])
        assert (float(found[3]), float(found[4])) == (round(expected, 1), round(paper, 1))
        # The simulator flies as the firmware does: within a few % of the expected time.
        # Our simulator flies within a few % of the SITL-calibrated expectation.
        assert percent == round(100 * flown / expected) and 94 <= percent <= 106
    assert "of plan" not in out


# --- The report ----------------------------------------------------------------------------------


def _report(log_dir: Path, capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    code = cli_main(["report", str(log_dir)])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_report_on_a_complete_flight(
    ardu: PlannedFleet, ardu_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    stream = _merged(flight(ardu, 1), flight(ardu, 2))
    monitor = _fly_monitor(ardu, ardu_dir, tmp_path / "log", stream)
    live = [s.tally.collected.copy() for s in monitor.states.values()]
    flown = [s.flown_s(0.0) for s in monitor.states.values()]
    monitor.finish()
    code, out, err = _report(tmp_path / "log", capsys)
    assert (code, err) == (0, "")
    assert "all 4 sensors' data collected" in out
    doc = json.loads((tmp_path / "log" / "report.json").read_text())
    assert doc["all_collected"] is True and doc["missing"] == []
    ids = [s.id for s in ardu.problem.sensors]
    for v, own, seconds in zip(doc["vehicles"], live, flown, strict=True):
        expected = {ids[i]: a for i, a in enumerate(own) if a > 0}
        assert v["collected"] == pytest.approx(expected, rel=1e-9)
        assert v["flown_s"] == pytest.approx(seconds, abs=1e-9)
        assert v["landed"] and v["clock"] == "vehicle"
        assert v["planned_s"] == pytest.approx(v["flown_s"], rel=0.05)
    for s in doc["sensors"]:
        assert s["complete"] and s["fraction"] == 1.0
    assert (tmp_path / "log" / "report.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a_flight_whose_last_word_is_the_disarm_still_lands_in_the_report(
    ardu: PlannedFleet, ardu_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Seen on a fast simulation: the monitor stops on the disarming HEARTBEAT, before any
    # position after it; the CSV then had no disarmed row and the report said "not landed".
    one = flight(ardu, 1)
    armed_before = False
    cut = len(one)
    for k, (_, m) in enumerate(one):
        if m.get_type() == "HEARTBEAT":
            armed = bool(m.base_mode & 128)
            if armed_before and not armed:
                cut = k + 1
                break
            armed_before = armed
    assert cut < len(one)
    kept = one[:cut] + [e for e in one[cut:] if e[1].get_type() != "GLOBAL_POSITION_INT"]
    _fly_monitor(ardu, ardu_dir, tmp_path / "log", _merged(kept, flight(ardu, 2))).finish()
    code, out, _ = _report(tmp_path / "log", capsys)
    doc = json.loads((tmp_path / "log" / "report.json").read_text())
    assert code == 0 and [v["landed"] for v in doc["vehicles"]] == [True, True], out


def test_report_names_the_sensors_a_short_flight_missed(
    ardu: PlannedFleet, ardu_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Vehicle 2 turns back before its first sensor: its two sensors get nothing.
    stream = _merged(flight(ardu, 1), [e for e in flight(ardu, 2) if e[0] < 40.0])
    _fly_monitor(ardu, ardu_dir, tmp_path / "log", stream).finish()
    code, out, _ = _report(tmp_path / "log", capsys)
    assert code == 1
    assert "not collected: s1 (0.0%), s2 (0.0%)" in out
    doc = json.loads((tmp_path / "log" / "report.json").read_text())
    assert doc["missing"] == ["s1", "s2"] and doc["vehicles"][1]["landed"] is False


@pytest.mark.parametrize(
    "damage, message",
    [
        ("missing", "not a directory"),
        ("no plan", "no plan.json"),
        ("bad csv", "vehicle-1.csv: line 3"),
        ("no csv", "no vehicle-2.csv"),
    ],
)
def test_a_bad_log_dir_exits_2_with_one_line(
    ardu: PlannedFleet,
    ardu_dir: Path,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    damage: str,
    message: str,
) -> None:
    log_dir = tmp_path / "log"
    if damage != "missing":
        _fly_monitor(ardu, ardu_dir, log_dir, flight(ardu, 1)[:50]).finish()
    if damage == "no plan":
        os.remove(log_dir / "plan.json")
    elif damage == "bad csv":
        rows = (log_dir / "vehicle-1.csv").read_text().splitlines()
        rows[2] = rows[2].replace(",", ",x", 1)
        (log_dir / "vehicle-1.csv").write_text("\n".join(rows) + "\n")
    elif damage == "no csv":
        os.remove(log_dir / "vehicle-2.csv")
    code, out, err = _report(log_dir, capsys)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("ftpgcs: error: ") and message in err


# --- Over a real link ----------------------------------------------------------------------------


def _free_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def test_monitor_over_a_loopback_link_asks_for_telemetry_and_logs_it(
    ardu: PlannedFleet, ardu_dir: Path, tmp_path: Path
) -> None:
    import time

    from pymavlink import mavutil

    from ftpgcs.link.fleet import FleetLinks, fleet_targets

    port = _free_udp_port()
    targets = fleet_targets([f"udpin:127.0.0.1:{port}"], 2)
    vehicle = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{port}", source_system=2, source_component=1, dialect="ardupilotmega"
    )
    try:
        with FleetLinks(targets) as links:
            monitor = watch(ardu, targets, tmp_path / "log", plan_dir=ardu_dir)
            monitor.attach(links)
            requested: set[int] = set()
            deadline = time.monotonic() + 10.0
            while time.monotonic() < deadline and len(requested) < len(STREAM_RATES_HZ):
                vehicle.mav.send(heartbeat(ARDU, 4, armed=False))
                monitor.poll()
                while (m := vehicle.recv_match(type="COMMAND_LONG", timeout=0.1)) is not None:
                    if m.command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL and m.target_system == 2:
                        requested.add(int(m.param1))
            summary = monitor.finish()
    finally:
        vehicle.close()
    assert mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT in requested
    assert requested == {message_id for message_id, _ in STREAM_RATES_HZ}
    assert summary.vehicles[1].heard and summary.vehicles[1].mode == "GUIDED"
    assert not summary.vehicles[0].heard
    jsonl = (tmp_path / "log" / "vehicle-2.jsonl").read_text().splitlines()
    assert jsonl and all(json.loads(x)["type"] == "HEARTBEAT" for x in jsonl)
    assert (tmp_path / "log" / "telemetry.tlog").stat().st_size > 0
