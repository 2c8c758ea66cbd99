"""One simulated copter autopilot on a MAVLink UDP link: MAVSDK's server plugins and our flight.

The protocol is MAVSDK's (``mavsdk`` 4.x, its C++ library, an implementation written
independently of ours): ``MissionRawServer`` receives, stores and serves missions and tracks
the current item (``set_current_item_complete()`` sends MISSION_ITEM_REACHED and the next
MISSION_CURRENT); ``ActionServer`` answers ARM/DISARM, NAV_TAKEOFF and (PX4 flavour)
DO_SET_MODE; ``TelemetryServer`` sends SYS_STATUS, BATTERY_STATUS, GPS_RAW_INT,
EXTENDED_SYS_STATE and STATUSTEXT. The flight is ``ftpgcs.sim.kinematics``.

Gaps in the plugins, filled on the same link (MavlinkDirectServer to send and to take
commands, and MAVSDK's C-level message interceptors, which the Python wrapper does not wrap):

- HEARTBEAT: MAVSDK's says type 0, autopilot 0, base_mode 0 whatever we do (only the type
  has a C setter). It is dropped by the outgoing interceptor and ours is sent instead: type
  QUADROTOR (2), autopilot 3 (ArduPilot) or 12 (PX4), base_mode with the custom-mode and
  armed bits (and the stabilise/guided/auto bits each firmware sets), custom_mode in the
  firmware's numbering, system_status STANDBY on the ground and ACTIVE in the air.
- DO_SET_MODE on the ArduPilot flavour: ActionServer reads the custom mode in PX4's layout
  and refuses ArduCopter's (GUIDED = 4 is PX4's AUTO without a sub-mode, AUTO = 3 its
  POSCTL: TEMPORARILY_REJECTED both), so the command is taken by MavlinkDirectServer and
  answered from ArduCopter's mode numbers. Subscribing does not stop ActionServer from
  answering too; its ACK is dropped (MAVSDK's ACKs carry progress 255, ours 0, as ArduPilot
  and PX4 send).
- COMMAND_ACK for MAV_CMD_MISSION_START (300), NAV_LAND (21), NAV_RETURN_TO_LAUNCH (20),
  DO_CHANGE_SPEED (178) and PREFLIGHT_REBOOT_SHUTDOWN (246): MAVSDK's autopilot answers
  none of them and reports none of them to a plugin; they are taken and answered here.
- The take-off altitude: ActionServer's take-off callback carries only "accepted"; param7 is
  read from the COMMAND_LONG in the incoming interceptor.
- GLOBAL_POSITION_INT: TelemetryServer stamps time_boot_ms with the wall clock; a sped-up
  simulator (like SITL) must report simulated time, so it is sent directly, at a steady
  simulated rate.
- HOME_POSITION: TelemetryServer multiplies the altitude by 1e-3 instead of 1e3 (and
  truncates lat/lon); it is sent directly.
- MISSION_CURRENT: MAVSDK sends it only on a change, with total and mission_state 0; real
  autopilots stream it, so a lost one is made good. Ours goes out at 1 Hz with both filled.
- ArduCopter's home item: a mission starts at item 1 there, but MAVSDK can only move on by
  completing item 0, which sends MISSION_ITEM_REACHED(0); that one message is dropped.
- ArduCopter's MISSION_ITEM_REACHED on arriving at a waypoint with a hold time (it sends one
  on arrival and one when the hold ends): the first is sent directly.

What a vehicle sends, in simulated time: GLOBAL_POSITION_INT at ``telemetry_hz`` (4 Hz);
once a second HEARTBEAT, SYS_STATUS, BATTERY_STATUS, GPS_RAW_INT, EXTENDED_SYS_STATE (and at
once when the landed state changes), MISSION_CURRENT and HOME_POSITION; on events
MISSION_ITEM_REACHED with MISSION_CURRENT, COMMAND_ACK and STATUSTEXT; and on the wall
clock, as MAVSDK does by itself, AUTOPILOT_VERSION (about 1 Hz) and an occasional PING.

Signing (``signing_key``): MAVSDK has none, so a signing vehicle's UDP port is ours
(sim/mavsdk_link.py's ``SigningGate``): unsigned and wrongly signed messages are ignored and
counted (``signing_ignored``), as ArduPilot does on SERIAL1 and up.

Faults: ``loss`` drops each datagram's message with that probability in both directions
(in the interceptors: the simulator's own receive and send path); ``mute()`` (or
``mute_after_s``, for ``mute_for_s`` if given) makes the vehicle go silent and deaf while it
flies on, ``unmute()`` brings it back; ``reboot()``
closes the link, forgets the mission, and comes back ``delay_s`` later with home where it
stands. Simulated time runs ``speedup`` times faster than the wall clock, for every timer.
"""

from __future__ import annotations

