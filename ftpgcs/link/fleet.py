"""A fleet's links: which vehicle is where, uploading all at once, and starting them.

Vehicle K (1-based, in plan order) is reached at ``--upload`` URL K, or, when one URL is given
for the whole fleet, on that one link by system id K (or the K-th of ``--sysids``). Every
vehicle gets its own thread; one vehicle's failure is recorded with its reason and never
hides another's result.
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

from ftpgcs.autopilots import autopilot
from ftpgcs.errors import (
    CommandError,
    Failure,
    FtpgcsError,
    InputError,
    LinkError,
    MissionTransferError,
)
from ftpgcs.items import MissionType
from ftpgcs.link.commands import ParamValue, fetch_param, quiet_streams, set_param, start_mission
from ftpgcs.link.connection import Connection, LinkChange, LinkUrl, VehicleLink
from ftpgcs.link.mission_protocol import UNSUPPORTED, TransferResult, put_mission
from ftpgcs.link.signing import SigningCounts, SigningKey, ignored_line, signing_hint
from ftpgcs.link.transport import Clock, Link, MonotonicClock
from ftpgcs.mission import Firmware, Mission

HEARTBEAT_WAIT_S = 10.0
log = logging.getLogger(__name__)


@dataclass(frozen=True)
class VehicleTarget:
    vehicle: int
    sysid: int
    url: LinkUrl


def parse_sysids(text: str | None) -> list[int] | None:
    """``--sysids 1,2,3`` as numbers (None: not given).

    >>> parse_sysids("3,4")
    [3, 4]
    """
    if text is None:
        return None
    try:
        return [int(part) for part in text.split(",")]
    except ValueError:
        raise InputError(f"--sysids {text!r}: expected whole numbers separated by commas") from None


def fleet_targets(
    urls: Sequence[str], vehicles: int, sysids: Sequence[int] | None = None
) -> list[VehicleTarget]:
    """Where each of ``vehicles`` is, from ``--upload`` URLs and optional ``--sysids``."""
    parsed = [LinkUrl.parse(u) for u in urls]
    if sysids is not None:
        if len(sysids) != vehicles:
            raise InputError(f"--sysids gives {len(sysids)} system ids for {vehicles} vehicles")
        if len(set(sysids)) != len(sysids) or not all(1 <= s <= 255 for s in sysids):
            raise InputError("--sysids must be distinct whole numbers in 1..255")
    ids = list(sysids) if sysids is not None else list(range(1, vehicles + 1))
    if len(parsed) == 1:
        return [VehicleTarget(k + 1, ids[k], parsed[0]) for k in range(vehicles)]
    if len(parsed) == vehicles:
        return [VehicleTarget(k + 1, ids[k], parsed[k]) for k in range(vehicles)]
    raise InputError(
        f"--upload given {len(parsed)} times for {vehicles} vehicles: give it once per vehicle, "
        "in vehicle order, or once for a link that carries them all"
    )


def wait_heartbeat(link: Link, timeout_s: float, clock: Clock | None = None) -> object:
    """The vehicle's first HEARTBEAT, or a LinkError saying it is not there."""
    clock = clock or MonotonicClock()
    deadline = clock.now() + timeout_s
    while (left := deadline - clock.now()) > 0:
        message = link.recv(left)
        if message is not None and message.get_type() == "HEARTBEAT":
            return message
    raise LinkError(f"vehicle {link.sysid}: no HEARTBEAT within {timeout_s:g} s; is it there?")


@dataclass(frozen=True)
class FenceOutcome:
    transfer: TransferResult | None
    """The fence's upload, verified by download; None when the vehicle keeps no fence."""
    warning: str | None = None
    """Why the fence will not be enforced (or may not be), in words; None when it will."""
    on_breach: str | None = None
    """What the vehicle will do on a breach, in words, as its parameters read back say
    ("return to launch ..."); None when it will not enforce the fence or did not say."""


