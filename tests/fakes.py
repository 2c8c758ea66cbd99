"""Test doubles for the mission protocol: a fake clock and a scripted vehicle behind a fake link.

The vehicle is a small state machine driven by the messages it gets and by the fake clock; it
never sleeps. Every message crosses the fake link as bytes (packed by the sender, parsed by the
receiver), so the float32 params and altitude and the int32 positions are what a real peer sees.

Faults are named by message kind, or kind and seq: ``lose_in={"MISSION_COUNT": 1}`` loses the
first count the vehicle would receive, ``lose_out={"MISSION_REQUEST_INT:3": 1}`` the first
request for item 3 it sends, ``repeat_in={"MISSION_ITEM_INT:2": 1}`` delivers item 2 twice.
``loss=p`` with ``seed`` loses any message either way with probability p.
"""

from __future__ import annotations

import random
import struct
from collections import deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from enum import Enum
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as dialect

from ftpgcs.link.transport import AUTOPILOT_COMPID, GCS_COMPID, GCS_SYSID, Message
from ftpgcs.mission import POSITIONAL, MissionItem

ACCEPTED = dialect.MAV_MISSION_ACCEPTED
ReadBack = Callable[[Sequence[MissionItem]], list[MissionItem]]


class FakeClock:
    """The injected Clock: time moves only when told to."""

    def __init__(self, start_s: float = 1000.0) -> None:
        self.t = start_s

    def now(self) -> float:
        return self.t

    def advance(self, seconds: float) -> None:
        if seconds < 0:
            raise ValueError(f"a clock does not go back ({seconds} s)")
        self.t += seconds

    def advance_to(self, t: float) -> None:
        """To ``t`` exactly (adding the difference could miss it by a rounding)."""
        self.t = max(self.t, t)


class WrongSeq(Enum):
    """How a vehicle answers an item other than the one it asked for."""

    INVALID_SEQUENCE = "invalid_sequence"
    """ArduPilot: MISSION_ACK INVALID_SEQUENCE, and it keeps waiting for the one it asked for."""
    IGNORE = "ignore"
    """PX4: drop it; its re-request timer keeps running."""
    IGNORE_RESTART_TIMER = "ignore_restart_timer"
    """MAVSDK 4.1's MissionRawServer: drop it, but any item restarts its re-request timer."""


class AfterDone(Enum):
    """How a vehicle that is not receiving answers a mission item (the GCS resending one)."""

    IGNORE = "ignore"  # MAVSDK's MissionRawServer
    ERROR = "error"  # ArduPilot: MISSION_ACK ERROR
    REACK = "reack"  # PX4: the last item again is answered by ACCEPTED again, others ERROR


@dataclass(frozen=True)
class Event:
    t: float
    way: str  # "in": to the vehicle, "out": from it
    kind: str
    seq: int | None
    code: int | None  # a MISSION_ACK's type
    lost: bool


class _Faults:
    """Counters per "KIND" or "KIND:SEQ": each use of a matching rule takes one off."""

    def __init__(self, rules: Mapping[str, int] | None) -> None:
        self.left = dict(rules or {})

    def take(self, kind: str, seq: int | None) -> bool:
        for key in (f"{kind}:{seq}", kind):
            if self.left.get(key, 0) > 0:
                self.left[key] -= 1
                return True
        return False


def _wire(message: Message, sender: Any, receiver: Any) -> Message:
    """The message as the other end decodes it, after packing by ``sender``."""
    decoded = receiver.parse_buffer(message.pack(sender))
    assert decoded is not None and len(decoded) == 1, decoded
    return decoded[0]


def _item_from(message: Message) -> MissionItem:
    x, y = message.x, message.y
    if message.get_type() == "MISSION_ITEM":  # float degrees
        x, y = round(x * 1e7), round(y * 1e7)
    return MissionItem(
        int(message.seq),
        int(message.frame),
        int(message.command),
        int(message.current),
        int(message.autocontinue),
        float(message.param1),
        float(message.param2),
        float(message.param3),
        float(message.param4),
        int(x),
        int(y),
        float(message.z),
        int(message.mission_type),
    )


