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
  arrives after it has finished. Silence for RETRIES + 1 of the vehicle's re-request
  intervals (learnt from its repeated requests: MAVSDK 0.5 s, ArduPilot 1 s; until then
  FIRST_REPLY_S), at least FIRST_REPLY_S and at most (RETRIES + 1) * FIRST_REPLY_S, fails as
  stalled: MAVSDK gives up silently after 5 requests.
- A MISSION_ACK other than ACCEPTED ends the upload with its code by name, except
  INVALID_SEQUENCE, which ArduPilot sends for a duplicated item while it carries on waiting
  for the one it asked for, and any refusal after the last item went out: it may answer a
  late duplicate, so it is kept and the download decides. DENIED (ArduPilot, while it
  receives from another system) names another ground station as the likely cause and is not
  retried; OPERATION_CANCELLED or ERROR in mid-transfer (the vehicle gave up waiting) is a
  stall, tried again.
- NO_SPACE or ERROR for the count itself, before any item was asked for, is what an
  autopilot that has just booted answers (ArduPilot SITL: NO_SPACE; PX4 SITL: ERROR with
  "Operation timeout" in its log); the same upload a moment later succeeds, so it is tried
  again after BUSY_RETRY_S, at most BUSY_RETRIES times.
- The final ACK can be lost: once every item was asked for and sent, silence ends the upload
  as "unacknowledged", and the download that follows every upload decides.

