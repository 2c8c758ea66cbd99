"""MAVLink connections from URLs: the one module that opens pymavlink's links.

A connection has one reader thread that sorts every message by its source system into that
vehicle's queue (only the autopilot component, compid 1, is kept for the protocol), writes
every message it hears to an optional .tlog, and a thread that sends our GCS HEARTBEAT at
1 Hz from the start: a vehicle listening on UDP only learns where we are from our first
packet, so waiting for its heartbeat before sending anything could wait forever.
"""

from __future__ import annotations

import contextlib
import os
import queue
import re
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

from ftpgcs.errors import InputError, LinkError
from ftpgcs.link.transport import AUTOPILOT_COMPID, GCS_COMPID, GCS_SYSID, Message, encoder, mavlink

SCHEMES = ("udpin", "udpout", "udp", "tcp", "serial")
_INBOX_SIZE = 10_000
_HOST_PORT = re.compile(r"^(?P<host>[A-Za-z0-9.\-]+|\[[0-9A-Fa-f:]+\]):(?P<port>\d+)$")


@dataclass(frozen=True)
class LinkUrl:
    """``udpin:HOST:PORT`` (listen), ``udpout:HOST:PORT`` (send first), ``udp:`` (= udpin),
    ``tcp:HOST:PORT`` (connect), ``serial:/dev/X:BAUD``.

    >>> LinkUrl.parse("udpout:127.0.0.1:14550").device
    'udpout:127.0.0.1:14550'
    >>> LinkUrl.parse("serial:/dev/ttyUSB0:57600").baud
    57600
    """

    scheme: str
    host: str = ""
    port: int = 0
    path: str = ""
    baud: int = 0

    @classmethod
    def parse(cls, text: str) -> LinkUrl:
        scheme, sep, rest = text.partition(":")
        if not sep or scheme not in SCHEMES:
            raise InputError(
                f"link URL {text!r}: expected one of {', '.join(s + ':' for s in SCHEMES)} "
                "followed by HOST:PORT (or /dev/X:BAUD for serial)"
            )
        if scheme == "serial":
            path, sep, baud = rest.rpartition(":")
            if not sep or not path or not baud.isdigit() or int(baud) <= 0:
                raise InputError(f"link URL {text!r}: expected serial:/dev/X:BAUD")
            return cls("serial", path=path, baud=int(baud))
        match = _HOST_PORT.match(rest)
        if match is None:
            raise InputError(f"link URL {text!r}: expected {scheme}:HOST:PORT")
        port = int(match["port"])
        if not 0 < port < 65536:
            raise InputError(f"link URL {text!r}: port {port} is not in 1..65535")
        return cls("udpin" if scheme == "udp" else scheme, host=match["host"], port=port)

    @property
    def device(self) -> str:
        """The string pymavlink's mavlink_connection takes."""
        if self.scheme == "serial":
            return self.path
        return f"{self.scheme}:{self.host}:{self.port}"

    def __str__(self) -> str:
        if self.scheme == "serial":
            return f"serial:{self.path}:{self.baud}"
        return self.device


def _mavutil() -> Any:
    # pymavlink picks MAVLink 1 or 2 from the environment when mavutil is first imported;
    # mission types and the fields we read need 2. Kept here, in the one adapter module.
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    return mavutil


class TlogWriter:
    """The standard .tlog: per message, an 8-byte big-endian microsecond time, then its bytes."""

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self._file: BinaryIO = path.open("ab")
        self._lock = threading.Lock()

    def write(self, message: Message, when_s: float | None = None) -> None:
        stamp = int((time.time() if when_s is None else when_s) * 1e6)
        data = message.get_msgbuf()
        with self._lock:
            self._file.write(struct.pack(">Q", stamp) + bytes(data))

    def flush(self) -> None:
        with self._lock:
            if not self._file.closed:
                self._file.flush()

    def close(self) -> None:
        with self._lock:
            self._file.close()


