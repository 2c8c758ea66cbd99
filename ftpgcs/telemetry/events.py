"""What the watcher publishes (typed events, snapshots) and the Publisher that hands them out.

The monitor (telemetry/monitor.py) turns messages into vehicle state and publishes what it
sees; whoever wants it subscribes: the log files (logs.py), the terminal (view.py, summary.py),
the re-planner (replanning.py). A subscriber is a callable taking an ``Event``, or an object
with ``on_event``; one that raises is logged and cut off, and the monitor flies on.

Message events (``MessageHeard``, ``PositionFix``) come on a link's reader thread, the others
on the thread that runs the monitor's loop; a subscriber that keeps state of its own guards it.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

from ftpgcs.link.connection import LinkUrl
from ftpgcs.link.transport import Message
from ftpgcs.telemetry.state import Position, VehicleSnapshot

Xy = tuple[float, float]
_log = logging.getLogger(__name__)


def clock_text(wall_s: float) -> str:
    """Local time of day, as a user reads it beside a clock (events carry Unix times)."""
    return time.strftime("%H:%M:%S", time.localtime(wall_s))


# -- what the monitor publishes ---------------------------------------------------------------


@dataclass(frozen=True)
class MonitorStarted:
    """``Monitor.run`` begins: whoever shows the flight starts showing it."""

    at_s: float
    live_view: bool
    """The caller asks for the live view (else: plain lines of what happens)."""


@dataclass(frozen=True)
class MessageHeard:
    """One message heard (not BAD_DATA), before the vehicle's state takes it."""

    message: Message
    url: LinkUrl | None
    vehicle: int | None
    """The fleet's vehicle it came from (its autopilot), None for anyone else on the link."""
    wall_s: float
    mono_s: float
    """The monitor's clock (seconds from its start)."""


@dataclass(frozen=True)
class PositionFix:
    """A vehicle's new position, with what it was doing then (one CSV row)."""

    vehicle: int
    wall_s: float
    mono_s: float
    position: Position
    mode: str
    armed: bool
    in_air: bool
    seq: int | None
    """The mission item it flies to (MISSION_CURRENT), None before it said."""


@dataclass(frozen=True)
class Tick:
    """One round of the monitor's loop, before it looks at the fleet: time to act."""

    at_s: float
    wall_s: float


@dataclass(frozen=True)
class FleetSnapshot:
    """Every vehicle's state at the end of a round (plan order): time to show it."""

    at_s: float
    vehicles: tuple[VehicleSnapshot, ...]


@dataclass(frozen=True)
class LinkLost:
    vehicle: int
    at_s: float
    last_heard_s: float | None


@dataclass(frozen=True)
class LinkBack:
    vehicle: int
    at_s: float
    silent_s: float
    """How long it was not heard."""


@dataclass(frozen=True)
class Landed:
    """Landed and disarmed after its flight."""

    vehicle: int
    at_s: float
    at_base: bool


@dataclass(frozen=True)
class Notice:
    """One line for the user that stays readable (a subscriber has something to say)."""

    text: str


@dataclass(frozen=True)
class FleetEnding:
    """The monitor stops listening: each vehicle's last position (where heard), now."""

    at_s: float
    wall_s: float
    last_fixes: tuple[PositionFix, ...]


@dataclass(frozen=True)
class LogFailure:
    """The write that stopped the logs: nothing was logged after ``at_wall_s``."""

    at_wall_s: float
    at_s: float
    """The monitor's clock then."""
    file: str
    error: str
    disk_full: bool

    @property
    def what(self) -> str:
        """'disk full at 12:03:41'."""
        kind = "disk full" if self.disk_full else "a log write failed"
        return f"{kind} at {clock_text(self.at_wall_s)}"

    @property
    def why(self) -> str:
        """'vehicle-1.csv: No space left on device'."""
        return f"{self.file}: {self.error}"