Download: MISSION_REQUEST_LIST ──► MISSION_COUNT(n) ──► MISSION_REQUEST_INT(seq) for each
item ──► MISSION_ITEM_INT(seq) (or the float MISSION_ITEM) ──► our MISSION_ACK(ACCEPTED).
Each request is repeated after FIRST_REPLY_S (list) or ITEM_REPLY_S (items), RETRIES times;
an item still unanswered starts the download again from the list, DOWNLOAD_PASSES times in
all, asking twice for each item from the second pass on. DENIED is waited out for
DENIED_WAIT_S (ArduPilot refuses reads while it receives, ours or another station's); stray
ERROR / INVALID_SEQUENCE / OPERATION_CANCELLED answers to the upload's late duplicates are
ignored.

Whole transfers (upload, download, compare) are tried TRANSFER_ATTEMPTS times when one stalls
or the read-back differs; after a stall every item goes out twice, back to back (still only
when asked for: a vehicle ignores the copy or answers it INVALID_SEQUENCE).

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
from ftpgcs.items import Firmware, MissionItem, MissionType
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
MIN_REREQUEST_S = 0.15
"""Two requests for one item closer than this are a duplicate or a reordering on the link, not
the vehicle's re-request timer (PX4's, the fastest, is 0.25 s)."""
DENIED_WAIT_S = 10.0
"""How long a download waits out DENIED: ArduPilot refuses to be read while it receives an
upload, and cancels an upload after 8 s without an item."""
DOWNLOAD_PASSES = 4
"""Downloads started afresh (MISSION_REQUEST_LIST) when the vehicle stops answering item
requests: MAVSDK's server abandons a download after about 5 unanswered sends and then ignores
item requests until a new list request."""

UNSUPPORTED = "UNSUPPORTED"
"""MISSION_ACK's answer, by name, from a vehicle that has no store for that mission type."""
_BUSY = frozenset({mavlink.MAV_MISSION_NO_SPACE, mavlink.MAV_MISSION_ERROR})
# What a vehicle answers when it gives up waiting for an item (ArduPilot after 8 s, PX4 after
# 5 s): the transfer stalled, it was not refused.
_CANCELLED = frozenset({mavlink.MAV_MISSION_OPERATION_CANCELLED, mavlink.MAV_MISSION_ERROR})
# Answers a download may meet that belong to the upload before it (a late duplicate item,
# which ArduPilot answers with ERROR or INVALID_SEQUENCE): not an answer to the download.
_STRAY = frozenset(
    {
        mavlink.MAV_MISSION_ACCEPTED,
        mavlink.MAV_MISSION_ERROR,
        mavlink.MAV_MISSION_INVALID_SEQUENCE,
        mavlink.MAV_MISSION_OPERATION_CANCELLED,
    }
)
ANOTHER_STATION = "another ground station is likely transferring a mission with it"

Progress = Callable[[int, int], None]
"""progress(items done, items in all)."""


def ack_name(code: int) -> str:
    """MAV_MISSION_RESULT by name: 'INVALID_SEQUENCE' for 13."""
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(code)
    return entry.name.removeprefix("MAV_MISSION_") if entry is not None else f"code {code}"


def _for_us(message: Message, mission_type: int) -> bool:
    # A fence transfer must not take the mission's messages for its own, nor the reverse.
    target = getattr(message, "target_system", 0)
    return target in (0, GCS_SYSID) and getattr(message, "mission_type", 0) == mission_type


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

    def __init__(self, link: Link, clock: Clock, mission_type: int) -> None:
        self.link = link
        self.clock = clock
        self.mission_type = mission_type

    def next(self, timeout_s: float) -> Message | None:
        deadline = self.clock.now() + timeout_s
        while True:
            left = deadline - self.clock.now()
            if left <= 0:
                return None
            message = self.link.recv(left)
            if message is None:
                return None
            if message.get_type() in self.TYPES and _for_us(message, self.mission_type):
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
    mission_type: MissionType = MissionType.MISSION,
    copies: int = 1,
) -> UploadResult:
    """Put ``items`` (numbered 0..n-1, all of ``mission_type``) on the vehicle behind ``link``,
    answering each request with ``copies`` copies of the item, back to back."""
    clock = clock or MonotonicClock()
    sysid = link.sysid
    n = len(items)
    if [i.seq for i in items] != list(range(n)):
        raise ValueError("mission items must be numbered 0..n-1")
    if any(i.mission_type != mission_type for i in items):
        raise ValueError(f"every item of a {mission_type.name} upload must be of that type")
    wait = _Waiter(link, clock, mission_type)
    count = encoder.mission_count_encode(sysid, AUTOPILOT_COMPID, n, mission_type)
    busy_retries = 0
    sends = 0
    while True:  # the count phase, with its one NO_SPACE retry
        link.send(count)
        counts = 1
        asked: set[int] = set()
        last_sent: int | None = None
        late_nak: str | None = None
        timer = _RerequestTimer()
        quiet_since = clock.now()  # our last send, or the vehicle's last request
        while True:
            limit = FIRST_REPLY_S if last_sent is None else timer.stall_s()
            left = limit - (clock.now() - quiet_since)
            reply = wait.next(left) if left > 0 else None
            if reply is None:
                if last_sent is None:
                    if counts > RETRIES:
                        raise MissionTransferError(
                            sysid,
                            "upload",
                            f"no answer to MISSION_COUNT ({RETRIES} retries); is the vehicle "
                            "there?",
                            kind=Failure.NO_ANSWER,
                        )
                    link.send(count)
                    counts += 1
                    quiet_since = clock.now()
                    continue
                # The vehicle drives the item phase and asks again for what it lacks; an
                # unasked resend would only confuse it (MAVSDK restarts its re-request timer
                # on every item, ArduPilot answers ERROR once it has finished).
                if len(asked) == n:
                    return UploadResult(False, sends, late_nak)
                raise MissionTransferError(
                    sysid,
                    "upload",
                    f"no request after item {last_sent} for {limit:.1f} s; the vehicle stopped "
                    "asking",
                )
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
                timer.asked(seq, clock.now())
                for _ in range(copies):
                    link.send(_item_message(sysid, items[seq]))
                sends += copies
                asked.add(seq)
                last_sent = seq
                quiet_since = clock.now()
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
            name = ack_name(code)
            if code == mavlink.MAV_MISSION_DENIED:
                # ArduPilot, while it receives from another system: nothing of ours is on it.
                raise MissionTransferError(
                    sysid,
                    "upload",
                    f"vehicle answered MISSION_ACK {name}; {ANOTHER_STATION}",
                    ack=name,
                    kind=Failure.CONTENDED,
                )
            if code in _CANCELLED and asked:
                raise MissionTransferError(
                    sysid,
                    "upload",
                    f"vehicle answered MISSION_ACK {name} after item {last_sent}: it gave up "
                    "waiting for an item",
                    ack=name,
                    kind=Failure.STALLED,
                )
            raise MissionTransferError(
                sysid, "upload", f"vehicle answered MISSION_ACK {name}", ack=name
            )


