"""A simulated vehicle's MAVSDK side: its autopilot instance, interceptors and signing gate.

MAVSDK (``mavsdk`` 4.x) runs the autopilot's protocol; what its Python layer does not wrap is
reached through its C library with ctypes here: the JSON message interceptors (which the
vehicle uses to replace or drop some of MAVSDK's messages, see sim/vehicle.py) and the MAV_TYPE
of its configuration.

Signing: MAVSDK has no MAVLink 2 signing, and its interceptors see decoded messages, not
signatures. So a signing vehicle runs MAVSDK on a ``raw://`` connection and owns its UDP port
(``SigningGate``): what comes in is checked with pymavlink against the key and passed on to
MAVSDK with the signature taken off, what MAVSDK sends goes out signed. As on ArduPilot's
SERIAL1 and up, unsigned and wrongly signed messages are ignored (RADIO_STATUS and RADIO
excepted) and counted (``signing_ignored``), and a signed SETUP_SIGNING replaces the key.
"""

from __future__ import annotations

import contextlib
import ctypes
import hashlib
import json
import select
import socket
import struct
import threading
from typing import TYPE_CHECKING, Any

from ftpgcs.errors import InputError
from ftpgcs.link.signing import signing_timestamp
from ftpgcs.sim.kinematics import Flavour

if TYPE_CHECKING:
    from ftpgcs.sim.vehicle import SimVehicle

MAV_TYPE_QUADROTOR = 2


def mavsdk_url(url: str) -> str:
    """``udpin:HOST:PORT`` or ``udpin://HOST:PORT`` (or udpout) in MAVSDK's spelling.

    >>> mavsdk_url("udpin:127.0.0.1:14561")
    'udpin://127.0.0.1:14561'
    """
    scheme, sep, rest = url.partition(":")
    rest = rest.removeprefix("//")
    host, sep2, port = rest.rpartition(":")
    if not sep or not sep2 or scheme not in ("udpin", "udpout") or not port.isdigit():
        raise InputError(f"simulator link {url!r}: expected udpin:HOST:PORT or udpout:HOST:PORT")
    if not 0 < int(port) < 65536:
        raise InputError(f"simulator link {url!r}: port {port} is not in 1..65535")
    return f"{scheme}://{host}:{int(port)}"


def gcs_url(url: str) -> str:
    """Where a ground station reaches a vehicle on ``url`` (our URL spelling).

    >>> gcs_url("udpin://127.0.0.1:14561")
    'udpout:127.0.0.1:14561'
    """
    scheme, _, rest = mavsdk_url(url).partition("://")
    return f"{'udpout' if scheme == 'udpin' else 'udpin'}:{rest}"


def _c_library() -> Any:
    from mavsdk.cmavsdk_loader import _cmavsdk_lib as lib
    from mavsdk.types import InterceptJsonCallback

    # The JSON interceptors of both directions (the C API's names; not in the Python layer).
    for way in ("outgoing", "incoming"):
        subscribe = getattr(lib, f"mavsdk_subscribe_{way}_messages_json")
        subscribe.argtypes = [ctypes.c_void_p, InterceptJsonCallback, ctypes.c_void_p]
        subscribe.restype = ctypes.c_void_p
        unsubscribe = getattr(lib, f"mavsdk_unsubscribe_{way}_messages_json")
        unsubscribe.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        unsubscribe.restype = None
    lib.mavsdk_configuration_set_mav_type.argtypes = [ctypes.c_void_p, ctypes.c_uint8]
    lib.mavsdk_configuration_set_mav_type.restype = None
    return lib


_IFLAG_SIGNED = 0x01
_SIGNATURE_LEN = 13
_UNSIGNED_ACCEPTED = frozenset({109, 166})  # RADIO_STATUS, RADIO: ArduPilot takes them unsigned
_crc_extras: dict[int, int] = {}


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
    """A signing vehicle's UDP port, between the ground station and MAVSDK's raw connection."""

    LINK_ID = 1  # ArduPilot signs with its channel number; ours is its SERIAL1

    def __init__(self, vehicle: SimVehicle, mavsdk: Any) -> None:
        from pymavlink.dialects.v20 import ardupilotmega as dialect

        self._vehicle = vehicle
        self._mavsdk = mavsdk
        scheme, _, rest = vehicle.url.partition("://")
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
            target=self._receive, name=f"sim-signing-{vehicle.sysid}", daemon=True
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
        key = self._vehicle.signing_key
        signing = self._parser.signing
        if key is not None and signing.secret_key != key.secret:
            signing.secret_key = key.secret
            signing.link_id = self.LINK_ID
            signing.timestamp = max(signing.timestamp, self._vehicle._signing_timestamp)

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
                        self._vehicle.signing_ignored += 1
                    continue
                if kind.startswith("UNKNOWN"):
                    continue  # pymavlink does not check these: unverified
                if kind == "SETUP_SIGNING":
                    if message.target_system in (0, self._vehicle.sysid):
                        self._vehicle._install_key(
                            bytes(message.secret_key), message.initial_timestamp
                        )
                    continue
                raw = bytes(message.get_msgbuf())
                if message.get_signed():
                    stripped = _with_flags(raw[:-_SIGNATURE_LEN], signed=False)
                    if stripped is None:
                        continue
                    raw = stripped
                frames.append(raw)
        return frames


