"""The fleet monitor: each vehicle's messages to its state, published, until the fleet has landed.

The monitor knows the plan, the links and each vehicle's state (state.py); everything else it
does is to publish what it sees (events.py): the messages, each new position, each round of
its loop and the fleet's snapshot then, a link lost or back, a landing, its end and summary.
The log files, the terminal, the re-planner subscribe to it; which of them are attached is
decided in one place (session.py), not here. What it takes from its subscribers comes back
as events too: a log failure and the re-plans, for its summary; and through ``FleetHandle``'s
two calls (``set_out``, ``replace_mission``), which the re-planner makes.
"""

from __future__ import annotations

import contextlib
import functools
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

from ftpgcs.errors import InputError, LinkError
from ftpgcs.link.connection import LinkUrl
from ftpgcs.link.fleet import FleetLinks, VehicleTarget
from ftpgcs.link.signing import SigningCounts
from ftpgcs.link.transport import AUTOPILOT_COMPID, Clock, Message, MonotonicClock, encoder, mavlink
from ftpgcs.telemetry.events import (
    Event,
    FleetEnding,
    FleetSnapshot,
    Landed,
    LinkBack,
    LinkLost,
    LogFailure,
    MessageHeard,
    MonitorEnded,
    MonitorStarted,
    MonitorSummary,
    Notice,
    PositionFix,
    Publisher,
    ReplanEvent,
    SilentGap,
    Tick,
    VehicleSummary,
)
from ftpgcs.telemetry.planned import PlannedFleet, PlannedVehicle, collected_sensors
from ftpgcs.telemetry.state import SILENT_S, LinkGap, VehicleSnapshot, VehicleState, fleet_data

TICK_S = 0.5
GIVE_UP_SILENT_S = 60.0
"""``run`` stops waiting once every vehicle still to land has been silent (or never heard)
this long: a vehicle that will not speak again cannot land in the log either. While another
vehicle still flies, a lost one is waited for (it may come back), and the others followed."""
LAND_LOG_GRACE_S = 3.0
"""Once a vehicle has landed and disarmed, how long ``run`` waits for a position that shows it
on the ground, so that its CSV, and the report read from it, end there."""
# What the monitor asks each autopilot to send, as (message id, Hz). ArduPilot sends its
# telemetry streams only at the rates a ground station asks for (or its SRn_ parameters
# set); PX4 streams these already, and the request does it no harm.
STREAM_RATES_HZ = (
    (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 4.0),
    (mavlink.MAVLINK_MSG_ID_MISSION_CURRENT, 1.0),
    (mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 1.0),
    (mavlink.MAVLINK_MSG_ID_SYS_STATUS, 1.0),
    (mavlink.MAVLINK_MSG_ID_BATTERY_STATUS, 0.5),
    # The wind watch's: ArduPilot's WIND is in its EXTRA3 stream, which it sends only at the
    # rate asked for; PX4 streams WIND_COV itself, ArduPilot does not have it (a refused ask).
    (mavlink.MAVLINK_MSG_ID_WIND, 1.0),
    (mavlink.MAVLINK_MSG_ID_WIND_COV, 1.0),
)


