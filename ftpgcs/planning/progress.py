"""Progress of long planning steps, reported to whoever listens, without the core knowing who.

The planning core stays pure: its long loops call ``report(stage, done, total)``, which does
nothing unless a caller (the CLI, a benchmark) installed a callback with ``reporting``. The
callback lives in a context variable, so threads and nested calls each see their own.

>>> seen = []
>>> with reporting(lambda stage, done, total: seen.append((stage, done, total))):
...     report("tour", 1, 2)
>>> report("tour", 2, 2)  # nobody listens: nothing happens
>>> seen
[('tour', 1, 2)]
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from contextvars import ContextVar

Reporter = Callable[[str, int, int], None]
"""Called as (stage, done, total): ``done`` out of ``total`` units of the named stage."""

_reporter: ContextVar[Reporter | None] = ContextVar("ftpgcs_progress", default=None)


@contextmanager
def reporting(callback: Reporter | None) -> Iterator[None]:
    """Send the progress of planning done inside the block to ``callback`` (None: to nobody)."""
    token = _reporter.set(callback)
    try:
        yield
    finally:
        _reporter.reset(token)


def report(stage: str, done: int, total: int) -> None:
    """Tell the listener, if any, that ``done`` of ``total`` units of ``stage`` are finished."""
    callback = _reporter.get()
    if callback is not None:
        callback(stage, done, total)


def listening() -> bool:
    """Whether anyone listens: lets a loop skip work done only to report."""
    return _reporter.get() is not None