import contextlib
import json
import math
import random
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ftpgcs.errors import InputError
from ftpgcs.link.signing import SigningKey, signing_timestamp
from ftpgcs.sim.kinematics import (
    Behaviour,
    Copter,
    Event,
    EventKind,
    Flavour,
    FlightParams,
    Item,
    LandedState,
    Tangent,
)
from ftpgcs.sim.mavsdk_link import (
    MAV_TYPE_QUADROTOR,
    MavsdkLink,
    gcs_url,
    mavsdk_url,
    quiet_mavsdk,
)
from ftpgcs.sim.modes import (
    COPTER_ARMABLE,
    COPTER_GUIDED_BIT,
    COPTER_TAKEOFF,
    PX4_TAKEOFF_ALT_M,
    CopterMode,
    Px4Mode,
    px4_custom_mode,
    px4_main_mode,
)

# MAVLink numbers this module speaks (common.xml).
MAV_AUTOPILOT = {Flavour.ARDUPILOT: 3, Flavour.PX4: 12}
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_AUTO_ENABLED = 4
MAV_MODE_FLAG_GUIDED_ENABLED = 8
MAV_MODE_FLAG_STABILIZE_ENABLED = 16
MAV_MODE_FLAG_MANUAL_INPUT_ENABLED = 64
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_STATE_STANDBY = 3
MAV_STATE_ACTIVE = 4
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4

CMD_NAV_RETURN_TO_LAUNCH = 20
CMD_NAV_LAND = 21
CMD_NAV_TAKEOFF = 22
CMD_DO_SET_MODE = 176
CMD_DO_CHANGE_SPEED = 178
CMD_PREFLIGHT_REBOOT_SHUTDOWN = 246
CMD_MISSION_START = 300
CMD_SET_MESSAGE_INTERVAL = 511
MAV_MISSION_UNSUPPORTED = 3
_TRANSFER_STARTS = (b"MISSION_COUNT", b"MISSION_REQUEST_LIST")

MISSION_STATE_NO_MISSION = 1
MISSION_STATE_NOT_STARTED = 2
MISSION_STATE_ACTIVE = 3
MISSION_STATE_PAUSED = 4
MISSION_STATE_COMPLETE = 5

SLOW_PERIOD_S = 1.0
"""Simulated seconds between HEARTBEATs (and the other 1 Hz messages)."""


@dataclass(frozen=True)
class VehicleState:
    """A snapshot of one simulated vehicle, for tests and the console."""

    sysid: int
    firmware: Flavour
    time_s: float
    """Simulated seconds since (re)boot: what time_boot_ms says."""
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    relative_alt_m: float
    armed: bool
    landed_state: LandedState
    behaviour: Behaviour
    custom_mode: int
    mission_count: int
    current_seq: int
    mission_finished: bool
    reached: tuple[int, ...]
    """MISSION_ITEM_REACHED seqs sent since the mission was uploaded (home skip excluded)."""
    flown_s: float
    boots: int
    muted: bool


# --- the vehicle -------------------------------------------------------------------------------


