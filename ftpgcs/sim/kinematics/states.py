"""What the simulated copter reports: its landed state, what it is doing, and its events."""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum, StrEnum


class LandedState(IntEnum):
    """MAV_LANDED_STATE, as EXTENDED_SYS_STATE reports it."""

    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


class Behaviour(StrEnum):
    """What the copter is doing; the vehicle maps flight modes onto these."""

    IDLE = "idle"  # on the ground, or hovering where it stopped
    TAKEOFF = "takeoff"  # a take-off command (not the mission's), then hover
    MISSION = "mission"
    LAND = "land"
    RTL = "rtl"


class EventKind(StrEnum):
    """What happened in the flight that the autopilot reports."""

    SKIPPED = "skipped"
    """ArduPilot's home item (seq 0) passed over when a mission starts: no MISSION_ITEM_REACHED."""
    ARRIVED = "arrived"
    """At a waypoint with a hold time: ArduCopter sends MISSION_ITEM_REACHED here too."""
    REACHED = "reached"
    """The current mission item is complete (MISSION_ITEM_REACHED, then the next is current)."""
    MISSION_COMPLETE = "mission_complete"
    TAKEOFF_COMPLETE = "takeoff_complete"
    """A take-off command (not a mission item) reached its altitude."""
    TOUCHDOWN = "touchdown"
    DRIFTING = "drifting"
    """The wind is stronger than the copter can fly against: it is blown off its hover or
    its leg (said once per wind; an autopilot warns of it)."""
    LANDED = "landed"
    DISARMED = "disarmed"


@dataclass(frozen=True)
class Event:
    """One thing that happened, at its exact simulated time (and the mission item's seq)."""

    kind: EventKind
    time_s: float
    seq: int | None = None
