"""A simulated vehicle's MAVSDK side: the autopilot instance that the vehicle owns and drives.

MAVSDK (``mavsdk`` 4.x) runs the autopilot's protocol: ``MissionRawServer`` receives, stores
and serves missions and tracks the current item, ``ActionServer`` answers ARM/DISARM,
NAV_TAKEOFF and (PX4 flavour) DO_SET_MODE, ``TelemetryServer`` publishes, and
``MavlinkDirectServer`` sends what we build and takes the commands MAVSDK does not answer.
What its Python layer does not wrap is reached through its C library with ctypes here: the
JSON message interceptors (which the vehicle uses to replace or drop some of MAVSDK's
messages, see sim/filters.py) and the MAV_TYPE of its configuration.

This is the only module that touches MAVSDK's types. The vehicle hands a ``MavsdkLink`` its
``LinkConfig`` and ``LinkHandlers`` (plain callbacks, called with plain values: items, seqs,
flags, a ``CommandRequest``) and drives it through a few methods (send, publish, complete the
item, set what ActionServer may allow); the link never sees the vehicle. A signing vehicle's
link runs on ``raw://`` behind a ``SigningGate`` (sim/signing_gate.py).
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from ftpgcs.errors import InputError
from ftpgcs.sim.kinematics import Item
from ftpgcs.sim.signing_gate import SigningGate, SigningState

MAV_TYPE_QUADROTOR = 2


class JsonMessage(Protocol):
    """A message as MAVSDK's JSON interceptors hand it over (on its I/O threads)."""

    @property
    def message_name(self) -> bytes: ...

    @property
    def fields_json(self) -> bytes: ...

    @property
    def system_id(self) -> int: ...

    @property
    def component_id(self) -> int: ...


@dataclass(frozen=True)
class CommandRequest:
    """A COMMAND_LONG or COMMAND_INT that the vehicle answers itself."""

    name: str
    command: int
    params: tuple[float, ...]
    """param1..param7 (COMMAND_INT: param1..param4, then x, y, z)."""
    system_id: int
    component_id: int


@dataclass(frozen=True)
class TelemetrySample:
    """What the 1 Hz SYS_STATUS, BATTERY_STATUS, EXTENDED_SYS_STATE and GPS_RAW_INT say."""

    voltage_v: float
    remaining: float
    """Battery charge left, 0..1."""
    landed_state: int
    """MAV_LANDED_STATE."""
    time_us: int
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    speed_m_s: float
    heading_deg: float


@dataclass(frozen=True)
class LinkConfig:
    """Who the autopilot is and where its link is."""

    sysid: int
    url: str
    """In MAVSDK's spelling (``mavsdk_url``)."""
    own_commands: frozenset[int]
    """The commands the vehicle takes and answers itself (through MavlinkDirectServer)."""
    flight_modes: bool
    """Whether ActionServer's flight mode changes reach the vehicle (PX4's DO_SET_MODE)."""


@dataclass(frozen=True)
class LinkHandlers:
    """The vehicle's side of the link: what MAVSDK's threads call, with plain values.

    The interceptors (``outgoing``, ``incoming``: True lets the message through) run on
    MAVSDK's I/O threads and must be quick and take no locks; the rest run on its callback
    thread. A mission is handed over only when its upload succeeded and it has mission items.
    """

    outgoing: Callable[[JsonMessage], bool]
    incoming: Callable[[JsonMessage], bool]
    mission: Callable[[list[Item]], None]
    current_item: Callable[[int], None]
    clear_all: Callable[[], None]
    arm_disarm: Callable[[bool, bool], None]
    """(arm, force)."""
    takeoff: Callable[[], None]
    flight_mode: Callable[[int], None]
    """ActionServer's FlightMode number."""
    command: Callable[[CommandRequest], None]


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