def put_fence(
    link: Link, mission: Mission, firmware: Firmware, *, enforce: bool = False
) -> FenceOutcome:
    """Upload the mission's fence as MAV_MISSION_TYPE_FENCE, verified by download, and read
    the parameters that say whether and how the autopilot enforces it.

    With ``enforce``, first set those parameters so that it does (``Autopilot.fence_settings``),
    each read back: one that does not take is a CommandError naming it.

    A vehicle that answers UNSUPPORTED (an autopilot built without a fence, or our
    MAVSDK-based simulator) keeps none: reported, not a failure, since the missions were
    checked against the fence on the ground. Any other failure raises, naming the fence.
    """
    try:
        transfer = put_mission(
            link, mission.fence.items(), firmware, mission_type=MissionType.FENCE
        )
    except MissionTransferError as error:
        if error.ack == UNSUPPORTED:
            return FenceOutcome(None, f"it keeps no fence (MISSION_ACK {error.ack})")
        raise MissionTransferError(
            error.sysid, f"fence {error.step}", error.reason, ack=error.ack, kind=error.kind
        ) from None
    pilot = autopilot(firmware)
    found = {name: fetch_param(link, name, pilot.params_bytewise) for name in pilot.fence_params}
    if enforce:
        known: dict[str, ParamValue] = {}
        for name, param in found.items():
            if param is None:
                raise CommandError(
                    link.sysid,
                    f"PARAM_REQUEST_READ {name}",
                    "no PARAM_VALUE: cannot set it to enforce the fence",
                    Failure.NO_ANSWER,
                )
            known[name] = param
        wanted = pilot.fence_settings({name: p.value for name, p in known.items()})
        for name, value in wanted.items():
            found[name] = set_param(link, known[name], value, pilot.params_bytewise)
    stance = pilot.fence_stance({n: None if p is None else p.value for n, p in found.items()})
    return FenceOutcome(transfer, stance.warning, stance.on_breach)


class FleetLinks:
    """Open connections (one per distinct URL) and each vehicle's link over them."""

    def __init__(
        self,
        targets: Sequence[VehicleTarget],
        *,
        signing: SigningKey | None = None,
        on_link_change: Callable[[str], None] | None = None,
    ) -> None:
        """``signing``: every link signs with this key and ignores what is not signed with it.

        ``on_link_change(line)`` is told, once per change, that a link was lost (and is being
        redialled) or is back, in words naming its vehicles ("vehicle 2: link lost,
        reconnecting"); it is called on that link's reader thread. Without it, each line is
        a warning on the ``ftpgcs.link.fleet`` logger.
        """
        self.targets = list(targets)
        self.signing = signing
        self._on_link_change = on_link_change
        self._connections: dict[LinkUrl, Connection] = {}
        try:
            for target in self.targets:
                if target.url not in self._connections:
                    self._connections[target.url] = Connection(
                        target.url, signing=signing, on_change=self._link_changed
                    )
        except BaseException:
            self.close()
            raise

    def _link_changed(self, change: LinkChange) -> None:
        vehicles = [t.vehicle for t in self.targets if t.url == change.url]
        if len(vehicles) == 1:
            who = f"vehicle {vehicles[0]}"
        else:
            who = f"vehicles {', '.join(str(v) for v in vehicles)} ({change.url})"
        line = change.describe(who)
        if self._on_link_change is None:
            log.warning("%s", line)
        else:
            self._on_link_change(line)

    def tell_link_changes(self, tell: Callable[[str], None] | None) -> None:
        """From now on, each link change is ``tell(line)`` (None: a warning logged, as
        without ``on_link_change``). The monitor takes them over while it watches, so that
        the line appears in its live view instead of under it."""
        self._on_link_change = tell

    def link(self, target: VehicleTarget) -> VehicleLink:
        return self._connections[target.url].vehicle(target.sysid)

    def connections(self) -> list[Connection]:
        return list(self._connections.values())

    def heard(self, target: VehicleTarget) -> list[int]:
        return self._connections[target.url].heard_systems()

    def close(self) -> None:
        for connection in self._connections.values():
            connection.close()

    def __enter__(self) -> FleetLinks:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass(frozen=True)
class VehicleOutcome:
    vehicle: int
    sysid: int
    transfer: TransferResult | None
    started: bool
    error: str | None
    fence: FenceOutcome | None = None
    """None: the mission has no fence."""

    @property
    def ok(self) -> bool:
        return self.error is None


Uploader = Callable[[VehicleTarget, Mission], TransferResult]


