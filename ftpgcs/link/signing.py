"""MAVLink 2 signing: the key file, what a signed link ignored, and installing a key on a vehicle.

A key file holds the 32-byte secret as 64 hex characters and must be readable by its owner
only. The secret is kept in a ``SigningKey`` whose repr hides it, and it is never written
anywhere but into a SETUP_SIGNING message (which ``Connection`` keeps out of its .tlog).

It knows nothing of connections or fleets: ``Connection`` takes a key and counts what it ignored
(``SigningCounts``), and installing a key works on any link that has the few methods of
``KeyedConnection``. Explaining a fleet's failures with these counts lives in ``fleet.py``.

Signing state per MAVLink spec: every link has its own link id, and timestamps are 10 µs
units since 2015-01-01 00:00 UTC, strictly increasing per (link id, sysid, compid) stream.
"""

from __future__ import annotations

import hashlib
import itertools
import stat
import string
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

from ftpgcs.errors import CommandError, Failure, InputError
from ftpgcs.link.transport import AUTOPILOT_COMPID, GCS_SYSID, Link, Message, encoder

KEY_BYTES = 32
_EPOCH_2015_S = 1_420_070_400
SETUP_SIGNING = "SETUP_SIGNING"

# Replies that only come when a vehicle took something we sent (streams do not count).
ANSWERS = frozenset(
    {
        "MISSION_REQUEST",
        "MISSION_REQUEST_INT",
        "MISSION_COUNT",
        "MISSION_ACK",
        "MISSION_ITEM",
        "MISSION_ITEM_INT",
        "COMMAND_ACK",
        "PARAM_VALUE",
    }
)


@dataclass(frozen=True)
class SigningKey:
    """A MAVLink 2 secret key (32 bytes) and the file it came from; repr never shows it."""

    secret: bytes = field(repr=False)
    source: str = ""

    def __post_init__(self) -> None:
        if len(self.secret) != KEY_BYTES:
            raise ValueError(f"a signing key is {KEY_BYTES} bytes, got {len(self.secret)}")

    @property
    def fingerprint(self) -> str:
        """8 hex digits that tell keys apart without revealing them."""
        return hashlib.sha256(b"ftpgcs key id\0" + self.secret).hexdigest()[:8]


def load_signing_key(path: Path | str) -> SigningKey:
    """The key in ``path``: 64 hex characters (whitespace around them allowed).

    Refused (InputError, exit 2) when the file is missing, not a regular file, readable or
    writable by group or others, or not exactly 64 hex digits, or all zeros (a zero key with a
    zero timestamp is how SETUP_SIGNING turns signing off). Errors never quote the file.
    """
    path = Path(path)
    where = f"--signing-key {path}"
    try:
        info = path.stat()
    except FileNotFoundError:
        raise InputError(f"{where}: no such file") from None
    except OSError as error:
        raise InputError(f"{where}: cannot read it: {error.strerror}") from None
    if not stat.S_ISREG(info.st_mode):
        raise InputError(f"{where}: not a regular file")
    if info.st_mode & 0o077:
        raise InputError(
            f"{where}: group or others may access it (mode {stat.S_IMODE(info.st_mode):04o}); "
            f"a signing key must be private to its owner: chmod 600 {path}"
        )
    try:
        text = path.read_bytes().decode("ascii").strip()
    except OSError as error:
        raise InputError(f"{where}: cannot read it: {error.strerror}") from None
    except UnicodeDecodeError:
        text = "\0"  # not hex: reported below without quoting the bytes
    if len(text) != 2 * KEY_BYTES or any(c not in string.hexdigits for c in text):
        raise InputError(
            f"{where}: expected exactly {2 * KEY_BYTES} hex digits (the {KEY_BYTES}-byte "
            f"secret) on one line, found {len(text)} characters"
            + ("" if all(c in string.hexdigits for c in text) else " that are not all hex")
            + "; make one with: python3 -c 'import secrets; print(secrets.token_hex(32))' "
            f"> {path} && chmod 600 {path}"
        )
    secret = bytes.fromhex(text)
    if not any(secret):
        raise InputError(
            f"{where}: the key is all zeros, which turns signing off: use a random one"
        )
    return SigningKey(secret, str(path))


def signing_key_option(path: str | None) -> SigningKey | None:
    """``--signing-key FILE`` as given on the command line (None: not given)."""
    return None if path is None else load_signing_key(path)


