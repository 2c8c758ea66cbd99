"""What ftpgcs needs to know of an autopilot, in one place per firmware.

Each firmware is one subclass (``ardupilot.py``, ``px4.py``), as Skybrush keeps one class per
autopilot: how it stores a mission item and what it reads back, whether seq 0 is a home item,
how it rounds a hover, which DO_CHANGE_SPEED types it honours, its default speeds,
accelerations and acceptance radius, its flight modes and how a mission is started. Mission
building, verification, expected times, commands and telemetry ask it; none of them branches
on the firmware itself.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from enum import StrEnum
from typing import ClassVar

from ftpgcs.items import (
    POSITIONAL,
    Firmware,
    MavCmd,
    MavFrame,
    MissionItem,
    MissionType,
    SpeedType,
)
from ftpgcs.planning.flight_time import AutopilotParams, with_overrides


class StepKind(StrEnum):
    MODE = "mode"  # COMMAND_LONG DO_SET_MODE
    ARM = "arm"  # retried while pre-arm checks refuse it
    TAKEOFF = "takeoff"  # a lost ACK is forgiven once telemetry shows the climb
    MISSION = "mission"  # the command that starts the mission: a lost ACK is answered by a
    # HEARTBEAT armed in a mission mode (or MISSION_CURRENT moving on while armed)
    COMMAND = "command"  # any other command


@dataclass(frozen=True)
class StartStep:
    """One COMMAND_LONG of the sequence that starts an uploaded mission."""

    kind: StepKind
    command: int
    params: tuple[float, ...] = ()
    label: str = ""


@dataclass(frozen=True)
class FenceStance:
    """What a vehicle will make of an uploaded fence, read from its parameters."""

    warning: str | None
    """Why it will not enforce the fence (or may not), in words; None when it will."""
    on_breach: str | None
    """What it does when it leaves the fence, in words ("return to launch"); None: unknown."""


MAV_CMD_DO_SET_MODE = 176
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_MISSION_START = 300
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1


Params = tuple[float, float, float, float]


def kept(
    item: MissionItem,
    frame: int,
    params: Params,
    position: tuple[int, int, float] = (0, 0, 0.0),
    autocontinue: int | None = None,
) -> MissionItem:
    """``item`` as a firmware keeps it: its frame, params and position (x, y, z) as stored;
    never 'current' (that is the vehicle's state, not the mission's)."""
    x, y, z = position
    p1, p2, p3, p4 = params
    return replace(
        item,
        frame=int(frame),
        param1=p1,
        param2=p2,
        param3=p3,
        param4=p4,
        x=x,
        y=y,
        z=z,
        current=0,
        autocontinue=item.autocontinue if autocontinue is None else autocontinue,
    )


def _same(a: float, b: float, tolerance: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= tolerance + 1e-6 * abs(a)


def _fence_differences(a: MissionItem, b: MissionItem) -> list[str]:
    """A fence item is its command, position and param1 (vertex count or radius): all that
    ArduPilot keeps of one, and all that either firmware enforces."""
    where = f"fence item {a.seq}"
    if a.command != b.command:
        return [f"{where}: command {a.command} read back as {b.command}"]
    out = []
    if (a.x, a.y) != (b.x, b.y):
        out.append(f"{where}: position {a.x},{a.y} read back as {b.x},{b.y}")
    if not _same(a.param1, b.param1, 1e-3):
        out.append(f"{where}: param1 {a.param1} read back as {b.param1}")
    return out


class Autopilot(ABC):
    """One firmware's facts and habits. Instances are stateless; see ``autopilot()``."""

    firmware: ClassVar[Firmware]
    mav_autopilot: ClassVar[int]
    """MAV_AUTOPILOT in its HEARTBEAT, and QGroundControl's .plan firmwareType."""
    home_at_seq0: ClassVar[bool]
    """Whether seq 0 of its mission is the home position (ArduPilot) or a real item (PX4)."""
    defaults: ClassVar[AutopilotParams]
    """Its published parameter defaults, as the expected flight time and robustness use them."""
    max_hover_s: ClassVar[float]
    min_hover_s: ClassVar[float]
    """The shortest hover it holds at the point: where the robustness model needs a stop."""
    hover_step_s: ClassVar[float]
    """The step ``hover_s`` rounds hover times up to."""
    altitude_resolution_m: ClassVar[float]
    """The step in which it keeps an item's altitude."""
    vertical_speed_items: ClassVar[bool]
    """Whether DO_CHANGE_SPEED's climb and descent types set its vertical speeds."""
    waypoint_acceptance_param2: ClassVar[bool]
    """Whether it honours NAV_WAYPOINT param2 (the item's own acceptance radius)."""
    mission_modes: ClassVar[frozenset[str]]
    """Mode names (as ``mode_name`` gives them) in which it flies the uploaded mission."""
    return_modes: ClassVar[frozenset[str]]
    land_modes: ClassVar[frozenset[str]]
    takeoff_modes: ClassVar[frozenset[str]]
    start_modes: ClassVar[frozenset[str]] = frozenset()
    """Modes its start sequence takes off in before the mission (ArduCopter: GUIDED)."""
    params_bytewise: ClassVar[bool]
    """Whether PARAM_VALUE carries an integer's bytes in its float (PX4), not its value cast
    to a float (ArduPilot): the two encodings the parameter protocol allows."""
    fence_switch: ClassVar[str]
    """The parameter that makes it enforce an uploaded fence (0: it keeps but ignores it)."""
    fence_params: ClassVar[tuple[str, ...]]
    """The parameters that decide whether and how it enforces a fence (``fence_switch``
    first): read after every fence upload, and set by ``fence_settings``."""
    quiet_streams: ClassVar[tuple[tuple[int, float], ...]] = ()
    """(message id, interval in microseconds, -1: off) for the streams a ground station of
    ours has no use for, asked for once it is heard (MAV_CMD_SET_MESSAGE_INTERVAL)."""

    def params(self, overrides: dict[str, float] | None = None) -> AutopilotParams:
        """Its defaults with a scenario's [autopilot] overrides in place."""
        return with_overrides(self.defaults, overrides)

    # --- the mission as it keeps it -------------------------------------------------------

    @abstractmethod
    def stored(self, item: MissionItem) -> MissionItem:
        """``item`` as this firmware keeps it and reads it back (its own packed form)."""

    @abstractmethod
    def hover_s(self, need_s: float) -> float:
        """A hover of at least ``need_s`` as this firmware will store and fly it."""

    def differences(self, sent: Sequence[MissionItem], read: Sequence[MissionItem]) -> list[str]:
        """What differs between a mission uploaded and the one read back (empty: the same).

        Both sides are compared in the firmware's stored form, so what it drops or packs
        (params it has no room for, its altitude step) is not a difference, and anything it
        does keep must match: command, frame, position, altitude, the params it stores.
        """
        if len(sent) != len(read):
            return [f"{len(sent)} items sent, {len(read)} read back"]
        out = []
        for raw_a, raw_b in zip(sent, read, strict=True):
            if raw_a.mission_type == MissionType.FENCE:
                out += _fence_differences(raw_a, raw_b)
                continue
            if self.home_at_seq0 and raw_a.seq == 0:
                continue  # its seq 0 is its own home, whatever we sent
            # Compared as stored, reported as sent and as read.
            a, b = self.stored(raw_a), self.stored(raw_b)
            where = f"item {raw_a.seq}"
            if a.command != b.command:
                out.append(f"{where}: command {raw_a.command} read back as {raw_b.command}")
                continue
            if a.command in POSITIONAL:
                if a.frame != b.frame:
                    out.append(f"{where}: frame {raw_a.frame} read back as {raw_b.frame}")
                if (a.x, a.y) != (b.x, b.y):
                    out.append(
                        f"{where}: position {raw_a.x},{raw_a.y} read back as {raw_b.x},{raw_b.y}"
                    )
                if not _same(a.z, b.z, self.altitude_resolution_m * 1.01):
                    out.append(f"{where}: altitude {raw_a.z} read back as {raw_b.z}")
            pairs = zip(a.params, b.params, raw_a.params, raw_b.params, strict=True)
            for k, (pa, pb, sa, sb) in enumerate(pairs, start=1):
                if not _same(pa, pb, 1e-4):
                    out.append(f"{where}: param{k} {sa} read back as {sb}")
            if a.autocontinue != b.autocontinue:
                out.append(
                    f"{where}: autocontinue {raw_a.autocontinue} read back as {raw_b.autocontinue}"
                )
        return out

    # --- building missions ----------------------------------------------------------------

    def speed_items(self, horizontal_m_s: float, vertical_m_s: float) -> list[MissionItem]:
        """DO_CHANGE_SPEED items (unnumbered) that set the planned speeds."""
        speeds = [(SpeedType.GROUND_SPEED, horizontal_m_s)]
        if self.vertical_speed_items:
            speeds += [
                (SpeedType.CLIMB_SPEED, vertical_m_s),
                (SpeedType.DESCENT_SPEED, vertical_m_s),
            ]
        return [
            MissionItem(
                0, MavFrame.MISSION, MavCmd.DO_CHANGE_SPEED, param1=kind, param2=speed, param3=-1.0
            )
            for kind, speed in speeds
        ]

    def waypoint_param2(self, acceptance_radius_m: float) -> float:
        """NAV_WAYPOINT param2 for a pass-by waypoint: the acceptance radius, where honoured."""
        return acceptance_radius_m if self.waypoint_acceptance_param2 else 0.0

    # --- the fence ------------------------------------------------------------------------

    @abstractmethod
    def fence_settings(self, current: Mapping[str, float]) -> dict[str, float]:
        """The values of ``fence_params`` that make it enforce an uploaded fence, given their
        ``current`` values (all of them read), in the order to set them."""

    @abstractmethod
    def fence_stance(self, values: Mapping[str, float | None]) -> FenceStance:
        """What it will make of an uploaded fence with these ``fence_params`` values (None:
        the parameter did not answer)."""

    # --- flying ---------------------------------------------------------------------------

    @abstractmethod
    def mode_name(self, custom_mode: int) -> str:
        """HEARTBEAT custom_mode as its own ground stations name it."""

    @abstractmethod
    def start_steps(self, takeoff_alt_m: float) -> tuple[StartStep, ...]:
        """The commands that start an uploaded (and verified) mission, in order."""
