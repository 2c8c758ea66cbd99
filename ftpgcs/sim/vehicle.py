"""One simulated copter autopilot on a MAVLink UDP link: its life, its clocks and its tick loop.

The protocol is MAVSDK's (``mavsdk`` 4.x, its C++ library, an implementation written
independently of ours), in a ``MavsdkLink`` the vehicle owns and drives (sim/mavsdk_link.py):
``MissionRawServer`` receives, stores and serves missions and tracks the current item
(completing one sends MISSION_ITEM_REACHED and the next MISSION_CURRENT); ``ActionServer``
answers ARM/DISARM, NAV_TAKEOFF and (PX4 flavour) DO_SET_MODE; ``TelemetryServer`` sends
SYS_STATUS, BATTERY_STATUS, GPS_RAW_INT, EXTENDED_SYS_STATE and STATUSTEXT. The flight is
``ftpgcs.sim.kinematics``; the firmware's modes and commands are sim/autopilot.py's; what
MAVSDK sends that a real autopilot would not is dropped in sim/filters.py, and what it lacks
is sent here, built in sim/reports.py: our HEARTBEAT, COMMAND_ACK for the commands MAVSDK
does not answer, GLOBAL_POSITION_INT and HOME_POSITION in simulated time, MISSION_CURRENT at
1 Hz, and ArduCopter's MISSION_ITEM_REACHED on arriving at a waypoint with a hold time (it
sends one on arrival and one when the hold ends).

What a vehicle sends, in simulated time: GLOBAL_POSITION_INT at ``telemetry_hz`` (4 Hz);
once a second HEARTBEAT, SYS_STATUS, BATTERY_STATUS, GPS_RAW_INT, EXTENDED_SYS_STATE (and at
once when the landed state changes), MISSION_CURRENT and HOME_POSITION; on events
MISSION_ITEM_REACHED with MISSION_CURRENT, COMMAND_ACK and STATUSTEXT; its wind estimate
(ArduPilot's WIND, PX4's WIND_COV) only at the rate a ground station asked for with
SET_MESSAGE_INTERVAL; and on the wall clock, as MAVSDK does by itself, AUTOPILOT_VERSION
(about 1 Hz) and an occasional PING.

Wind (``wind``): the copter flies in it (kinematics/air.py, with the firmware's
``max_airspeed_m_s`` from ftpgcs.autopilots), and its estimate is that wind with a seeded
noise; past its limit it warns once that it cannot hold position.

Signing (``signing_key``): MAVSDK has none, so a signing vehicle's UDP port is ours
(sim/signing_gate.py): unsigned and wrongly signed messages are ignored and counted
(``signing_ignored``), as ArduPilot does on SERIAL1 and up.

Faults: ``loss`` drops each datagram's message with that probability in both directions
(in the interceptors: the simulator's own receive and send path); ``mute()`` (or
``mute_after_s``, for ``mute_for_s`` if given) makes the vehicle go silent and deaf while it
flies on, ``unmute()`` brings it back; ``reboot()``
closes the link, forgets the mission, and comes back ``delay_s`` later with home where it
stands. Simulated time runs ``speedup`` times faster than the wall clock, for every timer.
"""

from __future__ import annotations