def signing_timestamp(now_s: float | None = None) -> int:
    """The MAVLink signing timestamp for ``now_s`` (Unix seconds): 10 µs units since 2015.

    >>> signing_timestamp(1_420_070_401.5)
    150000
    """
    now = time.time() if now_s is None else now_s
    return int(max(now - _EPOCH_2015_S, 0.0) * 100_000)


_link_ids = itertools.count(1)
_link_ids_lock = threading.Lock()


def next_link_id() -> int:
    """A link id for a new signed link of this process: 1, 2, ... 255, then 1 again.

    Not 0: pymavlink replaces a link id of 0 by the one of the first signed packet from its
    target, which would merge our stream with the vehicle's.
    """
    with _link_ids_lock:
        return (next(_link_ids) - 1) % 255 + 1


@dataclass(frozen=True)
class SigningCounts:
    """What a link heard from one system, as signing sees it."""

    verified: int = 0
    """Signed with our key (with no key of ours: 0)."""
    unsigned: int = 0
    """Unsigned, so ignored (counted also while a setup still accepts them)."""
    bad_signature: int = 0
    """Signed, but not with our key, or replayed (an old timestamp): ignored."""
    unchecked_signed: int = 0
    """With no key of ours: messages carrying a signature we could not check."""
    heartbeats: int = 0
    """HEARTBEATs taken (verified, or with no key of ours, any)."""
    answers: int = 0
    """Replies taken that only come when the vehicle took what we sent (MISSION_*, ACKs)."""

    @property
    def ignored(self) -> int:
        return self.unsigned + self.bad_signature


def ignored_line(url: object, counts: dict[int, SigningCounts]) -> str:
    """One line on what a signed link ignored (the key never appears)."""
    unsigned = sum(c.unsigned for c in counts.values())
    bad = sum(c.bad_signature for c in counts.values())
    per = ", ".join(
        f"sysid {s}: {c.unsigned} unsigned, {c.bad_signature} wrongly signed"
        for s, c in sorted(counts.items())
        if c.ignored
    )
    return (
        f"signing on {url}: every message sent was signed; ignored {unsigned} unsigned and "
        f"{bad} wrongly signed messages" + (f" ({per})" if per else "")
    )


def signing_hint(counts: SigningCounts, keyed: bool) -> str | None:
    """Why a vehicle that failed us may have ignored us, from what its messages showed.

    ``keyed``: we signed with a key. None when signing does not explain it (the vehicle
    answered, or was never heard at all).
    """
    if keyed and counts.verified == 0:
        if counts.bad_signature:
            return (
                f"its messages are signed with another key ({counts.bad_signature} ignored): "
                "the vehicle has a different signing key; give that key (--signing-key) or "
                "install this one (ftpgcs setup-signing)"
            )
        if counts.unsigned:
            return (
                f"its messages are unsigned ({counts.unsigned} ignored): the vehicle has no "
                "signing key; install this one (ftpgcs setup-signing) or do not sign "
                "(no --signing-key)"
            )
        return None
    if counts.answers:
        return None
    if not keyed and counts.unchecked_signed:
        return (
            "the vehicle signs its messages (MAVLink 2 signing is on) and answers nothing we "
            "send: it likely requires signing (--signing-key)"
        )
    if counts.heartbeats:
        return (
            "the vehicle answers nothing we send, but its heartbeats arrive: it may require "
            "MAVLink 2 signing" + (" with another key" if keyed else " (--signing-key)")
        )
    return None


# --- installing a key on a vehicle ------------------------------------------------------------

CONFIRM_REPLY_S = 1.5
CONFIRM_RETRIES = 5
SETUP_ATTEMPTS = 3


@dataclass(frozen=True)
class SetupResult:
    sysid: int
    confirmed_after_s: float
    """From the first SETUP_SIGNING to the signed answer that confirmed it."""
    attempts: int
    unsigned_refused: bool | None
    """Whether this link now ignores unsigned requests (None: not probed)."""


class KeyedConnection(Protocol):
    """What installing a key needs of a link (``Connection`` is one): it signs with the key,
    can send one message unsigned, and can stop taking unsigned messages."""

    def vehicle(self, sysid: int) -> Link: ...

    def send(self, message: Message) -> None: ...

    def send_unsigned(self, message: Message) -> None: ...

    def accept_unsigned(self, accept: bool) -> None: ...

    def signing_timestamp(self) -> int: ...

    def signing_counts(self) -> Mapping[int, SigningCounts]: ...


