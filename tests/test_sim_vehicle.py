"""Simulated copters over MAVLink on loopback, flown by our own ground-station code.

Each test starts its vehicles (MAVSDK autopilot instances) and its ground-station links, and
stops them all, within timeouts; simulated time runs 50 times faster than the wall clock.
"""

from __future__ import annotations

import argparse
import io
import itertools
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import ExitStack, redirect_stdout
from pathlib import Path

import pytest

from ftpgcs.link.commands import send_command, start_mission
from ftpgcs.link.connection import Connection, LinkUrl, VehicleLink
from ftpgcs.link.fleet import wait_heartbeat
from ftpgcs.link.mission_protocol import download, put_mission
from ftpgcs.link.transport import Message, encoder
from ftpgcs.mission import Firmware, FleetMissions, MissionItem, build_missions
from ftpgcs.scenario import Scenario, load_scenario
from ftpgcs.sim.fleet import SimFleet, free_udp_port, run_sim
from ftpgcs.sim.kinematics import FlightParams, Item, Tangent, fly_mission
from tests.conftest import robust_plan

DATA = Path(__file__).parent / "data"
SPEEDUP = 50.0
WALL_TIMEOUT_S = 40.0


@pytest.fixture(scope="module")
def scenario() -> Scenario:
    return load_scenario(DATA / "small.toml")


@pytest.fixture(scope="module")
def missions(scenario: Scenario) -> dict[Firmware, FleetMissions]:
    result = robust_plan(scenario.problem)
    return {fw: build_missions(result, scenario.problem, scenario.frame, fw) for fw in Firmware}


def home_of(scenario: Scenario) -> tuple[float, float, float]:
    return (scenario.frame.lat_deg, scenario.frame.lon_deg, scenario.frame.alt_amsl_m)