class FakeVehicle:
    """The vehicle side of the mission protocol (upload and download), scripted.

    The defaults follow the spec with ArduPilot's timing: it asks with MISSION_REQUEST_INT,
    re-requests an item 1 s after asking for it, cancels an upload after 8 s without an item,
    answers a wrong item with INVALID_SEQUENCE and ignores items once the upload is done.
    ``ardupilot()``, ``px4()`` and ``mavsdk()`` build vehicles that behave like those.
    """

    def __init__(
        self,
        clock: FakeClock,
        *,
        sysid: int = 1,
        legacy_requests: bool = False,
        dead: bool = False,
        lose_in: Mapping[str, int] | None = None,
        lose_out: Mapping[str, int] | None = None,
        repeat_in: Mapping[str, int] | None = None,
        repeat_out: Mapping[str, int] | None = None,
        loss: float = 0.0,
        seed: int = 0,
        count_acks: Iterable[int] = (),
        final_ack: int = ACCEPTED,
        wrong_seq: WrongSeq = WrongSeq.INVALID_SEQUENCE,
        after_done: AfterDone = AfterDone.IGNORE,
        rerequest_s: float | None = 1.0,
        rerequests: int | None = None,
        partial_on_timeout: bool = False,
        cancel_s: float | None = 8.0,
        read_back: ReadBack | None = None,
        mission: Sequence[MissionItem] = (),
    ) -> None:
        self.clock = clock
        self.sysid = sysid
        self.legacy_requests = legacy_requests
        self.dead = dead
        self._lose_in, self._lose_out = _Faults(lose_in), _Faults(lose_out)
        self._repeat_in, self._repeat_out = _Faults(repeat_in), _Faults(repeat_out)
        self.loss = loss
        self._rng = random.Random(seed)
        self._count_acks = deque(count_acks)
        self.final_ack = final_ack
        self.wrong_seq = wrong_seq
        self.after_done = after_done
        self.rerequest_s = rerequest_s
        self.rerequests = rerequests
        self.partial_on_timeout = partial_on_timeout
        self.cancel_s = cancel_s
        self.read_back = read_back
        self.mission: list[MissionItem] = list(mission)
        """What the vehicle has stored (changed only by an upload it accepted)."""
        self.fence: list[MissionItem] = []
        """Its fence (MAV_MISSION_TYPE_FENCE, or any type but 0), kept apart, read back as sent."""
        self.mission_type = 0
        """The mission type of the transfer under way: every reply carries it."""
        self.log: list[Event] = []
        self.outbox: deque[Message] = deque()
        self._mav = dialect.MAVLink(None, srcSystem=sysid, srcComponent=AUTOPILOT_COMPID)
        self._gcs_mav = dialect.MAVLink(None, srcSystem=GCS_SYSID, srcComponent=GCS_COMPID)
        self._parse_in = dialect.MAVLink(None)
        self._parse_out = dialect.MAVLink(None)
        # upload state
        self.receiving = False
        self._count = 0
        self._expected = 0
        self._buffer: list[MissionItem] = []
        self._asked_at = 0.0
        self._item_at = 0.0
        self._rerequests_done = 0
        self._last_count: int | None = None  # of the last completed upload
        self._served: list[MissionItem] | None = None  # the download in progress

    # -- personalities ------------------------------------------------------------------

    @classmethod
    def ardupilot(cls, clock: FakeClock, home: MissionItem, **overrides: Any) -> FakeVehicle:
        """Asks with the legacy MISSION_REQUEST, answers a stray item after the upload with
        MISSION_ACK ERROR, and reads seq 0 back as its own ``home``
        (libraries/GCS_MAVLink/MissionItemProtocol.cpp and GCS_Common.cpp)."""
        settings: dict[str, Any] = {
            "legacy_requests": True,
            "after_done": AfterDone.ERROR,
            "read_back": ardupilot_home(home),
        }
        return cls(clock, **(settings | overrides))

    @classmethod
    def px4(cls, clock: FakeClock, **overrides: Any) -> FakeVehicle:
        """Re-requests after 0.25 s, gives up after 5 s, re-ACKs a repeated last item, reads
        frame 3 back as 6 and non-positional items as frame 2
        (src/modules/mavlink/mavlink_mission.cpp)."""
        settings: dict[str, Any] = {
            "wrong_seq": WrongSeq.IGNORE,
            "after_done": AfterDone.REACK,
            "rerequest_s": 0.25,
            "cancel_s": 5.0,
            "read_back": px4_frames,
        }
        return cls(clock, **(settings | overrides))

    @classmethod
    def mavsdk(cls, clock: FakeClock, **overrides: Any) -> FakeVehicle:
        """MAVSDK 4.1's MissionRawServer: re-requests 5 times 0.5 s apart, then gives up without
        a word and keeps what it got so far; ignores an unexpected item but restarts its timer
        on it (all seen on loopback)."""
        settings: dict[str, Any] = {
            "wrong_seq": WrongSeq.IGNORE_RESTART_TIMER,
            "rerequest_s": 0.5,
            "rerequests": 5,
            "partial_on_timeout": True,
            "cancel_s": None,
        }
        return cls(clock, **(settings | overrides))

    # -- what the tests read ------------------------------------------------------------

    def events(
        self, way: str, kind: str | None = None, *, seq: int | None = None, lost: bool = False
    ) -> list[Event]:
        """Messages that went ``way`` ("in" or "out"): those delivered, or with ``lost`` those
        the faults took."""
        return [
            e
            for e in self.log
            if e.way == way
            and (kind is None or e.kind == kind)
            and (seq is None or e.seq == seq)
            and e.lost == lost
        ]

    # -- the link's side ----------------------------------------------------------------

    def deliver(self, message: Message) -> Message:
        """A message from the ground station; returns it as decoded here."""
        decoded = _wire(message, self._gcs_mav, self._parse_in)
        kind, seq = decoded.get_type(), getattr(decoded, "seq", None)
        lost = self._lose_in.take(kind, seq) or self._random_loss()
        self._record("in", decoded, lost)
        if lost or self.dead or getattr(decoded, "target_system", 0) not in (0, self.sysid):
            return decoded
        for _ in range(2 if self._repeat_in.take(kind, seq) else 1):
            self._handle(decoded)
        return decoded

    def next_due(self) -> float | None:
        """When the vehicle will next act on its own (a re-request, a cancel), if ever."""
        if not self.receiving or self.dead:
            return None
        due = []
        if self.rerequest_s is not None:
            due.append(self._asked_at + self.rerequest_s)
        if self.cancel_s is not None:
            due.append(self._item_at + self.cancel_s)
        return min(due) if due else None

    def poll(self) -> None:
        """Act on the clock: re-request the awaited item, or give the upload up."""
        if not self.receiving or self.dead:
            return
        now = self.clock.now()
        if self.cancel_s is not None and now >= self._item_at + self.cancel_s:
            self.receiving = False
            self._ack(dialect.MAV_MISSION_OPERATION_CANCELLED)
        elif self.rerequest_s is not None and now >= self._asked_at + self.rerequest_s:
            if self.rerequests is not None and self._rerequests_done >= self.rerequests:
                # MAVSDK: a TIMEOUT for its user, nothing on the link, and the items received
                # so far replace the stored mission.
                self.receiving = False
                if self.partial_on_timeout:
                    self.mission = self._buffer
                return
            self._rerequests_done += 1
            self._request(self._expected)

    # -- the protocol -------------------------------------------------------------------

    def _handle(self, m: Message) -> None:
        kind = m.get_type()
        if kind == "MISSION_COUNT":
            self.mission_type = int(m.mission_type)
            self._on_count(int(m.count))
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._on_item(_item_from(m))
        elif kind == "MISSION_REQUEST_LIST":
            if self.receiving:
                self._ack(dialect.MAV_MISSION_DENIED)  # ArduPilot: not while an upload runs
                return
            self.mission_type = int(m.mission_type)
            if self.mission_type != 0:  # a fence (or rally points) is read back as sent
                self._served = list(self.fence)
            else:
                stored = list(self.mission)
                self._served = self.read_back(stored) if self.read_back else stored
            self._send(
                self._mav.mission_count_encode(
                    GCS_SYSID, GCS_COMPID, len(self._served), self.mission_type
                )
            )
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._serve(int(m.seq), legacy=kind == "MISSION_REQUEST")

    def _on_count(self, count: int) -> None:
        if self._count_acks:
            code = self._count_acks.popleft()
            if code != ACCEPTED:
                self._ack(code)
                return
        # A new count restarts an upload in progress (ArduPilot does, for the same GCS).
        self._count, self._expected, self._buffer = count, 0, []
        self._item_at = self.clock.now()
        self._rerequests_done = 0
        if count == 0:
            self._complete()
            return
        self.receiving = True
        self._request(0)

    def _on_item(self, item: MissionItem) -> None:
        if not self.receiving:
            if self.after_done is AfterDone.ERROR:
                self._ack(dialect.MAV_MISSION_ERROR)
            elif self.after_done is AfterDone.REACK:
                last = self._last_count is not None and item.seq == self._last_count - 1
                self._ack(ACCEPTED if last else dialect.MAV_MISSION_ERROR)
            return
        if item.seq != self._expected:
            if self.wrong_seq is WrongSeq.INVALID_SEQUENCE:
                self._ack(dialect.MAV_MISSION_INVALID_SEQUENCE)
            elif self.wrong_seq is WrongSeq.IGNORE_RESTART_TIMER:
                self._asked_at = self.clock.now()
            return
        self._buffer.append(item)
        self._expected += 1
        self._item_at = self.clock.now()
        self._rerequests_done = 0
        if self._expected == self._count:
            self._complete()
        else:
            self._request(self._expected)

    def _complete(self) -> None:
        self.receiving = False
        self._last_count = self._count
        if self.final_ack == ACCEPTED and self.mission_type != 0:
            self.fence = self._buffer
        elif self.final_ack == ACCEPTED:
            self.mission = self._buffer
        self._ack(self.final_ack)

    def _serve(self, seq: int, legacy: bool) -> None:
        if self.receiving:
            self._ack(dialect.MAV_MISSION_DENIED)
            return
        served = self._served if self._served is not None else self.mission
        if not 0 <= seq < len(served):
            self._ack(dialect.MAV_MISSION_INVALID_SEQUENCE)
            return
        i = served[seq]
        if legacy:  # ArduPilot answers the float request with the float item
            self._send(
                self._mav.mission_item_encode(
                    GCS_SYSID,
                    GCS_COMPID,
                    i.seq,
                    i.frame,
                    i.command,
                    i.current,
                    i.autocontinue,
                    i.param1,
                    i.param2,
                    i.param3,
                    i.param4,
                    i.x / 1e7,
                    i.y / 1e7,
                    i.z,
                    i.mission_type,
                )
            )
            return
        self._send(
            self._mav.mission_item_int_encode(
                GCS_SYSID,
                GCS_COMPID,
                i.seq,
                i.frame,
                i.command,
                i.current,
                i.autocontinue,
                i.param1,
                i.param2,
                i.param3,
                i.param4,
                i.x,
                i.y,
                i.z,
                i.mission_type,
            )
        )

    def _request(self, seq: int) -> None:
        self._asked_at = self.clock.now()
        encode = (
            self._mav.mission_request_encode
            if self.legacy_requests
            else self._mav.mission_request_int_encode
        )
        self._send(encode(GCS_SYSID, GCS_COMPID, seq, self.mission_type))

    def _ack(self, code: int) -> None:
        self._send(self._mav.mission_ack_encode(GCS_SYSID, GCS_COMPID, code, self.mission_type))

    def _send(self, message: Message) -> None:
        decoded = _wire(message, self._mav, self._parse_out)
        kind, seq = decoded.get_type(), getattr(decoded, "seq", None)
        lost = self._lose_out.take(kind, seq) or self._random_loss()
        self._record("out", decoded, lost)
        if not lost:
            self.outbox.extend([decoded] * (2 if self._repeat_out.take(kind, seq) else 1))

    def _random_loss(self) -> bool:
        return self.loss > 0 and self._rng.random() < self.loss

    def _record(self, way: str, m: Message, lost: bool) -> None:
        code = int(m.type) if m.get_type() == "MISSION_ACK" else None
        seq = int(m.seq) if hasattr(m, "seq") else None
        self.log.append(Event(self.clock.now(), way, m.get_type(), seq, code, lost))


