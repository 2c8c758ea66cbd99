"""A signing simulated vehicle's UDP port: MAVLink 2 signatures checked and made around MAVSDK.

MAVSDK has no MAVLink 2 signing, and its interceptors see decoded messages, not signatures.
So a signing vehicle runs MAVSDK on a ``raw://`` connection and owns its UDP port
(``SigningGate``): what comes in is checked with pymavlink against the key and passed on to
MAVSDK with the signature taken off, what MAVSDK sends goes out signed. As on ArduPilot's
SERIAL1 and up, unsigned and wrongly signed messages are ignored (RADIO_STATUS and RADIO
excepted) and counted (``SigningState.ignored``), and a signed SETUP_SIGNING replaces the key.
"""

from __future__ import annotations

import contextlib
import hashlib
import select
import socket
import struct
import threading
from dataclasses import dataclass, field
from typing import Protocol

from ftpgcs.link.signing import SigningKey, signing_timestamp

_IFLAG_SIGNED = 0x01
_SIGNATURE_LEN = 13
_UNSIGNED_ACCEPTED = frozenset({109, 166})  # RADIO_STATUS, RADIO: ArduPilot takes them unsigned
_crc_extras: dict[int, int] = {}


@dataclass
class SigningState:
    """A vehicle's signing: its key, the floor of its timestamps, and what it ignored.

    The vehicle owns it (it outlives the links, over reboots); the gate reads the key, counts
    what it ignores and installs what a signed SETUP_SIGNING brings.
    """

    key: SigningKey | None
    """The MAVLink 2 key it requires and signs with (None: it neither signs nor checks)."""
    timestamp: int = field(default_factory=signing_timestamp)
    ignored: int = 0
    """Messages ignored as unsigned or not signed with the key (replays included)."""

    def install(self, secret: bytes, initial_timestamp: int) -> None:
        """SETUP_SIGNING (signed with the current key: the gate checked it); kept over reboots."""
        if any(secret):
            self.key = SigningKey(secret, "SETUP_SIGNING")
            self.timestamp = max(self.timestamp, int(initial_timestamp))


class RawConnection(Protocol):
    """The two calls of MAVSDK's ``raw://`` connection that the gate uses."""

    def subscribe_raw_bytes_to_be_sent(self, callback: object) -> object: ...

    def pass_received_raw_bytes(self, data: bytes) -> object: ...


def _crc_extra(frame: bytes) -> int | None:
    """The CRC_EXTRA of a MAVLink 2 frame's message id: pymavlink's, or found from its CRC."""
    msgid = frame[7] | frame[8] << 8 | frame[9] << 16
    if msgid not in _crc_extras:
        from pymavlink.dialects.v20 import ardupilotmega as dialect

        known = dialect.mavlink_map.get(msgid)
        if known is not None:
            _crc_extras[msgid] = int(known.crc_extra)
        else:  # an id pymavlink does not know: the one extra byte that gives the frame's CRC
            (crc,) = struct.unpack("<H", frame[-2:])
            for extra in range(256):
                check = dialect.x25crc(frame[1:-2])
                check.accumulate(bytes([extra]))
                if check.crc == crc:
                    _crc_extras[msgid] = extra
                    break
    return _crc_extras.get(msgid)


def _with_flags(frame: bytes, signed: bool) -> bytes | None:
    """An unsigned MAVLink 2 frame with the signed flag set or cleared and its CRC redone."""
    from pymavlink.dialects.v20 import ardupilotmega as dialect

    extra = _crc_extra(frame)
    if extra is None:
        return None
    buf = bytearray(frame)
    buf[2] = (buf[2] | _IFLAG_SIGNED) if signed else (buf[2] & ~_IFLAG_SIGNED)
    check = dialect.x25crc(buf[1:-2])
    check.accumulate(bytes([extra]))
    buf[-2:] = struct.pack("<H", check.crc)
    return bytes(buf)