@dataclass(frozen=True)
class ReplanEvent:
    """One re-plan, as said on screen and kept in summary.json (the report draws it)."""

    at_s: float
    """Monitor seconds."""
    at_wall_s: float
    lost: tuple[int, ...]
    reasons: tuple[str, ...]
    lost_at_m: tuple[Xy | None, ...]
    """Where each lost vehicle was last heard (east, north of the base; None: never)."""
    seconds: float
    """From the decision to the last verified upload."""
    moved: tuple[tuple[int, tuple[str, ...]], ...] = ()
    """(vehicle, sensor ids it took over)."""
    routes: tuple[tuple[int, tuple[str, ...]], ...] = ()
    """(vehicle, every sensor its new mission collects, in order)."""
    expected_s: tuple[tuple[int, float], ...] = ()
    """(vehicle, its new mission's expected time from now, as the firmware flies it)."""
    expected_flight_s: tuple[tuple[int, float], ...] = ()
    """(vehicle, its whole flight's expected time from the take-off, with the new mission)."""
    paper_flight_s: tuple[tuple[int, float], ...] = ()
    """(vehicle, the same in the paper's model: constant speeds)."""
    tracks_m: tuple[tuple[int, tuple[Xy, ...]], ...] = ()
    """(vehicle, its new mission's track from where it was: east, north of the base)."""
    unreachable: tuple[tuple[str, str], ...] = ()
    """(sensor id, why) for the sensors that stay uncollected."""
    failed: tuple[str, ...] = ()
    """Vehicles whose new mission could not be put on board, and why."""
    cause: str | None = None
    """Why it re-planned when no copter was lost (the measured wind); None: ``lost``."""

    def lines(self) -> list[str]:
        head = ", ".join(
            f"vehicle {v} ({why})" for v, why in zip(self.lost, self.reasons, strict=True)
        )
        out = [f"re-plan: {self.cause or f'{head} out of the mission'}"]
        for vehicle, ids in self.moved:
            if ids:
                out.append(f"  vehicle {vehicle} takes over {', '.join(ids)}")
        for vehicle, ids in self.routes:
            out.append(f"  vehicle {vehicle} now collects {', '.join(ids) or 'nothing'}")
        times = ", ".join(f"vehicle {v} in {t:.0f} s" for v, t in self.expected_s)
        if times:
            out.append(f"  expected landings: {times} (verified on board in {self.seconds:.1f} s)")
        if self.unreachable and not self.routes:
            names = ", ".join(i for i, _ in self.unreachable)
            out.append(f"  no copter is left in the mission to take over: {names} stay uncollected")
        else:
            for why in dict.fromkeys(why for _, why in self.unreachable):
                names = ", ".join(i for i, w in self.unreachable if w == why)
                out.append(f"  {names} stay uncollected: {why}")
        out += [f"  FAILED: {why}" for why in self.failed]
        return out

    @classmethod
    def from_json(cls, doc: dict[str, Any]) -> ReplanEvent:
        """Read back what ``dataclasses.asdict`` and JSON made of one (summary.json)."""

        def pairs(key: str) -> tuple[tuple[int, Any], ...]:
            return tuple((int(v), x) for v, x in doc[key])

        return cls(
            at_s=float(doc["at_s"]),
            at_wall_s=float(doc["at_wall_s"]),
            lost=tuple(int(v) for v in doc["lost"]),
            reasons=tuple(str(r) for r in doc["reasons"]),
            lost_at_m=tuple(
                None if p is None else (float(p[0]), float(p[1])) for p in doc["lost_at_m"]
            ),
            moved=tuple((v, tuple(map(str, ids))) for v, ids in pairs("moved")),
            routes=tuple((v, tuple(map(str, ids))) for v, ids in pairs("routes")),
            expected_s=tuple((v, float(t)) for v, t in pairs("expected_s")),
            expected_flight_s=tuple((v, float(t)) for v, t in pairs("expected_flight_s")),
            paper_flight_s=tuple((v, float(t)) for v, t in pairs("paper_flight_s")),
            tracks_m=tuple(
                (v, tuple((float(e), float(n)) for e, n in track)) for v, track in pairs("tracks_m")
            ),
            unreachable=tuple((str(i), str(why)) for i, why in doc["unreachable"]),
            failed=tuple(str(f) for f in doc["failed"]),
            seconds=float(doc["seconds"]),
            cause=None if doc.get("cause") is None else str(doc["cause"]),
        )


@dataclass(frozen=True)
class SilentGap:
    """A vehicle's silence on the link, after which it was heard again."""

    from_wall_s: float
    """Unix time it was last heard before the silence."""
    seconds: float


@dataclass(frozen=True)
class VehicleSummary:
    vehicle: int
    sysid: int
    counts: bool
    """False: an empty mission, which need not fly."""
    heard: bool
    planned_s: float
    """The mission's time in the paper's constant-speed model (plan.json mission_time_s)."""
    flown_s: float
    items_done: int
    items_total: int
    reached: int
    """Distinct MISSION_ITEM_REACHED reports."""
    landed: bool
    """Landed and disarmed after having flown."""
    silent_s: float | None
    """Silent this long when the monitor ended (None: never heard)."""
    mode: str
    phase: str
    sensors: tuple[str, ...]
    """Ids of the sensors complete with a share from this vehicle."""
    expected_s: float | None = None
    """The expected flight time as the firmware flies it (plan.json expected_flight_time_s),
    which ``flown_s`` is compared with; None for a plan without it (then: ``planned_s``)."""
    lost: bool = False
    """Lost (silent longer than the monitor's threshold) when the monitor ended."""
    gaps: tuple[SilentGap, ...] = ()
    """Silences it came back from."""
    data_kept: bool = True
    """Whether its data counts (state.data_kept): False for a vehicle out of the mission
    that did not land at the base."""