def upload_fleet(
    targets: Sequence[VehicleTarget],
    missions: Sequence[Mission],
    firmware: Firmware,
    *,
    links: FleetLinks | None = None,
    uploader: Uploader | None = None,
    start: bool = False,
    takeoff_alt_m: float = 0.0,
    progress: Callable[[int, int, int], None] | None = None,
    heartbeat_wait_s: float = HEARTBEAT_WAIT_S,
    enforce_fence: bool = False,
    uploaded: Callable[[VehicleTarget, Mission], None] | None = None,
) -> list[VehicleOutcome]:
    """Upload (and verify) every mission concurrently; with ``start``, arm and start each.

    With ``enforce_fence``, a vehicle whose mission has a fence is also set to enforce it
    (``put_fence``); a setting that does not take fails that vehicle before its mission goes
    up, so that it never flies a fence it would not enforce.

    The pymavlink protocol client runs over ``links``; ``uploader`` replaces it (the MAVSDK
    backend plugs in here). Starting needs ``links``. ``progress(vehicle, done, total)`` is
    called from the vehicles' threads, and so is ``uploaded(target, mission)``, once per
    vehicle, when its mission's items have first all gone out (``put_mission``'s).
    """
    if uploader is None and links is None:
        raise ValueError("give the links to upload over, or an uploader")
    if start and links is None:
        raise InputError("starting missions needs the pymavlink link (not --backend mavsdk)")
    outcomes: dict[int, VehicleOutcome] = {}

    def one(target: VehicleTarget, mission: Mission) -> None:
        transfer: TransferResult | None = None
        fence: FenceOutcome | None = None
        started = False
        try:
            if uploader is not None:
                transfer = uploader(target, mission)
                if progress is not None:
                    progress(target.vehicle, len(mission.items), len(mission.items))
            else:
                assert links is not None
                link = links.link(target)
                try:
                    wait_heartbeat(link, heartbeat_wait_s)
                except LinkError as error:
                    heard = links.heard(target)
                    raise LinkError(
                        f"{error} (heard on {target.url}: "
                        + (", ".join(f"sysid {s}" for s in heard) or "nothing")
                        + ")"
                    ) from None

                quiet_streams(link, firmware)
                if mission.fence:
                    # The fence first: a mission is never on board without the fence it
                    # was checked against.
                    fence = put_fence(link, mission, firmware, enforce=enforce_fence)

                def report(done: int, total: int) -> None:
                    if progress is not None:
                        progress(target.vehicle, done, total)

                transfer = put_mission(
                    link,
                    mission.items,
                    firmware,
                    progress=report,
                    uploaded=None if uploaded is None else lambda: uploaded(target, mission),
                )
            if start and mission.flight_items:
                assert links is not None
                start_mission(links.link(target), firmware, takeoff_alt_m)
                started = True
            outcomes[target.vehicle] = VehicleOutcome(
                target.vehicle, target.sysid, transfer, started, None, fence
            )
        except FtpgcsError as error:
            outcomes[target.vehicle] = VehicleOutcome(
                target.vehicle, target.sysid, transfer, started, str(error), fence
            )
        except Exception as error:  # a bug must not take the other vehicles down with it
            outcomes[target.vehicle] = VehicleOutcome(
                target.vehicle,
                target.sysid,
                transfer,
                started,
                f"internal error: {error!r}",
                fence,
            )

    by_vehicle = {m.vehicle: m for m in missions}
    threads = [
        threading.Thread(
            target=one, args=(t, by_vehicle[t.vehicle]), name=f"vehicle-{t.vehicle}", daemon=True
        )
        for t in targets
        if t.vehicle in by_vehicle
    ]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    return [outcomes[k] for k in sorted(outcomes)]


def explain_outcomes(
    outcomes: list[VehicleOutcome], links: FleetLinks
) -> tuple[list[VehicleOutcome], list[tuple[bool, str]]]:
    """The outcomes, each failure with its signing hint added when its link's counts show one,
    and per signed link the line saying what it ignored: (worth a warning, line)."""
    keyed = links.signing is not None
    by_vehicle = {t.vehicle: t for t in links.targets}
    explained = []
    for outcome in outcomes:
        target = by_vehicle.get(outcome.vehicle)
        hint = None
        if not outcome.ok and target is not None:
            counts = links.link(target).connection.signing_counts()
            hint = signing_hint(counts.get(target.sysid, SigningCounts()), keyed)
        explained.append(
            outcome if hint is None else replace(outcome, error=f"{outcome.error}; {hint}")
        )
    lines = []
    if keyed:
        for connection in links.connections():
            counts = connection.signing_counts()
            ignored = any(c.ignored for c in counts.values())
            lines.append((ignored, ignored_line(connection.url, counts)))
    return explained, lines
