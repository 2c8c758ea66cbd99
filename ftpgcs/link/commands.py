"""MAVLink commands with acknowledgement, and starting a mission per firmware.

COMMAND_LONG is resent (with the confirmation field counting up, as the command protocol
asks) when no COMMAND_ACK arrives within ACK_TIMEOUT_S, at most RETRIES times; IN_PROGRESS
extends the wait. A result other than ACCEPTED is reported by name.

Starting, only ever after a verified upload and only when the user asked for it, runs the
firmware's own sequence (``Autopilot.start_steps``: ArduCopter GUIDED, arm, take off, AUTO;
PX4 arm, MISSION_START). Arming is retried while the autopilot refuses it (it lacks a
position estimate for the first tens of seconds after boot). The step that starts the
mission is answered, as a pilot reads it, by a HEARTBEAT that shows the vehicle armed in its
mission mode even when the COMMAND_ACK is lost; it is then not sent again (a second
MISSION_START can restart a mission already under way).
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass

from ftpgcs.autopilots import Autopilot, StepKind, autopilot
from ftpgcs.errors import CommandError, Failure
from ftpgcs.items import Firmware
from ftpgcs.link.transport import (
    AUTOPILOT_COMPID,
    Clock,
    Link,
    Message,
    MonotonicClock,
    encoder,
    mavlink,
)

ACK_TIMEOUT_S = 1.0
RETRIES = 5
ARM_PATIENCE_S = 60.0
ARM_RETRY_S = 2.0
START_PATIENCE_S = 10.0


def result_name(code: int) -> str:
    entry = mavlink.enums["MAV_RESULT"].get(code)
    return entry.name.removeprefix("MAV_RESULT_") if entry is not None else f"code {code}"


def command_name(command: int) -> str:
    entry = mavlink.enums["MAV_CMD"].get(command)
    return entry.name.removeprefix("MAV_CMD_") if entry is not None else f"command {command}"


@dataclass(frozen=True)
class CommandResult:
    command: int
    result: int
    sends: int
    acknowledged: bool = True
    """False: no COMMAND_ACK came, but the telemetry answered (``answered_by``)."""


def send_command(
    link: Link,
    command: int,
    params: tuple[float, ...] = (),
    clock: Clock | None = None,
    accept_unacknowledged: bool = False,
    done_already: Callable[[Message], bool] | None = None,
    answered_by: Callable[[Message], bool] | None = None,
) -> CommandResult:
    """COMMAND_LONG to the vehicle's autopilot, until COMMAND_ACK or RETRIES resends.

    ``done_already(message)`` recognises, in the telemetry heard meanwhile, that a command
    whose ACK was lost did take effect: a resent take-off is refused by a copter that is
    already climbing, and that refusal is then the first send's success.
    ``answered_by(message)`` recognises telemetry that answers the command as surely as its
    ACK would: once heard, the command is done (ACCEPTED, not acknowledged) and not resent.
    """
    clock = clock or MonotonicClock()
    p = (*params, *([0.0] * (7 - len(params))))
    sends = 0
    took_effect = False
    for confirmation in range(RETRIES + 1):
        link.send(
            encoder.command_long_encode(
                link.sysid, AUTOPILOT_COMPID, command, confirmation % 256, *p
            )
        )
        sends += 1
        deadline = clock.now() + ACK_TIMEOUT_S
        while (left := deadline - clock.now()) > 0:
            message = link.recv(left)
            if message is None:
                break
            if done_already is not None and done_already(message):
                took_effect = True
            if answered_by is not None and answered_by(message):
                return CommandResult(
                    command, mavlink.MAV_RESULT_ACCEPTED, sends, acknowledged=False
                )
            if message.get_type() != "COMMAND_ACK" or int(message.command) != command:
                continue
            result = int(message.result)
            if result == mavlink.MAV_RESULT_IN_PROGRESS:
                deadline = clock.now() + ACK_TIMEOUT_S * 3
                continue
            if result == mavlink.MAV_RESULT_ACCEPTED:
                return CommandResult(command, result, sends)
            if sends > 1 and took_effect:
                return CommandResult(command, mavlink.MAV_RESULT_ACCEPTED, sends)
            raise CommandError(
                link.sysid,
                command_name(command),
                f"refused: {result_name(result)}",
                Failure.REFUSED,
            )
    if accept_unacknowledged:
        return CommandResult(command, -1, sends)
    raise CommandError(
        link.sysid, command_name(command), f"no COMMAND_ACK after {sends} sends", Failure.NO_ANSWER
    )


def _arm(link: Link, clock: Clock) -> None:
    # Pre-arm checks fail until the estimator has a position: try again.
    _until_accepted(link, clock, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), ARM_PATIENCE_S)


def _until_accepted(
    link: Link,
    clock: Clock,
    command: int,
    params: tuple[float, ...],
    patience_s: float,
    answered_by: Callable[[Message], bool] | None = None,
) -> CommandResult:
    """``command``, sent again every ARM_RETRY_S while the vehicle refuses it, for up to
    ``patience_s``."""
    deadline = clock.now() + patience_s
    while True:
        try:
            return send_command(link, command, params, clock, answered_by=answered_by)
        except CommandError as error:
            if error.kind is not Failure.REFUSED or clock.now() > deadline:
                raise
            _drain(link, clock, ARM_RETRY_S)


def _taking_off(message: Message) -> bool:
    kind = message.get_type()
    if kind == "GLOBAL_POSITION_INT":
        return int(message.relative_alt) > 500  # mm: half a metre up
    if kind == "EXTENDED_SYS_STATE":
        return int(message.landed_state) in (
            mavlink.MAV_LANDED_STATE_IN_AIR,
            mavlink.MAV_LANDED_STATE_TAKEOFF,
        )
    return False


class FlyingTheMission:
    """Telemetry that shows a mission start took effect, whether or not its ACK came: a
    HEARTBEAT armed in one of the autopilot's mission modes, or, armed, MISSION_CURRENT moving
    on from the item it showed first. Only messages heard after the command was sent count
    (it is called with each as it arrives)."""

    def __init__(self, pilot: Autopilot) -> None:
        self._pilot = pilot
        self._armed = False
        self._first_seq: int | None = None

    def __call__(self, message: Message) -> bool:
        kind = message.get_type()
        if kind == "HEARTBEAT":
            self._armed = bool(int(message.base_mode) & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            mode = self._pilot.mode_name(int(message.custom_mode))
            return self._armed and mode in self._pilot.mission_modes
        if kind == "MISSION_CURRENT":
            seq = int(message.seq)
            if self._first_seq is None:
                self._first_seq = seq
                return False
            return self._armed and seq > self._first_seq
        return False


def _drain(link: Link, clock: Clock, seconds: float) -> list[Message]:
    heard = []
    deadline = clock.now() + seconds
    while (left := deadline - clock.now()) > 0:
        message = link.recv(left)
        if message is not None:
            heard.append(message)
    return heard


PARAM_REPLY_S = 1.0


_INT_TYPES = {
    mavlink.MAV_PARAM_TYPE_UINT8: "<B",
    mavlink.MAV_PARAM_TYPE_INT8: "<b",
    mavlink.MAV_PARAM_TYPE_UINT16: "<H",
    mavlink.MAV_PARAM_TYPE_INT16: "<h",
    mavlink.MAV_PARAM_TYPE_UINT32: "<I",
    mavlink.MAV_PARAM_TYPE_INT32: "<i",
}


@dataclass(frozen=True)
class ParamValue:
    """A parameter as the vehicle reported it (PARAM_VALUE), its value decoded."""

    name: str
    value: float
    param_type: int
    """MAV_PARAM_TYPE: how it is encoded in PARAM_SET."""


def fetch_param(
    link: Link, name: str, bytewise: bool, clock: Clock | None = None
) -> ParamValue | None:
    """The vehicle's parameter ``name`` (PARAM_REQUEST_READ), or None when it never says.

    ``bytewise``: the autopilot sends an integer parameter's bytes in the float field (PX4)
    rather than the integer cast to a float (ArduPilot).
    """
    clock = clock or MonotonicClock()
    request = encoder.param_request_read_encode(
        link.sysid, AUTOPILOT_COMPID, name.encode("ascii"), -1
    )
    for _ in range(RETRIES + 1):
        link.send(request)
        deadline = clock.now() + PARAM_REPLY_S
        while (left := deadline - clock.now()) > 0:
            message = link.recv(left)
            if message is None:
                break
            if message.get_type() == "PARAM_VALUE" and _param_id(message) == name:
                return _decoded(message, name, bytewise)
    return None


def read_param(link: Link, name: str, bytewise: bool, clock: Clock | None = None) -> float | None:
    """The value of the vehicle's parameter ``name``, or None when it never says."""
    found = fetch_param(link, name, bytewise, clock)
    return None if found is None else found.value