class Connection:
    """One open MAVLink link, possibly carrying several vehicles told apart by system id."""

    def __init__(
        self,
        url: LinkUrl | str,
        *,
        tlog: Path | None = None,
        heartbeat_hz: float = 1.0,
        connect_timeout_s: float = 10.0,
    ) -> None:
        mavutil = _mavutil()
        url = LinkUrl.parse(url) if isinstance(url, str) else url
        self.url = url
        try:
            kwargs: dict[str, Any] = {
                "source_system": GCS_SYSID,
                "source_component": GCS_COMPID,
                "dialect": "ardupilotmega",
                "autoreconnect": url.scheme == "tcp",
            }
            if url.scheme == "serial":
                kwargs["baud"] = url.baud
            if url.scheme == "tcp":
                kwargs["retries"] = max(1, int(connect_timeout_s))
            self._conn = mavutil.mavlink_connection(url.device, **kwargs)
        except Exception as error:  # pymavlink raises bare OSErrors and SerialExceptions
            raise LinkError(f"{url}: cannot open: {error}") from None
        self._send_lock = threading.Lock()
        self._queues: dict[int, queue.Queue[Message]] = {}
        self._queues_lock = threading.Lock()
        self._heard: set[int] = set()
        self._listeners: list[Callable[[Message], None]] = []
        self._tlog = TlogWriter(tlog) if tlog is not None else None
        self._stop = threading.Event()
        self._closed = False
        self._reader = threading.Thread(target=self._read, name=f"mavlink-read {url}", daemon=True)
        self._reader.start()
        self._beat = threading.Thread(
            target=self._heartbeat, args=(heartbeat_hz,), name="gcs-heartbeat", daemon=True
        )
        self._beat.start()

    # -- sending ----------------------------------------------------------------------------

    def send(self, message: Message) -> None:
        if self._closed:
            raise LinkError(f"{self.url}: the link is closed")
        with self._send_lock:
            try:
                self._conn.mav.send(message)
            except OSError as error:
                raise LinkError(f"{self.url}: send failed: {error}") from None
        if self._tlog is not None:
            self._tlog.write(message)

    def _heartbeat(self, hz: float) -> None:
        while not self._stop.is_set():
            beat = encoder.heartbeat_encode(
                mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE
            )
            # A UDP link that no one listens to yet can fail to send: keep announcing.
            with contextlib.suppress(LinkError):
                self.send(beat)
            self._stop.wait(1.0 / hz)

    # -- receiving --------------------------------------------------------------------------

    def _read(self) -> None:
        while not self._stop.is_set():
            try:
                message = self._conn.recv_match(blocking=True, timeout=0.2)
            except Exception:  # a closed socket during shutdown, a serial unplugged
                if self._stop.is_set():
                    return
                time.sleep(0.05)
                continue
            if message is None or message.get_type() == "BAD_DATA":
                continue
            if self._tlog is not None:
                self._tlog.write(message)
            for listener in list(self._listeners):
                listener(message)
            if message.get_srcComponent() != AUTOPILOT_COMPID:
                continue
            sysid = message.get_srcSystem()
            with self._queues_lock:
                self._heard.add(sysid)
                inbox = self._queues.get(sysid)
            if inbox is None:
                continue  # a system nobody asked for: heard, not kept
            while True:
                try:
                    inbox.put_nowait(message)
                    break
                except queue.Full:
                    # Nobody is reading this vehicle just now: keep the newest messages.
                    with contextlib.suppress(queue.Empty):
                        inbox.get_nowait()

    def _queue(self, sysid: int) -> queue.Queue[Message]:
        with self._queues_lock:
            q = self._queues.get(sysid)
            if q is None:
                q = self._queues[sysid] = queue.Queue(maxsize=_INBOX_SIZE)
            return q

    def add_listener(self, listener: Callable[[Message], None]) -> None:
        """Call ``listener`` with every message heard, from any system (on the reader thread)."""
        self._listeners.append(listener)

    def vehicle(self, sysid: int) -> VehicleLink:
        """The link to the autopilot of ``sysid`` on this connection."""
        return VehicleLink(self, sysid, self._queue(sysid))

    def heard_systems(self) -> list[int]:
        """System ids whose autopilot has been heard on this link."""
        with self._queues_lock:
            return sorted(self._heard)

    def close(self) -> None:
        if self._closed:
            return
        self._stop.set()
        self._beat.join(timeout=2.0)
        self._closed = True
        self._reader.join(timeout=2.0)
        with contextlib.suppress(Exception):
            self._conn.close()
        if self._tlog is not None:
            self._tlog.close()

    def __enter__(self) -> Connection:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class VehicleLink:
    """A Link to one autopilot (sysid, compid 1) over a shared Connection."""

    def __init__(self, connection: Connection, sysid: int, inbox: queue.Queue[Message]) -> None:
        self.connection = connection
        self.sysid = sysid
        self._inbox = inbox

    def send(self, message: Message) -> None:
        self.connection.send(message)

    def recv(self, timeout_s: float) -> Message | None:
        try:
            return self._inbox.get(timeout=max(timeout_s, 0.0))
        except queue.Empty:
            return None
