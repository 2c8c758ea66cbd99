"""Uploads to a real third-party peer: MAVSDK's MissionRawServer on loopback, over our Connection.

Each MAVSDK instance is an autopilot (compid 1) with its own system id. Every instance, link,
relay and thread a test starts is stopped by a fixture's finaliser, and every wait has a
timeout.
"""

from __future__ import annotations

import contextlib
import math
import queue
import socket
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk, log_subscribe
from mavsdk.plugins.mission_raw_server import MissionRawServer, MissionRawServerResult

from ftpgcs.errors import MissionTransferError
from ftpgcs.link.connection import Connection, LinkUrl, VehicleLink
from ftpgcs.link.mission_protocol import TransferResult, put_mission
from ftpgcs.mission import Firmware, MissionItem
from ftpgcs.sim.relay import DirectionStats, UdpRelay, free_udp_port
from tests.conftest import hovering_missions

DATA = Path(__file__).parent / "data"
FIRMWARE = Firmware.ARDUPILOT  # items with a home at seq 0; MAVSDK stores them as sent
WAIT_S = 5.0


@pytest.fixture(scope="module", autouse=True)
def quiet_mavsdk() -> None:
    log_subscribe(lambda *args: True)  # MAVSDK logs every discovery to the console otherwise


@pytest.fixture(autouse=True)
def no_threads_left() -> Iterator[None]:
    """Every thread a test starts (links, relays, uploads) has ended once its fixtures are
    torn down. MAVSDK's own threads are native; Python sees them only as dummies."""
    before = set(threading.enumerate())
    yield
    deadline = time.monotonic() + 3.0
    while True:
        left = [
            t
            for t in threading.enumerate()
            if t not in before and t.is_alive() and not isinstance(t, threading._DummyThread)
        ]
        if not left or time.monotonic() > deadline:
            break
        time.sleep(0.02)
    assert not left, left


@pytest.fixture(scope="module")
def missions() -> list[tuple[MissionItem, ...]]:
    """small.toml for three copters, with 200 times the data: every mission dives and hovers."""
    built = hovering_missions(FIRMWARE)
    assert len(built) == 3 and all(19 in {i.command for i in m} for m in built)
    return built


# -- peers ----------------------------------------------------------------------------------


@dataclass
class Autopilot:
    sysid: int
    mavsdk: Mavsdk
    server: MissionRawServer
    incoming: queue.Queue[tuple[Any, list[Any]]]
    others: list[Any] = field(default_factory=list)
    """Results other than SUCCESS, e.g. BUSY for a duplicated MISSION_COUNT mid-transfer."""

    def next_mission(self, timeout_s: float = WAIT_S) -> list[Any]:
        """The items of the next mission the server received in full."""
        deadline = time.monotonic() + timeout_s
        while True:
            result, items = self.incoming.get(timeout=max(0.0, deadline - time.monotonic()))
            if result == MissionRawServerResult.SUCCESS:
                return items
            self.others.append(result)


@pytest.fixture
def autopilots() -> Iterator[Callable[[int, str], Autopilot]]:
    # The Autopilots are kept until their Mavsdk is destroyed: a MissionRawServer that Python
    # collects while its Mavsdk runs leaves MAVSDK calling into freed memory (a segfault
    # seen in MissionRawServerImpl's download callback).
    started: list[Autopilot] = []
    pending: list[Mavsdk] = []

    def start(sysid: int, url: str) -> Autopilot:
        config = Configuration.create_with_component_type(ComponentType.AUTOPILOT)
        config.system_id = sysid  # before Mavsdk(config): it copies the configuration
        instance = Mavsdk(config)
        config.destroy()
        pending.append(instance)
        assert instance.add_any_connection(url) == ConnectionResult.SUCCESS
        server = MissionRawServer(instance.server_component())
        incoming: queue.Queue[tuple[Any, list[Any]]] = queue.Queue()
        # Runs on MAVSDK's callback thread: hand the items over and return at once.
        server.subscribe_incoming_mission(
            lambda result, plan, _data: incoming.put((result, list(plan.mission_items)))
        )
        started.append(Autopilot(sysid, instance, server, incoming))
        pending.remove(instance)
        return started[-1]

    yield start
    for instance in [*pending, *(a.mavsdk for a in started)]:
        instance.destroy()  # from the test thread: never from a MAVSDK callback
    started.clear()


