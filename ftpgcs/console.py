"""Terminal output: one progress bar per vehicle for uploads, one bar for a long plan.

On a terminal the bars are redrawn in place; into a file or a pipe each vehicle's bar is
printed once, when it completes, so logs stay readable.
"""

from __future__ import annotations

import math
import sys
import threading
import time
from typing import TextIO


class ProgressBoard:
    def __init__(self, vehicles: list[int], label: str = "upload", out: TextIO | None = None):
        self.out = out or sys.stdout
        self.label = label
        self._state = {k: (0, 0) for k in vehicles}
        self._done: set[int] = set()
        self._lock = threading.Lock()
        self._tty = self.out.isatty()
        self._drawn = False

    def _bar(self, vehicle: int) -> str:
        done, total = self._state[vehicle]
        width = 30
        filled = (
            width
            if total == 0 and vehicle in self._done
            else (width * done // total if total else 0)
        )
        return f"vehicle {vehicle:>2} {self.label} [{'#' * filled}{'.' * (width - filled)}] " + (
            f"{done}/{total} items"
        )

    def update(self, vehicle: int, done: int, total: int) -> None:
        with self._lock:
            self._state[vehicle] = (done, total)
            if self._tty:
                self._redraw()
            elif total and done >= total and vehicle not in self._done:
                self._done.add(vehicle)
                print(self._bar(vehicle), file=self.out, flush=True)

    def _redraw(self) -> None:
        if self._drawn:
            self.out.write(f"\x1b[{len(self._state)}F")  # back to the first bar
        for vehicle in self._state:
            self.out.write("\x1b[2K" + self._bar(vehicle) + "\n")
        self.out.flush()
        self._drawn = True


class StageBar:
    """A one-line progress bar for a long computation that reports (stage, done, total).

    Quick work shows nothing: the bar appears once ``delay_s`` have passed. On a terminal it
    is redrawn in place and erased at the end; into a file or a pipe a line is written when
    a stage starts or every ``every_s`` seconds, and only once the work has lasted
    ``log_after_s``, so that logs of short plans stay as they were.
    """

    def __init__(
        self,
        out: TextIO | None = None,
        label: str = "planning",
        delay_s: float = 0.5,
        log_after_s: float = 5.0,
        every_s: float = 10.0,
    ) -> None:
        self.out = out or sys.stderr
        self.label = label
        self._tty = self.out.isatty()
        self._start = time.monotonic()
        self._after_s = delay_s if self._tty else log_after_s
        self._every_s = 0.1 if self._tty else every_s
        self._last_s = -math.inf
        self._stage = ""
        self._drawn = False

    def __enter__(self) -> StageBar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def update(self, stage: str, done: int, total: int) -> None:
        now = time.monotonic()
        if now - self._start < self._after_s:
            return
        new_stage = stage != self._stage
        if not new_stage and now - self._last_s < self._every_s:
            return
        self._stage, self._last_s = stage, now
        width = 30
        filled = width * min(done, total) // total if total > 0 else 0
        text = (
            f"{self.label}: {stage} [{'#' * filled}{'.' * (width - filled)}] {done}/{total} "
            f"({now - self._start:.0f} s)"
        )
        if self._tty:
            self.out.write("\r\x1b[2K" + text)
        else:
            self.out.write(text + "\n")
        self.out.flush()
        self._drawn = True

    def close(self) -> None:
        if self._tty and self._drawn:
            self.out.write("\r\x1b[2K")
            self.out.flush()
        self._drawn = False