class Heard:
    """Every message from one system, in arrival order (filled on the reader thread)."""

    def __init__(self, connection: Connection, sysid: int) -> None:
        self.sysid = sysid
        self._lock = threading.Lock()
        self._messages: list[tuple[float, Message]] = []
        connection.add_listener(self._hear)

    def _hear(self, message: Message) -> None:
        if message.get_srcSystem() == self.sysid and message.get_srcComponent() == 1:
            with self._lock:
                self._messages.append((time.monotonic(), message))

    def of(self, kind: str, since: float = 0.0) -> list[Message]:
        """Messages of ``kind`` that arrived after ``since`` (time.monotonic())."""
        with self._lock:
            return [m for t, m in self._messages if m.get_type() == kind and t > since]

    def wait_for(self, done: Callable[[Heard], bool], timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if done(self):
                return True
            time.sleep(0.05)
        return done(self)


def armed(heartbeat: Message) -> bool:
    return bool(heartbeat.base_mode & 128)


def finished(last_seq: int) -> Callable[[Heard], bool]:
    """Landed (EXTENDED_SYS_STATE), disarmed (HEARTBEAT), last item reached."""

    def done(heard: Heard) -> bool:
        reached = [m.seq for m in heard.of("MISSION_ITEM_REACHED")]
        hb = heard.of("HEARTBEAT")
        ess = heard.of("EXTENDED_SYS_STATE")
        return (
            last_seq in reached
            and any(armed(h) for h in hb)
            and bool(hb)
            and not armed(hb[-1])
            and bool(ess)
            and ess[-1].landed_state == 1
        )

    return done


def deduplicated(seqs: list[int]) -> list[int]:
    return [s for k, s in enumerate(seqs) if k == 0 or seqs[k - 1] != s]


def flown_s(heard: Heard) -> float:
    """Lift-off to touch-down on the vehicle's clock, from GLOBAL_POSITION_INT (4 Hz)."""
    samples = [(m.time_boot_ms / 1000.0, m.relative_alt) for m in heard.of("GLOBAL_POSITION_INT")]
    up = [t for t, alt_mm in samples if alt_mm > 0]
    # Each end is somewhere within one sample period; take the middle.
    return float(up[-1] - up[0] + 0.25)


def predicted_flight_s(
    mission_items: list[MissionItem],
    firmware: Firmware,
    alt_m: float,
    home: tuple[float, float, float],
) -> float:
    items = [
        Item(i.seq, i.command, i.frame, i.param1, i.param2, i.param3, i.param4, i.x, i.y, i.z)
        for i in mission_items
    ]
    takeoff = alt_m if firmware is Firmware.ARDUPILOT else None
    copter, _ = fly_mission(FlightParams.for_flavour(firmware), Tangent(*home), items, takeoff)
    return copter.flown_s


@pytest.fixture
def stack() -> Iterator[ExitStack]:
    with ExitStack() as s:
        yield s


def connect(stack: ExitStack, url: str, sysid: int) -> tuple[VehicleLink, Heard]:
    connection = stack.enter_context(Connection(LinkUrl.parse(url)))
    return connection.vehicle(sysid), Heard(connection, sysid)


# --- a planned fleet, flown ----------------------------------------------------------------


@pytest.mark.parametrize("firmware", list(Firmware), ids=[f.value for f in Firmware])
def test_planned_missions_fly_as_the_kinematics_predict(
    firmware: Firmware,
    scenario: Scenario,
    missions: dict[Firmware, FleetMissions],
    stack: ExitStack,
) -> None:
    fleet_missions = missions[firmware].missions
    home = home_of(scenario)
    alt_m = scenario.problem.fleet.cruise_alt_m
    fleet = stack.enter_context(
        SimFleet(len(fleet_missions), home, firmware=firmware, speedup=SPEEDUP, free_ports=True)
    )
    links = [connect(stack, url, k) for k, url in enumerate(fleet.gcs_urls, start=1)]
    for (link, _), mission in zip(links, fleet_missions, strict=True):
        first: Message = wait_heartbeat(link, 5.0)
        assert (first.type, first.autopilot) == (2, 3 if firmware is Firmware.ARDUPILOT else 12)
        put_mission(link, mission.items, firmware)
    for link, _ in links:
        start_mission(link, firmware, alt_m)

    for (link, heard), mission, vehicle in zip(links, fleet_missions, fleet.vehicles, strict=True):
        n = len(mission.items)
        assert heard.wait_for(finished(n - 1), WALL_TIMEOUT_S), f"vehicle {link.sysid} not done"
        # Items reached in mission order (ArduPilot never reports its home, item 0).
        first = 1 if firmware is Firmware.ARDUPILOT else 0
        reached = deduplicated([m.seq for m in heard.of("MISSION_ITEM_REACHED")])
        assert reached == list(range(first, n))
        assert vehicle.state().reached == tuple(range(first, n))
        # HEARTBEAT: a quadrotor, the firmware's autopilot, armed in AUTO / AUTO.MISSION.
        beats = heard.of("HEARTBEAT")
        autopilot = 3 if firmware is Firmware.ARDUPILOT else 12
        assert {(h.type, h.autopilot) for h in beats} == {(2, autopilot)}
        flying = [h for h in beats if armed(h)]
        auto = 3 if firmware is Firmware.ARDUPILOT else (4 << 16) | (4 << 24)
        assert flying and all(h.base_mode & 1 for h in beats)
        assert any(h.custom_mode == auto and h.system_status == 4 for h in flying)  # ACTIVE
        assert not armed(beats[-1]) and beats[-1].system_status == 3
        # Landed, in EXTENDED_SYS_STATE's words: ground, take-off, air, landing, ground.
        states = deduplicated([m.landed_state for m in heard.of("EXTENDED_SYS_STATE")])
        assert states == [1, 3, 2, 4, 1]
        # At home, on the ground, at a steady 4 Hz of simulated time.
        positions = heard.of("GLOBAL_POSITION_INT")
        last = positions[-1]
        assert abs(last.lat - mission.items[-1].x) <= 1 and abs(last.lon - mission.items[-1].y) <= 1
        assert last.relative_alt == 0 and abs(last.alt - round(home[2] * 1000)) <= 1
        gaps = [b.time_boot_ms - a.time_boot_ms for a, b in itertools.pairwise(positions)]
        assert sum(g == 250 for g in gaps) >= 0.95 * len(gaps)
        current = heard.of("MISSION_CURRENT")
        assert current[-1].seq == n and current[-1].total == n and current[-1].mission_state == 5
        # The flight took the time the kinematics predict, in simulated seconds...
        predicted = predicted_flight_s(list(mission.items), firmware, alt_m, home)
        assert flown_s(heard) == pytest.approx(predicted, abs=0.5)
        # ...and the planner's expectation (calibrated on SITL) agrees with this independent
        # flight to within what the simulator leaves out: it stops at every waypoint where the
        # real autopilots round corners, and it has no spool-up or settling times.
        expected = getattr(missions[firmware], "expected_time_s", None)
        if expected is not None:
            assert predicted == pytest.approx(expected[vehicle.sysid - 1], rel=0.05)


# --- commands ------------------------------------------------------------------------------


def small_mission(home: tuple[float, float, float], firmware: Firmware) -> list[MissionItem]:
    plane = Tangent(*home)

    def at(seq: int, command: int, east: float, north: float, alt: float) -> MissionItem:
        lat, lon = plane.to_global(east, north)
        return MissionItem(seq, 3, command, x=round(lat * 1e7), y=round(lon * 1e7), z=alt)

    items = [at(0, 22, 0, 0, 10), at(1, 16, 60, 0, 10), at(2, 21, 0, 0, 0)]
    if firmware is Firmware.ARDUPILOT:
        lat, lon = plane.to_global(0, 0)
        home_item = MissionItem(
            0, 0, 16, current=1, x=round(lat * 1e7), y=round(lon * 1e7), z=home[2]
        )
        items = [home_item] + [MissionItem(**{**i.__dict__, "seq": i.seq + 1}) for i in items]
    return items


def acks(heard: Heard, command: int) -> list[int]:
    return [m.result for m in heard.of("COMMAND_ACK") if m.command == command]


def test_ardupilot_commands_get_one_ack_each_with_arducopters_answer(
    scenario: Scenario, stack: ExitStack
) -> None:
    home = home_of(scenario)
    vehicle = stack.enter_context(SimFleet(1, home, speedup=SPEEDUP, free_ports=True)).vehicles[0]
    link, heard = connect(stack, vehicle.gcs_url, 1)
    wait_heartbeat(link, 5.0)
    with pytest.raises(Exception, match="FAILED"):
        send_command(link, 176, (1.0, 3.0))  # AUTO without a mission
    put_mission(link, small_mission(home, Firmware.ARDUPILOT), Firmware.ARDUPILOT)
    send_command(link, 176, (1.0, 3.0))  # AUTO, disarmed: allowed
    with pytest.raises(Exception, match="TEMPORARILY_REJECTED"):
        send_command(link, 400, (1.0,))  # ArduCopter does not arm in AUTO
    with pytest.raises(Exception, match="FAILED"):
        send_command(link, 176, (1.0, 42.0))  # no such mode
    send_command(link, 176, (1.0, 4.0))  # GUIDED
    send_command(link, 400, (1.0,))
    send_command(link, 22, (0, 0, 0, 0, 0, 0, 10.0))
    state = vehicle.wait_until(lambda s: s.relative_alt_m > 9.9, 10.0)
    assert state is not None and state.custom_mode == 4
    send_command(link, 21)  # NAV_LAND: LAND mode, lands where it is
    assert vehicle.wait_until(lambda s: not s.armed, 10.0) is not None
    time.sleep(0.1)
    assert acks(heard, 176) == [4, 0, 4, 0]  # ActionServer's own (PX4-read) ACKs dropped
    assert acks(heard, 400) == [1, 0]
    assert acks(heard, 22) == [0]
    assert acks(heard, 21) == [0]
    assert [m.custom_mode for m in heard.of("HEARTBEAT")][-1] == 9  # LAND
    assert vehicle.state().reached == ()  # the mission never ran


def test_px4_set_mode_then_arm_starts_the_mission(scenario: Scenario, stack: ExitStack) -> None:
    home = home_of(scenario)
    fleet = SimFleet(1, home, firmware="px4", speedup=SPEEDUP, free_ports=True)
    vehicle = stack.enter_context(fleet).vehicles[0]
    link, heard = connect(stack, vehicle.gcs_url, 1)
    wait_heartbeat(link, 5.0)
    items = small_mission(home, Firmware.PX4)
    put_mission(link, items, Firmware.PX4)
    send_command(link, 176, (1.0, 4.0, 4.0))  # AUTO.MISSION, in PX4's layout
    send_command(link, 400, (1.0,))
    assert heard.wait_for(finished(len(items) - 1), 20.0)
    assert deduplicated([m.seq for m in heard.of("MISSION_ITEM_REACHED")]) == [0, 1, 2]
    assert acks(heard, 176) == [0] and acks(heard, 400) == [0]


# --- faults --------------------------------------------------------------------------------


def test_lossy_link_still_uploads_and_flies(scenario: Scenario, stack: ExitStack) -> None:
    home = home_of(scenario)
    fleet = SimFleet(1, home, firmware="px4", speedup=SPEEDUP, free_ports=True, loss=0.1, seed=3)
    vehicle = stack.enter_context(fleet).vehicles[0]
    link, heard = connect(stack, vehicle.gcs_url, 1)
    wait_heartbeat(link, 5.0)
    items = small_mission(home, Firmware.PX4)
    put_mission(link, items, Firmware.PX4)
    start_mission(link, Firmware.PX4, 10.0)
    state = vehicle.wait_until(lambda s: s.mission_finished and not s.armed, 20.0)
    assert state is not None and state.reached == (0, 1, 2)
    # Some messages were lost on the way; the stream is still there.
    beats = heard.of("HEARTBEAT")
    assert beats and len(beats) < state.time_s
    assert set(deduplicated([m.seq for m in heard.of("MISSION_ITEM_REACHED")])) <= {0, 1, 2}


def test_muted_vehicle_flies_on_in_silence(scenario: Scenario, stack: ExitStack) -> None:
    home = home_of(scenario)
    fleet = SimFleet(1, home, firmware="px4", speedup=SPEEDUP, free_ports=True)
    vehicle = stack.enter_context(fleet).vehicles[0]
    link, heard = connect(stack, vehicle.gcs_url, 1)
    wait_heartbeat(link, 5.0)
    items = small_mission(home, Firmware.PX4)
    put_mission(link, items, Firmware.PX4)
    start_mission(link, Firmware.PX4, 10.0)
    vehicle.mute()
    time.sleep(0.1)
    count = len(heard.of("HEARTBEAT"))
    assert vehicle.wait_until(lambda s: s.mission_finished and not s.armed, 20.0) is not None
    assert len(heard.of("HEARTBEAT")) == count  # not a word
    answered = len(acks(heard, 400))
    link.send(encoder.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0))  # ARM
    time.sleep(0.2)
    assert not vehicle.state().armed and len(acks(heard, 400)) == answered  # deaf too
    vehicle.unmute()
    assert heard.wait_for(lambda h: len(h.of("HEARTBEAT")) > count, 2.0)
    assert not armed(heard.of("HEARTBEAT")[-1])


