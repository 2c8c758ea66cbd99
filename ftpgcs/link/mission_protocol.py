"""The MAVLink mission protocol, ground side: upload, download and verify over an injected link.

Upload (MAVLink mission protocol; timeouts and retries as QGroundControl uses them):

    send MISSION_COUNT(n) ──► wait for a request ──► answer MISSION_REQUEST_INT(seq) and the
    legacy MISSION_REQUEST(seq) (ArduPilot asks with it) with MISSION_ITEM_INT(seq) ──► ...
    ──► MISSION_ACK(ACCEPTED) after the last item: done.

- No request within FIRST_REPLY_S of MISSION_COUNT: send the count again, at most RETRIES
  times, then fail ("no answer").
- The vehicle drives the item phase: a request for an item already sent is normal on a lossy
  link (the item or the next request was lost) and is answered again. We never send an item
  it did not ask for: ArduPilot re-requests after about 1 s, MAVSDK after 0.5 s, but MAVSDK
  restarts that timer on every item it gets, and ArduPilot answers ERROR to an item that
  arrives after it has finished. Silence for (RETRIES + 1) * FIRST_REPLY_S fails.
- A MISSION_ACK other than ACCEPTED ends the upload with its code by name, except
  INVALID_SEQUENCE, which ArduPilot sends for a duplicated item while it carries on waiting
  for the one it asked for, and any refusal after the last item went out: it may answer a
  late duplicate, so it is kept and the download decides.
- NO_SPACE or ERROR for the count itself, before any item was asked for, is what an
  autopilot that has just booted answers (ArduPilot SITL: NO_SPACE; PX4 SITL: ERROR with
  "Operation timeout" in its log); the same upload a moment later succeeds, so it is tried
  again after BUSY_RETRY_S, at most BUSY_RETRIES times.
- The final ACK can be lost: once every item was asked for and sent, silence ends the upload
  as "unacknowledged", and the download that follows every upload decides.

Download: MISSION_REQUEST_LIST ──► MISSION_COUNT(n) ──► MISSION_REQUEST_INT(seq) for each
item ──► MISSION_ITEM_INT(seq) (or the float MISSION_ITEM) ──► our MISSION_ACK(ACCEPTED).
Each request is repeated after FIRST_REPLY_S (list) or ITEM_REPLY_S (items), RETRIES times.

Verify: every uploaded item is compared with the one read back in the firmware's stored form
(``Autopilot.differences``: ArduPilot packs an item into 15 bytes and reads back what it kept,
PX4 reads frames back in their _INT form, both replace what they do not store). A mismatch is
an error, never a warning: ArduPilot uploads are not atomic, so a failed one can leave old
and new items mixed.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

from ftpgcs.autopilots import autopilot
from ftpgcs.errors import Failure, MissionTransferError
from ftpgcs.items import Firmware, MissionItem
from ftpgcs.link.transport import (
    AUTOPILOT_COMPID,
    GCS_SYSID,
    Clock,
    Link,
    Message,
    MonotonicClock,
    encoder,
    mavlink,
)

FIRST_REPLY_S = 1.5
ITEM_REPLY_S = 0.25
RETRIES = 5
BUSY_RETRY_S = 1.0
BUSY_RETRIES = 3

MISSION_TYPE = 0  # MAV_MISSION_TYPE_MISSION
_BUSY = frozenset({mavlink.MAV_MISSION_NO_SPACE, mavlink.MAV_MISSION_ERROR})

Progress = Callable[[int, int], None]
"""progress(items done, items in all)."""


def ack_name(code: int) -> str:
    """MAV_MISSION_RESULT by name: 'INVALID_SEQUENCE' for 13."""
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(code)
    return entry.name.removeprefix("MAV_MISSION_") if entry is not None else f"code {code}"


def _for_us(message: Message) -> bool:
    target = getattr(message, "target_system", 0)
    return target in (0, GCS_SYSID) and getattr(message, "mission_type", 0) == MISSION_TYPE


class _Waiter:
    """recv() until a deadline on the injected clock, handing back only mission messages."""

    TYPES = frozenset(
        {
            "MISSION_REQUEST",
            "MISSION_REQUEST_INT",
            "MISSION_ACK",
            "MISSION_COUNT",
            "MISSION_ITEM_INT",
            "MISSION_ITEM",
        }
    )

    def __init__(self, link: Link, clock: Clock) -> None:
        self.link = link
        self.clock = clock

    def next(self, timeout_s: float) -> Message | None:
        deadline = self.clock.now() + timeout_s
        while True:
            left = deadline - self.clock.now()
            if left <= 0:
                return None
            message = self.link.recv(left)
            if message is None:
                return None
            if message.get_type() in self.TYPES and _for_us(message):
                return message


@dataclass(frozen=True)
class UploadResult:
    acknowledged: bool
    """False when every item went out but no final MISSION_ACK came (the download decides)."""
    item_sends: int
    """MISSION_ITEM_INTs sent, resends included: the link's loss shows here."""
    late_nak: str | None = None
    """A refusal heard after the last item, which may answer a stray duplicate."""


