"""MAVLink connections from URLs: the one module that opens pymavlink's links.

A connection has one reader thread that sorts every message by its source system into that
vehicle's queue (only the autopilot component, compid 1, is kept for the protocol), writes
every message it hears to an optional .tlog, and a thread that sends our GCS HEARTBEAT at
1 Hz from the start: a vehicle listening on UDP only learns where we are from our first
packet, so waiting for its heartbeat before sending anything could wait forever.

With a signing key every message sent is signed, and a message not signed with the key is
ignored and counted per system (``signing_counts``). SETUP_SIGNING carries a key in clear: it
is never written to the .tlog nor handed to anyone, in either direction.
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
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, BinaryIO

from ftpgcs.errors import InputError, LinkError
from ftpgcs.link.signing import (
    ANSWERS,
    SETUP_SIGNING,
    SigningCounts,
    SigningKey,
    next_link_id,
    signing_timestamp,
)
from ftpgcs.link.transport import AUTOPILOT_COMPID, GCS_COMPID, GCS_SYSID, Message, encoder, mavlink

SCHEMES = ("udpin", "udpout", "udp", "tcp", "serial")
_INBOX_SIZE = 10_000
_MAVLINK2_MAGIC = 0xFD
_IFLAG_SIGNED = 0x01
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
        signing: SigningKey | None = None,
        accept_unsigned: bool = False,
    ) -> None:
        """``signing``: sign everything sent with this key and ignore what is not signed with
        it, unless ``accept_unsigned`` (set up a vehicle that has no key yet)."""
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
        self.signing = signing
        self._accept_unsigned = accept_unsigned
        self._unverified = False  # set by pymavlink, on the reader thread, per message
        self._counts: dict[int, SigningCounts] = {}
        if signing is not None:
            self._setup_signing(signing)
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

    # -- signing ----------------------------------------------------------------------------

    def _setup_signing(self, key: SigningKey) -> None:
        mav = self._conn.mav
        self._conn.setup_signing(
            key.secret,
            sign_outgoing=True,
            allow_unsigned_callback=self._unsigned,
            initial_timestamp=signing_timestamp(),
            link_id=next_link_id(),
        )
        check = mav.check_signature

        def locked_check(msgbuf: bytearray, sysid: int, compid: int) -> bool:
            # pymavlink raises its timestamp to every one it verifies (reader thread) and
            # counts it up on every signed send (our senders), unlocked: a lost update would
            # send one timestamp twice, and the vehicle ignores the second as a replay.
            with self._send_lock:
                return bool(check(msgbuf, sysid, compid))

        mav.check_signature = locked_check

    def _unsigned(self, _mav: object, _msgid: int) -> bool:
        # pymavlink asks for every unsigned or wrongly signed message once a key is set.
        self._unverified = True
        return self._accept_unsigned

    def accept_unsigned(self, accept: bool) -> None:
        """Take (True) or ignore (False) messages not signed with our key from now on."""
        self._accept_unsigned = accept

    def signing_timestamp(self) -> int:
        """The signing timestamp our next message carries (0 without a key)."""
        with self._send_lock:
            return int(self._conn.mav.signing.timestamp)

    def signing_counts(self) -> dict[int, SigningCounts]:
        """Per system id: what signing made of its messages so far."""
        with self._queues_lock:
            return dict(self._counts)

    def _count(self, sysid: int, **more: int) -> None:
        with self._queues_lock:
            old = self._counts.get(sysid, SigningCounts())
            self._counts[sysid] = replace(
                old, **{name: getattr(old, name) + n for name, n in more.items()}
            )

    def _count_ignored(self, frame: bytes) -> None:
        if len(frame) < 7:
            return
        if frame[0] == _MAVLINK2_MAGIC:
            signed = bool(frame[2] & _IFLAG_SIGNED)
            self._count(frame[5], **{"bad_signature" if signed else "unsigned": 1})
        else:  # MAVLink 1 cannot be signed
            self._count(frame[3], unsigned=1)

    def _count_taken(self, message: Message, unverified: bool) -> None:
        sysid = message.get_srcSystem()
        kind = message.get_type()
        signed = bool(message.get_header().incompat_flags & _IFLAG_SIGNED)
        more = {"heartbeats": int(kind == "HEARTBEAT"), "answers": int(kind in ANSWERS)}
        if self.signing is None:
            more["unchecked_signed"] = int(signed)
        elif unverified:  # taken while a setup accepts messages without our signature
            more["bad_signature" if signed else "unsigned"] = 1
        else:
            more["verified"] = 1
        self._count(sysid, **more)

    # -- sending ----------------------------------------------------------------------------

    def send(self, message: Message) -> None:
        self._send(message, signed=True)

    def send_unsigned(self, message: Message) -> None:
        """Send one message without a signature, even on a signed link (to probe a vehicle)."""
        self._send(message, signed=False)

    def _send(self, message: Message, *, signed: bool) -> None:
        if self._closed:
            raise LinkError(f"{self.url}: the link is closed")
        signing = self._conn.mav.signing
        with self._send_lock:
            sign = signing.sign_outgoing
            signing.sign_outgoing = sign and signed
            try:
                self._conn.mav.send(message)
            except OSError as error:
                raise LinkError(f"{self.url}: send failed: {error}") from None
            finally:
                signing.sign_outgoing = sign
        if self._tlog is not None and message.get_type() != SETUP_SIGNING:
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
            unverified, self._unverified = self._unverified, False
            if message is None:
                continue
            kind = message.get_type()
            if kind == "BAD_DATA":
                if unverified:  # ignored for its signature: say from whom
                    self._count_ignored(bytes(message.data))
                continue
            if kind == SETUP_SIGNING:
                continue  # someone else's key, in clear: never logged, never passed on
            if self.signing is not None and kind.startswith("UNKNOWN"):
                # pymavlink hands back messages of ids it does not know before it checks
                # their signature: unverified, so ignored.
                continue
            self._count_taken(message, unverified)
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
