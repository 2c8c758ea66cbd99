"""A loopback UDP relay between a ground station and a vehicle that loses, repeats and reorders.

    ground station ──► 127.0.0.1:listen_port [relay] ──► 127.0.0.1:target_port (vehicle, udpin)
    ground station ◄── (its last source address) [relay] ◄── vehicle replies

Each direction has its own seeded ``random.Random``, so a given sequence of datagrams meets the
same faults on every run (which datagram is the n-th still depends on the timing of the peers'
heartbeats).
"""

from __future__ import annotations

import contextlib
import heapq
import ipaddress
import random
import select
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

# The loop wakes at least this often, so that stop() returns promptly.
_TICK_S = 0.05
# A held-back datagram goes out after the next one, or after this long if no other comes: a
# reordering link delays the last datagram of an exchange (a final ACK), it does not lose it.
_MAX_HOLD_S = 0.1

Probability = float | tuple[float, float]
"""One probability for both directions, or (to the vehicle, to the ground station)."""

Intercept = Callable[[str, bytes], bool]
"""intercept(direction, datagram) -> False to drop it; direction "to_vehicle" or "to_gcs"."""


def _pair(name: str, p: Probability) -> tuple[float, float]:
    pair = (float(p), float(p)) if isinstance(p, int | float) else (float(p[0]), float(p[1]))
    for value in pair:
        if not 0.0 <= value <= 1.0:
            raise ValueError(f"UdpRelay: {name} must be in [0, 1], got {p}")
    return pair


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port that was free a moment ago (bind to port 0, read it, close)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind((host, 0))
        return int(sock.getsockname()[1])


@dataclass(frozen=True)
class DirectionStats:
    forwarded: int = 0
    """Datagrams passed on (once, or twice when duplicated)."""
    dropped: int = 0
    duplicated: int = 0
    reordered: int = 0
    """Datagrams held back and sent after the next one."""


@dataclass(frozen=True)
class RelayStats:
    to_vehicle: DirectionStats
    to_gcs: DirectionStats


@dataclass
class _Held:
    data: bytes
    sock: socket.socket
    to: tuple[str, int]
    copies: int
    since: float


@dataclass
class _Direction:
    rng: random.Random
    drop: float
    duplicate: float
    reorder: float
    stats: DirectionStats = field(default_factory=DirectionStats)
    held: _Held | None = None

    def count(self, **increments: int) -> None:
        self.stats = replace(
            self.stats, **{k: getattr(self.stats, k) + v for k, v in increments.items()}
        )


