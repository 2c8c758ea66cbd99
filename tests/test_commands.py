"""Commands with acknowledgement, and starting a mission per firmware, on a scripted autopilot."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

import pytest
from pymavlink.dialects.v20 import ardupilotmega as dialect

from ftpgcs.errors import CommandError
from ftpgcs.link.commands import ACK_TIMEOUT_S, RETRIES, send_command, start_mission
from ftpgcs.link.transport import Message
from ftpgcs.mission import Firmware
from tests.fakes import FakeAutopilot, FakeClock, FakeLink

ACCEPTED, DENIED, FAILED = (
    dialect.MAV_RESULT_ACCEPTED,
    dialect.MAV_RESULT_DENIED,
    dialect.MAV_RESULT_FAILED,
)
_vehicle = dialect.MAVLink(None, srcSystem=1, srcComponent=1)


class ScriptedAutopilot:
    """Answers each COMMAND_LONG with ``answer(command, nth_time)``; None: the ACK is lost."""

    sysid = 1

    def __init__(self, clock: FakeClock, answer: Callable[[int, int], int | None]) -> None:
        self.clock = clock
        self.answer = answer
        self.sent: list[tuple[int, tuple[float, ...]]] = []
        self.inbox: deque[Message] = deque()
        self.climbing = False

    def send(self, message: Message) -> None:
        if message.get_type() != "COMMAND_LONG":
            return
        command = int(message.command)
        nth = sum(1 for c, _ in self.sent if c == command)
        self.sent.append((command, (message.param1, message.param2, message.param7)))
        if command == dialect.MAV_CMD_NAV_TAKEOFF:
            self.climbing = True
        if self.climbing:
            self.inbox.append(_vehicle.global_position_int_encode(0, 0, 0, 0, 1500, 0, 0, 0, 0))
        result = self.answer(command, nth)
        if result is not None:
            self.inbox.append(_vehicle.command_ack_encode(command, result))

    def recv(self, timeout_s: float) -> Message | None:
        if self.inbox:
            return self.inbox.popleft()
        self.clock.advance(timeout_s)
        return None


def test_a_lost_ack_is_answered_by_a_resend() -> None:
    clock = FakeClock()
    link = ScriptedAutopilot(clock, lambda cmd, nth: None if nth == 0 else ACCEPTED)
    result = send_command(link, dialect.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), clock)
    assert result.sends == 2 and result.result == ACCEPTED


def test_a_refusal_is_named_and_silence_is_an_error() -> None:
    clock = FakeClock()
    link = ScriptedAutopilot(clock, lambda cmd, nth: DENIED)
    with pytest.raises(CommandError, match="COMPONENT_ARM_DISARM: refused: DENIED"):
        send_command(link, dialect.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), clock)
    clock = FakeClock()
    link = ScriptedAutopilot(clock, lambda cmd, nth: None)
    start = clock.now()
    with pytest.raises(CommandError, match="no COMMAND_ACK after 6 sends"):
        send_command(link, dialect.MAV_CMD_MISSION_START, (), clock)
    assert clock.now() - start == pytest.approx((RETRIES + 1) * ACK_TIMEOUT_S)


def test_ardupilot_start_is_guided_arm_takeoff_auto() -> None:
    clock = FakeClock()
    link = ScriptedAutopilot(clock, lambda cmd, nth: ACCEPTED)
    start_mission(link, Firmware.ARDUPILOT, 60.0, clock)
    assert [(c, p) for c, p in link.sent] == [
        (dialect.MAV_CMD_DO_SET_MODE, (1.0, 4.0, 0.0)),  # GUIDED
        (dialect.MAV_CMD_COMPONENT_ARM_DISARM, (1.0, 0.0, 0.0)),
        (dialect.MAV_CMD_NAV_TAKEOFF, (0.0, 0.0, 60.0)),
        (dialect.MAV_CMD_DO_SET_MODE, (1.0, 3.0, 0.0)),  # AUTO
    ]


def test_px4_start_is_arm_then_mission_start() -> None:
    clock = FakeClock()
    link = ScriptedAutopilot(clock, lambda cmd, nth: ACCEPTED)
    start_mission(link, Firmware.PX4, 60.0, clock)
    assert [c for c, _ in link.sent] == [
        dialect.MAV_CMD_COMPONENT_ARM_DISARM,
        dialect.MAV_CMD_MISSION_START,
    ]


def test_arming_is_retried_while_prearm_checks_fail() -> None:
    # ArduCopter refuses to arm for the first tens of seconds ("Need Position Estimate").
    clock = FakeClock()
    arm = dialect.MAV_CMD_COMPONENT_ARM_DISARM
    link = ScriptedAutopilot(clock, lambda cmd, nth: FAILED if cmd == arm and nth < 3 else ACCEPTED)
    start_mission(link, Firmware.PX4, 60.0, clock)
    assert [c for c, _ in link.sent].count(arm) == 4


def test_a_takeoff_whose_ack_was_lost_is_not_failed_by_the_refused_resend() -> None:
    # The first take-off's ACK is lost; the copter climbs; the resend is refused (it is no
    # longer landed), and the telemetry shows the climb: that is the first send's success.
    clock = FakeClock()
    takeoff = dialect.MAV_CMD_NAV_TAKEOFF
    link = ScriptedAutopilot(
        clock, lambda cmd, nth: (None if nth == 0 else FAILED) if cmd == takeoff else ACCEPTED
    )
    start_mission(link, Firmware.ARDUPILOT, 60.0, clock)
    assert [c for c, _ in link.sent].count(takeoff) == 2
    assert link.sent[-1][0] == dialect.MAV_CMD_DO_SET_MODE  # went on to AUTO


def test_px4_is_asked_to_stop_the_streams_we_do_not_read_and_ardupilot_is_left_alone() -> None:
    from ftpgcs.link.commands import quiet_streams

    px4 = ScriptedAutopilot(FakeClock(), lambda cmd, nth: None)  # ACKs lost: nothing waits
    quiet_streams(px4, Firmware.PX4)
    asked = {int(p[0]): p[1] for c, p in px4.sent if c == dialect.MAV_CMD_SET_MESSAGE_INTERVAL}
    assert asked[dialect.MAVLINK_MSG_ID_HIGHRES_IMU] == -1
    assert asked[dialect.MAVLINK_MSG_ID_GPS_RAW_INT] == 1_000_000
    # ... but never what the monitor reads.
    for kept in ("GLOBAL_POSITION_INT", "HEARTBEAT", "MISSION_CURRENT", "EXTENDED_SYS_STATE"):
        assert getattr(dialect, f"MAVLINK_MSG_ID_{kept}") not in asked
    ardupilot = ScriptedAutopilot(FakeClock(), lambda cmd, nth: ACCEPTED)
    quiet_streams(ardupilot, Firmware.ARDUPILOT)
    assert ardupilot.sent == []


def _flying(firmware: str, **settings: object) -> tuple[FakeAutopilot, FakeLink]:
    vehicle = FakeAutopilot(FakeClock(), firmware, **settings)  # type: ignore[arg-type]
    return vehicle, FakeLink(vehicle)


@pytest.mark.parametrize(
    ("firmware", "start", "p2"),
    [
        (Firmware.PX4, dialect.MAV_CMD_MISSION_START, 0.0),
        (Firmware.ARDUPILOT, dialect.MAV_CMD_DO_SET_MODE, 3.0),  # AUTO
    ],
)
def test_a_lost_mission_start_ack_is_answered_by_a_heartbeat_armed_in_mission_mode(
    firmware: Firmware, start: int, p2: float
) -> None:
    # Every ACK of the step that starts the mission is lost; the vehicle flies the mission
    # all the same, and says so in its HEARTBEAT: started, and not started again (a second
    # MISSION_START could restart the mission from its first item).
    vehicle, link = _flying(firmware.value, ack_lost=lambda cmd, p: cmd == start and p[1] == p2)
    began = link.clock.now()
    result = start_mission(link, firmware, 30.0, link.clock)
    assert vehicle.flying_mission
    assert result.command == start and not result.acknowledged and result.sends == 1
    starts = [m for _, m in link.sent_of("COMMAND_LONG") if int(m.command) == start]
    assert len(starts) == (1 if firmware is Firmware.PX4 else 2)  # ArduPilot: GUIDED, AUTO
    assert link.clock.now() - began <= ACK_TIMEOUT_S + 1e-9  # the next heartbeat


def test_an_acknowledged_start_says_so() -> None:
    vehicle, link = _flying("px4")
    result = start_mission(link, Firmware.PX4, 30.0, link.clock)
    assert result.acknowledged and vehicle.flying_mission


def test_a_start_that_never_took_is_still_an_error_when_its_ack_is_lost() -> None:
    # Armed, but the MISSION_START never arrived: its heartbeat shows it waiting, not flying.
    vehicle, link = _flying("px4", ignored=[dialect.MAV_CMD_MISSION_START])
    with pytest.raises(CommandError, match="MISSION_START: no COMMAND_ACK after 6 sends"):
        start_mission(link, Firmware.PX4, 30.0, link.clock)
    assert vehicle.armed and not vehicle.flying_mission
