"""Uploads over hostile links: loss, duplication and reordering through a relay, a lost final
ACK, a second ground station, a vehicle rebooting mid-upload. Every case ends in a mission the
vehicle really holds (checked by a second, clean download) or an error naming the vehicle.

Our simulated copters (MAVSDK's mission server) are the peers; the DENIED answers that only
ArduPilot gives are played by a thin wrapper around the fake link. The same cases against
ArduCopter SITL are in sitl_tests/test_hostile_links.py.
"""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from ftpgcs.cli import main
from ftpgcs.errors import Failure, LinkError, MissionTransferError
from ftpgcs.link.connection import REDIAL_S, Connection, LinkUrl
from ftpgcs.link.fleet import FleetLinks, VehicleTarget
from ftpgcs.link.mission_protocol import (
    DENIED_WAIT_S,
    TRANSFER_ATTEMPTS,
    TransferResult,
    differences,
    download,
    put_mission,
)
from ftpgcs.link.transport import Message, encoder, mavlink
from ftpgcs.mission import Firmware, MissionItem
from ftpgcs.sim.relay import UdpRelay
from ftpgcs.sim.vehicle import SimVehicle
from tests.conftest import hovering_missions
from tests.fakes import FakeClock, FakeLink, FakeVehicle
from tests.peers import TcpVehicle

DATA = Path(__file__).parent / "data"
HOME = (-35.363262, 149.165237, 584.0)
FIRMWARE = Firmware.ARDUPILOT  # MAVSDK stores items as sent; seq 0 is a home item


@pytest.fixture(scope="module")
def missions() -> list[tuple[MissionItem, ...]]:
    """small.toml for three copters, with 200 times the data: missions that dive and hover."""
    built = hovering_missions(FIRMWARE)
    assert len(built) == 3 and all(len(m) >= 8 for m in built)
    return built


@pytest.fixture(scope="module", autouse=True)
def quiet_mavsdk() -> None:
    # Once, before any vehicle starts: SimVehicle(quiet=True) subscribes anew at each start,
    # and MAVSDK's Python layer frees the previous callback while other vehicles' threads
    # may be calling it (a segfault in mavsdk/logging.py's c_callback, seen here).
    from mavsdk import log_subscribe

    log_subscribe(lambda *args: True)


@pytest.fixture
def stack() -> Iterator[contextlib.ExitStack]:
    """Everything a test starts (vehicles, relays, connections) stops with it."""
    with contextlib.ExitStack() as stack:
        yield stack


def start_vehicle(stack: contextlib.ExitStack, sysid: int = 1) -> tuple[SimVehicle, int]:
    from ftpgcs.sim.relay import free_udp_port

    port = free_udp_port()
    vehicle = SimVehicle(
        sysid, f"udpin:127.0.0.1:{port}", HOME, firmware=FIRMWARE.value, quiet=False
    )
    stack.enter_context(vehicle)
    return vehicle, port


def connect(stack: contextlib.ExitStack, port: int) -> Connection:
    connection = Connection(LinkUrl.parse(f"udpout:127.0.0.1:{port}"))
    stack.callback(connection.close)
    return connection


def relay(stack: contextlib.ExitStack, port: int, **faults: Any) -> UdpRelay:
    started = UdpRelay(0, port, **faults).start()
    stack.callback(started.stop)
    return started


def holds(connection: Connection, sysid: int, items: Sequence[MissionItem]) -> bool:
    """A second download, over a clean link: what the vehicle really holds."""
    return not differences(items, download(connection.vehicle(sysid)), FIRMWARE)


def in_threads(jobs: dict[int, Callable[[], TransferResult]], timeout_s: float) -> dict[int, Any]:
    """Run the uploads at once; each key gets its TransferResult or the exception raised."""
    outcome: dict[int, Any] = {}

    def run(key: int, job: Callable[[], TransferResult]) -> None:
        try:
            outcome[key] = job()
        except BaseException as error:  # handed to the test thread
            outcome[key] = error

    threads = [threading.Thread(target=run, args=(k, j), daemon=True) for k, j in jobs.items()]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(timeout_s)
    assert not any(t.is_alive() for t in threads), "an upload did not end in time"
    return outcome


def faulty_fleet(
    stack: contextlib.ExitStack, loss: float, seed: int, count: int
) -> tuple[list[SimVehicle], list[UdpRelay], list[Connection]]:
    vehicles, relays, connections = [], [], []
    for k in range(1, count + 1):
        vehicle, port = start_vehicle(stack, k)
        r = relay(stack, port, drop=loss, duplicate=loss / 3, reorder=loss / 3, seed=seed + k)
        vehicles.append(vehicle)
        relays.append(r)
        connections.append(connect(stack, r.listen_port))
    return vehicles, relays, connections