@pytest.fixture
def links() -> Iterator[Callable[[str], Connection]]:
    opened: list[Connection] = []

    def open_link(url: str) -> Connection:
        connection = Connection(LinkUrl.parse(url))
        opened.append(connection)
        return connection

    yield open_link
    for connection in opened:
        connection.close()


@pytest.fixture
def relays() -> Iterator[Callable[..., UdpRelay]]:
    running: list[UdpRelay] = []

    def start(target_port: int, **faults: Any) -> UdpRelay:
        relay = UdpRelay(0, target_port, **faults)
        running.append(relay)
        return relay.start()

    yield start
    for relay in running:
        relay.stop()


Outcome = TransferResult | BaseException


def upload_job(link: VehicleLink, items: Sequence[MissionItem]) -> Callable[[], TransferResult]:
    return lambda: put_mission(link, items, FIRMWARE)


def in_threads(
    jobs: dict[int, Callable[[], TransferResult]], timeout_s: float = 30.0
) -> dict[int, Outcome]:
    """Run the jobs at once; each key gets its result or the exception it raised."""
    outcome: dict[int, Outcome] = {}

    def run(key: int, job: Callable[[], TransferResult]) -> None:
        try:
            outcome[key] = job()
        except BaseException as error:  # handed to the test thread, which re-raises
            outcome[key] = error

    threads = [
        threading.Thread(target=run, args=(k, job), name=f"upload {k}", daemon=True)
        for k, job in jobs.items()
    ]
    for thread in threads:
        thread.start()
    deadline = time.monotonic() + timeout_s
    for thread in threads:
        thread.join(max(0.0, deadline - time.monotonic()))
    assert not any(t.is_alive() for t in threads), "an upload did not finish in time"
    return outcome


def succeeded(outcome: Outcome) -> TransferResult:
    if isinstance(outcome, BaseException):
        raise outcome
    return outcome


def same_float32(a: float, b: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return bool(np.float32(a) == np.float32(b))


def assert_received(ours: Sequence[MissionItem], theirs: Sequence[Any]) -> None:
    """Field for field: integers exact, params and z as the float32 the wire carries."""
    assert len(theirs) == len(ours)
    for a, b in zip(ours, theirs, strict=True):
        exact = ("seq", "frame", "command", "current", "autocontinue", "x", "y", "mission_type")
        assert [getattr(b, f) for f in exact] == [getattr(a, f) for f in exact], a.seq
        floats = ("param1", "param2", "param3", "param4", "z")
        for f in floats:
            assert same_float32(getattr(a, f), getattr(b, f)), (a.seq, f, getattr(b, f))


def wait_until(condition: Callable[[], bool], timeout_s: float = WAIT_S) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.02)


# -- (a) three vehicles, three links, at once -----------------------------------------------


def test_three_vehicles_uploaded_concurrently(
    missions: list[tuple[MissionItem, ...]],
    autopilots: Callable[[int, str], Autopilot],
    links: Callable[[str], Connection],
) -> None:
    ports = {k: free_udp_port() for k in (1, 2, 3)}
    vehicles = {k: autopilots(k, f"udpin://127.0.0.1:{port}") for k, port in ports.items()}
    connections = {k: links(f"udpout:127.0.0.1:{port}") for k, port in ports.items()}

    outcome = in_threads({k: upload_job(connections[k].vehicle(k), missions[k - 1]) for k in ports})

    for k in ports:
        result = succeeded(outcome[k])
        assert (result.sysid, result.items, result.acknowledged) == (k, len(missions[k - 1]), True)
        assert result.item_sends == len(missions[k - 1])  # loopback loses nothing
        assert_received(missions[k - 1], vehicles[k].next_mission())
        assert vehicles[k].incoming.empty()
        assert connections[k].heard_systems() == [k]  # each link hears its own vehicle only


# -- (b) one ground-station port carrying several vehicles ---------------------------------


