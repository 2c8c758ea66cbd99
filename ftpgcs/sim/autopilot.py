"""A simulated copter's autopilot logic: flight modes, commands, arming and missions, by firmware.

ArduCopter's and PX4's reading of what a ground station asks, on one ``Copter``: mode changes
(ArduCopter's set_mode refusals, PX4's modes from MAVSDK's ActionServer), the commands that
MAVSDK does not answer (MISSION_START, NAV_LAND, NAV_RETURN_TO_LAUNCH, DO_CHANGE_SPEED,
PREFLIGHT_REBOOT_SHUTDOWN, and ArduCopter's DO_SET_MODE, which ActionServer reads in PX4's
layout: GUIDED = 4 is PX4's AUTO without a sub-mode there, AUTO = 3 its POSCTL), arming, the
take-off command, and what an upload or a new current item does to the flight. No I/O, no
threads: the vehicle calls it with its lock held and sends what it answers.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from ftpgcs.sim.kinematics import Behaviour, Copter, Flavour, FlightParams, Item, Tangent
from ftpgcs.sim.mavsdk_link import CommandRequest
from ftpgcs.sim.modes import (
    COPTER_ARMABLE,
    COPTER_TAKEOFF,
    MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
    PX4_TAKEOFF_ALT_M,
    CopterMode,
    Px4Mode,
    px4_custom_mode,
)

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_UNSUPPORTED = 3
MAV_RESULT_FAILED = 4

CMD_NAV_WAYPOINT = 16
CMD_NAV_LOITER_TIME = 19
CMD_NAV_RETURN_TO_LAUNCH = 20
CMD_NAV_LAND = 21
CMD_NAV_TAKEOFF = 22
CMD_DO_SET_MODE = 176
CMD_DO_CHANGE_SPEED = 178
CMD_PREFLIGHT_REBOOT_SHUTDOWN = 246
CMD_MISSION_START = 300
_NAV_COMMANDS = (
    CMD_NAV_WAYPOINT,
    CMD_NAV_LOITER_TIME,
    CMD_NAV_RETURN_TO_LAUNCH,
    CMD_NAV_LAND,
    CMD_NAV_TAKEOFF,
)


def own_commands(firmware: Flavour) -> frozenset[int]:
    """The commands the vehicle takes and answers itself: MAVSDK answers none of these (and
    refuses ArduCopter's DO_SET_MODE)."""
    commands = {
        CMD_MISSION_START,
        CMD_NAV_LAND,
        CMD_NAV_RETURN_TO_LAUNCH,
        CMD_DO_CHANGE_SPEED,
        CMD_PREFLIGHT_REBOOT_SHUTDOWN,
    }
    if firmware is Flavour.ARDUPILOT:
        commands.add(CMD_DO_SET_MODE)
    return frozenset(commands)


class Autopilot:
    """One boot of a simulated autopilot: its copter, its flight mode and its mission's record.

    ``mode`` is in the firmware's numbering: ArduCopter's ``CopterMode``, or ``Px4Mode`` (MAVSDK's
    FlightMode numbers); it boots in STABILIZE or HOLD. ``reached`` holds the seqs reported
    reached since the mission was uploaded (the home item's skip excluded).
    """

    def __init__(
        self, firmware: Flavour, params: FlightParams, home: tuple[float, float, float]
    ) -> None:
        lat, lon, alt = home
        self.firmware = firmware
        self.copter = Copter(params, Tangent(lat, lon, alt))
        self.mode = (
            int(CopterMode.STABILIZE) if firmware is Flavour.ARDUPILOT else int(Px4Mode.HOLD)
        )
        self.mission_count = 0
        self.reached: list[int] = []

    @property
    def custom_mode(self) -> int:
        """HEARTBEAT's custom_mode."""
        if self.firmware is Flavour.ARDUPILOT:
            return self.mode
        return px4_custom_mode(Px4Mode(self.mode))

    # -- missions ---------------------------------------------------------------------------

    def mission_uploaded(self, items: Sequence[Item]) -> None:
        """A whole upload received: on the ground item 0 becomes current; in a mission flown
        the index carries over, as on the real firmware (not a restart from the start).

        ArduCopter writes each item as it comes and keeps AP_Mission's nav index; ModeAuto's
        mission-change check then restarts the command at that index, now the new mission's
        ("Auto mission changed, restarted command"). PX4 swaps the mission in at the end
        (mavlink_mission.cpp) and flies the item the upload marked current, or else its old
        index clamped to the new count (MissionBase::updateMavlinkMission)."""
        copter = self.copter
        if copter.behaviour is Behaviour.MISSION and items:
            seq = copter.current_seq
            if self.firmware is Flavour.PX4:
                marked = [item.seq for item in items if item.current]
                seq = marked[-1] if marked else min(seq, len(items) - 1)
            copter.replace_mission(items, seq)
        else:
            copter.set_mission(items)
        self.mission_count = len(items)
        self.reached = []

    def mission_cleared(self) -> None:
        self.copter.set_mission(())
        self.mission_count = 0
        self.reached = []

    def choose_current(self, seq: int) -> None:
        """A ground station made ``seq`` current (MISSION_SET_CURRENT)."""
        if seq != self.copter.current_seq:
            self.copter.set_current(seq)

    def takeoff_complete(self) -> None:
        """A take-off command's altitude reached: PX4 holds there."""
        if self.firmware is Flavour.PX4:
            self.mode = int(Px4Mode.HOLD)

    # -- arming and take-off ----------------------------------------------------------------

    def arm_disarm(self, arm: bool, force: bool) -> str | None:
        """ActionServer accepted ARM/DISARM; returns the STATUSTEXT to send, if any."""
        copter = self.copter
        if arm:
            was = copter.armed
            if copter.arm() and not was:
                if self.in_mission_mode():
                    copter.start_mission()
                return "Arming motors"
        elif copter.armed and copter.disarm(force=force):
            return "Disarming motors"
        return None

    def takeoff(self, alt_m: float) -> None:
        """ActionServer accepted NAV_TAKEOFF to ``alt_m`` (NaN: the command had none)."""
        copter = self.copter
        if self.firmware is Flavour.ARDUPILOT:
            if self.mode in COPTER_TAKEOFF and math.isfinite(alt_m) and alt_m > 0:
                copter.takeoff(alt_m)
        else:
            if not (math.isfinite(alt_m) and alt_m > 0):
                alt_m = PX4_TAKEOFF_ALT_M
            if copter.takeoff(alt_m):
                self.mode = int(Px4Mode.TAKEOFF)

    def permissions(self, ready_after_s: float) -> tuple[bool, bool, bool]:
        """(armable, take-off allowed, disarmable) now, for ActionServer's answers."""
        copter = self.copter
        ready = copter.time_s >= ready_after_s
        if self.firmware is Flavour.ARDUPILOT:
            armable = ready and self.mode in COPTER_ARMABLE
            takeoff = copter.on_ground and self.mode in COPTER_TAKEOFF
        else:
            armable = ready
            takeoff = copter.on_ground
        return (armable, takeoff, copter.on_ground)

    # -- modes ------------------------------------------------------------------------------

    def in_mission_mode(self) -> bool:
        if self.firmware is Flavour.ARDUPILOT:
            return self.mode == CopterMode.AUTO
        return self.mode == Px4Mode.MISSION

    def flight_mode(self, number: int) -> None:
        """ActionServer's flight mode change (PX4's DO_SET_MODE); unknown numbers are ignored."""
        try:
            wanted = Px4Mode(number)
        except ValueError:
            return
        self.set_px4_mode(wanted)

    def set_px4_mode(self, mode: Px4Mode) -> None:
        copter = self.copter
        if int(mode) == self.mode and mode is not Px4Mode.MISSION:
            return  # the mode it is in (a command sent again after a lost ACK)
        if mode is Px4Mode.MISSION and copter.behaviour is Behaviour.MISSION:
            self.mode = int(mode)
            return  # already flying it
        self.mode = int(mode)
        if mode is Px4Mode.MISSION:
            if copter.armed:
                copter.start_mission()
        elif mode is Px4Mode.RETURN_TO_LAUNCH:
            copter.rtl()
        elif mode is Px4Mode.LAND:
            copter.land()
        elif mode is Px4Mode.TAKEOFF:
            if not copter.takeoff(PX4_TAKEOFF_ALT_M):
                copter.hold()
        else:
            copter.hold()

    def set_copter_mode(self, mode: int) -> int:
        """ArduCopter's set_mode; returns the MAV_RESULT."""
        copter = self.copter
        try:
            wanted = CopterMode(mode)
        except ValueError:
            return MAV_RESULT_FAILED
        if wanted == self.mode:
            return MAV_RESULT_ACCEPTED  # ArduCopter's set_mode: nothing to do
        if wanted is CopterMode.AUTO:
            if len(copter.mission) <= 1:
                return MAV_RESULT_FAILED  # ArduCopter: no commands
            if copter.armed and copter.on_ground and not self._starts_with_takeoff():
                return MAV_RESULT_FAILED  # "Auto: Missing Takeoff Cmd"
            self.mode = int(wanted)
            if copter.armed:
                copter.start_mission()
            return MAV_RESULT_ACCEPTED
        self.mode = int(wanted)
        if wanted is CopterMode.RTL:
            copter.rtl()
        elif wanted is CopterMode.LAND:
            copter.land()
        else:
            copter.hold()
        return MAV_RESULT_ACCEPTED

    def failsafe_land(self) -> None:
        """Switch to the firmware's LAND mode of its own, where it is (a battery failsafe)."""
        if self.firmware is Flavour.ARDUPILOT:
            self.set_copter_mode(int(CopterMode.LAND))
        else:
            self.set_px4_mode(Px4Mode.LAND)

    def _starts_with_takeoff(self) -> bool:
        for item in self.copter.mission[1:]:
            if item.command in _NAV_COMMANDS:
                return item.command == CMD_NAV_TAKEOFF
        return False

    # -- commands ---------------------------------------------------------------------------

    def command(self, request: CommandRequest) -> tuple[int, bool]:
        """One of ``own_commands``: (its MAV_RESULT, whether the vehicle is to reboot now)."""
        command = request.command
        p = request.params
        copter = self.copter
        reboot = False
        result = MAV_RESULT_ACCEPTED
        if command == CMD_MISSION_START:
            if self.firmware is Flavour.ARDUPILOT:
                result = (
                    self.set_copter_mode(CopterMode.AUTO) if copter.armed else MAV_RESULT_FAILED
                )
            elif not copter.mission:
                result = MAV_RESULT_FAILED
            else:
                self.set_px4_mode(Px4Mode.MISSION)
        elif command == CMD_NAV_LAND:
            if self.firmware is Flavour.ARDUPILOT:
                result = self.set_copter_mode(CopterMode.LAND)
            else:
                self.set_px4_mode(Px4Mode.LAND)
        elif command == CMD_NAV_RETURN_TO_LAUNCH:
            if self.firmware is Flavour.ARDUPILOT:
                result = self.set_copter_mode(CopterMode.RTL)
            else:
                self.set_px4_mode(Px4Mode.RETURN_TO_LAUNCH)
        elif command == CMD_DO_CHANGE_SPEED:
            copter.change_speed(int(p[0]), p[1])
        elif command == CMD_DO_SET_MODE:
            if int(p[0]) & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                result = self.set_copter_mode(int(p[1]))
            else:
                result = MAV_RESULT_UNSUPPORTED
        elif command == CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            if int(p[0]) == 1:
                if copter.armed:
                    result = MAV_RESULT_FAILED
                else:
                    reboot = True
            elif int(p[0]) != 0:
                result = MAV_RESULT_UNSUPPORTED
        else:
            result = MAV_RESULT_UNSUPPORTED
        return result, reboot
