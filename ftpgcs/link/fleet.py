"""A fleet's links: which vehicle is where, uploading all at once, and starting them.

Vehicle K (1-based, in plan order) is reached at ``--upload`` URL K, or, when one URL is given
for the whole fleet, on that one link by system id K (or the K-th of ``--sysids``). Every
vehicle gets its own thread; one vehicle's failure is recorded with its reason and never
hides another's result.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from ftpgcs.autopilots import autopilot
from ftpgcs.errors import FtpgcsError, InputError, LinkError, MissionTransferError
from ftpgcs.items import MissionType
from ftpgcs.link.commands import quiet_streams, read_param, start_mission
from ftpgcs.link.connection import Connection, LinkUrl, VehicleLink
from ftpgcs.link.mission_protocol import UNSUPPORTED, TransferResult, put_mission
from ftpgcs.link.signing import SigningKey
from ftpgcs.link.transport import Clock, Link, MonotonicClock
from ftpgcs.mission import Firmware, Mission

HEARTBEAT_WAIT_S = 10.0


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


def put_fence(link: Link, mission: Mission, firmware: Firmware) -> FenceOutcome:
    """Upload the mission's fence as MAV_MISSION_TYPE_FENCE, verified by download, and read
    the parameter that says whether the autopilot enforces it.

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
    switch = pilot.fence_switch
    value = read_param(link, switch, pilot.params_bytewise)
    if value is None:
        return FenceOutcome(transfer, f"{switch} did not answer: it may not enforce the fence")
    if value == 0:
        return FenceOutcome(transfer, f"{switch} is 0: it keeps the fence but will not enforce it")
    return FenceOutcome(transfer)


class FleetLinks:
    """Open connections (one per distinct URL) and each vehicle's link over them."""

    def __init__(
        self, targets: Sequence[VehicleTarget], *, signing: SigningKey | None = None
    ) -> None:
        """``signing``: every link signs with this key and ignores what is not signed with it."""
        self.targets = list(targets)
        self.signing = signing
        self._connections: dict[LinkUrl, Connection] = {}
        try:
            for target in self.targets:
                if target.url not in self._connections:
                    self._connections[target.url] = Connection(target.url, signing=signing)
        except BaseException:
            self.close()
            raise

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
) -> list[VehicleOutcome]:
    """Upload (and verify) every mission concurrently; with ``start``, arm and start each.

    The pymavlink protocol client runs over ``links``; ``uploader`` replaces it (the MAVSDK
    backend plugs in here). Starting needs ``links``. ``progress(vehicle, done, total)`` is
    called from the vehicles' threads.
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
                    fence = put_fence(link, mission, firmware)

                def report(done: int, total: int) -> None:
                    if progress is not None:
                        progress(target.vehicle, done, total)

                transfer = put_mission(link, mission.items, firmware, progress=report)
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
