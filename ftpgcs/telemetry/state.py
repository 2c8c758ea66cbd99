"""What each vehicle is doing, from the messages it sends: pure, no I/O, driven by handle().

The plan it is compared with is in planned.py.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

from ftpgcs.autopilots import Autopilot, by_mav_autopilot, mode_name
from ftpgcs.geodesy import LocalFrame
from ftpgcs.mission import MavCmd
from ftpgcs.planning.problem import Problem
from ftpgcs.telemetry.planned import (
    LANDED_AWAY_M,
    DataTally,
    FloatArray,
    PlannedVehicle,
    data_kept,
    fleet_collected,
)

Message = Any  # a pymavlink message; pymavlink ships no type hints

# --- MAVLink values this module reads (the dialect's numbers, named) -----------------------

AUTOPILOT_GENERIC = 0
AUTOPILOT_INVALID = 8  # a GCS or a component that is not a flight controller
MAV_TYPE_GCS = 6
MODE_FLAG_SAFETY_ARMED = 128

LANDED_UNDEFINED = 0
LANDED_ON_GROUND = 1
LANDED_IN_AIR = 2
LANDED_TAKEOFF = 3
LANDED_LANDING = 4
LANDED_STATE_NAME = {0: "undefined", 1: "on ground", 2: "in air", 3: "taking off", 4: "landing"}

MISSION_STATE_COMPLETE = 5
_UINT16_MAX = 65535

# --- One vehicle's state -----------------------------------------------------------------------


class Phase(StrEnum):
    UNKNOWN = "unknown"  # not heard yet
    ON_GROUND = "on ground"
    TAKEOFF = "takeoff"
    TRANSIT = "transit"
    DIVE = "dive"
    HOVER = "hover"
    CLIMB = "climb"
    RETURN = "return"
    LAND = "land"
    OFF_MISSION = "off mission"  # in the air in a mode that does not fly the mission


@dataclass(frozen=True)
class Position:
    lat_deg: float
    lon_deg: float
    alt_rel_m: float
    east_m: float
    north_m: float
    up_m: float
    speed_m_s: float
    """Ground speed."""
    climb_m_s: float
    boot_s: float | None
    """The vehicle's clock (time_boot_ms) when it sent this, if it gave one."""
    lat_e7: int = 0
    lon_e7: int = 0


@dataclass(frozen=True)
class LinkGap:
    """A silence of the vehicle longer than its lost threshold, after which it was heard again."""

    from_s: float
    """When it was last heard before the silence (the caller's clock, as ``handle``'s)."""
    to_s: float
    """When it was heard again."""

    @property
    def seconds(self) -> float:
        return self.to_s - self.from_s


@dataclass(frozen=True)
class StatusText:
    time_s: float
    severity: int
    text: str


STATUS_KEPT = 5
SILENT_S = 5.0
"""A vehicle not heard for this long is shown, and summed up, as lost (telemetry streams
at 1-10 Hz, and a HEARTBEAT comes every second)."""
LOST_AFTER_S = 15.0
"""``--lost-after``: with re-planning, a flying copter silent this long is out of the mission
(longer than SILENT_S: a link that drops for a few seconds is common, a re-plan is not)."""
AIRBORNE_ALT_M = 1.0
"""Without EXTENDED_SYS_STATE, an armed vehicle this far above home counts as in the air."""
HOVER_RADIUS_M = 5.0
HOVER_ALT_M = 3.0
"""A loiter item's hover begins within this of its point (ArduCopter WPNAV_RADIUS is 2 m,
PX4 NAV_ACC_RAD 2-10 m); before, the vehicle is still flying there."""
_SAME_M = 1.0
_REBOOT_S = 1.0