class _RerequestTimer:
    """The vehicle's re-request interval, as seen in this transfer, and the silence after which
    it has given up: (RETRIES + 1) of its intervals without a request reaching us.

    Until it has asked twice for one item the interval is unknown and FIRST_REPLY_S stands in
    (9 s in all, past ArduPilot's 8 s cancel). Learnt, it shortens the wait for a vehicle that
    gave up silently (MAVSDK after 5 requests 0.5 s apart) from 9 s to 3 s, while a vehicle
    still asking at 40 % loss is taken for gone only once in 250 waits (0.4 ** 6).
    """

    def __init__(self) -> None:
        self._last: dict[int, float] = {}
        self.interval_s: float | None = None

    def asked(self, seq: int, now: float) -> None:
        before = self._last.get(seq)
        self._last[seq] = now
        if before is not None and now - before >= MIN_REREQUEST_S:
            gap = now - before  # a multiple of the interval when requests were lost between
            self.interval_s = gap if self.interval_s is None else min(self.interval_s, gap)

    def stall_s(self) -> float:
        longest = (RETRIES + 1) * FIRST_REPLY_S
        if self.interval_s is None:
            return longest
        return min(longest, max(FIRST_REPLY_S, (RETRIES + 1) * self.interval_s))


def _sleep(clock: Clock, link: Link, seconds: float) -> None:
    """Wait on the link (draining it) rather than the wall clock, so a fake clock works too."""
    deadline = clock.now() + seconds
    while (left := deadline - clock.now()) > 0:
        link.recv(left)


def download(
    link: Link,
    clock: Clock | None = None,
    mission_type: MissionType = MissionType.MISSION,
    copies: int = 1,
) -> list[MissionItem]:
    """Read the vehicle's mission (or its fence, or rally points) back, asking for each item
    with ``copies`` requests back to back (two from the second pass on)."""
    clock = clock or MonotonicClock()
    sysid = link.sysid
    wait = _Waiter(link, clock, mission_type)
    request_list = encoder.mission_request_list_encode(sysid, AUTOPILOT_COMPID, mission_type)
    for attempt in range(1, DOWNLOAD_PASSES + 1):
        count = _read_count(wait, request_list)
        if count is None:
            raise MissionTransferError(
                sysid,
                "download",
                "no MISSION_COUNT for MISSION_REQUEST_LIST",
                # A vehicle that answered an earlier pass is there: it stalled.
                kind=Failure.NO_ANSWER if attempt == 1 else Failure.STALLED,
            )
        items: list[MissionItem] = []
        for seq in range(count):
            request = encoder.mission_request_int_encode(sysid, AUTOPILOT_COMPID, seq, mission_type)
            reply = _ask(
                wait, request, ITEM_REPLY_S, ("MISSION_ITEM_INT", "MISSION_ITEM"), seq, copies
            )
            if reply is None:
                # Read again from the start (MAVSDK serves items in order only), and ask
                # twice each time: its server gives up after about 5 sends of one item.
                copies = 2
                break
            items.append(_from_message(reply))
        else:
            link.send(encoder.mission_ack_encode(sysid, AUTOPILOT_COMPID, 0, mission_type))
            return items
    raise MissionTransferError(
        sysid,
        "download",
        f"no answer for item {seq} of {count} ({DOWNLOAD_PASSES} downloads from the start)",
    )


def _read_count(wait: _Waiter, request_list: Message) -> int | None:
    reply = _ask(wait, request_list, FIRST_REPLY_S, ("MISSION_COUNT",), None)
    return None if reply is None else int(reply.count)


def _ask(
    wait: _Waiter,
    request: Message,
    timeout_s: float,
    kinds: tuple[str, ...],
    seq: int | None,
    copies: int = 1,
) -> Message | None:
    """Send ``request`` until one of ``kinds`` answers it, at most RETRIES + 1 times (None).

    DENIED (ArduPilot while it receives an upload: another station's, or ours that it still
    waits on) is waited out for DENIED_WAIT_S, then ends the download naming the likely cause.
    """
    denied_since: float | None = None
    tries = 0
    while tries <= RETRIES:
        for _ in range(copies):
            wait.link.send(request)
        try:
            reply = _expect(wait, timeout_s, kinds, seq)
        except _Denied:
            now = wait.clock.now()
            denied_since = now if denied_since is None else denied_since
            if now - denied_since >= DENIED_WAIT_S:
                raise MissionTransferError(
                    wait.link.sysid,
                    "download",
                    f"vehicle answered MISSION_ACK DENIED for {DENIED_WAIT_S:g} s; "
                    f"{ANOTHER_STATION}",
                    ack=ack_name(mavlink.MAV_MISSION_DENIED),
                    kind=Failure.CONTENDED,
                ) from None
            _sleep(wait.clock, wait.link, BUSY_RETRY_S)
            continue  # a refusal is an answer: not counted as a lost request
        if reply is not None:
            return reply
        tries += 1
    return None


