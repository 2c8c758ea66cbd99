"""What a simulated vehicle lets through MAVSDK's message interceptors, in both directions.

MAVSDK's autopilot sends some messages that a real one would not, and answers a few that it
should not; the vehicle replaces them (sim/vehicle.py sends its own) and drops MAVSDK's here:

- HEARTBEAT: MAVSDK's says type 0, autopilot 0, base_mode 0 whatever we do (only the type
  has a C setter). It is dropped and the vehicle's is sent instead.
- COMMAND_ACK for the commands the vehicle answers itself (``own_commands``: MAVSDK answers
  none of them but ArduCopter's DO_SET_MODE, which ActionServer reads in PX4's layout and
  refuses): MAVSDK's ACKs carry progress 255, ours 0, as ArduPilot and PX4 send.
- ArduCopter's home item: a mission starts at item 1 there, but MAVSDK can only move on by
  completing item 0, which sends MISSION_ITEM_REACHED(0); that one message is dropped.

On the way in it reads what the plugins do not pass on: the take-off altitude (ActionServer's
take-off callback carries only "accepted"), the items a ground station makes current, and it
answers fence and rally transfers itself. ``loss`` drops each message with that probability
in both directions; a muted vehicle neither sends nor hears. These run on MAVSDK's I/O
threads: quick, and no locks.
"""

from __future__ import annotations

import json
import math
import random
import threading
from collections import deque
from collections.abc import Callable
from typing import Any

from ftpgcs.sim.autopilot import CMD_NAV_TAKEOFF
from ftpgcs.sim.mavsdk_link import JsonMessage

CMD_SET_MESSAGE_INTERVAL = 511
MAV_MISSION_UNSUPPORTED = 3
_TRANSFER_STARTS = (b"MISSION_COUNT", b"MISSION_REQUEST_LIST")

Send = Callable[[str, dict[str, Any], tuple[int, int]], None]
"""How the filter has a message sent: (name, fields, (target system, target component))."""


class MessageFilter:
    """The vehicle's interceptors, with the little state they keep between messages.

    ``muted`` says whether the vehicle is silent and deaf now; ``send`` sends a message of
    the vehicle's (it is called off the I/O thread, which must not send).
    """

    def __init__(
        self,
        own_commands: frozenset[int],
        loss: float,
        rng: random.Random,
        muted: Callable[[], bool],
        send: Send,
    ) -> None:
        self.loss = loss
        self._rng = rng
        self._muted = muted
        self._send = send
        self._own_command_bytes = {f'"command":{c},'.encode() for c in own_commands}
        self._suppress_home_reached = 0
        # Items a ground station asked to make current (MISSION_SET_CURRENT), as the receive
        # interceptor saw them: MAVSDK's current-item callback also fires for its own
        # bookkeeping (its count of completed items, its reset after an upload), which can
        # lag behind the flight and must not move it, least of all after an upload in flight.
        self._chosen: deque[int] = deque(maxlen=16)
        self.takeoff_alt_m = math.nan
        """The altitude of the last NAV_TAKEOFF command heard (NaN: none)."""
        self.intervals_us: dict[int, float] = {}
        """SET_MESSAGE_INTERVAL as asked, by message id: microseconds (-1: stop, 0: the
        default rate); the vehicle sends what it streams only when asked (its WIND)."""

    def reset(self) -> None:
        """A (re)boot: nothing chosen, no home item to hide."""
        self._chosen.clear()
        self._suppress_home_reached = 0
        self.intervals_us = {}  # an autopilot forgets the rates asked for when it reboots

    def hide_home_reached(self) -> None:
        """MAVSDK is about to report the home item reached (ArduCopter skips it): drop that."""
        self._suppress_home_reached += 1

    def take_chosen(self, seq: int) -> bool:
        """Whether a ground station made ``seq`` current (and forget that it did)."""
        if seq not in self._chosen:
            return False
        self._chosen.remove(seq)
        return True

    def outgoing(self, message: JsonMessage) -> bool:
        """True: send this message."""
        if self._muted():
            return False
        name = message.message_name
        if name == b"HEARTBEAT":
            body = message.fields_json.replace(b" ", b"")
            if b'"autopilot":0,' in body or b'"autopilot":0}' in body:
                return False  # MAVSDK's own; ours says who we are
        elif name == b"COMMAND_ACK":
            body = message.fields_json.replace(b" ", b"")
            if b'"progress":255' in body and any(c in body for c in self._own_command_bytes):
                return False  # MAVSDK's answer to a command we answer ourselves
        elif name == b"MISSION_ITEM_REACHED" and self._suppress_home_reached > 0:
            body = message.fields_json.replace(b" ", b"")
            if b'"seq":0,' in body or b'"seq":0}' in body:
                self._suppress_home_reached -= 1
                return False
        return not (self.loss > 0.0 and self._rng.random() < self.loss)

    def incoming(self, message: JsonMessage) -> bool:
        """True: MAVSDK gets this message."""
        if self._muted():
            return False
        if self.loss > 0.0 and self._rng.random() < self.loss:
            return False
        name = message.message_name
        mission_type = (
            int(json.loads(message.fields_json).get("mission_type", 0))
            if name in _TRANSFER_STARTS
            else 0
        )
        if mission_type != 0:
            # MAVSDK's mission server takes any MISSION_COUNT for a mission upload: a
            # fence would replace the mission. Answer as an autopilot without a fence
            # store does (off this I/O thread, which must not send).
            ack = {
                "target_system": message.system_id,
                "target_component": message.component_id,
                "type": MAV_MISSION_UNSUPPORTED,
                "mission_type": mission_type,
                "opaque_id": 0,
            }
            target = (message.system_id, message.component_id)
            threading.Thread(
                target=self._send, args=("MISSION_ACK", ack, target), daemon=True
            ).start()
            return False
        if name == b"MISSION_SET_CURRENT":
            self._chosen.append(int(json.loads(message.fields_json).get("seq", -1)))
        if name in (b"COMMAND_LONG", b"COMMAND_INT"):
            fields = json.loads(message.fields_json)
            if int(fields.get("command", -1)) == CMD_SET_MESSAGE_INTERVAL:
                # MAVSDK's server, handed these, stopped answering the mission protocol
                # (and the other copters in the process their HEARTBEATs). Our rates are
                # fixed but for the wind estimate's, which is kept here for the vehicle; a
                # ground station may not count on the request anyway.
                # (COMMAND_LONG and COMMAND_INT both: param1 the id, param2 the interval.)
                interval = float(fields.get("param2", math.nan))
                if math.isfinite(interval):
                    # Replaced whole, not changed in place: the vehicle's thread reads it.
                    message_id = int(float(fields.get("param1", -1)))
                    self.intervals_us = {**self.intervals_us, message_id: interval}
                return False
            if int(fields.get("command", -1)) == CMD_NAV_TAKEOFF:
                key = "param7" if name == b"COMMAND_LONG" else "z"
                self.takeoff_alt_m = float(fields.get(key, math.nan))
        return True
