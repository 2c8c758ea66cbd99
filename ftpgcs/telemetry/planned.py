"""The plan the monitor compares a flight against, and the data a flown track collected.

The planned missions (``PlannedFleet``, ``PlannedVehicle``), the estimate of each sensor's
data from position samples (``DataTally``), and the fleet's rules for which data counts
(``fleet_collected``, ``data_kept``, ``collected_sensors``): what the live state
(state.py), the re-planner and the flight report share.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from ftpgcs.geodesy import LocalFrame
from ftpgcs.mission import Firmware, MavCmd, MavFrame, Mission, MissionItem
from ftpgcs.planning.evaluate import collected_mask
from ftpgcs.planning.plan import FlightPlan, Point
from ftpgcs.planning.problem import Problem
from ftpgcs.planning.radio import leg_data
from ftpgcs.scenario import Scenario

FloatArray = NDArray[np.float64]

# --- The plan, as the telemetry needs it -------------------------------------------------------


@dataclass(frozen=True)
class PlannedVehicle:
    """One vehicle's mission as uploaded, with its items' targets in local metres."""

    vehicle: int
    items: tuple[MissionItem, ...]
    """Indexed by seq as the vehicle numbers them (ArduPilot: home at 0; PX4: none)."""
    targets: Mapping[int, Point]
    """(east_m, north_m, up_m) of every positional item, by seq."""
    planned_time_s: float
    """The mission's time in the paper's constant-speed model, as written (plan.json
    mission_time_s)."""
    sensors: tuple[int, ...] = ()
    """Indices of the sensors the plan has this vehicle collect from."""
    expected_time_s: float | None = None
    """The mission as the firmware flies it: corners, stops, its take-off and landing
    (plan.json expected_flight_time_s); None for a plan that does not give it."""

    @classmethod
    def from_mission(
        cls,
        mission: Mission,
        frame: LocalFrame,
        planned_time_s: float,
        sensors: Iterable[int] = (),
        expected_time_s: float | None = None,
    ) -> PlannedVehicle:
        targets: dict[int, Point] = {}
        for item in mission.items:
            if item.is_home or item.command not in _NAV_COMMANDS:
                continue
            east, north, _ = frame.to_local(item.lat_deg, item.lon_deg)
            up = float(item.z)
            if item.frame in (MavFrame.GLOBAL, MavFrame.GLOBAL_INT):
                up -= mission.home_alt_amsl_m
            targets[item.seq] = (float(east), float(north), up)
        return cls(
            mission.vehicle,
            mission.items,
            MappingProxyType(targets),
            float(planned_time_s),
            tuple(sorted(sensors)),
            None if expected_time_s is None else float(expected_time_s),
        )

    @property
    def flight_items(self) -> tuple[MissionItem, ...]:
        return tuple(item for item in self.items if not item.is_home)

    @property
    def empty(self) -> bool:
        """Nothing to fly: such a vehicle does not count towards the fleet having landed."""
        return not self.flight_items

    def item_number(self, seq: int | None) -> int | None:
        """k (1-based) of the flight item ``seq``, as in "item k of N"; None if not one."""
        for k, item in enumerate(self.flight_items, start=1):
            if item.seq == seq:
                return k
        return None

    def nav_from(self, seq: int) -> MissionItem | None:
        """The first navigation item at or after ``seq`` (DO items are passed in an instant)."""
        for item in self.flight_items:
            if item.seq >= seq and item.seq in self.targets:
                return item
            if item.seq >= seq and item.command == MavCmd.NAV_RETURN_TO_LAUNCH:
                return item
        return None

    def previous_target(self, seq: int) -> Point:
        """Where the vehicle flies from towards item ``seq``: the last target before it."""
        before = [s for s in self.targets if s < seq]
        return self.targets[max(before)] if before else (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class PlannedFleet:
    """What was planned, for every vehicle: what the monitor, the view and the report share."""

    scenario: Scenario
    plan: FlightPlan
    firmware: Firmware
    vehicles: tuple[PlannedVehicle, ...]

    @property
    def problem(self) -> Problem:
        return self.scenario.problem

    @property
    def frame(self) -> LocalFrame:
        return self.scenario.frame


_NAV_COMMANDS = frozenset(
    {MavCmd.NAV_WAYPOINT, MavCmd.NAV_LOITER_TIME, MavCmd.NAV_LAND, MavCmd.NAV_TAKEOFF}
)

# --- Data gathered along the flown track -------------------------------------------------------

ALT_TOLERANCE_M = 1.0
"""How far outside [h0, h] a flown altitude still counts as inside the cylinder.

