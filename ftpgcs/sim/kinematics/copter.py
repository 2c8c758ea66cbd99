"""One simulated copter's state machine: commands, its mission items in order, timers, events.

The copter works through one ``Task`` at a time (a command's, or the current mission item's)
and flies its segments with its ``Motion``; when the task is complete it reports the item and
starts the next. Timers (holds, waits, landing detection, disarming) run on the copter's own
clock, which only ``advance`` moves.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from .air import Air
from .items import NAV_COMMANDS, Cmd, Item
from .motion import Motion, Segment, SegmentKind, land_steps
from .params import FlightParams
from .profile import EPS_T
from .states import Behaviour, Event, EventKind, LandedState
from .tangent import Tangent, Vec
from .tasks import Task, hold_task, land_task, nav_item_task, rtl_task, takeoff_task


class Copter:
    """One copter's flight: call the commands, then ``advance(dt)`` to fly and get events.

    Time is injected: ``advance`` moves the copter's clock (``time_s``) on by ``dt`` and returns
    what happened, each event with its exact time. Commands act at the current time.
    """

    def __init__(
        self,
        params: FlightParams,
        tangent: Tangent | None = None,
        position_m: Vec = (0.0, 0.0, 0.0),
    ) -> None:
        self.params = params
        self.tangent = tangent or Tangent(0.0, 0.0, 0.0)
        self.time_s = 0.0
        self.motion = Motion(params, (position_m[0], position_m[1], 0.0))
        self.home_m: Vec = self.motion.position_m
        self.armed = False
        self.landed_state = LandedState.ON_GROUND
        self.behaviour = Behaviour.IDLE
        self.mission: tuple[Item, ...] = ()
        self.current_seq = 0
        self.mission_finished = False
        self.flown_s = 0.0
        """Time in the air: from lift-off to touch-down, summed over flights."""
        self._task: Task | None = None
        self._active: Segment | None = None
        self._wait_until: float | None = None
        self._touchdown_s: float | None = None
        self._disarm_at: float | None = None
        self._idle_since: float | None = None
        self._said_drift = False

    # -- state ------------------------------------------------------------------------------

    @property
    def position_m(self) -> Vec:
        """East, north, up metres in the tangent plane."""
        return self.motion.position_m

    @property
    def velocity_m_s(self) -> Vec:
        return self.motion.velocity_m_s

    @property
    def heading_deg(self) -> float:
        return self.motion.heading_deg

    @property
    def on_ground(self) -> bool:
        """Landed (and the landing detected), or never took off."""
        return self.landed_state is LandedState.ON_GROUND

    @property
    def airborne(self) -> bool:
        return not self.on_ground and self._touchdown_s is None

    @property
    def altitude_m(self) -> float:
        """Height above home."""
        return self.position_m[2] - self.home_m[2]

    @property
    def air(self) -> Air | None:
        """The wind it flies in (None: still air)."""
        return self.motion.air

    def set_air(self, air: Air | None) -> None:
        """Fly from now on in this wind (None or a calm one: still air)."""
        self.motion.air = air
        self._said_drift = False

    # -- commands ---------------------------------------------------------------------------

    def set_mission(self, items: Sequence[Item]) -> None:
        """A new mission replaces the old one; item 0 becomes current (as after an upload)."""
        self.mission = tuple(items)
        self.current_seq = 0
        self.mission_finished = False
        if self.behaviour is Behaviour.MISSION:
            if self.mission:
                self._start_item()
            else:
                self.hold()

    def replace_mission(self, items: Sequence[Item], seq: int) -> None:
        """A mission uploaded while this one is flown: ``seq`` of the new one is flown now.

        ``seq`` outside the new mission (or 0, ArduPilot's home): the item being flown is
        finished as it was, and the mission ends after it (ArduPilot's restart of its nav
        command fails there; PX4 never asks for one, it clamps the index)."""
        self.mission = tuple(items)
        self.mission_finished = False
        if self.behaviour is not Behaviour.MISSION or not self.mission:
            self.set_mission(items)
            return
        if 0 < seq < len(self.mission) or (seq == 0 and not self.params.home_is_item_zero):
            self.current_seq = seq
            self._start_item()

    def set_current(self, seq: int) -> bool:
        """The ground station chose the current item (MISSION_SET_CURRENT)."""
        if not 0 <= seq < len(self.mission):
            return False
        self.current_seq = seq
        self.mission_finished = False
        if self.behaviour is Behaviour.MISSION:
            self._start_item()
        return True

    def arm(self) -> bool:
        if self.armed:
            return True
        if not self.on_ground:
            return False
        self.armed = True
        self.home_m = self.position_m  # both autopilots set home where they arm
        self._idle_since = self.time_s
        return True

    def disarm(self, force: bool = False) -> bool:
        """Disarm on the ground; ``force`` in the air too (the copter drops where it is)."""
        if not self.armed:
            return True
        if not self.on_ground and not force:
            return False
        self._disarm(crash=not self.on_ground)
        return True

    def _disarm(self, crash: bool = False) -> None:
        self.armed = False
        self._disarm_at = self._idle_since = None
        if crash:
            x, y, _ = self.position_m
            self.motion.position_m = (x, y, self.home_m[2])
        self.motion.stop()
        self.landed_state = LandedState.ON_GROUND
        self._touchdown_s = None
        self._task = None
        self._active = None
        self._wait_until = None
        if self.behaviour is not Behaviour.MISSION:
            self.behaviour = Behaviour.IDLE

    def takeoff(self, alt_m: float) -> bool:
        """Climb straight up to ``alt_m`` above home, then hover (a take-off command)."""
        if not self.armed or not self.on_ground or not alt_m > 0:
            return False
        self.behaviour = Behaviour.TAKEOFF
        self._begin(takeoff_task(self.position_m, self.home_m, alt_m))
        return True

    def start_mission(self) -> bool:
        """Fly the mission from the current item (AUTO, or MISSION_START)."""
        if not self.mission:
            return False
        if self.behaviour is not Behaviour.MISSION and self.params.mission_start_resets_speeds:
            self.motion.reset_speeds()
        self.behaviour = Behaviour.MISSION
        if self.mission_finished:
            self._task = None
            return True
        self._start_item()
        return True

    def hold(self) -> None:
        """Stop and hover where it is (GUIDED, LOITER, BRAKE, PX4 Hold); on the ground: idle."""
        self.behaviour = Behaviour.IDLE
        if not self.airborne:
            if self.on_ground:
                self._task = None
                self._active = None
            return
        self._begin(hold_task())
        self.landed_state = LandedState.IN_AIR

    def land(self) -> None:
        """Stop, then land where it is (LAND mode, MAV_CMD_NAV_LAND as a command)."""
        self.behaviour = Behaviour.LAND
        if not self.airborne:
            if self.on_ground:
                self._task = None
            return
        self._begin(land_task())

    def rtl(self) -> None:
        """Return to launch: climb to the return altitude if lower, fly home, hover, land."""
        self.behaviour = Behaviour.RTL
        if not self.airborne:
            if self.on_ground:
                self._task = None
            return
        self._begin(rtl_task(self.params, self.position_m, self.home_m, Behaviour.RTL, None))

    def change_speed(self, speed_type: int, speed_m_s: float) -> None:
        """DO_CHANGE_SPEED: type 0 air, 1 ground, 2 climb, 3 descent; speed <= 0: no change."""
        if not math.isfinite(speed_m_s) or speed_m_s <= 0:
            return
        p = self.params
        if p.any_speed_type_is_cruise or speed_type in (0, 1):
            limit = p.max_speed_xy_m_s
            self.motion.speed_xy_m_s = min(speed_m_s, limit) if limit is not None else speed_m_s
        elif speed_type == 2:
            self.motion.speed_up_m_s = speed_m_s
        elif speed_type == 3:
            self.motion.speed_down_m_s = speed_m_s

    # -- mission items ----------------------------------------------------------------------

    def _start_item(self, keep_motion: bool = False) -> None:
        """Begin the current item; it may be complete at once (``instant``)."""
        if self.current_seq >= len(self.mission):
            self._task = None
            return
        item = self.mission[self.current_seq]
        seq = self.current_seq
        p = self.params
        command = item.command
        task = Task(Behaviour.MISSION, seq=seq)
        if p.home_is_item_zero and seq == 0:
            task.instant = True  # home: reported as SKIPPED
        elif command == Cmd.DO_CHANGE_SPEED:
            self.change_speed(int(item.param1), float(item.param2))
            task.instant = True
        elif command not in NAV_COMMANDS:
            task.instant = True  # nothing to fly: move on
        elif not self.armed or (
            self.on_ground and command in (Cmd.NAV_LAND, Cmd.NAV_RETURN_TO_LAUNCH)
        ):
            task.instant = True
        elif command == Cmd.NAV_RETURN_TO_LAUNCH:
            task = rtl_task(p, self.position_m, self.home_m, Behaviour.MISSION, seq)
        else:
            task = nav_item_task(
                p, self.tangent, item, seq, self.position_m, self.home_m, self.on_ground
            )
        self._begin(task, keep_motion)

    def _begin(self, task: Task, keep_motion: bool = False) -> None:
        self._task = task
        if not keep_motion or (self._active is not None and self._active.kind is SegmentKind.WAIT):
            self._active = None
            self._wait_until = None
        elif self._active is not None:
            self._active.marks_arrival = False  # its item is complete; it only brakes now
        if self.on_ground and self.armed and task.segments and not task.instant:
            self.landed_state = LandedState.TAKEOFF  # lift-off
            self._idle_since = None

    def _activate(self, seg: Segment) -> list[Segment]:
        """Set the segment up from here; returns segments to run before it (a brake), if any."""
        if seg.kind is SegmentKind.WAIT or seg.kind is SegmentKind.LAND:
            # A hover timer and a descent both start from rest.
            if self.motion.moving:
                return [Segment(SegmentKind.BRAKE), seg]
            if seg.kind is SegmentKind.WAIT:
                self._wait_until = self.time_s + seg.seconds
                return []
            steps = land_steps(
                self.params, self.position_m, self.home_m[2], self.motion.speed_down_m_s
            )
            self.landed_state = LandedState.LANDING
            return steps
        return self.motion.start(seg)

    # -- time -------------------------------------------------------------------------------

    def advance(self, dt_s: float) -> list[Event]:
        """Fly for ``dt_s`` seconds; returns the events on the way, in order."""
        if not math.isfinite(dt_s) or dt_s < 0:
            raise ValueError(f"advance: dt_s must be a finite number >= 0, got {dt_s}")
        end = self.time_s + dt_s
        events: list[Event] = []
        for _ in range(1_000_000):
            self._logic(events)
            if self.time_s >= end - EPS_T:
                break
            self._move_until(min(end, self._next_timer()), events)
        else:  # pragma: no cover - a bug, not a state
            raise RuntimeError("Copter.advance: no progress")
        self.time_s = max(self.time_s, end)
        return events

    def _next_timer(self) -> float:
        """The next moment a timer (hold, wait, land detection, disarm) runs out."""
        times = []
        if self._wait_until is not None:
            times.append(self._wait_until)
        task = self._task
        if task is not None and task.arrived_s is not None:
            times.append(task.arrived_s + task.hold_s)
        if self._touchdown_s is not None:
            times.append(self._touchdown_s + self.params.land_detect_s)
        if self._disarm_at is not None:
            times.append(self._disarm_at)
        if self._idle_since is not None and self.params.preflight_disarm_s is not None:
            times.append(self._idle_since + self.params.preflight_disarm_s)
        return min((x for x in times if x > self.time_s + EPS_T), default=math.inf)

    def _move_until(self, horizon: float, events: list[Event]) -> None:
        seg = self._active
        dt = max(horizon - self.time_s, 0.0)
        if seg is None or seg.kind is SegmentKind.WAIT:
            self.motion.stop()
            self._tick(dt)
            self._drift(dt, events)
            return
        if seg.kind is SegmentKind.MOVE and self.motion.ground_speed_m_s(seg) is None:
            # A leg it cannot fly against this wind: blown downwind, it tries again from
            # wherever that takes it (the heading to the target changes as it drifts).
            self.motion.stop()
            self._tick(dt)
            self._drift(dt, events)
            self.motion.start(seg)
            return
        task = self._task
        pending = (
            self.params.reach_on_radius
            and seg.marks_arrival
            and task is not None
            and task.arrived_s is None
        )
        mark = self.motion.arrival_mark(seg) if pending else 0.0
        if pending and task is not None and seg.length_m - seg.done_m <= mark + 1e-9:
            task.arrived_s = self.time_s  # already inside the acceptance radius
            return
        used, ended = self.motion.fly(seg, dt, mark)
        self._tick(used)
        if math.hypot(seg.unit[0], seg.unit[1]) <= 1e-6:
            self._drift(used, events, seg)  # straight up or down, it cannot hold its x, y
        if pending and task is not None and seg.length_m - seg.done_m <= mark + 1e-7:
            task.arrived_s = self.time_s
        if ended:
            self._active = None
            if seg.kind is SegmentKind.ZONE and seg.target[2] <= self.home_m[2] + 1e-9:
                self.motion.stop()
                self._touchdown_s = self.time_s
                events.append(Event(EventKind.TOUCHDOWN, self.time_s))
            elif seg.marks_arrival and task is not None and task.arrived_s is None:
                task.arrived_s = self.time_s

    def _drift(self, dt: float, events: list[Event], seg: Segment | None = None) -> None:
        """Past its limit, a copter not on a leg it can fly is blown downwind (``seg``, a
        vertical one, moves with it); said once per wind."""
        air = self.motion.air
        drift = None if air is None else air.drift_m_s
        if drift is None or dt <= 0 or not self.airborne:
            return
        dx, dy = drift[0] * dt, drift[1] * dt
        x, y, z = self.motion.position_m
        self.motion.position_m = (x + dx, y + dy, z)
        if seg is not None:
            for name in ("start", "target"):
                px, py, pz = getattr(seg, name)
                setattr(seg, name, (px + dx, py + dy, pz))
        if not self._said_drift:
            self._said_drift = True
            events.append(Event(EventKind.DRIFTING, self.time_s - dt))  # as it began

    def _tick(self, dt: float) -> None:
        if self.armed and self.airborne:
            self.flown_s += dt
        self.time_s += dt

    # -- logic at one instant ---------------------------------------------------------------

    def _logic(self, events: list[Event]) -> None:
        for _ in range(100_000):
            if not self._step_logic(events):
                return
        raise RuntimeError("Copter: the mission logic does not settle")  # pragma: no cover

    def _step_logic(self, events: list[Event]) -> bool:
        """Make one state change that is due now; False when none is."""
        t = self.time_s
        p = self.params
        due = t + EPS_T
        if self._disarm_at is not None and self._disarm_at <= due:
            self._disarm()
            events.append(Event(EventKind.DISARMED, t))
            return True
        if (
            self._idle_since is not None
            and p.preflight_disarm_s is not None
            and self.armed
            and self.on_ground
            and self._idle_since + p.preflight_disarm_s <= due
            and (self._task is None or (not self._task.segments and self._active is None))
        ):
            self._disarm()
            events.append(Event(EventKind.DISARMED, t))
            return True
        if self._touchdown_s is not None and self._touchdown_s + p.land_detect_s <= due:
            return self._landed(events)
        task = self._task
        if task is None:
            return False
        if task.instant:
            return self._complete(events)
        seg = self._active
        if seg is not None:
            if seg.kind is SegmentKind.WAIT:
                if self._wait_until is None or self._wait_until <= due:
                    self._active = self._wait_until = None
                    return True
                return False
            # PX4 moves on at the acceptance radius, while it still brakes into the point.
            if (
                task.behaviour is Behaviour.MISSION
                and seg.marks_arrival
                and not task.segments
                and task.arrived_s is not None
                and task.arrived_s + task.hold_s <= due
            ):
                if self.landed_state is LandedState.TAKEOFF:
                    self.landed_state = LandedState.IN_AIR
                return self._complete(events, keep_motion=True)
            return False
        if task.segments:
            seg = task.segments.popleft()
            first = self._activate(seg)
            if first:
                task.segments.extendleft(reversed(first))
                return True
            if seg.kind is SegmentKind.WAIT:
                self._active = seg
                return True
            if seg.length_m <= 1e-9 and seg.kind is not SegmentKind.ZONE:
                if seg.marks_arrival and task.arrived_s is None:
                    task.arrived_s = t
                return True
            self._active = seg
            return True
        # Stopped at the end of the path.
        if self._touchdown_s is not None or (task.lands and task.arrived_s is None):
            return False  # the landing is not detected yet
        if task.arrived_s is None:
            task.arrived_s = t
        if task.arrival_event:
            task.arrival_event = False
            events.append(Event(EventKind.ARRIVED, task.arrived_s, task.seq))
            return True
        if task.arrived_s + task.hold_s > due:
            return False
        if self.landed_state is LandedState.TAKEOFF and self.airborne:
            self.landed_state = LandedState.IN_AIR
        if task.behaviour is Behaviour.MISSION:
            return self._complete(events)
        self._task = None
        if task.behaviour is Behaviour.TAKEOFF:
            self.behaviour = Behaviour.IDLE
            events.append(Event(EventKind.TAKEOFF_COMPLETE, t))
        return True

    def _landed(self, events: list[Event]) -> bool:
        t = self.time_s
        self._touchdown_s = None
        self.landed_state = LandedState.ON_GROUND
        self.motion.stop()
        events.append(Event(EventKind.LANDED, t))
        task = self._task
        if task is not None and task.lands:
            task.segments.clear()
            self._active = None
            task.arrived_s = t
        if self.armed:
            self._idle_since = t
            if not self._takeoff_follows():
                self._disarm_at = t + self.params.disarm_after_land_s
        return True

    def _takeoff_follows(self) -> bool:
        """Whether the mission goes on with another flight after this landing."""
        if self.behaviour is not Behaviour.MISSION:
            return False
        for item in self.mission[self.current_seq + 1 :]:
            if item.command in NAV_COMMANDS:
                return bool(item.command == Cmd.NAV_TAKEOFF)
        return False

    def _complete(self, events: list[Event], keep_motion: bool = False) -> bool:
        """The current mission item is done: report it and start the next."""
        seq = self.current_seq
        skipped = self.params.home_is_item_zero and seq == 0
        events.append(Event(EventKind.SKIPPED if skipped else EventKind.REACHED, self.time_s, seq))
        self._task = None
        self.current_seq = seq + 1
        if self.current_seq >= len(self.mission):
            self.current_seq = len(self.mission)
            self.mission_finished = True
            events.append(Event(EventKind.MISSION_COMPLETE, self.time_s))
            if not keep_motion:
                self._active = None
            elif self._active is not None:
                # Let the last leg run out; then hover (mission end in the air: hold).
                self._task = Task(Behaviour.IDLE)
            return True
        if self.behaviour is Behaviour.MISSION:
            self._start_item(keep_motion)
        return True


def fly_mission(
    params: FlightParams,
    tangent: Tangent,
    items: Sequence[Item],
    takeoff_alt_m: float | None = None,
    max_s: float = 86_400.0,
    step_s: float = 1.0,
) -> tuple[Copter, list[Event]]:
    """Arm and fly ``items`` to the end, as our ground station starts a mission.

    ``takeoff_alt_m``: a take-off command first (ArduPilot: GUIDED, arm, take off, AUTO);
    None: the mission's own NAV_TAKEOFF lifts off (PX4: arm, MISSION_START). Returns the
    copter (on the ground and disarmed, if the mission ends with a landing) and every event.
    """
    copter = Copter(params, tangent)
    copter.set_mission(items)
    copter.arm()
    if takeoff_alt_m is not None:
        copter.takeoff(takeoff_alt_m)
    copter.start_mission()
    events: list[Event] = []
    while copter.time_s < max_s:
        events += copter.advance(step_s)
        if copter.mission_finished and not copter.armed:
            break
    return copter, events