class SigningGate:
    """A signing vehicle's UDP port, between the ground station and MAVSDK's raw connection.

    ``url`` is the vehicle's link in MAVSDK's spelling (``udpin://HOST:PORT`` or udpout).
    """

    LINK_ID = 1  # ArduPilot signs with its channel number; ours is its SERIAL1

    def __init__(self, url: str, sysid: int, signing: SigningState, mavsdk: RawConnection) -> None:
        from pymavlink.dialects.v20 import ardupilotmega as dialect

        self._sysid = sysid
        self._signing = signing
        self._mavsdk = mavsdk
        scheme, _, rest = url.partition("://")
        host, _, port = rest.rpartition(":")
        self._sock = socket.socket(
            socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_DGRAM
        )
        self._peer: tuple[str, int] | None = None
        self._listening = scheme == "udpin"
        if self._listening:
            self._sock.bind((host, int(port)))
        else:
            self._peer = (host, int(port))
        self._lock = threading.Lock()
        self._unverified = False
        self._parser = dialect.MAVLink(None)
        self._parser.robust_parsing = True
        self._parser.signing.allow_unsigned_callback = self._unsigned
        # Now, not the boot's: after a reboot our timestamps must still go up.
        self._parser.signing.timestamp = signing_timestamp()
        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=self._receive, name=f"sim-signing-{sysid}", daemon=True
        )

    def start(self) -> None:
        self._mavsdk.subscribe_raw_bytes_to_be_sent(self._send)
        self._thread.start()

    def close(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=2.0)
        self._sock.close()

    def _unsigned(self, _mav: object, msgid: int) -> bool:
        self._unverified = msgid not in _UNSIGNED_ACCEPTED
        return not self._unverified

    def _keyed(self) -> None:
        """Our parser checks against the vehicle's key of the moment (SETUP_SIGNING moves it)."""
        key = self._signing.key
        signing = self._parser.signing
        if key is not None and signing.secret_key != key.secret:
            signing.secret_key = key.secret
            signing.link_id = self.LINK_ID
            signing.timestamp = max(signing.timestamp, self._signing.timestamp)

    def _send(self, frame: bytes) -> None:
        """MAVSDK's outgoing frame, signed (MAVSDK's I/O thread)."""
        peer = self._peer
        if peer is None or len(frame) < 12 or frame[0] != 0xFD:
            return  # nobody to send to yet; MAVSDK speaks MAVLink 2 only
        with self._lock:
            self._keyed()
            signing = self._parser.signing
            buf = _with_flags(frame, signed=True)
            if buf is None or signing.secret_key is None:
                return
            buf += struct.pack("<BQ", signing.link_id, signing.timestamp)[:7]
            signing.timestamp += 1
            buf += hashlib.sha256(signing.secret_key + buf).digest()[:6]
        with contextlib.suppress(OSError):
            self._sock.sendto(buf, peer)

    def _receive(self) -> None:
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([self._sock], [], [], 0.1)
                if not ready:
                    continue
                data, source = self._sock.recvfrom(65536)
            except OSError:
                return
            if self._listening:
                self._peer = source  # as MAVSDK's udpin does: answer where it came from
            for frame in self._verified(data):
                self._mavsdk.pass_received_raw_bytes(frame)

    def _verified(self, data: bytes) -> list[bytes]:
        """The frames of a datagram that pass the signature check, as MAVSDK takes them."""
        frames: list[bytes] = []
        with self._lock:
            self._keyed()
            for message in self._parser.parse_buffer(data) or []:
                unverified, self._unverified = self._unverified, False
                kind = message.get_type()
                if kind == "BAD_DATA":
                    if unverified:
                        self._signing.ignored += 1
                    continue
                if kind.startswith("UNKNOWN"):
                    continue  # pymavlink does not check these: unverified
                if kind == "SETUP_SIGNING":
                    if message.target_system in (0, self._sysid):
                        self._signing.install(bytes(message.secret_key), message.initial_timestamp)
                    continue
                raw = bytes(message.get_msgbuf())
                if message.get_signed():
                    stripped = _with_flags(raw[:-_SIGNATURE_LEN], signed=False)
                    if stripped is None:
                        continue
                    raw = stripped
                frames.append(raw)
        return frames