def test_mute_after_simulated_seconds(scenario: Scenario, stack: ExitStack) -> None:
    fleet = SimFleet(1, home_of(scenario), speedup=SPEEDUP, free_ports=True, mute_after_s=20.0)
    vehicle = stack.enter_context(fleet).vehicles[0]
    _, heard = connect(stack, vehicle.gcs_url, 1)
    assert heard.wait_for(lambda h: bool(h.of("HEARTBEAT")), 5.0)
    time.sleep(1.0)  # 50 simulated seconds
    beats = heard.of("HEARTBEAT")
    assert vehicle.state().muted
    assert 10 <= len(beats) <= 21  # one per simulated second until 20 s, less what came early


def test_reboot_forgets_the_mission_and_comes_back(scenario: Scenario, stack: ExitStack) -> None:
    home = home_of(scenario)
    vehicle = stack.enter_context(SimFleet(1, home, speedup=SPEEDUP, free_ports=True)).vehicles[0]
    link, heard = connect(stack, vehicle.gcs_url, 1)
    started = time.monotonic()
    wait_heartbeat(link, 5.0)
    put_mission(link, small_mission(home, Firmware.ARDUPILOT), Firmware.ARDUPILOT)
    time.sleep(0.5)  # 25 simulated seconds of uptime
    commanded = time.monotonic()
    assert send_command(link, 246, (1.0,)).result == 0  # PREFLIGHT_REBOOT_SHUTDOWN
    assert vehicle.wait_until(lambda s: s.boots >= 2, 5.0) is not None
    rebooted = time.monotonic()
    # A new link hears of the ground station with its next packet (a 1 Hz HEARTBEAT).
    assert heard.wait_for(lambda h: bool(h.of("GLOBAL_POSITION_INT", rebooted)), 3.0)
    heard_at = time.monotonic()
    first = heard.of("GLOBAL_POSITION_INT", rebooted)[0].time_boot_ms / 1000.0
    assert first <= (heard_at - commanded) * SPEEDUP + 1.0  # the clock restarted at the reboot
    assert first < (heard_at - started) * SPEEDUP - 20.0
    assert download(link) == []  # the mission is forgotten
    assert vehicle.state().boots == 2  # one reboot for one command
    vehicle.reboot(delay_s=5.0)  # the method, with a longer silence (0.1 s of wall time)
    assert vehicle.wait_until(lambda s: s.boots == 3, 5.0) is not None
    wait_heartbeat(link, 3.0)
    home_msg = heard.of("HOME_POSITION")[-1]
    assert abs(home_msg.latitude - round(home[0] * 1e7)) <= 1
    assert abs(home_msg.altitude - round(home[2] * 1000)) <= 1