class FakeLink:
    """The Link protocol in memory: ``send`` hands the message to the vehicle at once;
    ``recv`` returns the vehicle's next reply, letting fake time run to the vehicle's own
    next action, or advances the clock by the whole timeout and returns None."""

    # More steps than any transfer needs: a state machine that stops advancing time is a
    # bug, and it should fail the test rather than hang it.
    MAX_STEPS = 100_000

    def __init__(self, vehicle: FakeVehicle) -> None:
        self.vehicle = vehicle
        self.sysid = vehicle.sysid
        self.clock = vehicle.clock
        self.sent: list[tuple[float, Message]] = []
        """(time, message as the vehicle decoded it) for everything the ground station sent."""
        self._steps = 0

    def send(self, message: Message) -> None:
        self._step()
        self.sent.append((self.clock.now(), self.vehicle.deliver(message)))

    def recv(self, timeout_s: float) -> Message | None:
        deadline = self.clock.now() + max(timeout_s, 0.0)
        while True:
            self._step()
            self.vehicle.poll()
            if self.vehicle.outbox:
                return self.vehicle.outbox.popleft()
            due = self.vehicle.next_due()
            if due is None or due > deadline:
                break
            self.clock.advance_to(due)
        self.clock.advance_to(deadline)
        return None

    def sent_of(self, kind: str) -> list[tuple[float, Message]]:
        return [(t, m) for t, m in self.sent if m.get_type() == kind]

    def _step(self) -> None:
        self._steps += 1
        if self._steps > self.MAX_STEPS:
            raise AssertionError("FakeLink: too many steps; is the protocol looping?")


