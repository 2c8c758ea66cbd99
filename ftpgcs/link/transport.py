"""What the protocol logic needs of a MAVLink link, so that tests can give it a fake one.

Messages are pymavlink message objects (``MAVLink_*_message``): built with ``encoder`` and
read by their fields. Only ``connection.py`` opens real links.
"""

from __future__ import annotations

import time
from typing import Any, Protocol

from pymavlink.dialects.v20 import ardupilotmega as dialect

Message = Any  # a pymavlink MAVLink_message; pymavlink ships no type hints

GCS_SYSID = 255
GCS_COMPID = 190  # MAV_COMP_ID_MISSIONPLANNER, as QGroundControl and MAVProxy use
AUTOPILOT_COMPID = 1

# Builds messages without sending them (``encoder.mission_count_encode(...)``). Packing, with
# our system id and the sequence number, happens in the link that sends them.
encoder = dialect.MAVLink(None, srcSystem=GCS_SYSID, srcComponent=GCS_COMPID)
mavlink = dialect  # enums and message classes: mavlink.MAV_MISSION_ACCEPTED, ...


class Clock(Protocol):
    def now(self) -> float:
        """Seconds, monotonic."""
        ...


class MonotonicClock:
    def now(self) -> float:
        return time.monotonic()


class Link(Protocol):
    """A link to one vehicle: messages from other systems are already filtered out."""

    sysid: int

    def send(self, message: Message) -> None: ...

    def recv(self, timeout_s: float) -> Message | None:
        """The next message from this vehicle, or None once ``timeout_s`` has passed."""
        ...
