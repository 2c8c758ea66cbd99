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
import logging
import os
import queue
import re
import socket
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
REDIAL_S = 1.0
"""Between two attempts to reach a TCP peer that is not (or no longer) listening."""
log = logging.getLogger(__name__)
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


def _open(url: LinkUrl, connect_timeout_s: float) -> Any:
    """pymavlink's link for ``url``; a TCP peer is dialled again every REDIAL_S for up to
    ``connect_timeout_s`` (it may still be starting), each failure logged, none printed."""
    mavutil = _mavutil()
    kwargs: dict[str, Any] = {
        "source_system": GCS_SYSID,
        "source_component": GCS_COMPID,
        "dialect": "ardupilotmega",
    }
    if url.scheme == "serial":
        kwargs["baud"] = url.baud
    if url.scheme == "tcp":
        # One attempt per call: pymavlink prints "<error> sleeping" to stdout between the
        # attempts of its own loop (mavtcp.do_connect), and that loop is replaced here.
        kwargs["retries"] = 1
    deadline = time.monotonic() + connect_timeout_s
    while True:
        try:
            return mavutil.mavlink_connection(url.device, **kwargs)
        except Exception as error:  # pymavlink raises bare OSErrors and SerialExceptions
            if url.scheme != "tcp" or time.monotonic() + REDIAL_S > deadline:
                raise LinkError(f"{url}: cannot open: {error}") from None
            log.debug("%s: cannot connect yet (%s); trying again", url, error)
            time.sleep(REDIAL_S)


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


@dataclass(frozen=True)
class LinkChange:
    """A link that went down (and is being redialled) or came back."""

    url: LinkUrl
    up: bool
    """False: lost, reconnecting; True: back."""
    reason: str = ""
    """What the socket said, for the log."""

    def describe(self, who: str | None = None) -> str:
        """One line in our words, naming ``who`` (a vehicle) or else the URL.

        >>> LinkChange(LinkUrl.parse("tcp:127.0.0.1:5770"), up=False).describe("vehicle 2")
        'vehicle 2: link lost, reconnecting'
        """
        name = who if who is not None else str(self.url)
        return f"{name}: link back" if self.up else f"{name}: link lost, reconnecting"


LinkChangeHook = Callable[[LinkChange], None]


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
        on_change: LinkChangeHook | None = None,
    ) -> None:
        """``signing``: sign everything sent with this key and ignore what is not signed with
        it, unless ``accept_unsigned`` (set up a vehicle that has no key yet).

        ``on_change`` is told, once per change, when a TCP link is lost (and is being
        redialled) and when it is back (on the reader thread); without it, each change is
        one warning on this module's logger. pymavlink's own chatter about it never reaches
        stdout: every failed redial goes to the log (debug).
        """
        url = LinkUrl.parse(url) if isinstance(url, str) else url
        self.url = url
        self._on_change = on_change
        self._conn = _open(url, connect_timeout_s)
        self._up = True
        self._redial_lock = threading.Lock()
        self._next_dial_s = 0.0
        if url.scheme == "tcp":
            self._own_tcp_reconnects()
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

    # -- a TCP peer that goes away ---------------------------------------------------------

    def _own_tcp_reconnects(self) -> None:
        # pymavlink's TCP link prints to stdout when its peer goes away ("EOF on TCP socket",
        # "Attempting reconnect", "[Errno 111] Connection refused sleeping", every second
        # for as long as it is gone: mavutil.mavtcp.handle_eof, reconnect, do_connect), in
        # the middle of whatever the terminal shows, and redials from whichever thread
        # happens to read or write. Its three hooks are replaced on this one link: the
        # loss is said once (``on_change``), the redials are logged, and only the reader
        # thread redials, once per REDIAL_S.
        self._conn.handle_eof = self._tcp_lost
        self._conn.handle_disconnect = self._tcp_lost
        self._conn.reconnect = self._tcp_redial

    def _tcp_lost(self) -> None:
        with self._redial_lock:
            port, self._conn.port, self._conn.fd = self._conn.port, None, None
        if port is not None:
            with contextlib.suppress(OSError):
                port.close()
        self._changed(False, "the peer closed the connection")

    def _tcp_redial(self) -> None:
        if threading.current_thread() is not getattr(self, "_reader", None):
            return  # a sender: its message is dropped, as on any link that is down
        wait_s = self._next_dial_s - time.monotonic()
        if wait_s > 0 and self._stop.wait(wait_s):
            return
        self._next_dial_s = time.monotonic() + REDIAL_S
        address = (self.url.host.strip("[]"), self.url.port)
        try:
            peer = socket.create_connection(address, timeout=REDIAL_S)
        except OSError as error:
            log.debug("%s: reconnect failed: %s", self.url, error)
            self._changed(False, str(error))
            raise
        peer.setblocking(False)
        peer.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        with self._redial_lock:
            self._conn.port, self._conn.fd = peer, peer.fileno()
        self._changed(True, "reconnected")

    def _changed(self, up: bool, reason: str) -> None:
        with self._redial_lock:  # a sender and the reader can both see the loss
            if up == self._up:
                return
            self._up = up
        change = LinkChange(self.url, up, reason)
        log.debug("%s: %s (%s)", self.url, "up" if up else "down", reason)
        if self._on_change is None:
            log.warning("%s", change.describe())
            return
        try:
            self._on_change(change)
        except Exception:  # a hook that fails must not take the link down
            log.exception("%s: link change hook failed", self.url)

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


def wait_for_vehicle(connection: Connection, sysid: int | None, timeout_s: float) -> int:
    """The system id to talk to: ``sysid`` once heard, or the one autopilot heard on the link."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        heard = connection.heard_systems()
        if sysid is not None and sysid in heard:
            return sysid
        if sysid is None and heard:
            time.sleep(min(1.0, max(deadline - time.monotonic(), 0.0)))  # others may answer
            heard = connection.heard_systems()
            if len(heard) > 1:
                listed = ", ".join(str(s) for s in heard)
                raise InputError(
                    f"{connection.url}: several vehicles heard (sysid {listed}): give --sysid"
                )
            return heard[0]
        time.sleep(0.05)
    what = f"sysid {sysid}" if sysid is not None else "any autopilot"
    raise LinkError(f"{connection.url}: no HEARTBEAT from {what} within {timeout_s:g} s")