# -- loss, duplication and reordering --------------------------------------------------------


@pytest.mark.parametrize("seed", [11, 12])
def test_every_vehicle_verified_at_30_percent_loss_both_ways(
    seed: int, missions: list[tuple[MissionItem, ...]], stack: contextlib.ExitStack
) -> None:
    # The first 8 items of each mission: MAVSDK re-requests a lost item after 0.5 s, so at
    # this rate an item costs about half a second (the bench uploads the whole missions).
    items = [m[:8] for m in missions]
    vehicles, relays, connections = faulty_fleet(stack, 0.3, seed, 3)

    outcome = in_threads(
        {
            k: (lambda k=k: put_mission(connections[k].vehicle(k + 1), items[k], FIRMWARE))
            for k in range(3)
        },
        timeout_s=120,
    )

    for k in range(3):
        result = outcome[k]
        assert isinstance(result, TransferResult), f"vehicle {k + 1}: {result}"
        assert result.items == len(items[k])
        relays[k].set_faults()
        assert holds(connections[k], k + 1, items[k])
        assert vehicles[k].state().mission_count == len(items[k])  # what it would fly
    lost = [r.stats.to_vehicle.dropped + r.stats.to_gcs.dropped for r in relays]
    duplicated = [r.stats.to_vehicle.duplicated + r.stats.to_gcs.duplicated for r in relays]
    assert all(n > 5 for n in lost) and all(n > 0 for n in duplicated)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [21])
def test_at_40_percent_verified_or_an_error_naming_the_vehicle(
    seed: int, missions: list[tuple[MissionItem, ...]], stack: contextlib.ExitStack
) -> None:
    # Six items each, two vehicles at once: the retries at this rate cost seconds each.
    items = [missions[0][:6], missions[1][:6]]
    _, relays, connections = faulty_fleet(stack, 0.4, seed, 2)

    outcome = in_threads(
        {
            k: (lambda k=k: put_mission(connections[k].vehicle(k + 1), items[k], FIRMWARE))
            for k in range(2)
        },
        timeout_s=300,
    )

    for k in range(2):
        relays[k].set_faults()
        result = outcome[k]
        if isinstance(result, TransferResult):
            assert holds(connections[k], k + 1, items[k])  # reported ok: it is there
        else:
            assert isinstance(result, MissionTransferError), result
            assert result.sysid == k + 1 and str(result).startswith(f"vehicle {k + 1}: ")


# -- a lost final MISSION_ACK ---------------------------------------------------------------


def _mission_acks(data: bytes) -> list[Message]:
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = True
    messages = parser.parse_buffer(data) or []
    return [m for m in messages if m.get_type() == "MISSION_ACK"]


