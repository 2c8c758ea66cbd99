"""The one exception tree of ftpgcs: every error a user can cause or meet derives from FtpgcsError.

Each class carries the facts a caller may want (which field, which sensor) and builds its own
message; the CLI prints ``str(error)`` on one line and exits with ``error.exit_code``.

    FtpgcsError                 exit 1: an internal failure that is not the user's doing
    ├── InputError              exit 2: bad input (a scenario, a file, a URL, an option)
    │   └── ScenarioError       a scenario file, or one of its sensors, is invalid
    ├── PlanningError           exit 1: the planner could not produce a valid plan
    └── LinkError               exit 3: a link or a vehicle failed (which one, and why)
        ├── MissionTransferError  an upload or download failed: the vehicle, the step, the ACK
        └── CommandError        a vehicle refused a command or never acknowledged it

Link errors carry a ``kind`` (``Failure``), so that retries decide on what happened rather
than on the wording of a message.
"""

from __future__ import annotations

from enum import StrEnum


class Failure(StrEnum):
    """What kind of thing went wrong with a vehicle."""

    NO_ANSWER = "no answer"  # it never answered: not there, or not listening on this link
    REFUSED = "refused"  # it answered no: a MISSION_ACK or COMMAND_ACK code
    STALLED = "stalled"  # it stopped half-way (replies lost on a lossy link, a restart)
    MISMATCH = "mismatch"  # what it read back differs from what was sent
    PROTOCOL = "protocol"  # it broke the protocol (asked for an item that does not exist)
    CONTENDED = "another ground station"  # busy with another station's transfer (DENIED)


class FtpgcsError(Exception):
    """Root of every error ftpgcs raises on purpose."""

    exit_code = 1


class InputError(FtpgcsError):
    """The user gave something we cannot use; exit status 2."""

    exit_code = 2


class ScenarioError(InputError):
    """A scenario is invalid.

    >>> str(ScenarioError("must be > 0, got -1", field="fleet.vehicles", source="a.toml"))
    'a.toml: fleet.vehicles: must be > 0, got -1'
    """

    def __init__(
        self,
        problem: str,
        *,
        field: str | None = None,
        sensor: str | None = None,
        source: str | None = None,
    ) -> None:
        self.problem = problem
        self.field = field
        self.sensor = sensor
        self.source = source
        super().__init__(self._message())

    def _message(self) -> str:
        where = []
        if self.source:
            where.append(self.source)
        if self.sensor is not None:
            where.append(f"sensor {self.sensor!r}")
        if self.field:
            where.append(self.field)
        return ": ".join([*where, self.problem])

    def with_source(self, source: str) -> ScenarioError:
        """The same error, located in ``source`` (a file name)."""
        return ScenarioError(self.problem, field=self.field, sensor=self.sensor, source=source)


class PlanningError(FtpgcsError):
    """The planner failed to produce a plan that collects every sensor's data."""


class LinkError(FtpgcsError):
    """A link could not be opened, or a vehicle on it failed; exit status 3."""

    exit_code = 3


class MissionTransferError(LinkError):
    """A mission upload, download or verification failed.

    >>> str(MissionTransferError(2, "upload", "vehicle answered MISSION_ACK INVALID_SEQUENCE"))
    'vehicle 2: upload: vehicle answered MISSION_ACK INVALID_SEQUENCE'
    """

    def __init__(
        self,
        sysid: int,
        step: str,
        reason: str,
        ack: str | None = None,
        kind: Failure | None = None,
    ) -> None:
        self.sysid = sysid
        self.step = step
        self.reason = reason
        self.ack = ack
        self.kind = kind or (Failure.REFUSED if ack is not None else Failure.STALLED)
        super().__init__(f"vehicle {sysid}: {step}: {reason}")


class CommandError(LinkError):
    """A vehicle refused a command, or never acknowledged it."""

    def __init__(self, sysid: int, command: str, reason: str, kind: Failure) -> None:
        self.sysid = sysid
        self.command = command
        self.reason = reason
        self.kind = kind
        super().__init__(f"vehicle {sysid}: {command}: {reason}")
