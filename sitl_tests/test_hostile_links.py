"""Hostile links against ArduCopter SITL: a second ground station uploading at the same time,
and the autopilot process restarted in the middle of our transfer (said once, in our words,
with none of pymavlink's reconnect chatter on the terminal).

Each test starts its own arducopter (instances 8 and 9: others may run instances 1-6 on this
machine), on loopback, and stops it. Skipped, naming the variables, when ARDUPILOT_SITL and
ARDUPILOT_DEFAULTS are not set (sitl_tests/conftest.py sets them from ../shared/sitl).
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import replace
from pathlib import Path

import pytest

from ftpgcs.errors import Failure, MissionTransferError
from ftpgcs.link.connection import Connection, LinkUrl
from ftpgcs.link.fleet import wait_heartbeat
from ftpgcs.link.mission_protocol import TransferResult, differences, download, put_mission
from ftpgcs.link.transport import encoder
from ftpgcs.mission import Firmware, MissionItem, build_missions, planning_problem
from ftpgcs.planning.solve import plan
from ftpgcs.scenario import load_scenario

ROOT = Path(__file__).resolve().parents[1]
HOME = "-35.363262,149.165237,584,353"
FIRMWARE = Firmware.ARDUPILOT
SYSID = 1

pytestmark = pytest.mark.skipif(
    not (os.environ.get("ARDUPILOT_SITL") and os.environ.get("ARDUPILOT_DEFAULTS")),
    reason="ArduPilot SITL not available: set ARDUPILOT_SITL and ARDUPILOT_DEFAULTS "
    '(eval "$(../shared/sitl/install)")',
)


class ArduCopter:
    """One arducopter process, instance ``instance``, in ``cwd``; ``restart`` kills it and starts
    it again on the same ports and eeprom (no --wipe), as a vehicle rebooting would."""

    def __init__(self, instance: int, cwd: Path) -> None:
        self.instance = instance
        self.cwd = cwd
        self.process: subprocess.Popen[bytes] | None = None

    def port(self, serial: int = 0) -> int:
        return 5760 + 10 * self.instance + (0 if serial == 0 else serial + 1)

    def start(self, wipe: bool) -> None:
        args = [
            os.environ["ARDUPILOT_SITL"],
            "--model",
            "+",
            "--speedup",
            "1",
            "--sysid",
            str(SYSID),
            "--defaults",
            os.environ["ARDUPILOT_DEFAULTS"],
            f"-I{self.instance}",
            "--home",
            HOME,
        ] + (["--wipe"] if wipe else [])
        log = (self.cwd / "arducopter.log").open("ab")
        self.process = subprocess.Popen(
            args, cwd=self.cwd, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT
        )
        log.close()

    def kill(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.send_signal(signal.SIGKILL)
            self.process.wait(timeout=10)
        self.process = None

    def restart(self) -> None:
        self.kill()
        self.start(wipe=False)

    def stop(self) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
            try:
                self.process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.kill()
        self.process = None


@pytest.fixture
def arducopter(tmp_path: Path) -> Iterator[Callable[[int], ArduCopter]]:
    started: list[ArduCopter] = []

    def start(instance: int) -> ArduCopter:
        vehicle = ArduCopter(instance, tmp_path / f"i{instance}")
        vehicle.cwd.mkdir()
        vehicle.start(wipe=True)
        started.append(vehicle)
        return vehicle

    yield start
    for vehicle in started:
        vehicle.stop()


@pytest.fixture(scope="module")
def items() -> tuple[MissionItem, ...]:
    scenario = load_scenario(ROOT / "tests" / "data" / "small.toml")
    problem = scenario.problem
    problem = replace(
        problem, sensors=tuple(replace(s, data=s.data * 200) for s in problem.sensors)
    )
    missions = build_missions(
        plan(planning_problem(replace(scenario, problem=problem), FIRMWARE), "ftpm"),
        problem,
        scenario.frame,
        FIRMWARE,
    ).missions
    return missions[0].items


def open_link(port: int, stack: list[Connection]) -> Connection:
    connection = Connection(LinkUrl.parse(f"tcp:127.0.0.1:{port}"))
    stack.append(connection)
    wait_heartbeat(connection.vehicle(SYSID), 30.0)
    return connection


def holds(connection: Connection, ours: Sequence[MissionItem]) -> bool:
    return not differences(ours, download(connection.vehicle(SYSID)), FIRMWARE)


class SlowStation(threading.Thread):
    """A second ground station (sysid 254) on SERIAL1 uploading ``items`` slowly: each request
    answered after ``pace_s``, so that its transfer is in progress for seconds."""

    def __init__(self, port: int, items: Sequence[MissionItem], pace_s: float) -> None:
        super().__init__(daemon=True)
        os.environ.setdefault("MAVLINK20", "1")
        from pymavlink import mavutil

        self.link = mavutil.mavlink_connection(
            f"tcp:127.0.0.1:{port}", source_system=254, source_component=190
        )
        self.items = list(items)
        self.pace_s = pace_s
        self.asked = threading.Event()
        self.result: int | None = None

    def run(self) -> None:
        self.link.wait_heartbeat(timeout=30)
        mav = self.link.mav
        mav.mission_count_send(SYSID, 1, len(self.items), 0)
        deadline = time.monotonic() + 40
        while time.monotonic() < deadline:
            m = self.link.recv_match(
                type=["MISSION_REQUEST", "MISSION_REQUEST_INT", "MISSION_ACK"],
                blocking=True,
                timeout=1.0,
            )
            if m is None or getattr(m, "target_system", 254) != 254:
                continue
            if m.get_type() == "MISSION_ACK":
                if not self.asked.is_set() and int(m.type) != 0:
                    # Refused before any request (ArduPilot's NO_SPACE just after boot):
                    # ask again, as a ground station would.
                    time.sleep(1.0)
                    mav.mission_count_send(SYSID, 1, len(self.items), 0)
                    continue
                self.result = int(m.type)
                return
            self.asked.set()
            time.sleep(self.pace_s)
            item = self.items[int(m.seq)]
            mav.send(encoder.mission_item_int_encode(SYSID, 1, *item.wire()))

    def close(self) -> None:
        self.link.close()


def test_second_ground_station_uploading_at_the_same_time(
    arducopter: Callable[[int], ArduCopter],
    items: tuple[MissionItem, ...],
) -> None:
    vehicle = arducopter(8)
    links: list[Connection] = []
    theirs = [replace(i, z=i.z + 7.0) if i.seq > 0 else i for i in items]
    try:
        ours = open_link(vehicle.port(0), links)
        other = SlowStation(vehicle.port(1), theirs, pace_s=0.4)
        other.start()
        assert other.asked.wait(30), "the vehicle never asked the other station for an item"

        try:
            result: TransferResult | MissionTransferError = put_mission(
                ours.vehicle(SYSID), items, FIRMWARE
            )
        except MissionTransferError as error:
            result = error
        other.join(40)
        other.close()

        # The other's transfer lasts seconds and ours began inside it: ArduPilot answers
        # DENIED to a count from another system while it receives. What we said matches
        # what it then holds: theirs, not ours.
        assert isinstance(result, MissionTransferError), result
        assert result.sysid == SYSID and str(result).startswith(f"vehicle {SYSID}: ")
        assert (result.kind, result.ack) == (Failure.CONTENDED, "DENIED")
        assert "another ground station" in str(result)
        assert other.result == 0  # theirs was accepted
        assert not holds(ours, items) and holds(ours, theirs)
        # Once the other station is done, ours goes in, verified.
        assert put_mission(ours.vehicle(SYSID), items, FIRMWARE).items == len(items)
        assert holds(ours, items)
    finally:
        for link in links:
            link.close()


def test_autopilot_restarted_during_our_transfer(
    arducopter: Callable[[int], ArduCopter],
    items: tuple[MissionItem, ...],
    capfd: pytest.CaptureFixture[str],
    caplog: pytest.LogCaptureFixture,
) -> None:
    vehicle = arducopter(9)
    links: list[Connection] = []
    caplog.set_level("WARNING", logger="ftpgcs.link.connection")
    try:
        ours = open_link(vehicle.port(0), links)
        # An old mission on board, so that a half-done upload would show as a mix.
        old = [replace(i, z=i.z + 3.0) if i.seq > 0 else i for i in items]
        put_mission(ours.vehicle(SYSID), old, FIRMWARE)
        restarted: list[float] = []

        def restart_at_item_3(done: int, _total: int) -> None:
            if done == 3 and not restarted:
                vehicle.restart()  # killed mid-transfer, started again on the same port
                restarted.append(time.monotonic())

        start = time.monotonic()
        try:
            result: TransferResult | MissionTransferError = put_mission(
                ours.vehicle(SYSID), items, FIRMWARE, progress=restart_at_item_3
            )
        except MissionTransferError as error:
            result = error

        assert restarted, "the autopilot was not restarted during the transfer"
        assert time.monotonic() - start < 60
        wait_heartbeat(ours.vehicle(SYSID), 30.0)
        if isinstance(result, MissionTransferError):
            assert result.sysid == SYSID and str(result).startswith(f"vehicle {SYSID}: ")
            assert not holds(ours, items)  # an error, and indeed not ours on board
        else:
            assert result.attempts >= 2
            assert holds(ours, items)  # reported verified: it is what it holds
        # The restart, said in our words (once down, once up), and none of pymavlink's
        # "EOF on TCP socket" / "Attempting reconnect" / "... sleeping" on the terminal.
        url = f"tcp:127.0.0.1:{vehicle.port(0)}"
        said = [r.getMessage() for r in caplog.records if r.name == "ftpgcs.link.connection"]
        assert said == [f"{url}: link lost, reconnecting", f"{url}: link back"], said
        terminal = "".join(capfd.readouterr())
        for chatter in ("EOF on TCP", "Attempting reconnect", "sleeping", "Connection reset"):
            assert chatter not in terminal, terminal
    finally:
        for link in links:
            link.close()
