"""MAVLink commands with acknowledgement, and starting a mission per firmware.

COMMAND_LONG is resent (with the confirmation field counting up, as the command protocol
asks) when no COMMAND_ACK arrives within ACK_TIMEOUT_S, at most RETRIES times; IN_PROGRESS
extends the wait. A result other than ACCEPTED is reported by name.

Starting, only ever after a verified upload and only when the user asked for it, runs the
firmware's own sequence (``Autopilot.start_steps``: ArduCopter GUIDED, arm, take off, AUTO;
PX4 arm, MISSION_START). Arming is retried while the autopilot refuses it (it lacks a
position estimate for the first tens of seconds after boot).
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass

from ftpgcs.autopilots import StepKind, autopilot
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


def send_command(
    link: Link,
    command: int,
    params: tuple[float, ...] = (),
    clock: Clock | None = None,
    accept_unacknowledged: bool = False,
    done_already: Callable[[Message], bool] | None = None,
) -> CommandResult:
    """COMMAND_LONG to the vehicle's autopilot, until COMMAND_ACK or RETRIES resends.

    ``done_already(message)`` recognises, in the telemetry heard meanwhile, that a command
    whose ACK was lost did take effect: a resent take-off is refused by a copter that is
    already climbing, and that refusal is then the first send's success.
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
    link: Link, clock: Clock, command: int, params: tuple[float, ...], patience_s: float
) -> None:
    """``command``, sent again every ARM_RETRY_S while the vehicle refuses it, for up to
    ``patience_s``."""
    deadline = clock.now() + patience_s
    while True:
        try:
            send_command(link, command, params, clock)
            return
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


def read_param(link: Link, name: str, bytewise: bool, clock: Clock | None = None) -> float | None:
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
                value = float(message.param_value)
                form = _INT_TYPES.get(int(message.param_type))
                if bytewise and form is not None:
                    raw = struct.pack("<f", value)
                    return float(struct.unpack(form, raw[: struct.calcsize(form)])[0])
                return value
    return None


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
) -> None:
    """Arm and start the uploaded mission. Call only after a verified upload."""
    clock = clock or MonotonicClock()
    for step in autopilot(firmware).start_steps(takeoff_alt_m):
        if step.kind is StepKind.ARM:
            _arm(link, clock)
        elif step.kind is StepKind.TAKEOFF:
            send_command(link, step.command, step.params, clock, done_already=_taking_off)
        else:
            # PX4 answers MISSION_START DENIED while its navigator has not yet checked the
            # mission against a fence uploaded just before (seen on SITL): it passes once it has.
            _until_accepted(link, clock, step.command, step.params, START_PATIENCE_S)