# -- how vehicles change a mission when they read it back ---------------------------------


def px4_frames(items: Sequence[MissionItem]) -> list[MissionItem]:
    """PX4: frame 3 comes back as 6, 0 as 5, and non-positional items as frame 2."""
    as_int = {0: 5, 3: 6}
    return [
        replace(i, frame=as_int.get(i.frame, i.frame) if i.command in POSITIONAL else 2)
        for i in items
    ]


def ardupilot_home(home: MissionItem) -> ReadBack:
    """ArduPilot: seq 0 is its own home, whatever was uploaded there."""

    def read_back(items: Sequence[MissionItem]) -> list[MissionItem]:
        return [replace(home, seq=0), *items[1:]] if items else []

    return read_back


def corrupt(seq: int, **changes: Any) -> ReadBack:
    """One item read back with ``changes`` (a bad store, a mixed old and new mission)."""

    def read_back(items: Sequence[MissionItem]) -> list[MissionItem]:
        return [replace(i, **changes) if i.seq == seq else i for i in items]

    return read_back


# -- a vehicle that also flies: commands, parameters, heartbeats ----------------------------

ARMED = dialect.MAV_MODE_FLAG_SAFETY_ARMED
CUSTOM = dialect.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
_INT_FORMS = {
    dialect.MAV_PARAM_TYPE_UINT8: "<B",
    dialect.MAV_PARAM_TYPE_INT8: "<b",
    dialect.MAV_PARAM_TYPE_INT16: "<h",
    dialect.MAV_PARAM_TYPE_INT32: "<i",
}