class Monitor:
    """Routes messages to each vehicle's state and publishes; ``run`` waits for the fleet to land.

    ``handle`` is the listener each connection calls on its reader thread; the state it
    touches is behind one lock, held while its message events are published (so that they
    come in the order the state took them). The clocks and ``sleep`` are injected so that a
    test can run the whole loop on a fake clock.
    """

    def __init__(
        self,
        plan: PlannedFleet,
        targets: Sequence[VehicleTarget],
        *,
        publisher: Publisher | None = None,
        log_dir: Path | None = None,
        replanning: bool = False,
        clock: Clock | None = None,
        wall_clock: Callable[[], float] = time.time,
        sleep: Callable[[float], None] = time.sleep,
        silent_after_s: float = SILENT_S,
        give_up_silent_s: float = GIVE_UP_SILENT_S,
    ) -> None:
        """``log_dir`` and ``replanning`` are what the summary says of the session: where
        its logs are, and whether the exit status asks for every sensor's data."""
        if len(targets) != len(plan.vehicles):
            raise InputError(f"{len(targets)} link targets for {len(plan.vehicles)} vehicles")
        self.plan = plan
        self.targets = list(targets)
        self.publisher = publisher if publisher is not None else Publisher()
        self.log_dir = log_dir
        self.replanning = replanning
        self._clock = clock or MonotonicClock()
        self._wall = wall_clock
        self._sleep = sleep
        self.silent_after_s = silent_after_s
        self.give_up_silent_s = give_up_silent_s
        self._t0 = self._clock.now()
        self._wall0 = self._wall()
        # Re-entrant: a subscriber called with the lock held may ask for a snapshot.
        self._lock = threading.RLock()
        self._closed = False
        self._links: FleetLinks | None = None
        self._signing_before: dict[tuple[int, int], SigningCounts] = {}
        self._requested: set[int] = set()
        self._out: dict[int, str] = {}
        self._landed_at: dict[int, float] = {}
        self._last_fix: dict[int, tuple[bool, bool]] = {}
        """(armed, in_air) at each vehicle's last published position."""
        self._seen: dict[int, tuple[bool, bool]] = {}
        """(lost, landed) at the last round, for the events of a change."""
        self.errors: list[str] = []
        self.log_failure: LogFailure | None = None
        self.replans: list[ReplanEvent] = []
        by_vehicle = {v.vehicle: v for v in plan.vehicles}
        self.states: dict[int, VehicleState] = {
            t.vehicle: VehicleState(
                by_vehicle[t.vehicle], plan.problem, plan.frame, t.sysid, silent_after_s
            )
            for t in self.targets
        }
        self._route: dict[tuple[LinkUrl, int], VehicleState] = {
            (t.url, t.sysid): self.states[t.vehicle] for t in self.targets
        }
        self._by_sysid: dict[int, VehicleState] = {}
        for t in self.targets:
            self._by_sysid.setdefault(t.sysid, self.states[t.vehicle])
        self.publisher.subscribe(self._record)

    def _record(self, event: Event) -> None:
        """What the subscribers tell back, for the summary."""
        if isinstance(event, LogFailure):
            with self._lock:
                self.log_failure = self.log_failure or event
        elif isinstance(event, ReplanEvent):
            with self._lock:
                self.replans.append(event)

    # -- messages -------------------------------------------------------------------------

    def now(self) -> float:
        """Seconds since the monitor started, on its monotonic clock."""
        return self._clock.now() - self._t0

    def attach(self, links: FleetLinks) -> None:
        """Listen to every connection of ``links``; ask the vehicles for telemetry through them."""
        self._links = links
        links.tell_link_changes(lambda line: self.publisher.publish(Notice(line)))
        for connection in links.connections():
            # What signing ignored before (an upload on the same links) is not the monitor's.
            for sysid, counts in connection.signing_counts().items():
                self._signing_before[(id(connection), sysid)] = counts
            connection.add_listener(functools.partial(self.handle, url=connection.url))

    def handle(self, message: Message, url: LinkUrl | None = None) -> None:
        """Take one message heard on ``url`` (None: any link). Never raises: it runs on a
        connection's reader thread, which an exception would end."""
        try:
            self._handle(message, url)
        except Exception as error:  # a malformed message must not stop the monitor
            with self._lock:
                if len(self.errors) < 20:
                    kind = getattr(message, "get_type", lambda: type(message).__name__)()
                    self.errors.append(f"a {kind} message was not taken: {error!r}")

    def _handle(self, message: Message, url: LinkUrl | None) -> None:
        kind = message.get_type()
        if kind == "BAD_DATA":
            return
        compid, sysid = message.get_srcComponent(), message.get_srcSystem()
        with self._lock:
            if self._closed:
                return
            now_s, wall_s = self.now(), self._wall()
            state = None
            if compid == AUTOPILOT_COMPID:
                state = self._by_sysid.get(sysid) if url is None else self._route.get((url, sysid))
            vehicle = None if state is None else state.vehicle
            self.publisher.publish(MessageHeard(message, url, vehicle, wall_s, now_s))
            if state is None:
                return
            before = state.position
            state.handle(message, now_s)
            if kind == "GLOBAL_POSITION_INT" and state.position is not before:
                self._publish_fix(state, wall_s, now_s)

    def _publish_fix(self, state: VehicleState, wall_s: float, now_s: float) -> None:
        assert state.position is not None
        fix = PositionFix(
            state.vehicle,
            wall_s,
            now_s,
            state.position,
            state.mode,
            state.armed,
            state.in_air,
            state.current_seq,
        )
        self._last_fix[state.vehicle] = (fix.armed, fix.in_air)
        self.publisher.publish(fix)

    # -- the loop -------------------------------------------------------------------------

    def snapshots(self) -> list[VehicleSnapshot]:
        with self._lock:
            now_s = self.now()
            return [
                replace(state.snapshot(now_s), out=self._out.get(vehicle))
                for vehicle, state in self.states.items()
            ]

    def poll(self) -> bool:
        """One tick: ask newly heard vehicles for telemetry, publish ``Tick``; True once all
        have landed."""
        with self._lock:
            heard = [t for t in self.targets if self.states[t.vehicle].heard]
        self._request_streams(heard)
        self.publisher.publish(Tick(self.now(), self._wall()))
        return self.all_landed()

    def all_landed(self) -> bool:
        """Every vehicle with a mission has landed and disarmed, and a position has shown it
        on the ground after the disarm (so that its log ends there), or LAND_LOG_GRACE_S
        has passed waiting for one."""
        with self._lock:
            now_s = self.now()
            done = True
            for vehicle, state in self.states.items():
                if state.planned.empty or vehicle in self._out:
                    continue
                if not state.landed_and_disarmed:
                    self._landed_at.pop(vehicle, None)
                    done = False
                    continue
                since = self._landed_at.setdefault(vehicle, now_s)
                shown = self._last_fix.get(vehicle) == (False, False)
                if not shown and now_s - since < LAND_LOG_GRACE_S:
                    done = False
            return done

    def _look(self) -> None:
        """The round's snapshot, published, after what changed in it."""
        snaps = self.snapshots()
        now_s = self.now()
        for snap in snaps:
            lost, landed = self._seen.get(snap.vehicle, (False, False))
            if snap.lost and not lost:
                self.publisher.publish(LinkLost(snap.vehicle, now_s, snap.last_heard_s))
            elif lost and not snap.lost and snap.gaps:
                self.publisher.publish(LinkBack(snap.vehicle, now_s, snap.gaps[-1].seconds))
            if snap.landed_and_disarmed and not landed:
                self.publisher.publish(Landed(snap.vehicle, now_s, snap.landed_at_base))
            self._seen[snap.vehicle] = (snap.lost, snap.landed_and_disarmed)
        self.publisher.publish(FleetSnapshot(now_s, tuple(snaps)))

    def _waiting_for_silent(self) -> bool:
        """Every vehicle still to land has been silent for give_up_silent_s (or never heard)."""
        with self._lock:
            now_s = self.now()
            waiting = [
                s
                for v, s in self.states.items()
                if not s.planned.empty and not s.landed_and_disarmed and v not in self._out
            ]
            if not waiting:
                return False
            return all(
                now_s - (s.last_heard_s if s.last_heard_s is not None else 0.0)
                > self.give_up_silent_s
                for s in waiting
            )

    def set_out(self, out: dict[int, str]) -> None:
        """Vehicles out of the mission (the re-planner's word): not waited for, data not
        counted."""
        with self._lock:
            self._out = dict(out)

    def replace_mission(self, vehicle: int, planned: PlannedVehicle) -> None:
        """A new mission, uploaded in flight, for ``vehicle`` to be followed on."""
        with self._lock:
            self.states[vehicle].new_mission(planned)

    def _request_streams(self, targets: Sequence[VehicleTarget]) -> None:
        if self._links is None:
            return
        for target in targets:
            if target.vehicle in self._requested:
                continue
            self._requested.add(target.vehicle)
            link = self._links.link(target)
            for message_id, hz in STREAM_RATES_HZ:
                request = encoder.command_long_encode(
                    target.sysid,
                    AUTOPILOT_COMPID,
                    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                    0,
                    float(message_id),
                    1e6 / hz,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                )
                # Fire and forget: a vehicle that ignores it still streams at its own rates.
                with contextlib.suppress(LinkError):
                    link.send(request)

    def run(self, timeout_s: float | None, view: bool = True) -> MonitorSummary:
        """Until every vehicle with a mission has landed and disarmed, or ``timeout_s``.

        ``view``: whoever shows the flight is asked for the live view (else plain lines).
        Ctrl-C ends it cleanly, with the summary marked interrupted.
        """
        self.publisher.publish(MonitorStarted(self.now(), view))
        started = self.now()
        timed_out = interrupted = gave_up = False
        try:
            while True:
                done = self.poll()
                self._look()
                if done:
                    break
                if timeout_s is not None and self.now() - started >= timeout_s:
                    timed_out = True
                    break
                if self._waiting_for_silent():
                    gave_up = True
                    break
                self._sleep(TICK_S)
        except KeyboardInterrupt:
            interrupted = True
        return self._finish(timed_out, interrupted, gave_up, in_run=True)

    def close(self) -> None:
        """Stop listening; publish ``FleetEnding`` (once): each vehicle's last position now."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            wall_s, now_s = self._wall(), self.now()
            fixes = tuple(
                PositionFix(v, wall_s, now_s, s.position, s.mode, s.armed, s.in_air, s.current_seq)
                for v, s in self.states.items()
                if s.position is not None
            )
        self.publisher.publish(FleetEnding(now_s, wall_s, fixes))

    def summary(
        self, *, timed_out: bool = False, interrupted: bool = False, gave_up: bool = False
    ) -> MonitorSummary:
        snaps = self.snapshots()
        with self._lock:
            out = dict(self._out)
        problem = self.plan.problem
        ids = tuple(s.id for s in problem.sensors)
        total = fleet_data(snaps, problem.n)
        done = set(collected_sensors(total, problem.data))
        fraction = tuple(float(min(1.0, t / v)) for t, v in zip(total, problem.data, strict=True))
        vehicles = []
        silent = []
        for snap in snaps:
            own = [i for i in sorted(done) if snap.collected[i] > 0.0]
            vehicles.append(
                VehicleSummary(
                    vehicle=snap.vehicle,
                    sysid=snap.sysid,
                    counts=snap.counts,
                    heard=snap.heard,
                    planned_s=snap.planned_s,
                    flown_s=snap.flown_s,
                    items_done=snap.items_done,
                    items_total=snap.items_total,
                    reached=len(snap.reached),
                    landed=snap.landed_and_disarmed,
                    silent_s=snap.silent_s,
                    mode=snap.mode,
                    phase=str(snap.phase),
                    sensors=tuple(ids[i] for i in own),
                    expected_s=snap.expected_s,
                    lost=snap.lost,
                    gaps=tuple(self._silent_gap(g) for g in snap.gaps),
                    data_kept=snap.data_kept,
                )
            )
            quiet = snap.silent_s is None or snap.lost
            if snap.counts and not snap.landed_and_disarmed and quiet:
                silent.append(snap.vehicle)
        with self._lock:
            errors = tuple(self.errors)
            failure = self.log_failure
            events = tuple(self.replans)
        unsigned, bad = self._ignored()
        return MonitorSummary(
            vehicles=tuple(vehicles),
            sensor_ids=ids,
            fraction=fraction,
            collected=tuple(ids[i] for i in sorted(done)),
            missing=tuple(ids[i] for i in range(problem.n) if i not in done),
            all_landed=self.all_landed(),
            timed_out=timed_out,
            interrupted=interrupted,
            gave_up=gave_up,
            silent=tuple(silent),
            log_dir=str(self.log_dir) if self.log_dir is not None else "",
            elapsed_s=self.now(),
            errors=errors,
            log_failure=failure,
            unlogged_s=0.0 if failure is None else max(0.0, self.now() - failure.at_s),
            replanning=self.replanning,
            out=tuple(sorted(out.items())),
            replans=tuple(line for event in events for line in event.lines()),
            replan_events=events,
            signing=self._links is not None and self._links.signing is not None,
            ignored_unsigned=unsigned,
            ignored_bad_signature=bad,
        )

    def _ignored(self) -> tuple[int, int]:
        """Messages signing made the links ignore since ``attach``: (unsigned, wrongly signed)."""
        if self._links is None or self._links.signing is None:
            return 0, 0
        unsigned = bad = 0
        for connection in self._links.connections():
            for sysid, counts in connection.signing_counts().items():
                before = self._signing_before.get((id(connection), sysid), SigningCounts())
                unsigned += counts.unsigned - before.unsigned
                bad += counts.bad_signature - before.bad_signature
        return unsigned, bad

    def _silent_gap(self, gap: LinkGap) -> SilentGap:
        return SilentGap(self._wall0 + gap.from_s, gap.seconds)

    def finish(
        self, *, timed_out: bool = False, interrupted: bool = False, gave_up: bool = False
    ) -> MonitorSummary:
        """Closed (``FleetEnding``), then the summary, published in ``MonitorEnded``."""
        return self._finish(timed_out, interrupted, gave_up, in_run=False)

    def _finish(
        self, timed_out: bool, interrupted: bool, gave_up: bool, *, in_run: bool
    ) -> MonitorSummary:
        # Closed before the summary is made, so that it knows whether the last writes failed.
        self.close()
        summary = self.summary(timed_out=timed_out, interrupted=interrupted, gave_up=gave_up)
        ended = MonitorEnded(summary, self.now(), tuple(self.snapshots()), in_run)
        self.publisher.publish(ended)
        return summary


__all__ = ["GIVE_UP_SILENT_S", "STREAM_RATES_HZ", "TICK_S", "Monitor"]