class UdpRelay:
    """Forwards UDP datagrams both ways between two loopback ports, injecting faults.

    ``drop``, ``duplicate`` and ``reorder`` are probabilities per datagram, the same both ways
    or a pair (to the vehicle, to the ground station); ``delay_s`` delays every datagram.
    ``intercept`` sees every datagram first and drops those it returns False for (a test that
    loses one chosen message). ``listen_port=0`` binds a free port: read ``listen_port`` after
    ``start()``. ``set_faults`` changes the probabilities while it runs.
    """

    def __init__(
        self,
        listen_port: int,
        target_port: int,
        *,
        drop: Probability = 0.0,
        duplicate: Probability = 0.0,
        reorder: Probability = 0.0,
        delay_s: float = 0.0,
        seed: int = 0,
        host: str = "127.0.0.1",
        intercept: Intercept | None = None,
    ) -> None:
        try:
            loopback = ipaddress.ip_address(host).is_loopback
        except ValueError:
            loopback = False
        if not loopback:
            raise ValueError(f"UdpRelay: host {host!r} is not a loopback address")
        if delay_s < 0.0:
            raise ValueError(f"UdpRelay: delay_s must be >= 0, got {delay_s}")
        self.host = host
        self.listen_port = listen_port
        self.target_port = target_port
        self.delay_s = delay_s
        self.intercept = intercept
        self._family = socket.AF_INET6 if ":" in host else socket.AF_INET
        drops, dups, reorders = (
            _pair("drop", drop),
            _pair("duplicate", duplicate),
            _pair("reorder", reorder),
        )
        # Separate streams per direction: loss on one side does not shift the other's pattern.
        self._up = _Direction(random.Random(f"{seed}:to_vehicle"), drops[0], dups[0], reorders[0])
        self._down = _Direction(random.Random(f"{seed}:to_gcs"), drops[1], dups[1], reorders[1])
        self._gcs_addr: tuple[str, int] | None = None
        self._pending: list[tuple[float, int, socket.socket, bytes, tuple[str, int]]] = []
        self._serial = 0  # ties in the heap go out in the order they were queued
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._gcs_side: socket.socket | None = None
        self._vehicle_side: socket.socket | None = None

    def set_faults(
        self, *, drop: Probability = 0.0, duplicate: Probability = 0.0, reorder: Probability = 0.0
    ) -> None:
        """New fault probabilities from the next datagram on (0, 0, 0: a clean link)."""
        drops, dups, reorders = (
            _pair("drop", drop),
            _pair("duplicate", duplicate),
            _pair("reorder", reorder),
        )
        with self._lock:
            for k, way in enumerate((self._up, self._down)):
                way.drop, way.duplicate, way.reorder = drops[k], dups[k], reorders[k]

    @property
    def stats(self) -> RelayStats:
        with self._lock:
            return RelayStats(self._up.stats, self._down.stats)

    def start(self) -> UdpRelay:
        if self._thread is not None:
            raise RuntimeError("UdpRelay already started")
        self._gcs_side = socket.socket(self._family, socket.SOCK_DGRAM)
        self._vehicle_side = socket.socket(self._family, socket.SOCK_DGRAM)
        try:
            self._gcs_side.bind((self.host, self.listen_port))
            # The vehicle listens (udpin) and answers whoever wrote to it: this socket.
            self._vehicle_side.bind((self.host, 0))
        except OSError:
            self._close_sockets()
            raise
        self.listen_port = int(self._gcs_side.getsockname()[1])
        self._stop.clear()
        self._thread = threading.Thread(
            target=self._run, name=f"udp-relay {self.listen_port}->{self.target_port}", daemon=True
        )
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        self._close_sockets()

    def __enter__(self) -> UdpRelay:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _close_sockets(self) -> None:
        for sock in (self._gcs_side, self._vehicle_side):
            if sock is not None:
                sock.close()
        self._gcs_side = self._vehicle_side = None

    # -- the loop ---------------------------------------------------------------------------

    def _run(self) -> None:
        gcs_side, vehicle_side = self._gcs_side, self._vehicle_side
        assert gcs_side is not None and vehicle_side is not None
        target = (self.host, self.target_port)
        while not self._stop.is_set():
            now = time.monotonic()
            timeout = _TICK_S
            if self._pending:
                timeout = min(timeout, max(0.0, self._pending[0][0] - now))
            try:
                readable, _, _ = select.select([gcs_side, vehicle_side], [], [], timeout)
            except (OSError, ValueError):  # closed under us by stop()
                return
            for sock in readable:
                try:
                    data, source = sock.recvfrom(65535)
                except OSError:  # e.g. an ICMP "port unreachable" reported on this socket
                    continue
                if sock is gcs_side:
                    self._gcs_addr = source
                    if self._wanted("to_vehicle", data):
                        self._pass(self._up, data, vehicle_side, target)
                elif self._gcs_addr is not None and self._wanted("to_gcs", data):
                    # (no ground station yet: nowhere to send)
                    self._pass(self._down, data, gcs_side, self._gcs_addr)
            for way in (self._up, self._down):
                self._release(way, older_than_s=_MAX_HOLD_S)
            self._send_due()

    def _wanted(self, direction: str, data: bytes) -> bool:
        if self.intercept is None:
            return True
        try:
            return self.intercept(direction, data)
        except Exception:  # a broken hook must not stop the relay: the datagram passes
            return True

    def _pass(self, way: _Direction, data: bytes, sock: socket.socket, to: tuple[str, int]) -> None:
        # Always draw all three, so each datagram consumes the same randomness whatever happens.
        r_drop, r_dup, r_reorder = way.rng.random(), way.rng.random(), way.rng.random()
        with self._lock:
            if r_drop < way.drop:
                way.count(dropped=1)
                return
            copies = 2 if r_dup < way.duplicate else 1
            way.count(forwarded=1, duplicated=copies - 1)
            if way.held is None and r_reorder < way.reorder:
                way.count(reordered=1)
                way.held = _Held(data, sock, to, copies, time.monotonic())
                return
        for _ in range(copies):
            self._queue(sock, data, to)
        self._release(way)  # a held datagram goes out after this one: the pair swapped

    def _release(self, way: _Direction, older_than_s: float = 0.0) -> None:
        held = way.held
        if held is not None and time.monotonic() - held.since >= older_than_s:
            for _ in range(held.copies):
                self._queue(held.sock, held.data, held.to)
            way.held = None

    def _queue(self, sock: socket.socket, data: bytes, to: tuple[str, int]) -> None:
        self._serial += 1
        heapq.heappush(
            self._pending, (time.monotonic() + self.delay_s, self._serial, sock, data, to)
        )

    def _send_due(self) -> None:
        now = time.monotonic()
        while self._pending and self._pending[0][0] <= now:
            _, _, sock, data, to = heapq.heappop(self._pending)
            with contextlib.suppress(OSError):  # nobody listening: the datagram is lost
                sock.sendto(data, to)