def test_one_link_carries_several_vehicles(
    missions: list[tuple[MissionItem, ...]],
    autopilots: Callable[[int, str], Autopilot],
    links: Callable[[str], Connection],
) -> None:
    port = free_udp_port()
    gcs = links(f"udpin:127.0.0.1:{port}")
    vehicles = {k: autopilots(k, f"udpout://127.0.0.1:{port}") for k in (1, 2, 3)}
    # udpin learns where each vehicle is from its packets (its 1 Hz HEARTBEAT).
    wait_until(lambda: {1, 2, 3} <= set(gcs.heard_systems()))

    outcome = in_threads({k: upload_job(gcs.vehicle(k), missions[k - 1]) for k in vehicles})

    for k, vehicle in vehicles.items():
        assert succeeded(outcome[k]).acknowledged
        assert_received(missions[k - 1], vehicle.next_mission())
    time.sleep(0.2)  # a misrouted upload would show up as a second mission by now
    assert all(v.incoming.empty() for v in vehicles.values())


# -- the relay itself, with plain sockets --------------------------------------------------


@pytest.fixture
def udp_sockets() -> Iterator[Callable[[], socket.socket]]:
    made: list[socket.socket] = []

    def bound() -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        made.append(sock)
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(0.3)
        return sock

    yield bound
    for sock in made:
        sock.close()


def through_relay(
    relays: Callable[..., UdpRelay], udp_sockets: Callable[[], socket.socket], **faults: Any
) -> tuple[list[int], UdpRelay]:
    """200 numbered datagrams from a 'ground station' to a 'vehicle': what arrived, in order."""
    vehicle, gcs = udp_sockets(), udp_sockets()
    relay = relays(vehicle.getsockname()[1], **faults)
    for k in range(200):
        gcs.sendto(k.to_bytes(2, "big"), ("127.0.0.1", relay.listen_port))
    got = []
    with contextlib.suppress(TimeoutError):
        while True:
            got.append(int.from_bytes(vehicle.recv(16), "big"))
    return got, relay


def test_relay_refuses_what_is_not_loopback() -> None:
    for host in ("0.0.0.0", "192.168.1.10", "example.com", ""):
        with pytest.raises(ValueError, match="not a loopback address"):
            UdpRelay(0, 14550, host=host)
    with pytest.raises(ValueError, match="drop must be in"):
        UdpRelay(0, 14550, drop=1.5)
    with pytest.raises(ValueError, match="reorder must be in"):
        UdpRelay(0, 14550, reorder=(0.0, -0.1))


def test_relay_passes_everything_and_answers_the_sender(
    relays: Callable[..., UdpRelay], udp_sockets: Callable[[], socket.socket]
) -> None:
    got, relay = through_relay(relays, udp_sockets)
    assert got == list(range(200)) and relay.listen_port != 0
    assert relay.stats.to_vehicle == DirectionStats(forwarded=200)
    vehicle, gcs = udp_sockets(), udp_sockets()
    relay = relays(vehicle.getsockname()[1])
    gcs.sendto(b"ping", ("127.0.0.1", relay.listen_port))
    data, relay_address = vehicle.recvfrom(16)
    vehicle.sendto(b"pong", relay_address)  # the vehicle answers whoever wrote to it
    assert (data, gcs.recv(16)) == (b"ping", b"pong")
    assert relay.stats.to_gcs == DirectionStats(forwarded=1)


def test_relay_faults_are_counted_and_seeded(
    relays: Callable[..., UdpRelay], udp_sockets: Callable[[], socket.socket]
) -> None:
    faults = {"drop": 0.2, "duplicate": 0.1, "reorder": 0.1}
    got, relay = through_relay(relays, udp_sockets, seed=5, **faults)
    up = relay.stats.to_vehicle
    assert up.dropped + up.forwarded == 200
    assert len(got) == up.forwarded + up.duplicated
    assert 20 < up.dropped < 60 and up.duplicated > 5 and up.reordered > 5
    assert len(set(got)) == up.forwarded and got != sorted(got)  # swapped pairs
    again, _ = through_relay(relays, udp_sockets, seed=5, **faults)
    other, _ = through_relay(relays, udp_sockets, seed=6, **faults)
    assert again == got and other != got
    start = time.monotonic()
    relay.stop()
    assert time.monotonic() - start < 0.5