def set_param(
    link: Link, current: ParamValue, value: float, bytewise: bool, clock: Clock | None = None
) -> ParamValue:
    """Set a parameter (PARAM_SET, of the type ``current`` was read with) and return what
    the vehicle then reports. A vehicle that keeps another value, or never answers, is a
    CommandError naming the parameter."""
    clock = clock or MonotonicClock()
    name = current.name
    form = _INT_TYPES.get(current.param_type)
    wire = float(value)
    if bytewise and form is not None:
        # PX4 copies the four bytes of param_value into the parameter whatever its type: an
        # INT32 of 3 travels as the float whose bytes are 03 00 00 00, not as 3.0.
        raw = struct.pack(form, int(value)).ljust(4, b"\0")
        wire = float(struct.unpack("<f", raw)[0])
    request = encoder.param_set_encode(
        link.sysid, AUTOPILOT_COMPID, name.encode("ascii"), wire, current.param_type
    )
    seen: ParamValue | None = None
    sends = 0
    for _ in range(RETRIES + 1):
        link.send(request)
        sends += 1
        deadline = clock.now() + PARAM_REPLY_S
        while (left := deadline - clock.now()) > 0:
            message = link.recv(left)
            if message is None:
                break
            if message.get_type() == "PARAM_VALUE" and _param_id(message) == name:
                seen = _decoded(message, name, bytewise)
                if seen.value == float(value):
                    return seen
    if seen is None:
        raise CommandError(
            link.sysid,
            f"PARAM_SET {name}",
            f"no PARAM_VALUE after {sends} sends",
            Failure.NO_ANSWER,
        )
    raise CommandError(
        link.sysid,
        f"PARAM_SET {name}",
        f"set to {value:g}, but the vehicle reports {seen.value:g}: the value did not take",
        Failure.REFUSED,
    )