@dataclass(frozen=True)
class MeasuredWind:
    """A vehicle's own wind estimate: its speed and where it blows FROM (0 = north, as a
    forecast and a scenario's ``[wind]`` give it)."""

    speed_m_s: float
    from_deg: float

    @property
    def towards_m_s(self) -> tuple[float, float]:
        """The velocity of the air, east and north metres per second."""
        bearing = math.radians(self.from_deg)
        return (-self.speed_m_s * math.sin(bearing), -self.speed_m_s * math.cos(bearing))

    def text(self) -> str:
        """'9.8 m/s from 245 deg'."""
        return f"{self.speed_m_s:.1f} m/s from {self.from_deg:.0f} deg"


def measured_wind(message: Message) -> MeasuredWind | None:
    """The wind in an ArduPilot WIND or a PX4 WIND_COV, None for any other message or one
    whose numbers are not finite (PX4 sends NaN before its estimator has one).

    WIND (ardupilotmega, 168) gives the speed and the direction it comes from, in degrees
    that ArduPilot computes with atan2 (so -180..180); WIND_COV (common, 231) gives the
    air's velocity north (wind_x) and east (wind_y), the direction it blows towards.
    """
    kind = message.get_type()
    if kind == "WIND":
        speed, direction = float(message.speed), float(message.direction)
        # Exactly 0 is no estimate: ArduCopter without EK3_DRAG_* (copter.parm's case) sends
        # 0 m/s from -180 all flight, in SITL's 8 m/s wind; a real estimate is never exact.
        if not (math.isfinite(speed) and math.isfinite(direction)) or speed <= 0:
            return None
        return MeasuredWind(speed, direction % 360.0)
    if kind == "WIND_COV":
        north, east = float(message.wind_x), float(message.wind_y)
        if not (math.isfinite(north) and math.isfinite(east)):
            return None
        speed = math.hypot(east, north)
        # From is opposite to towards: the bearing of (-east, -north).
        from_deg = math.degrees(math.atan2(-east, -north)) % 360.0 if speed > 0 else 0.0
        return MeasuredWind(speed, from_deg)
    return None


@dataclass(frozen=True)
class VehicleSnapshot:
    """A vehicle's state at one moment, for the view and the summary (safe to pass on)."""

    vehicle: int
    sysid: int
    heard: bool
    mode: str
    armed: bool
    landed_state: int
    seq: int | None
    item: int | None
    """k of "item k of N"."""
    items_total: int
    items_done: int
    reached: tuple[int, ...]
    phase: Phase
    flown_s: float
    planned_s: float
    flew: bool
    landed_and_disarmed: bool
    counts: bool
    """False for a vehicle with an empty mission: it need not fly."""
    battery_pct: int | None
    voltage_v: float | None
    position: Position | None
    collected: tuple[float, ...]
    status: tuple[StatusText, ...]
    last_heard_s: float | None
    """GCS time the vehicle was last heard."""
    silent_s: float | None
    """How long since it was last heard (None: never heard)."""
    planned_sensors: tuple[int, ...]
    expected_s: float | None = None
    """The planned flight time as the firmware flies it (None: the plan does not give it);
    ``planned_s`` is the paper model's."""
    lost: bool = False
    """Heard before, and silent longer than the state's ``lost_after_s`` now; not once landed
    and disarmed (a vehicle switched off after its flight is not lost)."""
    gaps: tuple[LinkGap, ...] = ()
    """The silences it came back from, oldest first."""
    out: str | None = None
    """Why it is out of the mission (the re-planner's word), or None while it is in it."""
    wind: MeasuredWind | None = None
    """Its latest wind estimate (WIND or WIND_COV), None before it sent one."""

    @property
    def last_text(self) -> str:
        return self.status[-1].text if self.status else ""

    @property
    def landed_at_base(self) -> bool:
        here = self.position
        return (
            self.landed_and_disarmed
            and here is not None
            and math.hypot(here.east_m, here.north_m) <= LANDED_AWAY_M
        )

    @property
    def data_kept(self) -> bool:
        """Whether what it collected counts (``data_kept``)."""
        return data_kept(self.out is not None, self.landed_at_base)


def fleet_data(snaps: Iterable[VehicleSnapshot], n: int) -> FloatArray:
    """Data collected from each of n sensors that the fleet keeps (``data_kept``)."""
    return fleet_collected((s.collected for s in snaps if s.data_kept), n)