@dataclass(frozen=True)
class MonitorSummary:
    """What the monitor saw, when it ended: printed, and written to summary.json."""

    vehicles: tuple[VehicleSummary, ...]
    sensor_ids: tuple[str, ...]
    fraction: tuple[float, ...]
    """Each sensor's estimated collected fraction (capped at 1), over the fleet."""
    collected: tuple[str, ...]
    missing: tuple[str, ...]
    all_landed: bool
    timed_out: bool
    interrupted: bool
    gave_up: bool
    """Ended because every vehicle still to land had gone silent for GIVE_UP_SILENT_S."""
    silent: tuple[int, ...]
    """Vehicles (1-based) that were to fly, have not landed, and are silent or never heard."""
    log_dir: str
    elapsed_s: float
    errors: tuple[str, ...] = ()
    """Messages the monitor could not take (it carried on)."""
    log_failure: LogFailure | None = None
    """Why the logs stop early (None: they are complete)."""
    unlogged_s: float = 0.0
    """Seconds from the log failure to the monitor's end: heard but not logged."""
    replanning: bool = False
    """Whether vehicles out of the mission were re-planned for (``--replan``)."""
    out: tuple[tuple[int, str], ...] = ()
    """Vehicles declared out of the mission, and why; their data is not counted."""
    replans: tuple[str, ...] = ()
    """What each re-plan did, as said on screen."""
    replan_events: tuple[ReplanEvent, ...] = ()
    """The same, as data: when, where the lost were, the new tracks and times."""
    signing: bool = False
    """Whether the links checked signatures (``--signing-key``)."""
    ignored_unsigned: int = 0
    """With signing: messages ignored while the monitor listened, for carrying no signature."""
    ignored_bad_signature: int = 0
    """... for a signature not made with our key (or replayed)."""

    @property
    def exit_code(self) -> int:
        """0 when every vehicle that was to fly has landed; 130 on Ctrl-C; 3 otherwise.

        With re-planning, 0 needs every sensor's data on a vehicle landed at the base too
        (the vehicles out of the mission need not land).

        A log that stopped early (a full disk) does not change it: the status says how the
        flight ended, which is what a user acts on; the summary says the log is incomplete.
        """
        if self.all_landed and not (self.replanning and self.missing):
            return 0
        if self.interrupted:
            return 130
        return 3


@dataclass(frozen=True)
class MonitorEnded:
    """The monitor's end: its summary, and the fleet's last state."""

    summary: MonitorSummary
    at_s: float
    vehicles: tuple[VehicleSnapshot, ...]
    in_run: bool
    """Ended by ``Monitor.run`` (which prints it), not by a bare ``finish``."""


Event = (
    MonitorStarted
    | MessageHeard
    | PositionFix
    | Tick
    | FleetSnapshot
    | LinkLost
    | LinkBack
    | Landed
    | Notice
    | FleetEnding
    | LogFailure
    | ReplanEvent
    | MonitorEnded
)


# -- handing them out -------------------------------------------------------------------------


@runtime_checkable
class Subscriber(Protocol):
    def on_event(self, event: Event) -> None: ...


class Publisher:
    """Hands each event to every subscriber, in the order they subscribed, on the caller's
    thread. Subscribing and publishing may happen on any thread."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._subscribers: list[Callable[[Event], None]] = []

    def subscribe(self, subscriber: Subscriber | Callable[[Event], None]) -> None:
        callback = subscriber.on_event if isinstance(subscriber, Subscriber) else subscriber
        with self._lock:
            self._subscribers.append(callback)

    def publish(self, event: Event) -> None:
        with self._lock:
            # A copy: a subscriber may subscribe, or be cut off, while this runs.
            subscribers = list(self._subscribers)
        for callback in subscribers:
            try:
                callback(event)
            except Exception:  # one broken subscriber must not stop the monitor or the others
                _log.exception(
                    "subscriber %r raised on %s: cut off", callback, type(event).__name__
                )
                with self._lock:
                    if callback in self._subscribers:
                        self._subscribers.remove(callback)
