"""The files the plan alone decides (plan.png, plan.geojson), rendered in a forked child process.

Loading the plotting library, drawing and encoding the disks take about a second at 1,000
sensors and several at 10,000, none of it needed for the missions or the other files. The child
is forked as the command starts: it loads the library while the parent plans, is sent the plan,
and renders both files while the parent builds and checks the missions and renders the rest.
It sends them back through a pipe; the parent writes them with the others (atomically, after
every file has been rendered), so a failure in the child is the command's error and leaves no
half file. Without ``os.fork`` (Windows) they are rendered in the parent when asked for.
"""

from __future__ import annotations

import contextlib
import os
import pickle
import signal
import sys
import threading
from types import TracebackType

from ftpgcs.errors import FtpgcsError
from ftpgcs.planning.plan import FlightPlan
from ftpgcs.scenario import Scenario

_DONE, _FAILED = b"P", b"E"  # the first byte of the child's reply


def plan_only_files(scenario: Scenario, plan: FlightPlan) -> dict[str, bytes]:
    """plan.geojson and plan.png, by name, as they are written."""
    from ftpgcs.formats.geojson import geojson_text
    from ftpgcs.formats.plot import render_plot

    return {
        "plan.geojson": geojson_text(scenario, plan).encode("utf-8"),
        "plan.png": render_plot(scenario, plan),
    }


class PlanFilesProcess:
    """The child that renders them: ``send`` it the plan, then ``files()`` waits for them.

    Use it as a context manager: leaving the block stops a child that was never asked (the
    command failed before it had a plan) instead of waiting for it.
    """

    def __init__(self) -> None:
        self._pid: int | None = None
        self._to_child: int | None = None
        self._from_child: int | None = None
        self._job: tuple[Scenario, FlightPlan] | None = None  # without fork: made in files()

    def __enter__(self) -> PlanFilesProcess:
        if not hasattr(os, "fork"):
            return self
        to_read, to_write = os.pipe()
        from_read, from_write = os.pipe()
        # Whatever the parent has buffered would otherwise be written twice, once by each.
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:  # the child: never returns into the parent's code
            try:
                os.close(to_write)
                os.close(from_read)
                _child(to_read, from_write)
            finally:
                os._exit(0)
        os.close(to_read)
        os.close(from_write)
        self._pid, self._to_child, self._from_child = pid, to_write, from_read
        return self

    def send(self, scenario: Scenario, plan: FlightPlan) -> None:
        """Give the child the plan to draw; returns at once (the child reads it as it comes)."""
        if self._to_child is None:
            self._job = (scenario, plan)
            return
        data = pickle.dumps((scenario, plan), protocol=pickle.HIGHEST_PROTOCOL)
        try:
            _write_all(self._to_child, data)
        finally:
            os.close(self._to_child)
            self._to_child = None

    def files(self) -> dict[str, bytes]:
        """The files by name, once the child has rendered them; its failure is raised here."""
        if self._pid is None:
            if self._job is None:
                raise FtpgcsError("plan.png and plan.geojson: asked for before the plan was sent")
            return plan_only_files(*self._job)
        assert self._from_child is not None
        reply = _read_all(self._from_child)
        os.close(self._from_child)
        self._from_child = None
        _, status = os.waitpid(self._pid, 0)
        self._pid = None
        if reply[:1] == _DONE:
            files: dict[str, bytes] = pickle.loads(reply[1:])
            return files
        if reply[:1] == _FAILED:
            why = reply[1:].decode(errors="replace")
            raise FtpgcsError(f"plan.png and plan.geojson could not be made: {why}")
        if os.WIFSIGNALED(status):
            why = f"killed by signal {os.WTERMSIG(status)}"
        else:
            why = f"exit status {os.waitstatus_to_exitcode(status)}"
        raise FtpgcsError(
            f"plan.png and plan.geojson could not be made: their process stopped ({why})"
        )

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        for fd in (self._to_child, self._from_child):
            if fd is not None:
                os.close(fd)
        self._to_child = self._from_child = None
        if self._pid is not None:  # never asked for its files: it has nothing to give
            os.kill(self._pid, signal.SIGKILL)  # ours and not yet waited for: still there
            os.waitpid(self._pid, 0)
            self._pid = None


def _child(job_fd: int, reply_fd: int) -> None:
    # The plan is read by a thread while the library loads, so that the parent's send never
    # waits on a full pipe for the import to finish.
    job = bytearray()
    reader = threading.Thread(target=lambda: job.extend(_read_all(job_fd)), daemon=True)
    reader.start()
    try:
        import ftpgcs.formats.geojson
        import ftpgcs.formats.plot  # noqa: F401 -- the slow import, made while the parent plans

        reader.join()
        if not job:  # the parent stopped before it had a plan
            return
        scenario, plan = pickle.loads(bytes(job))
        reply = _DONE + pickle.dumps(plan_only_files(scenario, plan), pickle.HIGHEST_PROTOCOL)
    except BaseException as error:  # reported to the parent, which raises it as its own
        reply = _FAILED + f"{type(error).__name__}: {error}".encode()
    with contextlib.suppress(OSError):  # the parent has gone: nobody to tell
        _write_all(reply_fd, reply)


def _write_all(fd: int, data: bytes) -> None:
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view) :]


def _read_all(fd: int) -> bytes:
    chunks = []
    while chunk := os.read(fd, 1 << 20):
        chunks.append(chunk)
    return b"".join(chunks)