class MavsdkLink:
    """One MAVSDK autopilot instance with its plugins, subscriptions and interceptors."""

    def __init__(self, vehicle: SimVehicle) -> None:
        from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk
        from mavsdk.plugins.action_server import ActionServer, AllowableFlightModes
        from mavsdk.plugins.mavlink_direct_server import MavlinkDirectServer
        from mavsdk.plugins.mission_raw_server import MissionRawServer
        from mavsdk.plugins.telemetry_server import TelemetryServer
        from mavsdk.types import InterceptJsonCallback

        self._lib = _c_library()
        config = Configuration.create_with_component_type(ComponentType.AUTOPILOT)
        config.system_id = vehicle.sysid
        self._lib.mavsdk_configuration_set_mav_type(config._handle, MAV_TYPE_QUADROTOR)
        self.mavsdk = Mavsdk(config)
        config.destroy()
        self._out_handle: Any = None
        self._in_handle: Any = None
        self._gate: SigningGate | None = None
        try:
            if vehicle.signing_key is not None:
                self._gate = SigningGate(vehicle, self.mavsdk)
            result = self.mavsdk.add_any_connection("raw://" if self._gate else vehicle.url)
            if result != ConnectionResult.SUCCESS:
                raise InputError(f"simulated vehicle {vehicle.sysid}: {vehicle.url}: {result.name}")
            if self._gate is not None:
                self._gate.start()
            # Keep the ctypes trampolines referenced for as long as they are subscribed.
            self._out_cb = InterceptJsonCallback(vehicle._outgoing)
            self._in_cb = InterceptJsonCallback(vehicle._incoming)
            self._out_handle = self._lib.mavsdk_subscribe_outgoing_messages_json(
                self.mavsdk._handle, self._out_cb, None
            )
            self._in_handle = self._lib.mavsdk_subscribe_incoming_messages_json(
                self.mavsdk._handle, self._in_cb, None
            )
            component = self.mavsdk.server_component()
            self.mission = MissionRawServer(component)
            self.telemetry = TelemetryServer(component)
            self.action = ActionServer(component)
            self.direct = MavlinkDirectServer(component)
            self.action.set_allowable_flight_modes(
                AllowableFlightModes(True, True, True, True, True, True, True)
            )
            self.mission.subscribe_incoming_mission(vehicle._on_mission)
            self.mission.subscribe_current_item_changed(vehicle._on_current_item)
            self.mission.subscribe_clear_all(vehicle._on_clear_all)
            self.action.subscribe_arm_disarm(vehicle._on_arm_disarm)
            self.action.subscribe_takeoff(vehicle._on_takeoff)
            if vehicle.firmware is Flavour.PX4:
                self.action.subscribe_flight_mode_change(vehicle._on_px4_mode)
            for command in vehicle._own_commands:
                self.direct.subscribe_command(command, vehicle._on_command)
        except BaseException:
            self.close()
            raise

    def send(
        self, name: str, sysid: int, fields: dict[str, Any], target: tuple[int, int] = (0, 0)
    ) -> None:
        from mavsdk.plugins.mavlink_direct_server import MavlinkMessage

        with contextlib.suppress(Exception):  # a link being closed under us: the datagram is lost
            self.direct.send_message(
                MavlinkMessage(name, sysid, 1, target[0], target[1], json.dumps(fields))
            )

    def close(self) -> None:
        if self._gate is not None:
            self._gate.close()
        handle = self.mavsdk._handle
        if handle:
            if self._out_handle is not None:
                self._lib.mavsdk_unsubscribe_outgoing_messages_json(handle, self._out_handle)
            if self._in_handle is not None:
                self._lib.mavsdk_unsubscribe_incoming_messages_json(handle, self._in_handle)
        self._out_handle = self._in_handle = None
        self.mavsdk.destroy()


_QUIETED = threading.Lock()
_quieted = False


def quiet_mavsdk() -> None:
    """Silence MAVSDK's console log, once per process: subscribing again frees the callback
    before, which other vehicles' MAVSDK threads may be calling just then (a segfault)."""
    global _quieted
    from mavsdk import log_subscribe

    with _QUIETED:
        if not _quieted:
            log_subscribe(lambda *args: True)  # it logs every connection to the console
            _quieted = True
