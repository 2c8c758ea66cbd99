"""What the copter flies for a command or a mission item: a ``Task`` of segments, then a hold.

Each firmware's reading of an item is here (``FlightParams`` says which): where a take-off
climbs to and whether it then flies to the item's position, how a landing approaches, what a
return to launch does, how long a hold lasts, and which positions mean "here".
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

from .items import ABSOLUTE_FRAMES, Cmd, Item
from .motion import Segment, SegmentKind
from .params import FlightParams
from .states import Behaviour
from .tangent import Tangent, Vec


@dataclass
class Task:
    """What the copter works through: segments in order, then a hold, then it is complete."""

    behaviour: Behaviour
    segments: deque[Segment] = field(default_factory=deque)
    seq: int | None = None
    hold_s: float = 0.0
    arrived_s: float | None = None
    arrival_event: bool = False
    lands: bool = False
    instant: bool = False


def takeoff_task(here_m: Vec, home_m: Vec, alt_m: float) -> Task:
    """A take-off command: straight up to ``alt_m`` above home, then hover."""
    task = Task(Behaviour.TAKEOFF)
    task.segments.append(Segment(SegmentKind.CLIMB, (here_m[0], here_m[1], home_m[2] + alt_m)))
    return task


def hold_task() -> Task:
    """Stop and hover where it is."""
    task = Task(Behaviour.IDLE)
    task.segments.append(Segment(SegmentKind.BRAKE))
    return task


def land_task() -> Task:
    """Stop, then land where it is."""
    task = Task(Behaviour.LAND, lands=True)
    task.segments.extend([Segment(SegmentKind.BRAKE), Segment(SegmentKind.LAND)])
    return task


def rtl_task(
    params: FlightParams, here_m: Vec, home_m: Vec, behaviour: Behaviour, seq: int | None
) -> Task:
    """Return to launch: climb to the return altitude if lower, fly home, hover, land."""
    p = params
    here = here_m
    home = home_m
    task = Task(behaviour, seq=seq, lands=True)
    task.segments.append(Segment(SegmentKind.BRAKE))
    alt = max(here[2], home[2] + p.rtl_alt_m)
    task.segments.append(Segment(SegmentKind.MOVE, (here[0], here[1], alt)))
    task.segments.append(Segment(SegmentKind.MOVE, (home[0], home[1], alt)))
    if p.rtl_loiter_s > 0:
        task.segments.append(Segment(SegmentKind.WAIT, seconds=p.rtl_loiter_s))
    task.segments.append(Segment(SegmentKind.LAND))
    return task


def item_target(
    params: FlightParams, tangent: Tangent, item: Item, here_m: Vec, home_m: Vec
) -> Vec:
    """Where a navigation item leads, in the plane's metres (home's altitude from the frame)."""
    p = params
    here = here_m
    if p.zero_position_is_here and item.x == 0 and item.y == 0:
        east, north = here[0], here[1]
    else:
        east, north = tangent.to_local(item.x / 1e7, item.y / 1e7)
    if item.frame in ABSOLUTE_FRAMES:
        up = float(item.z) - tangent.alt_amsl_m
    else:
        up = float(item.z) + home_m[2]
    if p.zero_position_is_here and item.z == 0 and item.command != Cmd.NAV_LAND:
        up = here[2]
    return (east, north, up)


def hold_seconds(params: FlightParams, p1: float) -> float:
    """A waypoint's or loiter's hold time as the firmware keeps it."""
    if not math.isfinite(p1) or p1 <= 0:
        return 0.0
    # ArduCopter keeps the time as uint16 whole seconds (a C cast: truncation).
    return float(min(int(p1), 65535)) if params.whole_second_holds else p1


def nav_item_task(
    params: FlightParams,
    tangent: Tangent,
    item: Item,
    seq: int,
    here_m: Vec,
    home_m: Vec,
    on_ground: bool,
) -> Task:
    """A NAV_TAKEOFF, NAV_LAND, NAV_WAYPOINT or NAV_LOITER_TIME item, flown from ``here_m``."""
    p = params
    here = here_m
    command = item.command
    task = Task(Behaviour.MISSION, seq=seq)
    target = item_target(p, tangent, item, here, home_m)
    if command == Cmd.NAV_TAKEOFF:
        climb_to = max(target[2], here[2])
        task.segments.append(Segment(SegmentKind.CLIMB, (here[0], here[1], climb_to)))
        far = math.hypot(target[0] - here[0], target[1] - here[1])
        if p.takeoff_flies_to_position and far > p.acceptance_radius_m:
            task.segments.append(Segment(SegmentKind.MOVE, (target[0], target[1], climb_to)))
        task.segments[-1].marks_arrival = True
    elif command == Cmd.NAV_LAND:
        task.lands = True
        if math.hypot(target[0] - here[0], target[1] - here[1]) > 0.01:
            task.segments.append(Segment(SegmentKind.MOVE, (target[0], target[1], here[2])))
        task.segments.append(Segment(SegmentKind.LAND))
    else:
        if on_ground:  # PX4 takes off by itself for a mission without NAV_TAKEOFF
            task.segments.append(Segment(SegmentKind.CLIMB, (here[0], here[1], target[2])))
        task.segments.append(Segment(SegmentKind.MOVE, target, marks_arrival=True))
        task.hold_s = hold_seconds(p, float(item.param1))
        task.arrival_event = (
            command == Cmd.NAV_WAYPOINT and task.hold_s > 0 and not p.reach_on_radius
        )
    return task