def test_lost_final_ack_is_verified_by_download_and_said_so(
    stack: contextlib.ExitStack, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # `ftpgcs plan --upload`, as a user runs it; vehicle 1's relay loses the one MISSION_ACK
    # its vehicle sends (the end of the upload), vehicle 2's link is clean.
    dropped: list[int] = []

    def lose_the_ack(direction: str, data: bytes) -> bool:
        if direction == "to_gcs" and not dropped and _mission_acks(data):
            dropped.append(int(_mission_acks(data)[0].type))
            return False
        return True

    urls = []
    vehicles = []
    for k in (1, 2):
        vehicle, port = start_vehicle(stack, k)
        r = relay(stack, port, intercept=lose_the_ack if k == 1 else None)
        vehicles.append(vehicle)
        urls += ["--upload", f"udpout:127.0.0.1:{r.listen_port}"]

    code = main(["plan", str(DATA / "small.toml"), "--out", str(tmp_path), *urls])

    printed = capsys.readouterr().out
    assert code == 0
    assert dropped == [mavlink.MAV_MISSION_ACCEPTED]
    lines = {
        k: [ln for ln in printed.splitlines() if ln.startswith(f"vehicle {k} ")] for k in (1, 2)
    }
    assert "verified" in lines[1][0] and "final ACK lost; verified by download" in lines[1][0]
    assert "verified" in lines[2][0] and "final ACK lost" not in lines[2][0]
    for k, vehicle in enumerate(vehicles, start=1):
        n = sum(1 for _ in (tmp_path / f"vehicle-{k}.waypoints").open()) - 1
        assert vehicle.state().mission_count == n


# -- a second ground station ----------------------------------------------------------------


class OtherStation:
    """A second ground station (sysid 254) on the vehicle's own port: it starts uploading its
    mission, answers the first request, and then goes quiet (a slow or frozen station)."""

    SYSID = 254

    def __init__(self, port: int) -> None:
        os.environ.setdefault("MAVLINK20", "1")
        from pymavlink import mavutil

        self.link = mavutil.mavlink_connection(
            f"udpout:127.0.0.1:{port}", source_system=self.SYSID, source_component=190
        )
        self.requests: list[int] = []

    def start_upload(self, items: Sequence[MissionItem]) -> None:
        mav = self.link.mav
        mav.mission_count_send(1, 1, len(items), 0)
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline:
            message = self.link.recv_match(
                type=["MISSION_REQUEST_INT", "MISSION_REQUEST"], blocking=True, timeout=0.5
            )
            if message is not None and message.target_system == self.SYSID:
                self.requests.append(int(message.seq))
                item = items[int(message.seq)]
                mav.send(encoder.mission_item_int_encode(1, 1, *item.wire()))
                return  # and nothing more: the vehicle is left waiting for item 1
        raise AssertionError("the vehicle never asked the other station for an item")

    def close(self) -> None:
        self.link.close()


def test_second_station_mid_upload_ours_ends_verified(
    missions: list[tuple[MissionItem, ...]], stack: contextlib.ExitStack
) -> None:
    vehicle, port = start_vehicle(stack)
    other = OtherStation(port)
    stack.callback(other.close)
    theirs = [replace(i, z=i.z + 7.0) for i in missions[1]]
    other.start_upload(theirs)  # the vehicle is now receiving from the other station
    ours = connect(stack, port)

    result = put_mission(ours.vehicle(1), missions[0], FIRMWARE)

    # MAVSDK ignores a count while it receives from someone else; ours went through once it
    # gave the other up. What we reported is what it holds, not the other's.
    assert other.requests == [0]
    assert result.seconds > 1.0
    assert holds(ours, 1, missions[0])
    assert vehicle.state().mission_count == len(missions[0])


class DeniesDownloads:
    """A link to an ArduPilot-like vehicle that, for ``times`` list requests, answers DENIED
    (as ArduPilot does while it receives an upload from someone)."""

    def __init__(self, inner: FakeLink, times: int) -> None:
        self.inner = inner
        self.sysid = inner.sysid
        self.left = times
        self.pending: list[Message] = []

    def send(self, message: Message) -> None:
        if message.get_type() == "MISSION_REQUEST_LIST" and self.left > 0:
            self.left -= 1
            self.pending.append(encoder.mission_ack_encode(255, 190, mavlink.MAV_MISSION_DENIED, 0))
            return
        self.inner.send(message)

    def recv(self, timeout_s: float) -> Message | None:
        if self.pending:
            return self.pending.pop(0)
        return self.inner.recv(timeout_s)


def simple(n: int = 6, dz: float = 0.0) -> list[MissionItem]:
    return [
        MissionItem(k, 3, 16, param1=0.5 * k, x=-353632620 + k, y=1491652370 + k, z=10.0 + k + dz)
        for k in range(n)
    ]


def test_a_denied_count_names_another_ground_station() -> None:
    clock = FakeClock()
    vehicle = FakeVehicle(clock, count_acks=[mavlink.MAV_MISSION_DENIED], mission=simple(3))
    with pytest.raises(MissionTransferError) as caught:
        put_mission(FakeLink(vehicle), simple(), Firmware.PX4, clock)
    error = caught.value
    assert (error.sysid, error.kind, error.ack) == (1, Failure.CONTENDED, "DENIED")
    assert str(error).startswith("vehicle 1: upload: vehicle answered MISSION_ACK DENIED")
    assert "another ground station" in str(error)
    assert vehicle.mission == simple(3)  # nothing of ours on it, and we did not insist


def test_a_download_denied_for_a_while_is_waited_out() -> None:
    clock = FakeClock()
    link = DeniesDownloads(FakeLink(FakeVehicle(clock)), times=3)
    result = put_mission(link, simple(), Firmware.PX4, clock)
    assert result.attempts == 1 and link.left == 0


def test_a_download_denied_for_good_names_another_ground_station() -> None:
    clock = FakeClock()
    link = DeniesDownloads(FakeLink(FakeVehicle(clock)), times=10_000)
    start = clock.now()
    with pytest.raises(MissionTransferError) as caught:
        put_mission(link, simple(), Firmware.PX4, clock)
    error = caught.value
    assert (error.sysid, error.step, error.kind) == (1, "download", Failure.CONTENDED)
    assert "another ground station" in str(error)
    assert DENIED_WAIT_S <= clock.now() - start < DENIED_WAIT_S + 5


def test_the_other_stations_mission_on_board_is_said() -> None:
    # The vehicle accepts every one of our uploads, yet reads back another station's
    # mission (it uploads again right after us, each time): we say so, naming it.
    clock = FakeClock()
    theirs = simple(3, dz=50.0)
    vehicle = FakeVehicle(clock, read_back=lambda _items: list(theirs))
    with pytest.raises(MissionTransferError) as caught:
        put_mission(FakeLink(vehicle), simple(), Firmware.PX4, clock)
    error = caught.value
    assert (error.sysid, error.step, error.kind) == (1, "verify", Failure.MISMATCH)
    assert "6 items sent, 3 read back" in str(error)
    assert "it holds a mission of 3 items, not ours; another ground station" in str(error)
    assert str(error).endswith(f"(after {TRANSFER_ATTEMPTS} attempts)")


# -- a vehicle that reboots mid-upload ------------------------------------------------------


def test_vehicle_rebooting_mid_upload_ends_verified_after_a_retry(
    missions: list[tuple[MissionItem, ...]], stack: contextlib.ExitStack
) -> None:
    vehicle, port = start_vehicle(stack)
    connection = connect(stack, port)
    items = missions[0]

    def reboot_at_item_3(done: int, _total: int) -> None:
        if done == 3 and vehicle.boots == 1:
            vehicle.reboot(delay_s=0.5)
            # The reboot happens on the vehicle's thread; the next item must meet it down.
            time.sleep(0.2)

    result = put_mission(connection.vehicle(1), items, FIRMWARE, progress=reboot_at_item_3)

    assert vehicle.boots == 2  # it did reboot, during our transfer
    assert result.attempts >= 2
    assert holds(connection, 1, items)
    assert vehicle.state().mission_count == len(items)


# -- a TCP vehicle that goes away --------------------------------------------------------------

PYMAVLINK_CHATTER = ("sleeping", "Attempting reconnect", "EOF on TCP", "Connection reset")


def _until(condition: Callable[[], bool], timeout_s: float = 8.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return True
        time.sleep(0.05)
    return condition()


def test_a_tcp_vehicle_that_goes_away_is_said_once_in_our_words_and_pymavlink_is_quiet(
    capfd: pytest.CaptureFixture[str],
) -> None:
    lines: list[str] = []
    with TcpVehicle(sysid=2) as vehicle:
        target = VehicleTarget(2, 2, LinkUrl.parse(f"tcp:127.0.0.1:{vehicle.port}"))
        with FleetLinks([target], on_link_change=lines.append) as links:
            link = links.link(target)
            assert link.recv(5.0) is not None  # its heartbeat
            vehicle.go_away()
            assert _until(lambda: bool(lines))
            time.sleep(3 * REDIAL_S)  # redials refused meanwhile: none of them is said
            assert lines == ["vehicle 2: link lost, reconnecting"]
            vehicle.come_back()
            assert _until(lambda: len(lines) == 2)
            assert lines[1] == "vehicle 2: link back"
            while link.recv(0.0) is not None:
                pass
            assert link.recv(5.0) is not None  # heard again over the new connection
    terminal = "".join(capfd.readouterr())  # stdout and stderr
    assert not [c for c in PYMAVLINK_CHATTER if c in terminal], terminal


def test_without_a_hook_the_loss_is_one_warning_in_the_log(
    capfd: pytest.CaptureFixture[str], caplog: pytest.LogCaptureFixture
) -> None:
    with TcpVehicle(sysid=1) as vehicle:
        url = f"tcp:127.0.0.1:{vehicle.port}"
        with Connection(url) as connection:
            assert _until(lambda: connection.heard_systems() == [1])
            with caplog.at_level("DEBUG", logger="ftpgcs.link.connection"):
                vehicle.go_away()
                time.sleep(3 * REDIAL_S)
    warnings = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert warnings == [f"{url}: link lost, reconnecting"]
    assert any("reconnect failed" in r.getMessage() for r in caplog.records)  # the rest: debug
    assert not [c for c in PYMAVLINK_CHATTER if c in "".join(capfd.readouterr())]


def test_a_tcp_vehicle_not_there_yet_is_dialled_quietly_until_the_timeout(
    capfd: pytest.CaptureFixture[str],
) -> None:
    with TcpVehicle() as vehicle:
        port = vehicle.port
        vehicle.go_away()
        began = time.monotonic()
        with pytest.raises(LinkError, match=f"tcp:127.0.0.1:{port}: cannot open"):
            Connection(f"tcp:127.0.0.1:{port}", connect_timeout_s=2.5)
    assert 1.5 <= time.monotonic() - began < 4.0  # dialled more than once
    assert not [c for c in PYMAVLINK_CHATTER if c in "".join(capfd.readouterr())]