def test_reboot_refused_while_armed(scenario: Scenario, stack: ExitStack) -> None:
    home = home_of(scenario)
    fleet = SimFleet(1, home, firmware="px4", speedup=SPEEDUP, free_ports=True)
    vehicle = stack.enter_context(fleet).vehicles[0]
    link, _ = connect(stack, vehicle.gcs_url, 1)
    wait_heartbeat(link, 5.0)
    send_command(link, 400, (1.0,))
    with pytest.raises(Exception, match="FAILED"):
        send_command(link, 246, (1.0,))
    assert vehicle.state().boots == 1


# --- fleet wiring --------------------------------------------------------------------------


def test_all_vehicles_on_one_ground_station_port(scenario: Scenario, stack: ExitStack) -> None:
    port = free_udp_port()
    connection = stack.enter_context(Connection(LinkUrl.parse(f"udpin:127.0.0.1:{port}")))
    home = home_of(scenario)
    fleet = SimFleet(2, home, speedup=SPEEDUP, urls=[f"udpout:127.0.0.1:{port}"])
    stack.enter_context(fleet)
    items = small_mission(home, Firmware.ARDUPILOT)
    for sysid in (1, 2):
        link = connection.vehicle(sysid)
        beat: Message = wait_heartbeat(link, 5.0)
        assert beat.get_srcSystem() == sysid
        put_mission(link, items[: 2 + sysid], Firmware.ARDUPILOT)
    assert connection.heard_systems() == [1, 2]
    # The ACK goes out before MAVSDK's incoming-mission callback runs: wait for it.
    assert fleet.vehicles[0].wait_until(lambda s: s.mission_count == 3, 2.0) is not None
    assert fleet.vehicles[1].wait_until(lambda s: s.mission_count == 4, 2.0) is not None


def test_cli_runs_until_stopped() -> None:
    ports = [free_udp_port(), free_udp_port()]
    args = argparse.Namespace(
        vehicles=2,
        home="-35.363262,149.165237,584",
        listen=[f"udpin:127.0.0.1:{p}" for p in ports],
        speedup=10.0,
        firmware="px4",
        loss=0.0,
        mute_after=None,
        seed=0,
        telemetry_hz=4.0,
    )
    stop = threading.Event()
    out = io.StringIO()
    result: list[int] = []

    def run() -> None:
        with redirect_stdout(out):
            result.append(run_sim(args, stop))

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    try:
        with Connection(LinkUrl.parse(f"udpout:127.0.0.1:{ports[1]}")) as connection:
            beat: Message = wait_heartbeat(connection.vehicle(2), 5.0)
            assert beat.autopilot == 12
    finally:
        stop.set()
        thread.join(5.0)
    assert result == [0]
    lines = out.getvalue().splitlines()
    assert lines[0] == (
        f"vehicle 1: sysid 1 px4 on udpin://127.0.0.1:{ports[0]} "
        f"(ground station: udpout:127.0.0.1:{ports[0]})"
    )
    assert lines[1].startswith("vehicle 2: sysid 2 px4")