class SimVehicle:
    """One simulated copter: an autopilot with system id ``sysid`` on ``url``.

    ``url`` is where the vehicle's link is: ``udpin:127.0.0.1:PORT`` listens (a ground station
    reaches it with ``udpout:127.0.0.1:PORT``, see ``gcs_url``), ``udpout:HOST:PORT`` sends to
    a ground station listening there. ``home`` is (lat, lon, alt AMSL) where it boots.
    Use as a context manager, or ``start()`` / ``stop()``.
    """

    def __init__(
        self,
        sysid: int,
        url: str,
        home: tuple[float, float, float],
        *,
        firmware: Flavour | str = Flavour.ARDUPILOT,
        speedup: float = 1.0,
        loss: float = 0.0,
        seed: int | None = None,
        mute_after_s: float | None = None,
        mute_for_s: float | None = None,
        telemetry_hz: float = 4.0,
        ready_after_s: float = 0.0,
        params: FlightParams | None = None,
        quiet: bool = True,
        signing_key: SigningKey | None = None,
    ) -> None:
        if not 1 <= sysid <= 255:
            raise InputError(f"simulated vehicle: sysid must be in 1..255, got {sysid}")
        if not (math.isfinite(speedup) and speedup > 0):
            raise InputError(f"simulated vehicle {sysid}: speedup must be > 0, got {speedup}")
        if not 0.0 <= loss <= 1.0:
            raise InputError(f"simulated vehicle {sysid}: loss must be in [0, 1], got {loss}")
        if not (math.isfinite(telemetry_hz) and telemetry_hz > 0):
            raise InputError(
                f"simulated vehicle {sysid}: telemetry_hz must be > 0, got {telemetry_hz}"
            )
        lat, lon, alt = home
        if not (-90 <= lat <= 90 and -180 <= lon <= 180 and math.isfinite(alt)):
            raise InputError(f"simulated vehicle {sysid}: home {home} is not a lat, lon, alt")
        self.sysid = sysid
        self.url = mavsdk_url(url)
        self.gcs_url = gcs_url(url)
        self.firmware = Flavour(firmware)
        self.speedup = float(speedup)
        self.loss = float(loss)
        self.mute_after_s = mute_after_s
        self.lose_in_flight_s: float | None = None
        """Silent for good this many simulated seconds after it armed (None: never)."""
        self.land_in_flight_s: float | None = None
        """Lands where it is this many simulated seconds after it armed, in LAND mode, as a
        battery failsafe makes it (None: never)."""
        self._armed_at_s: float | None = None
        self.mute_for_s = mute_for_s
        self.telemetry_hz = float(telemetry_hz)
        self.ready_after_s = ready_after_s
        self.params = params or FlightParams.for_flavour(self.firmware)
        self.quiet = quiet
        self.signing_key = signing_key
        """The MAVLink 2 key it requires and signs with (None: it neither signs nor checks)."""
        self._signing_timestamp = signing_timestamp()
        self.signing_ignored = 0
        """Messages ignored as unsigned or not signed with the key (replays included)."""
        self._rng = random.Random(f"sim-loss:{sysid}:{seed}")
        self._own_commands = {
            CMD_MISSION_START,
            CMD_NAV_LAND,
            CMD_NAV_RETURN_TO_LAUNCH,
            CMD_DO_CHANGE_SPEED,
            CMD_PREFLIGHT_REBOOT_SHUTDOWN,
        }
        if self.firmware is Flavour.ARDUPILOT:
            self._own_commands.add(CMD_DO_SET_MODE)
        self._own_command_bytes = {f'"command":{c},'.encode() for c in self._own_commands}

        self._lock = threading.RLock()
        self._changed = threading.Condition(self._lock)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._link: MavsdkLink | None = None
        self._muted = False
        self._reboot_delay_s: float | None = None
        self._wall0 = 0.0
        self._boot_sim_s = 0.0
        self.boots = 0
        self._takeoff_alt_m = math.nan
        self._suppress_home_reached = 0
        # Items a ground station asked to make current (MISSION_SET_CURRENT), as the receive
        # interceptor saw them: MAVSDK's current-item callback also fires for its own
        # bookkeeping (its count of completed items, its reset after an upload), which can
        # lag behind the flight and must not move it, least of all after an upload in flight.
        self._chosen: deque[int] = deque(maxlen=16)
        self._reached: list[int] = []
        self._action_state: tuple[bool, bool, bool] | None = None
        self._battery_used_s = 0.0
        self.failure: BaseException | None = None
        """Why the simulation thread stopped, if it did on its own."""
        self._boot(home)

    # -- life cycle -------------------------------------------------------------------------

    def _boot(self, home: tuple[float, float, float]) -> None:
        lat, lon, alt = home
        self.home = (lat, lon, alt)
        self._copter = Copter(self.params, Tangent(lat, lon, alt))
        self._mode = (
            int(CopterMode.STABILIZE) if self.firmware is Flavour.ARDUPILOT else int(Px4Mode.HOLD)
        )
        self._reached = []
        self._chosen.clear()
        self._suppress_home_reached = 0
        self._action_state = None
        self._mission_count = 0
        self.boots += 1

    def start(self) -> SimVehicle:
        if self._thread is not None:
            raise RuntimeError(f"simulated vehicle {self.sysid} already started")
        if self.quiet:
            quiet_mavsdk()
        self._wall0 = time.monotonic()
        self._boot_sim_s = 0.0
        self._link = MavsdkLink(self)
        self._sync_action_server()
        self._stop.clear()
        self._thread = threading.Thread(
            target=self._run, name=f"sim-vehicle-{self.sysid}", daemon=True
        )
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10.0)
            self._thread = None
        link, self._link = self._link, None
        if link is not None:
            link.close()

    def __enter__(self) -> SimVehicle:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- faults -----------------------------------------------------------------------------

    def mute(self) -> None:
        """Stop sending and hearing anything (the vehicle flies on)."""
        self._muted = True

    def unmute(self) -> None:
        self._muted = False

    def reboot(self, delay_s: float = 1.0) -> None:
        """Reboot: the link closes, the mission is forgotten, and after ``delay_s`` simulated
        seconds the vehicle is back, on the ground and disarmed, with home where it stood."""
        with self._lock:
            self._reboot_delay_s = max(0.0, delay_s)

    def _install_key(self, secret: bytes, initial_timestamp: int) -> None:
        """SETUP_SIGNING (signed with the current key: the gate checked it); kept over reboots."""
        if any(secret):
            self.signing_key = SigningKey(secret, "SETUP_SIGNING")
            self._signing_timestamp = max(self._signing_timestamp, int(initial_timestamp))

    # -- clocks -----------------------------------------------------------------------------

    def _sim_now(self) -> float:
        """Simulated seconds since start()."""
        return (time.monotonic() - self._wall0) * self.speedup

    @property
    def sim_time_s(self) -> float:
        """Simulated seconds since the vehicle last booted."""
        return self._sim_now() - self._boot_sim_s

    # -- state ------------------------------------------------------------------------------

    def state(self) -> VehicleState:
        with self._lock:
            c = self._copter
            lat, lon = c.tangent.to_global(c.position_m[0], c.position_m[1])
            return VehicleState(
                self.sysid,
                self.firmware,
                c.time_s,
                lat,
                lon,
                self.home[2] + c.position_m[2],
                c.altitude_m,
                c.armed,
                c.landed_state,
                c.behaviour,
                self._mode
                if self.firmware is Flavour.ARDUPILOT
                else px4_custom_mode(Px4Mode(self._mode)),
                self._mission_count,
                c.current_seq,
                c.mission_finished,
                tuple(self._reached),
                c.flown_s,
                self.boots,
                self._muted,
            )

    def wait_until(
        self, predicate: Callable[[VehicleState], bool], timeout_s: float
    ) -> VehicleState | None:
        """Wait (wall clock) until ``predicate(state())`` holds; None on timeout."""
        deadline = time.monotonic() + timeout_s
        while True:
            state = self.state()
            if predicate(state):
                return state
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            with self._changed:
                self._changed.wait(min(left, 0.05))

    # -- the simulation loop ----------------------------------------------------------------

    def _run(self) -> None:
        try:
            self._loop()
        except BaseException as error:  # kept for stop() and the console; the thread ends
            self.failure = error

    def _loop(self) -> None:
        pos_period = 1.0 / self.telemetry_hz
        next_pos = next_slow = 0.0
        max_sleep_wall = min(0.02, 0.25 / self.speedup)
        last_landed = self._copter.landed_state
        while not self._stop.is_set():
            if self._reboot_delay_s is not None:
                self._do_reboot()
                next_pos = next_slow = 0.0
                last_landed = self._copter.landed_state
                continue
            if self._armed_at_s is None and self._copter.armed:
                self._armed_at_s = self._sim_now()
            armed_for_s = None if self._armed_at_s is None else self._sim_now() - self._armed_at_s
            if armed_for_s is not None:
                # Faults on the vehicle's flight clock (``ftpgcs demo --lose-vehicle``).
                if self.lose_in_flight_s is not None and armed_for_s >= self.lose_in_flight_s:
                    self._muted = True
                if self.land_in_flight_s is not None and armed_for_s >= self.land_in_flight_s:
                    self.land_in_flight_s = None
                    with self._lock:
                        self._failsafe_land()
            if self.mute_after_s is not None and self._sim_now() >= self.mute_after_s:
                # The window mutes once: after it, mute() and unmute() rule again.
                quiet_s = math.inf if self.mute_for_s is None else self.mute_for_s
                self._muted = self._sim_now() < self.mute_after_s + quiet_s
                if not self._muted:
                    self.mute_after_s = None
            actions: list[Callable[[], None]] = []
            with self._lock:
                copter = self._copter
                now = self._sim_now() - self._boot_sim_s
                while min(next_pos, next_slow) <= now:
                    due = min(next_pos, next_slow)
                    self._advance_to(due, actions)
                    if copter.landed_state is not last_landed:
                        last_landed = copter.landed_state
                        actions.append(self._extended_sys_state_action())
                    if next_pos <= due:
                        actions.append(self._position_action())
                        next_pos = max(next_pos + pos_period, now - 1.0)
                    if next_slow <= due:
                        actions.extend(self._slow_actions())
                        next_slow = max(next_slow + SLOW_PERIOD_S, now - SLOW_PERIOD_S)
                self._advance_to(now, actions)
                if copter.landed_state is not last_landed:
                    last_landed = copter.landed_state
                    actions.append(self._extended_sys_state_action())
                wake = min(next_pos, next_slow)
                self._changed.notify_all()
            for action in actions:
                action()
            self._sync_action_server()
            sleep = (wake - (self._sim_now() - self._boot_sim_s)) / self.speedup
            self._stop.wait(min(max(sleep, 0.0), max_sleep_wall))

    def _advance_to(self, t: float, actions: list[Callable[[], None]]) -> None:
        copter = self._copter
        dt = t - copter.time_s
        if dt <= 0:
            return
        if copter.armed:
            self._battery_used_s += dt
        for event in copter.advance(dt):
            self._on_event(event, actions)

    def _do_reboot(self) -> None:
        with self._lock:
            delay = self._reboot_delay_s or 0.0
            self._reboot_delay_s = None
            c = self._copter
            lat, lon = c.tangent.to_global(c.position_m[0], c.position_m[1])
            alt = self.home[2]
        # Let the last messages (the reboot command's ACK) leave first, as an autopilot
        # flushes its links before it restarts.
        self._stop.wait(0.05)
        with self._lock:
            link, self._link = self._link, None
        if link is not None:
            link.close()
        self._stop.wait(delay / self.speedup)
        if self._stop.is_set():
            return
        with self._lock:
            self._boot((lat, lon, alt))
            self._boot_sim_s = self._sim_now()
            self._battery_used_s = 0.0
        self._link = MavsdkLink(self)
        self._sync_action_server()

    # -- events from the flight -------------------------------------------------------------

    def _on_event(self, event: Event, actions: list[Callable[[], None]]) -> None:
        """Turn a flight event into what the autopilot sends (called with the lock held)."""
        kind = event.kind
        if kind is EventKind.SKIPPED:
            self._suppress_home_reached += 1
            actions.append(self._complete_item)
        elif kind is EventKind.REACHED:
            assert event.seq is not None
            self._reached.append(event.seq)
            actions.append(self._complete_item)
        elif kind is EventKind.ARRIVED:
            seq = event.seq
            actions.append(lambda: self._send("MISSION_ITEM_REACHED", {"seq": seq}))
        elif kind is EventKind.TAKEOFF_COMPLETE:
            if self.firmware is Flavour.PX4:
                self._mode = int(Px4Mode.HOLD)
        elif kind is EventKind.MISSION_COMPLETE:
            actions.append(lambda: self._status_text("Mission complete"))
        elif kind is EventKind.LANDED:
            actions.append(lambda: self._status_text("Landed"))
        elif kind is EventKind.DISARMED:
            actions.append(self._disarmed_action)

    def _complete_item(self) -> None:
        link = self._link
        if link is not None and not self._muted:
            with contextlib.suppress(Exception):
                link.mission.set_current_item_complete()

    def _disarmed_action(self) -> None:
        link = self._link
        if link is not None:
            with contextlib.suppress(Exception):
                link.action.set_armed_state(False)
        self._status_text("Disarming motors")

    # -- sending ----------------------------------------------------------------------------

    def _send(self, name: str, fields: dict[str, Any], target: tuple[int, int] = (0, 0)) -> None:
        link = self._link
        if link is not None and not self._muted:
            link.send(name, self.sysid, fields, target)

    def _status_text(self, text: str) -> None:
        self._send("STATUSTEXT", {"severity": 6, "text": text[:50], "id": 0, "chunk_seq": 0})

    def _position_action(self) -> Callable[[], None]:
        c = self._copter
        lat, lon = c.tangent.to_global(c.position_m[0], c.position_m[1])
        ve, vn, vu = c.velocity_m_s
        fields = {
            "time_boot_ms": int(c.time_s * 1000.0) & 0xFFFFFFFF,
            "lat": round(lat * 1e7),
            "lon": round(lon * 1e7),
            "alt": round((self.home[2] + c.position_m[2]) * 1000.0),
            "relative_alt": round(c.altitude_m * 1000.0),
            "vx": round(vn * 100.0),
            "vy": round(ve * 100.0),
            "vz": round(-vu * 100.0),
            "hdg": round(c.heading_deg * 100.0) % 36000,
        }
        return lambda: self._send("GLOBAL_POSITION_INT", fields)

    def _extended_sys_state_action(self) -> Callable[[], None]:
        landed = int(self._copter.landed_state)

        def send() -> None:
            link = self._link
            if link is None or self._muted:
                return
            from mavsdk.plugins.telemetry_server import LandedState as MavsdkLanded
            from mavsdk.plugins.telemetry_server import VtolState

            with contextlib.suppress(Exception):
                link.telemetry.publish_extended_sys_state(VtolState.MC, MavsdkLanded(landed))

        return send

    def _heartbeat_fields(self) -> dict[str, Any]:
        c = self._copter
        base = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if c.armed:
            base |= MAV_MODE_FLAG_SAFETY_ARMED
        if self.firmware is Flavour.ARDUPILOT:
            # ArduCopter's GCS_MAVLINK_Copter::base_mode()
            base |= MAV_MODE_FLAG_STABILIZE_ENABLED | MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
            if self._mode in COPTER_GUIDED_BIT:
                base |= MAV_MODE_FLAG_GUIDED_ENABLED
            custom = self._mode
            status = MAV_STATE_STANDBY if c.on_ground else MAV_STATE_ACTIVE
        else:
            mode = Px4Mode(self._mode)
            main = px4_main_mode(mode)
            if main in (4, 6):  # AUTO.*, OFFBOARD
                base |= (
                    MAV_MODE_FLAG_AUTO_ENABLED
                    | MAV_MODE_FLAG_GUIDED_ENABLED
                    | MAV_MODE_FLAG_STABILIZE_ENABLED
                )
            elif mode is Px4Mode.POSCTL:
                base |= (
                    MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
                    | MAV_MODE_FLAG_GUIDED_ENABLED
                    | MAV_MODE_FLAG_STABILIZE_ENABLED
                )
            else:
                base |= MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | MAV_MODE_FLAG_STABILIZE_ENABLED
            custom = px4_custom_mode(mode)
            status = MAV_STATE_ACTIVE if c.armed else MAV_STATE_STANDBY
        return {
            "type": MAV_TYPE_QUADROTOR,
            "autopilot": MAV_AUTOPILOT[self.firmware],
            "base_mode": base,
            "custom_mode": custom,
            "system_status": status,
            "mavlink_version": 3,
        }

    def _mission_current_fields(self) -> dict[str, Any]:
        c = self._copter
        n = len(c.mission)
        in_mission_mode = (
            self._mode == CopterMode.AUTO
            if self.firmware is Flavour.ARDUPILOT
            else self._mode == Px4Mode.MISSION
        )
        if n == 0:
            state = MISSION_STATE_NO_MISSION
        elif c.mission_finished:
            state = MISSION_STATE_COMPLETE
        elif c.behaviour is Behaviour.MISSION:
            state = MISSION_STATE_ACTIVE
        elif self._reached:
            state = MISSION_STATE_PAUSED
        else:
            state = MISSION_STATE_NOT_STARTED
        return {
            "seq": c.current_seq,
            "total": n,
            "mission_state": state,
            "mission_mode": 1 if in_mission_mode else 2,
        }

    def _slow_actions(self) -> list[Callable[[], None]]:
        """The 1 Hz messages, built now (lock held) and sent later."""
        c = self._copter
        heartbeat = self._heartbeat_fields()
        current = self._mission_current_fields()
        home_lat, home_lon = c.tangent.to_global(c.home_m[0], c.home_m[1])
        home = {
            "latitude": round(home_lat * 1e7),
            "longitude": round(home_lon * 1e7),
            "altitude": round((self.home[2] + c.home_m[2]) * 1000.0),
            "x": 0.0,
            "y": 0.0,
            "z": 0.0,
            "q": [1.0, 0.0, 0.0, 0.0],
            "approach_x": 0.0,
            "approach_y": 0.0,
            "approach_z": 0.0,
            "time_usec": int(c.time_s * 1e6),
        }
        remaining = max(0.0, 1.0 - self._battery_used_s / 1500.0)  # about 25 min of flight
        voltage = 13.6 + 3.2 * remaining  # a 4S pack
        lat, lon = c.tangent.to_global(c.position_m[0], c.position_m[1])
        alt_amsl = self.home[2] + c.position_m[2]
        speed = math.hypot(c.velocity_m_s[0], c.velocity_m_s[1])
        time_us = int(c.time_s * 1e6)
        landed = int(c.landed_state)
        heading = c.heading_deg

        def telemetry() -> None:
            link = self._link
            if link is None or self._muted:
                return
            from mavsdk.plugins.telemetry_server import (
                Battery,
                FixType,
                GpsInfo,
                RawGps,
                VtolState,
            )
            from mavsdk.plugins.telemetry_server import LandedState as MavsdkLanded

            t = link.telemetry
            with contextlib.suppress(Exception):
                battery = Battery(voltage, remaining)
                t.publish_sys_status(battery, True, True, True, True, True)
                t.publish_battery(battery)
                t.publish_extended_sys_state(VtolState.MC, MavsdkLanded(landed))
                t.publish_raw_gps(
                    RawGps(
                        timestamp_us=time_us,
                        latitude_deg=lat,
                        longitude_deg=lon,
                        absolute_altitude_m=alt_amsl,
                        hdop=0.7,
                        vdop=1.0,
                        velocity_m_s=speed,
                        cog_deg=heading,
                        altitude_ellipsoid_m=alt_amsl,
                        horizontal_uncertainty_m=0.3,
                        vertical_uncertainty_m=0.5,
                        velocity_uncertainty_m_s=0.1,
                        heading_uncertainty_deg=1.0,
                        yaw_deg=heading,
                    ),
                    GpsInfo(14, FixType.FIX_3D),
                )

        return [
            lambda: self._send("HEARTBEAT", heartbeat),
            telemetry,
            lambda: self._send("MISSION_CURRENT", current),
            lambda: self._send("HOME_POSITION", home),
        ]

    # -- interceptors (MAVSDK's I/O threads: quick, no locks) ---------------------------------

    def _outgoing(self, message: Any, _user_data: Any) -> int:
        """1: send this message, 0: drop it."""
        try:
            if self._muted:
                return 0
            name = message.message_name
            if name == b"HEARTBEAT":
                body = message.fields_json.replace(b" ", b"")
                if b'"autopilot":0,' in body or b'"autopilot":0}' in body:
                    return 0  # MAVSDK's own; ours says who we are
            elif name == b"COMMAND_ACK":
                body = message.fields_json.replace(b" ", b"")
                if b'"progress":255' in body and any(c in body for c in self._own_command_bytes):
                    return 0  # MAVSDK's answer to a command we answer ourselves
            elif name == b"MISSION_ITEM_REACHED" and self._suppress_home_reached > 0:
                body = message.fields_json.replace(b" ", b"")
                if b'"seq":0,' in body or b'"seq":0}' in body:
                    self._suppress_home_reached -= 1
                    return 0
            if self.loss > 0.0 and self._rng.random() < self.loss:
                return 0
            return 1
        except Exception:
            return 1

    def _incoming(self, message: Any, _user_data: Any) -> int:
        try:
            if self._muted:
                return 0
            if self.loss > 0.0 and self._rng.random() < self.loss:
                return 0
            name = message.message_name
            mission_type = (
                int(json.loads(message.fields_json).get("mission_type", 0))
                if name in _TRANSFER_STARTS
                else 0
            )
            if mission_type != 0:
                # MAVSDK's mission server takes any MISSION_COUNT for a mission upload: a
                # fence would replace the mission. Answer as an autopilot without a fence
                # store does (off this I/O thread, which must not send).
                ack = {
                    "target_system": message.system_id,
                    "target_component": message.component_id,
                    "type": MAV_MISSION_UNSUPPORTED,
                    "mission_type": mission_type,
                    "opaque_id": 0,
                }
                target = (message.system_id, message.component_id)
                threading.Thread(
                    target=self._send, args=("MISSION_ACK", ack, target), daemon=True
                ).start()
                return 0
            if name == b"MISSION_SET_CURRENT":
                self._chosen.append(int(json.loads(message.fields_json).get("seq", -1)))
            if name in (b"COMMAND_LONG", b"COMMAND_INT"):
                fields = json.loads(message.fields_json)
                if int(fields.get("command", -1)) == CMD_SET_MESSAGE_INTERVAL:
                    # MAVSDK's server, handed these, stopped answering the mission protocol
                    # (and the other copters in the process their HEARTBEATs). Our rates are
                    # fixed; a ground station may not count on the request anyway.
                    return 0
                if int(fields.get("command", -1)) == CMD_NAV_TAKEOFF:
                    key = "param7" if name == b"COMMAND_LONG" else "z"
                    self._takeoff_alt_m = float(fields.get(key, math.nan))
            return 1
        except Exception:
            return 1

    # -- plugin callbacks (MAVSDK's callback thread) ----------------------------------------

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
            )
            for i in raw
        ]
        with self._lock:
            self._copter.set_mission(items)
            self._mission_count = len(items)
            self._reached = []

    def _on_current_item(self, item: Any, _user_data: Any) -> None:
        seq = int(item.seq)
        with self._lock:
            if seq not in self._chosen:
                return  # MAVSDK's own bookkeeping, not a ground station's choice
            self._chosen.remove(seq)
            copter = self._copter
            if seq != copter.current_seq:
                copter.set_current(seq)  # the ground station chose it

    def _on_clear_all(self, _clear_type: Any, _user_data: Any) -> None:
        with self._lock:
            self._copter.set_mission(())
            self._mission_count = 0
            self._reached = []

    def _on_arm_disarm(self, result: Any, arm_disarm: Any, _user_data: Any) -> None:
        from mavsdk.plugins.action_server import ActionServerResult

        if result != ActionServerResult.SUCCESS:
            return
        text = None
        with self._lock:
            copter = self._copter
            if arm_disarm.arm:
                was = copter.armed
                if copter.arm() and not was:
                    text = "Arming motors"
                    if self._in_mission_mode():
                        copter.start_mission()
            elif copter.armed and copter.disarm(force=bool(arm_disarm.force)):
                text = "Disarming motors"
        if text is not None:
            self._status_text(text)
        self._sync_action_server()

    def _on_takeoff(self, result: Any, accepted: Any, _user_data: Any) -> None:
        from mavsdk.plugins.action_server import ActionServerResult

        if result != ActionServerResult.SUCCESS or not accepted:
            return
        alt = self._takeoff_alt_m
        with self._lock:
            copter = self._copter
            if self.firmware is Flavour.ARDUPILOT:
                if self._mode in COPTER_TAKEOFF and math.isfinite(alt) and alt > 0:
                    copter.takeoff(alt)
            else:
                if not (math.isfinite(alt) and alt > 0):
                    alt = PX4_TAKEOFF_ALT_M
                if copter.takeoff(alt):
                    self._mode = int(Px4Mode.TAKEOFF)
        self._sync_action_server()

    def _on_px4_mode(self, result: Any, mode: Any, _user_data: Any) -> None:
        from mavsdk.plugins.action_server import ActionServerResult

        if result != ActionServerResult.SUCCESS:
            return
        try:
            wanted = Px4Mode(int(mode))
        except ValueError:
            return
        with self._lock:
            self._set_px4_mode(wanted)
        self._sync_action_server()

    def _set_px4_mode(self, mode: Px4Mode) -> None:
        copter = self._copter
        if int(mode) == self._mode and mode is not Px4Mode.MISSION:
            return  # the mode it is in (a command sent again after a lost ACK)
        if mode is Px4Mode.MISSION and copter.behaviour is Behaviour.MISSION:
            self._mode = int(mode)
            return  # already flying it
        self._mode = int(mode)
        if mode is Px4Mode.MISSION:
            if copter.armed:
                copter.start_mission()
        elif mode is Px4Mode.RETURN_TO_LAUNCH:
            copter.rtl()
        elif mode is Px4Mode.LAND:
            copter.land()
        elif mode is Px4Mode.TAKEOFF:
            if not copter.takeoff(PX4_TAKEOFF_ALT_M):
                copter.hold()
        else:
            copter.hold()

    def _failsafe_land(self) -> None:
        """Switch to the firmware's LAND mode of its own, where it is (lock held)."""
        if self.firmware is Flavour.ARDUPILOT:
            self._set_copter_mode(int(CopterMode.LAND))
        else:
            self._set_px4_mode(Px4Mode.LAND)

    def _in_mission_mode(self) -> bool:
        if self.firmware is Flavour.ARDUPILOT:
            return self._mode == CopterMode.AUTO
        return self._mode == Px4Mode.MISSION

    def _set_copter_mode(self, mode: int) -> int:
        """ArduCopter's set_mode (lock held); returns the MAV_RESULT."""
        copter = self._copter
        try:
            wanted = CopterMode(mode)
        except ValueError:
            return MAV_RESULT_FAILED
        if wanted == self._mode:
            return MAV_RESULT_ACCEPTED  # ArduCopter's set_mode: nothing to do
        if wanted is CopterMode.AUTO:
            if len(copter.mission) <= 1:
                return MAV_RESULT_FAILED  # ArduCopter: no commands
            if copter.armed and copter.on_ground and not self._starts_with_takeoff():
                return MAV_RESULT_FAILED  # "Auto: Missing Takeoff Cmd"
            self._mode = int(wanted)
            if copter.armed:
                copter.start_mission()
            return MAV_RESULT_ACCEPTED
        self._mode = int(wanted)
        if wanted is CopterMode.RTL:
            copter.rtl()
        elif wanted is CopterMode.LAND:
            copter.land()
        else:
            copter.hold()
        return MAV_RESULT_ACCEPTED

    def _starts_with_takeoff(self) -> bool:
        for item in self._copter.mission[1:]:
            if item.command in (16, 19, 20, 21, 22):
                return item.command == CMD_NAV_TAKEOFF
        return False

    def _on_command(self, message: Any, _user_data: Any) -> None:
        """The commands MAVSDK does not answer (and ArduCopter's DO_SET_MODE)."""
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
        reboot = False
        with self._lock:
            copter = self._copter
            result = MAV_RESULT_ACCEPTED
            if command == CMD_MISSION_START:
                if self.firmware is Flavour.ARDUPILOT:
                    result = (
                        self._set_copter_mode(CopterMode.AUTO)
                        if copter.armed
                        else MAV_RESULT_FAILED
                    )
                elif not copter.mission:
                    result = MAV_RESULT_FAILED
                else:
                    self._set_px4_mode(Px4Mode.MISSION)
            elif command == CMD_NAV_LAND:
                if self.firmware is Flavour.ARDUPILOT:
                    result = self._set_copter_mode(CopterMode.LAND)
                else:
                    self._set_px4_mode(Px4Mode.LAND)
            elif command == CMD_NAV_RETURN_TO_LAUNCH:
                if self.firmware is Flavour.ARDUPILOT:
                    result = self._set_copter_mode(CopterMode.RTL)
                else:
                    self._set_px4_mode(Px4Mode.RETURN_TO_LAUNCH)
            elif command == CMD_DO_CHANGE_SPEED:
                copter.change_speed(int(p[0]), p[1])
            elif command == CMD_DO_SET_MODE:
                if int(p[0]) & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                    result = self._set_copter_mode(int(p[1]))
                else:
                    result = MAV_RESULT_UNSUPPORTED
            elif command == CMD_PREFLIGHT_REBOOT_SHUTDOWN:
                if int(p[0]) == 1:
                    if copter.armed:
                        result = MAV_RESULT_FAILED
                    else:
                        reboot = True
                elif int(p[0]) != 0:
                    result = MAV_RESULT_UNSUPPORTED
            else:
                result = MAV_RESULT_UNSUPPORTED
        self._sync_action_server()
        self._send(
            "COMMAND_ACK",
            {
                "command": command,
                "result": result,
                "progress": 0,
                "result_param2": 0,
                "target_system": message.system_id,
                "target_component": message.component_id,
            },
            (message.system_id, message.component_id),
        )
        if reboot:
            self.reboot()

    def _sync_action_server(self) -> None:
        """Tell ActionServer what may be done now, so that its ACKs say what we would."""
        with self._lock:
            copter = self._copter
            ready = copter.time_s >= self.ready_after_s
            if self.firmware is Flavour.ARDUPILOT:
                armable = ready and self._mode in COPTER_ARMABLE
                takeoff = copter.on_ground and self._mode in COPTER_TAKEOFF
            else:
                armable = ready
                takeoff = copter.on_ground
            wanted = (armable, takeoff, copter.on_ground)
            link = self._link
            if wanted == self._action_state or link is None:
                return
            self._action_state = wanted
        with contextlib.suppress(Exception):
            link.action.set_armable(wanted[0], True)
            link.action.set_allow_takeoff(wanted[1])
            link.action.set_disarmable(wanted[2], True)