class MavsdkLink:
    """One MAVSDK autopilot instance with its plugins, subscriptions and interceptors."""

    def __init__(
        self, config: LinkConfig, handlers: LinkHandlers, signing: SigningState | None = None
    ) -> None:
        from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk
        from mavsdk.plugins.action_server import ActionServer, AllowableFlightModes
        from mavsdk.plugins.mavlink_direct_server import MavlinkDirectServer
        from mavsdk.plugins.mission_raw_server import MissionRawServer
        from mavsdk.plugins.telemetry_server import TelemetryServer
        from mavsdk.types import InterceptJsonCallback

        self._sysid = config.sysid
        self._handlers = handlers
        self._lib = _c_library()
        mavsdk_config = Configuration.create_with_component_type(ComponentType.AUTOPILOT)
        mavsdk_config.system_id = config.sysid
        self._lib.mavsdk_configuration_set_mav_type(mavsdk_config._handle, MAV_TYPE_QUADROTOR)
        self.mavsdk = Mavsdk(mavsdk_config)
        mavsdk_config.destroy()
        self._out_handle: Any = None
        self._in_handle: Any = None
        self._gate: SigningGate | None = None
        try:
            if signing is not None and signing.key is not None:
                self._gate = SigningGate(config.url, config.sysid, signing, self.mavsdk)
            result = self.mavsdk.add_any_connection("raw://" if self._gate else config.url)
            if result != ConnectionResult.SUCCESS:
                raise InputError(f"simulated vehicle {config.sysid}: {config.url}: {result.name}")
            if self._gate is not None:
                self._gate.start()
            # Keep the ctypes trampolines referenced for as long as they are subscribed.
            self._out_cb = InterceptJsonCallback(self._outgoing)
            self._in_cb = InterceptJsonCallback(self._incoming)
            self._out_handle = self._lib.mavsdk_subscribe_outgoing_messages_json(
                self.mavsdk._handle, self._out_cb, None
            )
            self._in_handle = self._lib.mavsdk_subscribe_incoming_messages_json(
                self.mavsdk._handle, self._in_cb, None
            )
            component = self.mavsdk.server_component()
            self._mission = MissionRawServer(component)
            self._telemetry = TelemetryServer(component)
            self._action = ActionServer(component)
            self._direct = MavlinkDirectServer(component)
            self._action.set_allowable_flight_modes(
                AllowableFlightModes(True, True, True, True, True, True, True)
            )
            self._mission.subscribe_incoming_mission(self._on_mission)
            self._mission.subscribe_current_item_changed(self._on_current_item)
            self._mission.subscribe_clear_all(self._on_clear_all)
            self._action.subscribe_arm_disarm(self._on_arm_disarm)
            self._action.subscribe_takeoff(self._on_takeoff)
            if config.flight_modes:
                self._action.subscribe_flight_mode_change(self._on_flight_mode)
            for command in config.own_commands:
                self._direct.subscribe_command(command, self._on_command)
        except BaseException:
            self.close()
            raise

    # -- what the vehicle does with it --------------------------------------------------------

    def send(self, name: str, fields: dict[str, Any], target: tuple[int, int] = (0, 0)) -> None:
        from mavsdk.plugins.mavlink_direct_server import MavlinkMessage

        with contextlib.suppress(Exception):  # a link being closed under us: the datagram is lost
            self._direct.send_message(
                MavlinkMessage(name, self._sysid, 1, target[0], target[1], json.dumps(fields))
            )

    def complete_current_item(self) -> None:
        """MISSION_ITEM_REACHED for the current item, then MISSION_CURRENT for the next."""
        with contextlib.suppress(Exception):
            self._mission.set_current_item_complete()

    def report_disarmed(self) -> None:
        """The vehicle disarmed by itself: ActionServer's armed state follows."""
        with contextlib.suppress(Exception):
            self._action.set_armed_state(False)

    def publish_landed_state(self, landed_state: int) -> None:
        """EXTENDED_SYS_STATE with this MAV_LANDED_STATE (a multicopter's)."""
        from mavsdk.plugins.telemetry_server import LandedState as MavsdkLanded
        from mavsdk.plugins.telemetry_server import VtolState

        with contextlib.suppress(Exception):
            self._telemetry.publish_extended_sys_state(VtolState.MC, MavsdkLanded(landed_state))

    def publish_telemetry(self, sample: TelemetrySample) -> None:
        """SYS_STATUS, BATTERY_STATUS, EXTENDED_SYS_STATE and GPS_RAW_INT from ``sample``."""
        from mavsdk.plugins.telemetry_server import (
            Battery,
            FixType,
            GpsInfo,
            RawGps,
            VtolState,
        )
        from mavsdk.plugins.telemetry_server import LandedState as MavsdkLanded

        t = self._telemetry
        with contextlib.suppress(Exception):
            battery = Battery(sample.voltage_v, sample.remaining)
            t.publish_sys_status(battery, True, True, True, True, True)
            t.publish_battery(battery)
            t.publish_extended_sys_state(VtolState.MC, MavsdkLanded(sample.landed_state))
            t.publish_raw_gps(
                RawGps(
                    timestamp_us=sample.time_us,
                    latitude_deg=sample.lat_deg,
                    longitude_deg=sample.lon_deg,
                    absolute_altitude_m=sample.alt_amsl_m,
                    hdop=0.7,
                    vdop=1.0,
                    velocity_m_s=sample.speed_m_s,
                    cog_deg=sample.heading_deg,
                    altitude_ellipsoid_m=sample.alt_amsl_m,
                    horizontal_uncertainty_m=0.3,
                    vertical_uncertainty_m=0.5,
                    velocity_uncertainty_m_s=0.1,
                    heading_uncertainty_deg=1.0,
                    yaw_deg=sample.heading_deg,
                ),
                GpsInfo(14, FixType.FIX_3D),
            )

    def set_permissions(self, armable: bool, takeoff: bool, disarmable: bool) -> None:
        """What ActionServer may accept now, so that its ACKs say what the vehicle would."""
        with contextlib.suppress(Exception):
            self._action.set_armable(armable, True)
            self._action.set_allow_takeoff(takeoff)
            self._action.set_disarmable(disarmable, True)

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

    # -- MAVSDK's threads: from its types to plain values -------------------------------------

    def _outgoing(self, message: Any, _user_data: Any) -> int:
        """1: send this message, 0: drop it (an exception sends it: MAVSDK must not see one)."""
        try:
            return 1 if self._handlers.outgoing(message) else 0
        except Exception:
            return 1

    def _incoming(self, message: Any, _user_data: Any) -> int:
        try:
            return 1 if self._handlers.incoming(message) else 0
        except Exception:
            return 1

    def _on_mission(self, result: Any, plan: Any, _user_data: Any) -> None:
        from mavsdk.plugins.mission_raw_server import MissionRawServerResult

        if result != MissionRawServerResult.SUCCESS:
            return
        raw = [i for i in plan.mission_items if int(i.mission_type) == 0]
        if len(raw) != len(plan.mission_items) and not raw:
            return  # a fence or rally upload: nothing to fly
        items = [
            Item(
                int(i.seq),
                int(i.command),
                int(i.frame),
                float(i.param1),
                float(i.param2),
                float(i.param3),
                float(i.param4),
                int(i.x),
                int(i.y),
                float(i.z),
                int(i.current),
            )
            for i in raw
        ]
        self._handlers.mission(items)

    def _on_current_item(self, item: Any, _user_data: Any) -> None:
        self._handlers.current_item(int(item.seq))

    def _on_clear_all(self, _clear_type: Any, _user_data: Any) -> None:
        self._handlers.clear_all()

    def _on_arm_disarm(self, result: Any, arm_disarm: Any, _user_data: Any) -> None:
        from mavsdk.plugins.action_server import ActionServerResult

        if result != ActionServerResult.SUCCESS:
            return
        self._handlers.arm_disarm(bool(arm_disarm.arm), bool(arm_disarm.force))

    def _on_takeoff(self, result: Any, accepted: Any, _user_data: Any) -> None:
        from mavsdk.plugins.action_server import ActionServerResult

        if result != ActionServerResult.SUCCESS or not accepted:
            return
        self._handlers.takeoff()

    def _on_flight_mode(self, result: Any, mode: Any, _user_data: Any) -> None:
        from mavsdk.plugins.action_server import ActionServerResult

        if result != ActionServerResult.SUCCESS:
            return
        self._handlers.flight_mode(int(mode))

    def _on_command(self, message: Any, _user_data: Any) -> None:
        try:
            fields = json.loads(message.fields_json)
        except ValueError:
            return
        command = int(fields.get("command", -1))
        if message.message_name == "COMMAND_INT":
            p = [float(fields.get(f"param{k}", 0.0)) for k in range(1, 5)]
            p += [float(fields.get("x", 0)), float(fields.get("y", 0)), float(fields.get("z", 0.0))]
        else:
            p = [float(fields.get(f"param{k}", 0.0)) for k in range(1, 8)]
        self._handlers.command(
            CommandRequest(
                str(message.message_name),
                command,
                tuple(p),
                int(message.system_id),
                int(message.component_id),
            )
        )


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
