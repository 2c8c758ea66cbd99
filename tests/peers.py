"""Independent implementations that read our files: pymavlink's loader and MAVSDK's importers.

MAVSDK's MissionRaw needs a System; offline, a raw:// connection fed one HEARTBEAT gives one
without a socket. A generic autopilot (MAV_AUTOPILOT 0) makes its WPL importer read one item
per line, without the extra home item it adds for an ArduPilot target.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass
from pathlib import Path

from mavsdk import ComponentType, Configuration, Mavsdk, log_subscribe
from mavsdk.plugins.mission_raw import MissionRaw
from pymavlink import mavwp
from pymavlink.dialects.v20 import common as mavlink2

MAV_AUTOPILOT_GENERIC = 0
MAV_AUTOPILOT_ARDUPILOTMEGA = 3


@dataclass(frozen=True)
class PeerItem:
    """An item as a peer parsed it, in MISSION_ITEM_INT terms."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    params: tuple[float, float, float, float]
    x: int
    y: int
    z: float


@contextmanager
def offline_mission_raw(autopilot: int = MAV_AUTOPILOT_GENERIC) -> Iterator[MissionRaw]:
    log_subscribe(lambda *args: True)  # MAVSDK logs to the console otherwise
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        m.add_any_connection("raw://")
        m.subscribe_raw_bytes_to_be_sent(lambda data: None)
        mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
        m.pass_received_raw_bytes(mav.heartbeat_encode(2, autopilot, 0, 0, 4).pack(mav))
        system = m.first_autopilot(2.0)
        assert system is not None
        yield MissionRaw(system)
    finally:
        m.destroy()


def _from_mavsdk(items: list) -> list[PeerItem]:  # type: ignore[type-arg]
    return [
        PeerItem(
            i.seq,
            i.frame,
            i.command,
            i.current,
            i.autocontinue,
            (i.param1, i.param2, i.param3, i.param4),
            i.x,
            i.y,
            i.z,
        )
        for i in items
    ]


def mavsdk_waypoints(path: Path, autopilot: int = MAV_AUTOPILOT_GENERIC) -> list[PeerItem]:
    with offline_mission_raw(autopilot) as mr:
        return _from_mavsdk(mr.import_mission_planner_mission(str(path)).mission_items)


def mavsdk_qgc_plan(path: Path, autopilot: int = MAV_AUTOPILOT_GENERIC) -> list[PeerItem]:
    with offline_mission_raw(autopilot) as mr:
        return _from_mavsdk(mr.import_qgroundcontrol_mission(str(path)).mission_items)


def pymavlink_waypoints(path: Path) -> list[PeerItem]:
    """pymavlink's MAVWPLoader (float MISSION_ITEMs; lat/lon converted to 1e7 for comparing)."""
    loader = mavwp.MAVWPLoader()
    loader.load(str(path))
    out = []
    for k in range(loader.count()):
        w = loader.wp(k)
        out.append(
            PeerItem(
                w.seq,
                w.frame,
                w.command,
                w.current,
                w.autocontinue,
                (w.param1, w.param2, w.param3, w.param4),
                round(w.x * 1e7),
                round(w.y * 1e7),
                w.z,
            )
        )
    return out


class TcpVehicle:
    """A vehicle on loopback TCP, as ArduPilot SITL serves one: it listens, and sends a
    HEARTBEAT (sysid ``sysid``) ten times a second to the ground station that connected.
    ``go_away()`` closes the connection and stops listening (a vehicle switched off);
    ``come_back()`` listens on the same port again. Use it as a context manager: every
    socket and thread it opened is closed on exit."""

    def __init__(self, sysid: int = 2) -> None:
        import socket
        import threading

        self._socket = socket
        self._mav = mavlink2.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self._listener: socket.socket | None = None
        self._client: socket.socket | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self.port = self._listen(0)
        self._thread = threading.Thread(target=self._serve, name="tcp-vehicle", daemon=True)
        self._thread.start()

    def _listen(self, port: int) -> int:
        s = self._socket
        listener = s.socket(s.AF_INET, s.SOCK_STREAM)
        listener.setsockopt(s.SOL_SOCKET, s.SO_REUSEADDR, 1)
        listener.bind(("127.0.0.1", port))
        listener.listen(1)
        listener.settimeout(0.05)
        with self._lock:
            self._listener = listener
        return int(listener.getsockname()[1])

    def _serve(self) -> None:
        beat = self._mav.heartbeat_encode(2, 3, 1, 0, 4)
        while not self._stop.wait(0.1):
            with self._lock:
                listener, client = self._listener, self._client
            if client is None and listener is not None:
                try:
                    client, _ = listener.accept()
                except OSError:  # the timeout, or closed by go_away
                    continue
                with self._lock:
                    self._client = client
            if client is not None:
                with suppress(OSError):
                    client.sendall(beat.pack(self._mav))

    def go_away(self) -> None:
        with self._lock:
            for sock in (self._client, self._listener):
                if sock is not None:
                    sock.close()
            self._client = self._listener = None

    def come_back(self) -> None:
        self._listen(self.port)

    def __enter__(self) -> TcpVehicle:
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.go_away()