def _request_list(sysid: int) -> Message:
    return encoder.mission_request_list_encode(sysid, AUTOPILOT_COMPID, 0)


def _answered(
    link: Link, request: Message, send: Callable[[Message], None], timeout_s: float
) -> bool:
    """Send ``request`` (with ``send``) until a MISSION_COUNT for us comes, or time is up."""
    deadline = time.monotonic() + timeout_s
    while (left := deadline - time.monotonic()) > 0:
        send(request)
        until = time.monotonic() + min(CONFIRM_REPLY_S, left)
        while (wait := until - time.monotonic()) > 0:
            reply = link.recv(wait)
            if (
                reply is not None
                and reply.get_type() == "MISSION_COUNT"
                and getattr(reply, "target_system", 0) in (0, GCS_SYSID)
                and getattr(reply, "mission_type", 0) == 0
            ):
                # Close the transfer we opened, so that the vehicle does not wait for us.
                link.send(encoder.mission_ack_encode(link.sysid, AUTOPILOT_COMPID, 0, 0))
                return True
    return False


def _drain(link: Link) -> None:
    while link.recv(0.0) is not None:
        pass


def install_key(
    connection: KeyedConnection, sysid: int, key: SigningKey, *, probe_unsigned: bool = True
) -> SetupResult:
    """Send SETUP_SIGNING to ``sysid`` and confirm that the vehicle uses the key.

    ``connection`` must sign with ``key`` and accept unsigned messages (so that the vehicle is
    heard before it has the key). Confirmed means: after the link stopped accepting anything
    not signed with ``key``, a signed MISSION_REQUEST_LIST got a MISSION_COUNT back. That
    answer shows both halves: the vehicle signs with the key (nothing else reaches us any
    more), and it took our signed request. Then, with ``probe_unsigned``, an unsigned request
    shows whether the vehicle's link now refuses unsigned messages (ArduPilot's SERIAL0, like
    USB, does not). A vehicle that never confirms is a CommandError (exit 3) saying what its
    messages showed.
    """
    link = connection.vehicle(sysid)
    started = time.monotonic()
    before = connection.signing_counts().get(sysid, SigningCounts())
    for attempt in range(1, SETUP_ATTEMPTS + 1):
        connection.accept_unsigned(True)
        connection.send(
            encoder.setup_signing_encode(
                sysid, AUTOPILOT_COMPID, key.secret, connection.signing_timestamp()
            )
        )
        connection.accept_unsigned(False)
        _drain(link)  # what came before the key was taken proves nothing
        timeout = CONFIRM_REPLY_S * (CONFIRM_RETRIES + 1) / SETUP_ATTEMPTS
        if _answered(link, _request_list(sysid), connection.send, timeout):
            confirmed = time.monotonic() - started
            refused: bool | None = None
            if probe_unsigned:
                _drain(link)
                refused = not _answered(
                    link, _request_list(sysid), connection.send_unsigned, 2 * CONFIRM_REPLY_S
                )
            return SetupResult(sysid, confirmed, attempt, refused)
    after = connection.signing_counts().get(sysid, SigningCounts())
    unsigned = after.unsigned - before.unsigned
    bad = after.bad_signature - before.bad_signature
    if bad:
        why = (
            f"its messages are signed with another key ({bad} since): it already has a key, "
            "and this link ignores a SETUP_SIGNING not signed with it; install the key over a "
            "link that accepts unsigned messages (ArduPilot: SERIAL0, the USB port)"
        )
    elif unsigned:
        why = (
            f"it still sends unsigned messages ({unsigned} since): it did not take the key "
            "(an autopilot without MAVLink 2 signing, or one that refuses SETUP_SIGNING on "
            "this link)"
        )
    else:
        why = "nothing was heard from it since"
    raise CommandError(
        sysid,
        "SETUP_SIGNING",
        f"key {key.fingerprint} sent {SETUP_ATTEMPTS} times but not confirmed: no answer "
        f"signed with it to a signed MISSION_REQUEST_LIST; {why}",
        Failure.NO_ANSWER,
    )