def _decoded(message: Message, name: str, bytewise: bool) -> ParamValue:
    value = float(message.param_value)
    param_type = int(message.param_type)
    form = _INT_TYPES.get(param_type)
    if bytewise and form is not None:
        raw = struct.pack("<f", value)
        value = float(struct.unpack(form, raw[: struct.calcsize(form)])[0])
    return ParamValue(name, value, param_type)


def _param_id(message: Message) -> str:
    raw = message.param_id
    text = raw.decode("ascii", "replace") if isinstance(raw, bytes) else str(raw)
    return text.rstrip("\x00")


def quiet_streams(link: Link, firmware: Firmware) -> None:
    """Ask the vehicle to stop the streams we do not read (``Autopilot.quiet_streams``).

    Best effort and unacknowledged: a lost request only leaves a stream on.
    """
    for message_id, interval_us in autopilot(firmware).quiet_streams:
        link.send(
            encoder.command_long_encode(
                link.sysid,
                AUTOPILOT_COMPID,
                mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                0,
                float(message_id),
                float(interval_us),
                0,
                0,
                0,
                0,
                0,
            )
        )


def start_mission(
    link: Link, firmware: Firmware, takeoff_alt_m: float, clock: Clock | None = None
) -> CommandResult:
    """Arm and start the uploaded mission. Call only after a verified upload.

    The result is that of the step that started the mission (``acknowledged`` False when its
    ACK was lost and the vehicle's heartbeat answered instead).
    """
    clock = clock or MonotonicClock()
    pilot = autopilot(firmware)
    started: CommandResult | None = None
    for step in pilot.start_steps(takeoff_alt_m):
        if step.kind is StepKind.ARM:
            _arm(link, clock)
        elif step.kind is StepKind.TAKEOFF:
            send_command(link, step.command, step.params, clock, done_already=_taking_off)
        else:
            # PX4 answers MISSION_START DENIED while its navigator has not yet checked the
            # mission against a fence uploaded just before (seen on SITL): it passes once it has.
            flying = FlyingTheMission(pilot) if step.kind is StepKind.MISSION else None
            result = _until_accepted(
                link, clock, step.command, step.params, START_PATIENCE_S, answered_by=flying
            )
            if step.kind is StepKind.MISSION:
                started = result
    if started is None:  # every firmware marks the step that starts its mission
        raise ValueError(f"{pilot.firmware}: no start step is marked StepKind.MISSION")
    return started


def set_current_item(link: Link, seq: int, last_ok: int, clock: Clock | None = None) -> int:
    """MISSION_SET_CURRENT(``seq``), resent until MISSION_CURRENT says an item of ``seq`` to
    ``last_ok`` is current (the copter may already have moved past instant items); returns
    the sends. Raises CommandError when it never does: the copter flies from elsewhere."""
    clock = clock or MonotonicClock()
    for sends in range(1, RETRIES + 2):
        link.send(encoder.mission_set_current_encode(link.sysid, AUTOPILOT_COMPID, seq))
        deadline = clock.now() + ACK_TIMEOUT_S
        while (left := deadline - clock.now()) > 0:
            message = link.recv(left)
            if (
                message is not None
                and message.get_type() == "MISSION_CURRENT"
                and seq <= int(message.seq) <= last_ok
            ):
                return sends
    raise CommandError(
        link.sysid,
        "MISSION_SET_CURRENT",
        f"item {seq} never reported current ({RETRIES + 1} sends)",
        Failure.NO_ANSWER,
    )