class FakeAutopilot(FakeVehicle):
    """A FakeVehicle that also answers commands and parameters and sends a HEARTBEAT (and,
    while it flies the mission, MISSION_CURRENT) every second of fake time.

    ``firmware`` "ardupilot" or "px4" decides its mode numbers, its MAV_AUTOPILOT and how it
    encodes integer parameters (ArduPilot: the value cast to a float; PX4: the integer's
    bytes in the float). ``params`` are name -> (value, MAV_PARAM_TYPE); ``stuck`` names
    parameters that answer a PARAM_SET with their old value. ``ack_lost(command, params)``
    says whether the COMMAND_ACK of one COMMAND_LONG is lost on its way back; the command
    takes effect all the same, as on a real vehicle. ``ignored`` commands have no effect and
    no ACK (a vehicle that never got them).
    """

    MODES: Mapping[str, Mapping[str, int]] = {
        "ardupilot": {"GUIDED": 4, "AUTO": 3, "LOITER": 5},
        "px4": {"LOITER": (4 << 16) | (3 << 24), "MISSION": (4 << 16) | (4 << 24)},
    }

    def __init__(
        self,
        clock: FakeClock,
        firmware: str,
        *,
        params: Mapping[str, tuple[float, int]] | None = None,
        stuck: Iterable[str] = (),
        ack_lost: Callable[[int, tuple[float, ...]], bool] | None = None,
        ignored: Iterable[int] = (),
        **overrides: Any,
    ) -> None:
        super().__init__(clock, **overrides)
        self.ack_lost = ack_lost
        self.ignored = set(ignored)
        self.firmware = firmware
        self.params = dict(params or {})
        self.stuck = set(stuck)
        self.armed = False
        self.mode = self.MODES[firmware]["LOITER"]
        self.flying_mission = False
        self.current_seq = 0
        self._next_beat = clock.now()

    @property
    def mission_mode(self) -> int:
        return self.MODES[self.firmware]["AUTO" if self.firmware == "ardupilot" else "MISSION"]

    def next_due(self) -> float | None:
        due = super().next_due()
        return self._next_beat if due is None else min(due, self._next_beat)

    def poll(self) -> None:
        super().poll()
        if self.dead or self.clock.now() < self._next_beat:
            return
        self._next_beat = self.clock.now() + 1.0
        mav_autopilot = 3 if self.firmware == "ardupilot" else 12
        base = CUSTOM | (ARMED if self.armed else 0)
        self._send(self._mav.heartbeat_encode(2, mav_autopilot, base, self.mode, 4))
        if self.flying_mission:
            self.current_seq += 1
            self._send(self._mav.mission_current_encode(self.current_seq))

    def _handle(self, m: Message) -> None:
        kind = m.get_type()
        if kind == "COMMAND_LONG":
            self._command(int(m.command), float(m.param1), float(m.param2))
        elif kind == "PARAM_REQUEST_READ":
            self._param_value(_text(m.param_id))
        elif kind == "PARAM_SET":
            name = _text(m.param_id)
            if name in self.params and name not in self.stuck:
                _, param_type = self.params[name]
                self.params[name] = (self._decode(float(m.param_value), param_type), param_type)
            self._param_value(name)
        else:
            super()._handle(m)

    def _command(self, command: int, p1: float, p2: float) -> None:
        if command in self.ignored:
            return
        if command == dialect.MAV_CMD_COMPONENT_ARM_DISARM:
            self.armed = p1 == 1.0
        elif command == dialect.MAV_CMD_DO_SET_MODE:
            self.mode = int(p2)
        elif command == dialect.MAV_CMD_MISSION_START:
            self.mode = self.mission_mode
        self.flying_mission = self.armed and self.mode == self.mission_mode
        if self.ack_lost is None or not self.ack_lost(command, (p1, p2)):
            self._send(self._mav.command_ack_encode(command, dialect.MAV_RESULT_ACCEPTED))

    def _param_value(self, name: str) -> None:
        if name not in self.params:
            return  # as both firmwares do for a name they do not know
        value, param_type = self.params[name]
        index = list(self.params).index(name)
        wire = self._encode(value, param_type)
        self._send(
            self._mav.param_value_encode(
                name.encode("ascii"), wire, param_type, len(self.params), index
            )
        )

    def _encode(self, value: float, param_type: int) -> float:
        form = _INT_FORMS.get(param_type)
        if self.firmware != "px4" or form is None:
            return value
        raw = struct.pack(form, int(value)).ljust(4, b"\0")
        return float(struct.unpack("<f", raw)[0])

    def _decode(self, wire: float, param_type: int) -> float:
        form = _INT_FORMS.get(param_type)
        if self.firmware != "px4" or form is None:
            return float(int(wire)) if form is not None else wire
        raw = struct.pack("<f", wire)
        return float(struct.unpack(form, raw[: struct.calcsize(form)])[0])


def _text(raw: bytes | str) -> str:
    text = raw.decode("ascii", "replace") if isinstance(raw, bytes) else str(raw)
    return text.rstrip("\x00")