def _item_message(sysid: int, item: MissionItem) -> Message:
    return encoder.mission_item_int_encode(sysid, AUTOPILOT_COMPID, *item.wire())


def upload(
    link: Link,
    items: Sequence[MissionItem],
    clock: Clock | None = None,
    progress: Progress | None = None,
) -> UploadResult:
    """Put ``items`` (numbered 0..n-1) on the vehicle behind ``link``."""
    clock = clock or MonotonicClock()
    sysid = link.sysid
    n = len(items)
    if [i.seq for i in items] != list(range(n)):
        raise ValueError("mission items must be numbered 0..n-1")
    wait = _Waiter(link, clock)
    count = encoder.mission_count_encode(sysid, AUTOPILOT_COMPID, n, MISSION_TYPE)
    busy_retries = 0
    sends = 0
    while True:  # the count phase, with its one NO_SPACE retry
        link.send(count)
        asked: set[int] = set()
        last_sent: int | None = None
        late_nak: str | None = None
        silent = 0
        while True:
            reply = wait.next(FIRST_REPLY_S)
            if reply is None:
                silent += 1
                if last_sent is None:
                    if silent > RETRIES:
                        raise MissionTransferError(
                            sysid,
                            "upload",
                            f"no answer to MISSION_COUNT ({RETRIES} retries); is the vehicle "
                            "there?",
                            kind=Failure.NO_ANSWER,
                        )
                    link.send(count)
                    continue
                # The vehicle drives the item phase and asks again for what it lacks; an
                # unasked resend would only confuse it (MAVSDK restarts its re-request timer
                # on every item, ArduPilot answers ERROR once it has finished).
                if silent > RETRIES:
                    if len(asked) == n:
                        return UploadResult(False, sends, late_nak)
                    raise MissionTransferError(
                        sysid,
                        "upload",
                        f"no request after item {last_sent} for "
                        f"{(RETRIES + 1) * FIRST_REPLY_S:g} s; the vehicle stopped asking",
                    )
                continue
            kind = reply.get_type()
            if kind in ("MISSION_REQUEST", "MISSION_REQUEST_INT"):
                seq = int(reply.seq)
                if not 0 <= seq < n:
                    raise MissionTransferError(
                        sysid,
                        "upload",
                        f"vehicle asked for item {seq} of {n}",
                        kind=Failure.PROTOCOL,
                    )
                link.send(_item_message(sysid, items[seq]))
                sends += 1
                asked.add(seq)
                last_sent = seq
                silent = 0
                if progress is not None:
                    progress(len(asked), n)
                continue
            if kind != "MISSION_ACK":
                continue
            code = int(reply.type)
            if code == mavlink.MAV_MISSION_ACCEPTED:
                if len(asked) == n:
                    return UploadResult(True, sends)
                continue  # an ACK of an earlier transfer, delayed: not ours
            if code == mavlink.MAV_MISSION_INVALID_SEQUENCE:
                # A duplicated item reached it; it keeps waiting for its request. After the
                # last item it may also be the vehicle's last word: kept for the verdict.
                if len(asked) == n:
                    late_nak = ack_name(code)
                continue
            if code in _BUSY and not asked and busy_retries < BUSY_RETRIES:
                busy_retries += 1
                _sleep(clock, link, BUSY_RETRY_S)
                break
            if len(asked) == n:
                # Every item went out: this may answer a duplicate that arrived after the
                # vehicle finished (ArduPilot answers those with ERROR). The download decides.
                return UploadResult(False, sends, ack_name(code))
            raise MissionTransferError(
                sysid,
                "upload",
                f"vehicle answered MISSION_ACK {ack_name(code)}",
                ack=ack_name(code),
            )


def _sleep(clock: Clock, link: Link, seconds: float) -> None:
    """Wait on the link (draining it) rather than the wall clock, so a fake clock works too."""
    deadline = clock.now() + seconds
    while (left := deadline - clock.now()) > 0:
        link.recv(left)


def download(link: Link, clock: Clock | None = None) -> list[MissionItem]:
    """Read the vehicle's mission back."""
    clock = clock or MonotonicClock()
    sysid = link.sysid
    wait = _Waiter(link, clock)
    request_list = encoder.mission_request_list_encode(sysid, AUTOPILOT_COMPID, MISSION_TYPE)
    count: int | None = None
    for _ in range(RETRIES + 1):
        link.send(request_list)
        reply = _expect(wait, FIRST_REPLY_S, "MISSION_COUNT", None)
        if reply is not None:
            count = int(reply.count)
            break
    if count is None:
        raise MissionTransferError(
            sysid, "download", "no MISSION_COUNT for MISSION_REQUEST_LIST", kind=Failure.NO_ANSWER
        )
    items: list[MissionItem] = []
    for seq in range(count):
        request = encoder.mission_request_int_encode(sysid, AUTOPILOT_COMPID, seq, MISSION_TYPE)
        for _ in range(RETRIES + 1):
            link.send(request)
            reply = _expect(wait, ITEM_REPLY_S, ("MISSION_ITEM_INT", "MISSION_ITEM"), seq)
            if reply is not None:
                items.append(_from_message(reply))
                break
        else:
            raise MissionTransferError(sysid, "download", f"no answer for item {seq} of {count}")
    link.send(encoder.mission_ack_encode(sysid, AUTOPILOT_COMPID, 0, MISSION_TYPE))
    return items