A copter holding the cruise altitude h reads 60.2 m as often as 59.8 m; the model's cylinder
ends exactly at h, so without this slack half the samples of a perfect flight would count
for nothing. 1 m of slack moves the edge of the cylinder from R to at most sqrt(r^2+(h+1)^2),
about 0.6 % further for the paper's radio: the estimate stays close to the model.
"""
MAX_GAP_S = 5.0
"""Between two position samples further apart than this, nothing is counted: over a
telemetry gap we do not know where the vehicle was, and the estimate must not guess high."""


class DataTally:
    """Data each sensor has given one vehicle along its flown track, from position samples.

    Consecutive samples are joined by straight legs flown at constant speed, and the paper's
    rate model (``leg_data``) integrated along each. Sample times are the vehicle's own clock
    (time_boot_ms) where it gives one: a simulation run faster than real time then collects
    what its vehicles do, not what the wall clock says. Where the vehicle gives no time, the
    ground station's clock is used; a leg between samples on different clocks is not counted.
    """

    def __init__(
        self,
        problem: Problem,
        *,
        alt_tolerance_m: float = ALT_TOLERANCE_M,
        max_gap_s: float = MAX_GAP_S,
    ) -> None:
        self._problem = problem
        self._xy = problem.xy_m
        self._tree = cKDTree(self._xy)
        self._r = problem.disk_radius_m
        self._h0 = problem.fleet.min_alt_m - alt_tolerance_m
        self._h = problem.fleet.cruise_alt_m + alt_tolerance_m
        self._max_gap_s = max_gap_s
        self.collected: FloatArray = np.zeros(problem.n)
        self.counted_s = 0.0
        """Time covered by the legs counted."""
        self.gap_s = 0.0
        """Time between samples that was not counted (gaps, clock changes)."""
        self._last: tuple[bool, float, FloatArray] | None = None

    def add(self, point_m: Sequence[float], vehicle_s: float | None, gcs_s: float) -> None:
        """One position sample: (east, north, up) metres at vehicle time (or None) and GCS time."""
        point = np.asarray(point_m, dtype=float)
        on_vehicle_clock = vehicle_s is not None
        t = vehicle_s if vehicle_s is not None else gcs_s
        last = self._last
        if last is not None and last[0] == on_vehicle_clock:
            dt = t - last[1]
            if dt == 0.0:
                return  # the same sample again (a repeated message)
            if dt < 0.0:
                self._last = (on_vehicle_clock, t, point)  # a reboot: start a new track
                return
            if dt > self._max_gap_s:
                self.gap_s += dt
            else:
                self._integrate(last[2], point, dt)
        self._last = (on_vehicle_clock, t, point)

    def _integrate(self, start: FloatArray, end: FloatArray, dt: float) -> None:
        middle = 0.5 * (start[:2] + end[:2])
        reach = self._r + 0.5 * math.hypot(*(end[:2] - start[:2])) + 1e-6
        near = self._tree.query_ball_point(middle, reach)
        self.counted_s += dt
        if not near:
            return
        idx = np.asarray(near, dtype=np.int64)
        self.collected[idx] += leg_data(
            start,
            end,
            dt,
            self._xy[idx],
            self._problem.radio,
            self._r,
            self._h0,
            self._h,
            # Over terrain each sensor's cylinder stands on its own ground.
            None if self._problem.ground_m is None else self._problem.ground_m[idx],
        )


def fleet_collected(per_vehicle: Iterable[Sequence[float] | FloatArray], n: int) -> FloatArray:
    """Data collected from each of n sensors, summed over the fleet."""
    total = np.zeros(n)
    for collected in per_vehicle:
        total += np.asarray(collected, dtype=float)
    return total


LANDED_AWAY_M = 10.0
"""A copter landed further than this from the base did not land at the base."""


def data_kept(out_of_mission: bool, landed_at_base: bool) -> bool:
    """Whether a vehicle's data counts as collected: it is on board, so it counts while the
    vehicle is in the mission (it will land at the base) or once it landed at the base; a
    vehicle declared out of the mission and not landed at the base has it lost with it."""
    return not out_of_mission or landed_at_base


def collected_sensors(total: Sequence[float] | FloatArray, required: FloatArray) -> list[int]:
    """Indices of the sensors whose data is all in (``collected_mask``, as the evaluator)."""
    return [int(i) for i in np.flatnonzero(collected_mask(total, required))]
