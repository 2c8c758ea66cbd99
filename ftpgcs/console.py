"""Terminal output that several threads feed: one progress bar per vehicle.

On a terminal the bars are redrawn in place; into a file or a pipe each vehicle's bar is
printed once, when it completes, so logs stay readable.
"""

from __future__ import annotations

import sys
import threading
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