class VehicleState:
    """One vehicle, updated only by ``handle(message, now_s)``; every other member reads.

    ``now_s`` is any monotonic clock in seconds (the monitor's, or a test's): the state never
    reads a clock itself. Silent for more than ``lost_after_s``, the vehicle is lost; heard
    again, the silence is kept in ``gaps``.
    """

    def __init__(
        self,
        planned: PlannedVehicle,
        problem: Problem,
        frame: LocalFrame,
        sysid: int,
        lost_after_s: float = SILENT_S,
    ) -> None:
        self.planned = planned
        self.lost_after_s = lost_after_s
        self.gaps: list[LinkGap] = []
        self.frame = frame
        self.sysid = sysid
        self.autopilot: int | None = None
        self.custom_mode = 0
        self.base_mode = 0
        self.mode = ""
        self.armed = False
        self.landed_state = LANDED_UNDEFINED
        self.position: Position | None = None
        self.current_seq: int | None = None
        self.mission_total: int | None = None
        self.mission_complete = False
        self.max_seq_in_air: int | None = None
        self.reached: set[int] = set()
        self.reached_order: list[int] = []
        self.battery_pct: int | None = None
        self.voltage_v: float | None = None
        self.wind: MeasuredWind | None = None
        self.status: deque[StatusText] = deque(maxlen=STATUS_KEPT)
        self._chunks: dict[int, list[str]] = {}
        self.first_heard_s: float | None = None
        self.last_heard_s: float | None = None
        self.boot_s: float | None = None
        self.rebooted = False
        self.flight_start_s: float | None = None
        self.flight_end_s: float | None = None
        self.flight_start_boot_s: float | None = None
        self.flight_end_boot_s: float | None = None
        self._start_boot_pending = False
        self._end_boot_pending = False
        self.been_in_mission_mode = False
        self.messages = 0
        self.tally = DataTally(problem)

    @property
    def vehicle(self) -> int:
        return self.planned.vehicle

    # -- updating -------------------------------------------------------------------------

    def handle(self, message: Message, now_s: float) -> None:
        """Take one message from this vehicle's autopilot (the caller has checked the source)."""
        kind = message.get_type()
        if kind == "HEARTBEAT" and not self._is_autopilot_heartbeat(message):
            return
        self.messages += 1
        if self.first_heard_s is None:
            self.first_heard_s = now_s
        if self.last_heard_s is not None and now_s - self.last_heard_s > self.lost_after_s:
            self.gaps.append(LinkGap(self.last_heard_s, now_s))
        self.last_heard_s = now_s
        self._clock(message)
        before = self.position
        handler = _HANDLERS.get(kind)
        if handler is not None:
            handler(self, message, now_s)
        self._update_flight(now_s)
        if self.position is not before and self.position is not None:
            # The flight's ends on the vehicle's clock are the first position reports at or
            # after them: the same samples the CSV log holds, so the report times alike.
            if self._start_boot_pending:
                self.flight_start_boot_s = self.position.boot_s
                self._start_boot_pending = False
            if self._end_boot_pending:
                self.flight_end_boot_s = self.position.boot_s
                self._end_boot_pending = False

    @staticmethod
    def _is_autopilot_heartbeat(message: Message) -> bool:
        return int(message.type) != MAV_TYPE_GCS and int(message.autopilot) != AUTOPILOT_INVALID

    def _clock(self, message: Message) -> None:
        boot_ms = getattr(message, "time_boot_ms", None)
        if not boot_ms:
            return  # absent, or 0: a sender that does not keep the time
        boot_s = float(boot_ms) / 1000.0
        if self.boot_s is not None and boot_s < self.boot_s - _REBOOT_S:
            self.rebooted = True
        self.boot_s = boot_s

    def _heartbeat(self, message: Message, now_s: float) -> None:
        self.autopilot = int(message.autopilot)
        self.base_mode = int(message.base_mode)
        self.custom_mode = int(message.custom_mode)
        self.mode = mode_name(self.autopilot, self.custom_mode)
        self.armed = bool(self.base_mode & MODE_FLAG_SAFETY_ARMED)
        if self.in_mission_mode:
            self.been_in_mission_mode = True

    def _position(self, message: Message, now_s: float) -> None:
        lat_e7, lon_e7 = int(message.lat), int(message.lon)
        if lat_e7 == 0 and lon_e7 == 0:
            return  # no position fix yet
        lat, lon = lat_e7 / 1e7, lon_e7 / 1e7
        alt_rel_m = int(message.relative_alt) / 1000.0
        east, north, _ = self.frame.to_local(lat, lon)
        speed = math.hypot(int(message.vx), int(message.vy)) / 100.0
        boot = int(message.time_boot_ms) / 1000.0 if message.time_boot_ms else None
        self.position = Position(
            lat,
            lon,
            alt_rel_m,
            float(east),
            float(north),
            alt_rel_m,
            speed,
            -int(message.vz) / 100.0,
            boot,
            lat_e7,
            lon_e7,
        )
        self.tally.add((float(east), float(north), alt_rel_m), boot, now_s)

    def _mission_current(self, message: Message, now_s: float) -> None:
        seq = int(message.seq)
        self.current_seq = seq
        total = int(getattr(message, "total", 0) or 0)
        if 0 < total < _UINT16_MAX:
            self.mission_total = total
        if int(getattr(message, "mission_state", 0) or 0) == MISSION_STATE_COMPLETE:
            self.mission_complete = True
        # Only progress made in the air counts: on the ground the current item can be a
        # leftover of an earlier flight, and PX4 resets it to the start after landing.
        if self.in_air and (self.max_seq_in_air is None or seq > self.max_seq_in_air):
            self.max_seq_in_air = seq

    def _item_reached(self, message: Message, now_s: float) -> None:
        seq = int(message.seq)
        # PX4 repeats each MISSION_ITEM_REACHED about once a second for ten seconds.
        if seq not in self.reached:
            self.reached.add(seq)
            self.reached_order.append(seq)

    def _statustext(self, message: Message, now_s: float) -> None:
        text = message.text
        if isinstance(text, bytes | bytearray):
            text = bytes(text).split(b"\0", 1)[0].decode("utf-8", "replace")
        chunk_id = int(getattr(message, "id", 0) or 0)
        if chunk_id == 0:
            self.status.append(StatusText(now_s, int(message.severity), str(text)))
            return
        # A long text comes in 50-character chunks sharing an id; a shorter chunk ends it.
        parts = self._chunks.setdefault(chunk_id, [])
        parts.append(str(text))
        if len(text) < 50 or len(parts) >= 8:
            del self._chunks[chunk_id]
            self.status.append(StatusText(now_s, int(message.severity), "".join(parts)))

    def _sys_status(self, message: Message, now_s: float) -> None:
        remaining = int(message.battery_remaining)
        if remaining >= 0:
            self.battery_pct = remaining
        mv = int(message.voltage_battery)
        if 0 < mv < _UINT16_MAX:
            self.voltage_v = mv / 1000.0

    def _wind(self, message: Message, now_s: float) -> None:
        wind = measured_wind(message)
        if wind is not None:
            self.wind = wind

    def _battery_status(self, message: Message, now_s: float) -> None:
        if int(message.id) != 0:
            return  # the first battery is the one SYS_STATUS also reports
        remaining = int(message.battery_remaining)
        if remaining >= 0:
            self.battery_pct = remaining
        cells = [int(v) for v in message.voltages if 0 < int(v) < _UINT16_MAX]
        if cells:
            self.voltage_v = sum(cells) / 1000.0

    def _extended_sys_state(self, message: Message, now_s: float) -> None:
        self.landed_state = int(message.landed_state)

    def _update_flight(self, now_s: float) -> None:
        air = self.in_air
        if self.flight_start_s is None:
            if self.armed and air:
                self.flight_start_s = now_s
                self._start_boot_pending = True
            return
        if not self.armed and not air:
            if self.flight_end_s is None:
                self.flight_end_s = now_s
                self._end_boot_pending = True
        elif air and self.flight_end_s is not None:
            # Off again after landing: the flight goes on, counted from the first take-off.
            self.flight_end_s = None
            self.flight_end_boot_s = None
            self._end_boot_pending = False

    def new_mission(self, planned: PlannedVehicle) -> None:
        """A mission uploaded in flight (a re-plan) replaces the one it flew: its progress
        starts again; its flight, its position and the data it gathered go on."""
        self.planned = planned
        self.current_seq = None
        self.mission_total = None
        self.mission_complete = False
        self.max_seq_in_air = None
        self.reached = set()
        self.reached_order = []

    # -- reading --------------------------------------------------------------------------

    @property
    def heard(self) -> bool:
        return self.first_heard_s is not None

    @property
    def pilot(self) -> Autopilot | None:
        """The firmware its HEARTBEAT names, if it is one we know."""
        return None if self.autopilot is None else by_mav_autopilot(self.autopilot)

    @property
    def in_mission_mode(self) -> bool:
        pilot = self.pilot
        if pilot is not None:
            return self.mode in pilot.mission_modes
        return True  # an autopilot whose modes we do not know: trust the mission items

    @property
    def in_air(self) -> bool:
        if self.landed_state != LANDED_UNDEFINED:
            return self.landed_state in (LANDED_IN_AIR, LANDED_TAKEOFF, LANDED_LANDING)
        if self.position is not None:
            return self.armed and self.position.up_m > AIRBORNE_ALT_M
        return self.armed

    @property
    def flew(self) -> bool:
        return self.flight_start_s is not None

    @property
    def landed_and_disarmed(self) -> bool:
        """Down and disarmed after having flown (before take-off this is False)."""
        return self.flight_end_s is not None

    def flown_s(self, now_s: float) -> float:
        """Time from the first armed moment in the air to landed and disarmed (or to now).

        On the vehicle's clock when it gives one at both ends (the time_boot_ms of the first
        position report at or after each), so a simulation run faster than real time is timed
        as its vehicles fly; otherwise on the ground station's clock.
        """
        if self.flight_start_s is None:
            return 0.0
        start_boot = self.flight_start_boot_s
        end_boot = self.flight_end_boot_s if self.flight_end_boot_s is not None else self.boot_s
        if start_boot is not None and end_boot is not None and end_boot >= start_boot:
            return end_boot - start_boot
        end = self.flight_end_s if self.flight_end_s is not None else now_s
        return max(0.0, end - self.flight_start_s)

    @property
    def done_seqs(self) -> set[int]:
        """Flight items done: reported reached, or passed (PX4 can merge or miss a report)."""
        flight = [item.seq for item in self.planned.flight_items]
        done = self.reached & set(flight)
        top = self.max_seq_in_air
        if top is not None:
            done |= {s for s in flight if s < top}
            if flight and top == flight[-1] and (self.landed_and_disarmed or self.mission_complete):
                done.add(top)  # the last item (the landing) ends on the ground
        return done

    @property
    def item_number(self) -> int | None:
        if self.landed_and_disarmed and self.planned.flight_items:
            top = self.max_seq_in_air
            if top is not None and top == self.planned.flight_items[-1].seq:
                return len(self.planned.flight_items)
        return self.planned.item_number(self.current_seq)

    @property
    def phase(self) -> Phase:
        if not self.heard:
            return Phase.UNKNOWN
        if not self.in_air:
            return Phase.ON_GROUND
        mode, pilot = self.mode, self.pilot
        if pilot is not None:
            if mode in pilot.return_modes:
                return Phase.LAND if self.landed_state == LANDED_LANDING else Phase.RETURN
            if mode in pilot.land_modes:
                return Phase.LAND
            if mode in pilot.takeoff_modes or (
                mode in pilot.start_modes and not self.been_in_mission_mode
            ):
                return Phase.TAKEOFF
        if not self.in_mission_mode:
            return Phase.OFF_MISSION
        return self._mission_phase()

    def _mission_phase(self) -> Phase:
        by_landed = {LANDED_TAKEOFF: Phase.TAKEOFF, LANDED_LANDING: Phase.LAND}
        if self.current_seq is None:
            return by_landed.get(self.landed_state, Phase.OFF_MISSION)
        item = self.planned.nav_from(self.current_seq)
        if item is None:
            return by_landed.get(self.landed_state, Phase.OFF_MISSION)
        command = item.command
        if command == MavCmd.NAV_TAKEOFF:
            return Phase.TAKEOFF
        if command == MavCmd.NAV_RETURN_TO_LAUNCH:
            return Phase.RETURN
        target = self.planned.targets[item.seq]
        before = self.planned.previous_target(item.seq)
        here = self.position
        near = here is not None and (
            math.hypot(here.east_m - target[0], here.north_m - target[1]) <= HOVER_RADIUS_M
        )
        at_home = math.hypot(target[0], target[1]) <= _SAME_M
        if command == MavCmd.NAV_LAND:
            if here is None or near:
                return Phase.LAND
            return Phase.RETURN if at_home else Phase.TRANSIT
        if command == MavCmd.NAV_LOITER_TIME and (
            here is None or (near and abs(here.up_m - target[2]) <= HOVER_ALT_M)
        ):
            return Phase.HOVER
        if math.hypot(target[0] - before[0], target[1] - before[1]) <= _SAME_M:
            if target[2] < before[2] - _SAME_M:
                return Phase.DIVE
            if target[2] > before[2] + _SAME_M:
                return Phase.CLIMB
            return Phase.HOVER
        return Phase.RETURN if at_home else Phase.TRANSIT

    def silent_s(self, now_s: float) -> float | None:
        """How long since it was last heard (None: never heard)."""
        return None if self.last_heard_s is None else max(0.0, now_s - self.last_heard_s)

    def snapshot(self, now_s: float) -> VehicleSnapshot:
        silent_s = self.silent_s(now_s)
        return VehicleSnapshot(
            vehicle=self.vehicle,
            sysid=self.sysid,
            heard=self.heard,
            mode=self.mode,
            armed=self.armed,
            landed_state=self.landed_state,
            seq=self.current_seq,
            item=self.item_number,
            items_total=len(self.planned.flight_items),
            items_done=len(self.done_seqs),
            reached=tuple(self.reached_order),
            phase=self.phase,
            flown_s=self.flown_s(now_s),
            planned_s=self.planned.planned_time_s,
            flew=self.flew,
            landed_and_disarmed=self.landed_and_disarmed,
            counts=not self.planned.empty,
            battery_pct=self.battery_pct,
            voltage_v=self.voltage_v,
            position=self.position,
            collected=tuple(float(x) for x in self.tally.collected),
            status=tuple(self.status),
            last_heard_s=self.last_heard_s,
            silent_s=silent_s,
            planned_sensors=self.planned.sensors,
            expected_s=self.planned.expected_time_s,
            lost=(
                silent_s is not None
                and silent_s > self.lost_after_s
                and not self.landed_and_disarmed
            ),
            gaps=tuple(self.gaps),
            wind=self.wind,
        )


_HANDLERS = {
    "HEARTBEAT": VehicleState._heartbeat,
    "GLOBAL_POSITION_INT": VehicleState._position,
    "MISSION_CURRENT": VehicleState._mission_current,
    "MISSION_ITEM_REACHED": VehicleState._item_reached,
    "STATUSTEXT": VehicleState._statustext,
    "SYS_STATUS": VehicleState._sys_status,
    "BATTERY_STATUS": VehicleState._battery_status,
    "EXTENDED_SYS_STATE": VehicleState._extended_sys_state,
    "WIND": VehicleState._wind,
    "WIND_COV": VehicleState._wind,
}
HANDLED_TYPES = frozenset(_HANDLERS)