class _Denied(Exception):
    """The vehicle answered a download request with DENIED."""


def _expect(
    wait: _Waiter, timeout_s: float, kinds: tuple[str, ...], seq: int | None
) -> Message | None:
    """The awaited reply, None on silence; a refusal ends the download with its name at once
    rather than after every retry (DENIED raises _Denied, for the caller to wait out)."""
    deadline = wait.clock.now() + timeout_s
    while (left := deadline - wait.clock.now()) > 0:
        reply = wait.next(left)
        if reply is None:
            return None
        if reply.get_type() in kinds and (seq is None or int(reply.seq) == seq):
            return reply
        if reply.get_type() != "MISSION_ACK" or int(reply.type) in _STRAY:
            continue
        if int(reply.type) == mavlink.MAV_MISSION_DENIED:
            raise _Denied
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


TRANSFER_ATTEMPTS = 8
"""Whole transfers tried before giving up, when the vehicle abandons one (MAVSDK stops asking
after 5 lost answers, a restart or reboot loses it) or the read-back differs (ArduPilot
uploads are not atomic). A refusal, another ground station or a vehicle that never answers is
not tried again. At 30 % loss both ways MAVSDK abandons about half of the first tries of a
20-item upload; with copies (below) the later ones mostly finish."""


def _worth_retrying(error: MissionTransferError) -> bool:
    return error.kind in (Failure.STALLED, Failure.MISMATCH, Failure.PROTOCOL)


def put_mission(
    link: Link,
    items: Sequence[MissionItem],
    firmware: Firmware,
    clock: Clock | None = None,
    progress: Progress | None = None,
    mission_type: MissionType = MissionType.MISSION,
    uploaded: Callable[[], None] | None = None,
) -> TransferResult:
    """Upload, download back and compare: the mission (or fence) is on the vehicle exactly, or
    this raises.

    ``uploaded`` is called once, as soon as the first of the attempts has sent every item
    (before its read-back): the moment a copter flying in AUTO starts on the new mission,
    which the attempts after it (a read-back that differed, an ACK lost) only write again.
    It may raise (an FtpgcsError other than MissionTransferError ends the upload)."""
    clock = clock or MonotonicClock()
    start = clock.now()
    copies = 1
    pending = [uploaded] if uploaded is not None else []
    for attempt in range(1, TRANSFER_ATTEMPTS + 1):
        try:
            result = _transfer(
                link, items, firmware, clock, progress, mission_type, copies, pending
            )
        except MissionTransferError as error:
            if error.kind is Failure.STALLED:
                # The link lost enough for the vehicle to give up: from now on each item
                # goes out twice, so that one lost copy no longer costs a re-request.
                copies = 2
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
    mission_type: MissionType,
    copies: int,
    pending: list[Callable[[], None]],
) -> TransferResult:
    start = clock.now()
    sent = upload(link, items, clock, progress, mission_type, copies)
    while pending:
        pending.pop()()
    read = download(link, clock, mission_type, copies)
    problems = differences(items, read, firmware)
    if problems and sent.late_nak is not None:
        # The refusal was real: report it, as the upload's failure, with what was read back.
        denied = sent.late_nak == ack_name(mavlink.MAV_MISSION_DENIED)
        cancelled = sent.late_nak == ack_name(mavlink.MAV_MISSION_OPERATION_CANCELLED)
        raise MissionTransferError(
            link.sysid,
            "upload",
            f"vehicle answered MISSION_ACK {sent.late_nak} (read back: {problems[0]})"
            + (f"; {ANOTHER_STATION}" if denied else ""),
            ack=sent.late_nak,
            # CANCELLED: it gave up waiting for an item we sent and it never got.
            kind=Failure.CONTENDED if denied else Failure.STALLED if cancelled else None,
        )
    if problems:
        shown = "; ".join(problems[:3]) + (
            f"; and {len(problems) - 3} more" if len(problems) > 3 else ""
        )
        if sent.acknowledged and 0 < len(read) != len(items):
            # It accepted all of ours, yet holds a mission of another length: someone
            # replaced it since. Said, and tried again like any mismatch (the download decides).
            shown += f"; it holds a mission of {len(read)} items, not ours; {ANOTHER_STATION}"
        raise MissionTransferError(
            link.sysid, "verify", f"read back differs: {shown}", kind=Failure.MISMATCH
        )
    return TransferResult(
        link.sysid, len(items), sent.acknowledged, sent.item_sends, clock.now() - start
    )