import math
import random
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from ftpgcs.autopilots import autopilot
from ftpgcs.errors import InputError
from ftpgcs.link.signing import SigningKey
from ftpgcs.planning.wind import Wind
from ftpgcs.sim.autopilot import Autopilot, own_commands
from ftpgcs.sim.filters import MessageFilter
from ftpgcs.sim.kinematics import (
    Air,
    Behaviour,
    Event,
    EventKind,
    Flavour,
    FlightParams,
    Item,
    LandedState,
)
from ftpgcs.sim.mavsdk_link import (
    CommandRequest,
    LinkConfig,
    LinkHandlers,
    MavsdkLink,
    gcs_url,
    mavsdk_url,
    quiet_mavsdk,
)
from ftpgcs.sim.reports import (
    WIND_NOISE_M_S,
    heartbeat_fields,
    home_position_fields,
    mission_current_fields,
    position_fields,
    telemetry_sample,
    wind_fields,
    wind_message_id,
)
from ftpgcs.sim.signing_gate import SigningState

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
        wind: Wind | None = None,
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
        self.wind = wind
        """The wind it flies in (None: still air); its WIND / WIND_COV estimate it, with a
        seeded noise (``WIND_NOISE_M_S``)."""
        self._wind_rng = random.Random(f"sim-wind:{sysid}:{seed}")
        self._signing = SigningState(signing_key)
        self._own_commands = own_commands(self.firmware)
        self._filter = MessageFilter(
            self._own_commands,
            float(loss),
            random.Random(f"sim-loss:{sysid}:{seed}"),
            lambda: self._muted,
            self._send,
        )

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
        self._action_state: tuple[bool, bool, bool] | None = None
        self._battery_used_s = 0.0
        self.failure: BaseException | None = None
        """Why the simulation thread stopped, if it did on its own."""
        self._boot(home)

    @property
    def loss(self) -> float:
        """The probability that a message is dropped, in each direction."""
        return self._filter.loss

    @property
    def signing_key(self) -> SigningKey | None:
        """The MAVLink 2 key it requires and signs with (None: it neither signs nor checks)."""
        return self._signing.key

    @property
    def signing_ignored(self) -> int:
        """Messages ignored as unsigned or not signed with the key (replays included)."""
        return self._signing.ignored

    # -- life cycle -------------------------------------------------------------------------

    def _boot(self, home: tuple[float, float, float]) -> None:
        lat, lon, alt = home
        self.home = (lat, lon, alt)
        self._autopilot = Autopilot(self.firmware, self.params, self.home)
        self._autopilot.copter.set_air(self._air())
        self._filter.reset()
        self._mavsdk_seq = 0
        """MAVSDK's mission server's own current item (0 after an upload, the ground
        station's choice, +1 per completion); the copter's may differ after an upload in
        flight, which keeps the copter's index but not MAVSDK's."""
        self._action_state = None
        self.boots += 1

    def _air(self) -> Air | None:
        """The wind as the copter flies it, with its firmware's airspeed limit."""
        if self.wind is None or self.wind.calm:
            return None
        limits = autopilot(self.firmware).defaults
        cap = limits.max_airspeed_m_s
        assert cap is not None  # each firmware has one (autopilots/)
        return Air(self.wind.towards_m_s, cap, limits.sideslip_exponent)

    def _open_link(self) -> MavsdkLink:
        config = LinkConfig(
            self.sysid, self.url, self._own_commands, flight_modes=self.firmware is Flavour.PX4
        )
        handlers = LinkHandlers(
            outgoing=self._filter.outgoing,
            incoming=self._filter.incoming,
            mission=self._on_mission,
            current_item=self._on_current_item,
            clear_all=self._on_clear_all,
            arm_disarm=self._on_arm_disarm,
            takeoff=self._on_takeoff,
            flight_mode=self._on_flight_mode,
            command=self._on_command,
        )
        return MavsdkLink(config, handlers, self._signing)

    def start(self) -> SimVehicle:
        if self._thread is not None:
            raise RuntimeError(f"simulated vehicle {self.sysid} already started")
        if self.quiet:
            quiet_mavsdk()
        self._wall0 = time.monotonic()
        self._boot_sim_s = 0.0
        self._link = self._open_link()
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
            ap = self._autopilot
            c = ap.copter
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
                ap.custom_mode,
                ap.mission_count,
                c.current_seq,
                c.mission_finished,
                tuple(ap.reached),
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
        next_pos = next_slow = next_wind = 0.0
        max_sleep_wall = min(0.02, 0.25 / self.speedup)
        last_landed = self._autopilot.copter.landed_state
        while not self._stop.is_set():
            if self._reboot_delay_s is not None:
                self._do_reboot()
                next_pos = next_slow = next_wind = 0.0
                last_landed = self._autopilot.copter.landed_state
                continue
            if self._armed_at_s is None and self._autopilot.copter.armed:
                self._armed_at_s = self._sim_now()
            armed_for_s = None if self._armed_at_s is None else self._sim_now() - self._armed_at_s
            if armed_for_s is not None:
                # Faults on the vehicle's flight clock (``ftpgcs demo --lose-vehicle``).
                if self.lose_in_flight_s is not None and armed_for_s >= self.lose_in_flight_s:
                    self._muted = True
                if self.land_in_flight_s is not None and armed_for_s >= self.land_in_flight_s:
                    self.land_in_flight_s = None
                    with self._lock:
                        self._autopilot.failsafe_land()
            if self.mute_after_s is not None and self._sim_now() >= self.mute_after_s:
                # The window mutes once: after it, mute() and unmute() rule again.
                quiet_s = math.inf if self.mute_for_s is None else self.mute_for_s
                self._muted = self._sim_now() < self.mute_after_s + quiet_s
                if not self._muted:
                    self.mute_after_s = None
            actions: list[Callable[[], None]] = []
            with self._lock:
                copter = self._autopilot.copter
                now = self._sim_now() - self._boot_sim_s
                wind_period = self._wind_period_s()
                if wind_period is None:
                    next_wind = math.inf
                elif next_wind == math.inf:
                    next_wind = now  # just asked for: the first at once
                while min(next_pos, next_slow, next_wind) <= now:
                    due = min(next_pos, next_slow, next_wind)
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
                    if next_wind <= due and wind_period is not None:
                        actions.append(self._wind_action())
                        next_wind = max(next_wind + wind_period, now - wind_period)
                self._advance_to(now, actions)
                if copter.landed_state is not last_landed:
                    last_landed = copter.landed_state
                    actions.append(self._extended_sys_state_action())
                wake = min(next_pos, next_slow, next_wind)
                self._changed.notify_all()
            for action in actions:
                action()
            self._sync_action_server()
            sleep = (wake - (self._sim_now() - self._boot_sim_s)) / self.speedup
            self._stop.wait(min(max(sleep, 0.0), max_sleep_wall))

    def _advance_to(self, t: float, actions: list[Callable[[], None]]) -> None:
        copter = self._autopilot.copter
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
            c = self._autopilot.copter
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
        self._link = self._open_link()
        self._sync_action_server()

    # -- events from the flight -------------------------------------------------------------

    def _on_event(self, event: Event, actions: list[Callable[[], None]]) -> None:
        """Turn a flight event into what the autopilot sends (called with the lock held)."""
        kind = event.kind
        if kind in (EventKind.SKIPPED, EventKind.REACHED):
            assert event.seq is not None
            if kind is EventKind.REACHED:
                self._autopilot.reached.append(event.seq)
            if event.seq == self._mavsdk_seq:
                if kind is EventKind.SKIPPED:
                    self._filter.hide_home_reached()
                self._mavsdk_seq += 1
                actions.append(self._complete_item)
            else:
                # MAVSDK counts from another item (the copter kept its index through an
                # upload): its report would name the wrong seq, so the vehicle says it.
                done: int = event.seq
                ap = self._autopilot
                current = mission_current_fields(ap.copter, self.firmware, ap.mode, True)
                if kind is EventKind.REACHED:
                    actions.append(lambda: self._send("MISSION_ITEM_REACHED", {"seq": done}))
                actions.append(lambda: self._send("MISSION_CURRENT", current))
        elif kind is EventKind.ARRIVED:
            seq = event.seq
            actions.append(lambda: self._send("MISSION_ITEM_REACHED", {"seq": seq}))
        elif kind is EventKind.TAKEOFF_COMPLETE:
            self._autopilot.takeoff_complete()
        elif kind is EventKind.MISSION_COMPLETE:
            actions.append(lambda: self._status_text("Mission complete"))
        elif kind is EventKind.LANDED:
            actions.append(lambda: self._status_text("Landed"))
        elif kind is EventKind.DISARMED:
            actions.append(self._disarmed_action)
        elif kind is EventKind.DRIFTING:
            speed = 0.0 if self.wind is None else self.wind.speed_m_s
            text = f"Wind {speed:.1f} m/s too strong: cannot hold position"
            actions.append(lambda: self._status_text(text, severity=4))

    def _complete_item(self) -> None:
        link = self._link
        if link is not None and not self._muted:
            link.complete_current_item()

    def _disarmed_action(self) -> None:
        link = self._link
        if link is not None:
            link.report_disarmed()
        self._status_text("Disarming motors")

    # -- sending ----------------------------------------------------------------------------

    def _send(self, name: str, fields: dict[str, Any], target: tuple[int, int] = (0, 0)) -> None:
        link = self._link
        if link is not None and not self._muted:
            link.send(name, fields, target)

    def _status_text(self, text: str, severity: int = 6) -> None:
        """STATUSTEXT: 6 is INFO, 4 WARNING."""
        self._send("STATUSTEXT", {"severity": severity, "text": text[:50], "id": 0, "chunk_seq": 0})

    def _position_action(self) -> Callable[[], None]:
        fields = position_fields(self._autopilot.copter, self.home[2])
        return lambda: self._send("GLOBAL_POSITION_INT", fields)

    def _wind_period_s(self) -> float | None:
        """Seconds between wind estimates: only as a ground station asked
        (SET_MESSAGE_INTERVAL; 0 is the default rate, 1 Hz here), None while not asked."""
        interval_us = self._filter.intervals_us.get(wind_message_id(self.firmware))
        if interval_us is None or interval_us < 0:
            return None
        return 1.0 if interval_us == 0 else max(interval_us / 1e6, 0.01)

    def _wind_action(self) -> Callable[[], None]:
        noise = (
            self._wind_rng.gauss(0.0, WIND_NOISE_M_S),
            self._wind_rng.gauss(0.0, WIND_NOISE_M_S),
        )
        name, fields = wind_fields(self._autopilot.copter, self.firmware, self.home[2], noise)
        return lambda: self._send(name, fields)

    def _extended_sys_state_action(self) -> Callable[[], None]:
        landed = int(self._autopilot.copter.landed_state)

        def send() -> None:
            link = self._link
            if link is None or self._muted:
                return
            link.publish_landed_state(landed)

        return send

    def _slow_actions(self) -> list[Callable[[], None]]:
        """The 1 Hz messages, built now (lock held) and sent later."""
        ap = self._autopilot
        c = ap.copter
        heartbeat = heartbeat_fields(c, self.firmware, ap.mode)
        current = mission_current_fields(c, self.firmware, ap.mode, bool(ap.reached))
        home = home_position_fields(c, self.home[2])
        sample = telemetry_sample(c, self.home[2], self._battery_used_s)

        def telemetry() -> None:
            link = self._link
            if link is None or self._muted:
                return
            link.publish_telemetry(sample)

        return [
            lambda: self._send("HEARTBEAT", heartbeat),
            telemetry,
            lambda: self._send("MISSION_CURRENT", current),
            lambda: self._send("HOME_POSITION", home),
        ]

    # -- the link's callbacks (MAVSDK's callback thread) ------------------------------------

    def _on_mission(self, items: list[Item]) -> None:
        with self._lock:
            self._mavsdk_seq = 0  # MAVSDK's server starts a new mission at its item 0
            self._autopilot.mission_uploaded(items)

    def _on_current_item(self, seq: int) -> None:
        with self._lock:
            if not self._filter.take_chosen(seq):
                return  # MAVSDK's own bookkeeping, not a ground station's choice
            self._mavsdk_seq = seq
            self._autopilot.choose_current(seq)

    def _on_clear_all(self) -> None:
        with self._lock:
            self._mavsdk_seq = 0
            self._autopilot.mission_cleared()

    def _on_arm_disarm(self, arm: bool, force: bool) -> None:
        with self._lock:
            text = self._autopilot.arm_disarm(arm, force)
        if text is not None:
            self._status_text(text)
        self._sync_action_server()

    def _on_takeoff(self) -> None:
        alt = self._filter.takeoff_alt_m
        with self._lock:
            self._autopilot.takeoff(alt)
        self._sync_action_server()

    def _on_flight_mode(self, mode: int) -> None:
        with self._lock:
            self._autopilot.flight_mode(mode)
        self._sync_action_server()

    def _on_command(self, request: CommandRequest) -> None:
        """The commands MAVSDK does not answer (and ArduCopter's DO_SET_MODE)."""
        with self._lock:
            result, reboot = self._autopilot.command(request)
        self._sync_action_server()
        self._send(
            "COMMAND_ACK",
            {
                "command": request.command,
                "result": result,
                "progress": 0,
                "result_param2": 0,
                "target_system": request.system_id,
                "target_component": request.component_id,
            },
            (request.system_id, request.component_id),
        )
        if reboot:
            self.reboot()

    def _sync_action_server(self) -> None:
        """Tell ActionServer what may be done now, so that its ACKs say what we would."""
        with self._lock:
            wanted = self._autopilot.permissions(self.ready_after_s)
            link = self._link
            if wanted == self._action_state or link is None:
                return
            self._action_state = wanted
        link.set_permissions(*wanted)