def _expect(
    wait: _Waiter, timeout_s: float, kinds: str | tuple[str, ...], seq: int | None
) -> Message | None:
    """The awaited reply, None on silence; a refusal (e.g. DENIED while another GCS is
    uploading) ends the download with its name at once rather than after every retry."""
    kinds = (kinds,) if isinstance(kinds, str) else kinds
    deadline = wait.clock.now() + timeout_s
    while (left := deadline - wait.clock.now()) > 0:
        reply = wait.next(left)
        if reply is None:
            return None
        if reply.get_type() in kinds and (seq is None or int(reply.seq) == seq):
            return reply
        if reply.get_type() == "MISSION_ACK" and int(reply.type) not in (
            mavlink.MAV_MISSION_ACCEPTED,
            mavlink.MAV_MISSION_INVALID_SEQUENCE,
        ):
            name = ack_name(int(reply.type))
            raise MissionTransferError(
                wait.link.sysid, "download", f"vehicle answered MISSION_ACK {name}", ack=name
            )
    return None


def _from_message(message: Message) -> MissionItem:
    item = MissionItem.from_wire(message)
    if message.get_type() == "MISSION_ITEM":  # float degrees: as close as it can say
        return replace(item, x=round(message.x * 1e7), y=round(message.y * 1e7))
    return item


def differences(
    sent: Sequence[MissionItem], read: Sequence[MissionItem], firmware: Firmware
) -> list[str]:
    """What differs between an uploaded mission and the one read back (empty: the same)."""
    return autopilot(firmware).differences(sent, read)


@dataclass(frozen=True)
class TransferResult:
    sysid: int
    items: int
    acknowledged: bool
    item_sends: int
    seconds: float
    attempts: int = 1


TRANSFER_ATTEMPTS = 3
"""Whole transfers tried before giving up, when the vehicle abandons one (MAVSDK stops asking
after 5 lost answers, a duplicated COUNT can restart it) or the read-back differs (ArduPilot
uploads are not atomic). A refusal or a vehicle that never answers is not tried again."""


def _worth_retrying(error: MissionTransferError) -> bool:
    return error.kind in (Failure.STALLED, Failure.MISMATCH, Failure.PROTOCOL)


def put_mission(
    link: Link,
    items: Sequence[MissionItem],
    firmware: Firmware,
    clock: Clock | None = None,
    progress: Progress | None = None,
) -> TransferResult:
    """Upload, download back and compare: the mission is on the vehicle exactly, or this raises."""
    clock = clock or MonotonicClock()
    start = clock.now()
    for attempt in range(1, TRANSFER_ATTEMPTS + 1):
        try:
            result = _transfer(link, items, firmware, clock, progress)
        except MissionTransferError as error:
            if attempt == TRANSFER_ATTEMPTS or not _worth_retrying(error):
                if attempt > 1:
                    error = MissionTransferError(
                        error.sysid,
                        error.step,
                        f"{error.reason} (after {attempt} attempts)",
                        ack=error.ack,
                        kind=error.kind,
                    )
                raise error from None
            continue
        return TransferResult(
            result.sysid,
            result.items,
            result.acknowledged,
            result.item_sends,
            clock.now() - start,
            attempt,
        )
    raise AssertionError("unreachable")


def _transfer(
    link: Link,
    items: Sequence[MissionItem],
    firmware: Firmware,
    clock: Clock,
    progress: Progress | None,
) -> TransferResult:
    start = clock.now()
    sent = upload(link, items, clock, progress)
    read = download(link, clock)
    problems = differences(items, read, firmware)
    if problems and sent.late_nak is not None:
        # The refusal was real: report it, as the upload's failure, with what was read back.
        raise MissionTransferError(
            link.sysid,
            "upload",
            f"vehicle answered MISSION_ACK {sent.late_nak} (read back: {problems[0]})",
            ack=sent.late_nak,
        )
    if problems:
        shown = "; ".join(problems[:3]) + (
            f"; and {len(problems) - 3} more" if len(problems) > 3 else ""
        )
        raise MissionTransferError(
            link.sysid, "verify", f"read back differs: {shown}", kind=Failure.MISMATCH
        )
    return TransferResult(
        link.sysid, len(items), sent.acknowledged, sent.item_sends, clock.now() - start
    )