# -- (c) through a lossy, duplicating, reordering relay ------------------------------------


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_upload_through_faulty_relay_is_verified(
    seed: int,
    missions: list[tuple[MissionItem, ...]],
    autopilots: Callable[[int, str], Autopilot],
    links: Callable[[str], Connection],
    relays: Callable[..., UdpRelay],
) -> None:
    # Loss towards the vehicle, duplicates and reordering both ways.
    port = free_udp_port()
    vehicle = autopilots(1, f"udpin://127.0.0.1:{port}")
    relay = relays(port, drop=(0.2, 0.0), duplicate=0.1, reorder=0.1, seed=seed)
    link = links(f"udpout:127.0.0.1:{relay.listen_port}")
    items = missions[0]

    result = put_mission(link.vehicle(1), items, FIRMWARE)

    assert result.items == len(items)
    assert_received(items, vehicle.next_mission())
    stats = relay.stats
    assert stats.to_vehicle.dropped > 0
    assert stats.to_vehicle.duplicated + stats.to_gcs.duplicated > 0
    assert stats.to_vehicle.reordered + stats.to_gcs.reordered > 0


def test_upload_through_relay_losing_requests(
    missions: list[tuple[MissionItem, ...]],
    autopilots: Callable[[int, str], Autopilot],
    links: Callable[[str], Connection],
    relays: Callable[..., UdpRelay],
) -> None:
    # 20 % loss towards the ground station: the requests are lost, never the items. A client
    # that waits for the vehicle's re-request (every 0.5 s, 5 times) gets through; one that
    # resent items unasked kept MAVSDK from ever asking again (about (0.8 ** 13) ** 3 < 1e-3
    # of these three would have passed).
    failures = []
    for seed in (1, 2, 3):
        port = free_udp_port()
        autopilots(1, f"udpin://127.0.0.1:{port}")
        relay = relays(port, drop=(0.0, 0.2), seed=seed)
        link = links(f"udpout:127.0.0.1:{relay.listen_port}")
        try:
            put_mission(link.vehicle(1), missions[2], FIRMWARE)
        except MissionTransferError as error:
            failures.append(f"seed {seed}: {error}")
    assert not failures, failures


@pytest.mark.parametrize("seed", [4, 5])
def test_upload_through_relay_faulty_both_ways_is_verified(
    seed: int,
    missions: list[tuple[MissionItem, ...]],
    autopilots: Callable[[int, str], Autopilot],
    links: Callable[[str], Connection],
    relays: Callable[..., UdpRelay],
) -> None:
    port = free_udp_port()
    vehicle = autopilots(1, f"udpin://127.0.0.1:{port}")
    relay = relays(port, drop=0.2, duplicate=0.1, reorder=0.1, seed=seed)
    link = links(f"udpout:127.0.0.1:{relay.listen_port}")
    items = missions[1]
    put_mission(link.vehicle(1), items, FIRMWARE)
    assert_received(items, vehicle.next_mission())
    assert relay.stats.to_gcs.dropped > 0 and relay.stats.to_vehicle.dropped > 0


# -- (d) nobody answers ---------------------------------------------------------------------


@pytest.mark.slow
def test_dead_link_fails_within_ten_seconds(
    missions: list[tuple[MissionItem, ...]],
    autopilots: Callable[[int, str], Autopilot],
    links: Callable[[str], Connection],
    relays: Callable[..., UdpRelay],
) -> None:
    port = free_udp_port()
    vehicle = autopilots(1, f"udpin://127.0.0.1:{port}")
    black_hole = relays(port, drop=1.0)
    through_relay = links(f"udpout:127.0.0.1:{black_hole.listen_port}")
    nobody = links(f"udpout:127.0.0.1:{free_udp_port()}")  # a port no one listens on
    start = time.monotonic()

    outcome = in_threads(
        {
            1: upload_job(through_relay.vehicle(1), missions[0]),
            2: upload_job(nobody.vehicle(1), missions[0]),
        },
        timeout_s=15.0,
    )

    elapsed = time.monotonic() - start
    assert elapsed < 10.5
    for error in outcome.values():
        assert isinstance(error, MissionTransferError), error
        assert (error.step, error.sysid) == ("upload", 1)
        assert "no answer" in str(error)
    assert black_hole.stats.to_vehicle.forwarded == 0 and black_hole.stats.to_vehicle.dropped >= 6
    assert vehicle.incoming.empty()
