"""The planning problem in local metres: sensors, their radio, and the fleet, each self-validating.

Coordinates are metres east / north of the base station and up from the (flat) ground at the
base, which is the origin. Validation happens in ``__post_init__`` and raises ScenarioError
naming the field, so a Problem that exists is one the planners can trust.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Protocol

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from ftpgcs.errors import ScenarioError
from ftpgcs.planning.wind import NO_AIRFRAME, STILL_AIR, Airframe, Wind


def _finite(name: str, value: float) -> None:
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ScenarioError(f"must be a number, got {value!r}", field=name)
    if not math.isfinite(value):
        raise ScenarioError(f"must be a finite number, got {value!r}", field=name)


MIN_SPEED_M_S = 0.1
MAX_SPEED_M_S = 20.0
"""Copter speeds ftpgcs plans for: the top is that of ArduCopter's WPNAV_SPEED range (2,000
cm/s) and of PX4's MPC_XY_CRUISE."""

MAX_HOVER_S = 65_535.0
"""The longest hover any sensor may need (ArduCopter keeps a hover in 16 bits of seconds;
no battery lasts 18 hours)."""

MIN_HOVER_S = 1e-6
"""The least time a sensor's data may take at the best rate: below it, the data is lost in
the evaluator's rounding (a visit that grazes the disk collects it or not by a hair)."""

REF_SNR_DB_RANGE = (-100.0, 300.0)
"""gamma0 in dB: wide of any radio, and inside what a float can raise 10 to."""


def _positive(name: str, value: float) -> None:
    _finite(name, value)
    if value <= 0:
        raise ScenarioError(f"must be > 0, got {value!r}", field=name)


@dataclass(frozen=True)
class Radio:
    """Every sensor's link: C(d) = W/2 * log2(1 + gamma0 / d**alpha), usable within range_m (R)."""

    range_m: float
    bandwidth: float
    ref_snr_db: float
    path_loss_exponent: float

    def __post_init__(self) -> None:
        _positive("radio.range_m", self.range_m)
        _positive("radio.bandwidth", self.bandwidth)
        _finite("radio.ref_snr_db", self.ref_snr_db)
        low, high = REF_SNR_DB_RANGE
        if not low <= self.ref_snr_db <= high:
            raise ScenarioError(
                f"must be in [{low:g}, {high:g}] dB, got {self.ref_snr_db!r}",
                field="radio.ref_snr_db",
            )
        _finite("radio.path_loss_exponent", self.path_loss_exponent)
        if not 2.0 <= self.path_loss_exponent < 4.0:
            raise ScenarioError(
                f"must be in [2, 4), got {self.path_loss_exponent!r}",
                field="radio.path_loss_exponent",
            )

    @property
    def ref_snr(self) -> float:
        """gamma0 as a linear power ratio."""
        return float(10.0 ** (self.ref_snr_db / 10.0))


@dataclass(frozen=True)
class Fleet:
    """m identical copters: cruise altitude h, lowest dive altitude h0, speeds v_f and v_h."""

    vehicles: int
    cruise_alt_m: float
    min_alt_m: float
    horizontal_speed_m_s: float
    vertical_speed_m_s: float
    battery_swap_s: float | None = None
    """Time on the ground between two sorties of a copter (landed to taken off again). None:
    no campaign, one sortie per copter (a scenario's [fleet] battery_swap_s or max_sorties
    asks for one, planning/sorties.py)."""
    max_sorties: int | None = None
    """The most sorties one copter flies in a campaign (its batteries); None: no limit."""

    def __post_init__(self) -> None:
        if self.battery_swap_s is not None:
            _finite("fleet.battery_swap_s", self.battery_swap_s)
            if self.battery_swap_s < 0:
                raise ScenarioError(
                    f"must be >= 0 s, got {self.battery_swap_s!r}", field="fleet.battery_swap_s"
                )
        if self.max_sorties is not None:
            whole = isinstance(self.max_sorties, numbers.Integral) and not isinstance(
                self.max_sorties, bool
            )
            if not whole or self.max_sorties < 1:
                raise ScenarioError(
                    f"must be a whole number >= 1, got {self.max_sorties!r}",
                    field="fleet.max_sorties",
                )
        if isinstance(self.vehicles, bool) or not isinstance(self.vehicles, numbers.Integral):
            raise ScenarioError(
                f"must be a whole number, got {self.vehicles!r}", field="fleet.vehicles"
            )
        object.__setattr__(self, "vehicles", int(self.vehicles))
        if self.vehicles < 1:
            raise ScenarioError(f"must be >= 1, got {self.vehicles}", field="fleet.vehicles")
        _positive("fleet.cruise_alt_m", self.cruise_alt_m)
        _positive("fleet.min_alt_m", self.min_alt_m)
        for name in ("horizontal_speed_m_s", "vertical_speed_m_s"):
            speed = getattr(self, name)
            _finite(f"fleet.{name}", speed)
            if not MIN_SPEED_M_S <= speed <= MAX_SPEED_M_S:
                raise ScenarioError(
                    f"must be in [{MIN_SPEED_M_S:g}, {MAX_SPEED_M_S:g}] m/s, got {speed!r}",
                    field=f"fleet.{name}",
                )
        if self.min_alt_m >= self.cruise_alt_m:
            raise ScenarioError(
                f"must be below fleet.cruise_alt_m ({self.cruise_alt_m}), got {self.min_alt_m}",
                field="fleet.min_alt_m",
            )


@dataclass(frozen=True)
class Sensor:
    """One ground sensor holding ``data`` units (the unit of radio.bandwidth times seconds)."""

    id: str
    east_m: float
    north_m: float
    data: float
    ground_m: float = 0.0
    """Its ground, in metres up from the base's ground (0: the paper's flat field). Its
    data-collection cylinder stands on it."""

    def __post_init__(self) -> None:
        if not isinstance(self.id, str) or not self.id:
            raise ScenarioError(f"must be a non-empty string, got {self.id!r}", field="sensor id")
        try:
            _finite("east_m", self.east_m)
            _finite("north_m", self.north_m)
            _positive("data", self.data)
            _finite("alt_amsl_m", self.ground_m)
        except ScenarioError as error:
            raise ScenarioError(error.problem, field=error.field, sensor=self.id) from None


@dataclass(frozen=True)
class FlightRules:
    """How an autopilot flies a plan, as the robustness model sees it (besides the error e).

    ``acceptance_radius_m`` (a): every waypoint it passes without stopping is cut by a chord
    from a before it to a after it. ``min_stop_s``: the shortest hover it holds (a stop).
    ``hover_step_s``: the step its hover times are rounded up to (0: any time).
    ``air``: its airspeed cap and cruise, for the planners' times in Problem.wind
    (planning/travel.py); the default knows none, and a wind then changes no planner's time.
    """

    acceptance_radius_m: float = 0.0
    min_stop_s: float = 0.0
    hover_step_s: float = 0.0
    air: Airframe = NO_AIRFRAME

    def __post_init__(self) -> None:
        for name in ("acceptance_radius_m", "min_stop_s", "hover_step_s"):
            value = getattr(self, name)
            _finite(f"autopilot.{name}", value)
            if value < 0:
                raise ScenarioError(f"must be >= 0, got {value!r}", field=f"autopilot.{name}")

    def stop_s(self, need_s: float) -> float:
        """A hover of ``need_s`` as held: rounded up to the step, at least the shortest stop."""
        held = need_s
        if self.hover_step_s > 0 and need_s > 0:
            held = math.ceil(need_s / self.hover_step_s - 1e-9) * self.hover_step_s
        return max(held, self.min_stop_s)


class Sight(Protocol):
    """Line of sight over the ground, as the evaluator asks for it (points in local metres,
    heights up from the base's ground)."""

    def visible(
        self, copter_m: NDArray[np.float64], sensor_m: NDArray[np.float64]
    ) -> NDArray[np.bool_]:
        """Per row of (k, 3) points: does the copter see the sensor?"""
        ...

    def may_hide(self, sensor_m: NDArray[np.float64], r_m: float, h0_m: float) -> NDArray[np.bool_]:
        """Per (n, 3) sensor: can the ground hide it from a copter in its cylinder?"""
        ...


@dataclass(frozen=True)
class Problem:
    """A whole instance: the paper's S, V, R, W, gamma0, alpha, m, h, h0, v_f, v_h; s0 = origin.

    ``position_error_m`` (e) is the robustness margin: how far a real copter may be from where
    it means to be. Every data-collection disk shrinks by e (``disk_radius_m``), so a plan
    made and checked in this problem still collects everything when the copter is e off.

    ``flight`` is how the autopilot will fly the plan (corners cut, shortest stop, hover
    step): planners that judge their candidates as flown read it (see planning/flown.py).
    The default is the paper's model, where a copter flies exactly what is drawn.

    ``wind`` is the wind the plan is made for (still air by default): expected times fly
    each leg at its wind-triangle ground speed (planning/wind.py, planning/flight_time.py).

    ``draped``: legs are flown over real ground (planning/terrain.py), with altitudes up from
    the base's ground and every sensor's cylinder on its own ``ground_m``; the flat model's
    rules on the cruise altitude (no diagonal legs) give way to the terrain clearance.
    """

    radio: Radio
    fleet: Fleet
    sensors: tuple[Sensor, ...]
    position_error_m: float = 0.0
    flight: FlightRules = field(default_factory=FlightRules)
    wind: Wind = STILL_AIR
    draped: bool = False
    sight: Sight | None = None
    """Over terrain (planning/terrain.py's Terrain): data counts only where the line from
    the copter to the sensor clears the ground. None: every point sees every sensor."""

    def __post_init__(self) -> None:
        if not self.sensors:
            raise ScenarioError("there are no sensors", field="sensors")
        if self.fleet.cruise_alt_m >= self.radio.range_m:
            raise ScenarioError(
                f"must be below radio.range_m ({self.radio.range_m}) so that the data-collection "
                f"disk has a radius, got {self.fleet.cruise_alt_m}",
                field="fleet.cruise_alt_m",
            )
        _finite("autopilot.position_error_m", self.position_error_m)
        if not 0.0 <= self.position_error_m < 0.5 * self.full_disk_radius_m:
            raise ScenarioError(
                f"must be in [0, r/2) = [0, {0.5 * self.full_disk_radius_m:.2f}) m for a "
                f"data-collection disk of radius r = {self.full_disk_radius_m:.2f} m, "
                f"got {self.position_error_m!r}",
                field="autopilot.position_error_m",
            )
        seen: set[str] = set()
        for sensor in self.sensors:
            if sensor.id in seen:
                raise ScenarioError("the id is used twice", sensor=sensor.id)
            seen.add(sensor.id)
        self._check_disjoint()
        self._check_hover_time()

    def _check_hover_time(self) -> None:
        # The least time any plan spends on a sensor: all of it at the best rate, straight
        # above at the lowest altitude. Past MAX_HOVER_S no mission can hold it (and a planner
        # handed an infinite service time has nothing to optimise).
        radio, h0 = self.radio, self.fleet.min_alt_m
        with np.errstate(over="ignore", divide="ignore", invalid="ignore"):
            best_rate = (
                0.5 * radio.bandwidth * np.log2(1.0 + radio.ref_snr / h0**radio.path_loss_exponent)
            )
            need_s = self.data / best_rate
        worst = int(np.argmax(np.where(np.isfinite(need_s), need_s, np.inf)))
        if not need_s[worst] <= MAX_HOVER_S:  # also catches nan
            raise ScenarioError(
                f"needs {need_s[worst]:.3g} s of hover at the best rate (straight above at "
                f"fleet.min_alt_m), more than the {MAX_HOVER_S:,.0f} s any mission holds: check "
                "radio.bandwidth, radio.ref_snr_db and its data",
                field="data",
                sensor=self.sensors[worst].id,
            )
        least = int(np.argmin(need_s))
        if need_s[least] < MIN_HOVER_S:
            raise ScenarioError(
                f"its data takes {need_s[least]:.3g} s to send at the best rate, under "
                f"{MIN_HOVER_S:g} s: give data in larger units (and radio.bandwidth in the same)",
                field="data",
                sensor=self.sensors[least].id,
            )

    def _check_disjoint(self) -> None:
        # The paper assumes disjoint data-collection disks; touching (distance exactly 2r) is
        # allowed. A k-d tree keeps this O(n log n) for fields of many thousand sensors.
        limit = 2.0 * self.full_disk_radius_m
        pairs = self.sensor_tree.query_pairs(limit * (1 - 1e-12), output_type="ndarray")
        if len(pairs):
            d = np.hypot(*(self.xy_m[pairs[:, 0]] - self.xy_m[pairs[:, 1]]).T)
            i, j = pairs[int(np.argmin(d))]
            a, b = self.sensors[int(i)].id, self.sensors[int(j)].id
            raise ScenarioError(
                f"the data-collection disks of sensors {a!r} and {b!r} overlap: they are "
                f"{float(d.min()):.2f} m apart, less than 2r = {limit:.2f} m "
                f"(r = sqrt(R^2 - h^2)); the paper's model needs disjoint disks",
                field="sensors",
            )

    @property
    def n(self) -> int:
        return len(self.sensors)

    @property
    def full_disk_radius_m(self) -> float:
        """r = sqrt(R^2 - h^2), the radius of every data-collection disk at cruise altitude."""
        return math.sqrt(self.radio.range_m**2 - self.fleet.cruise_alt_m**2)

    @property
    def disk_radius_m(self) -> float:
        """The radius planners and the evaluator use: r less the position error e."""
        return self.full_disk_radius_m - self.position_error_m

    @cached_property
    def xy_m(self) -> NDArray[np.float64]:
        """Sensor positions as an (n, 2) array of east, north metres."""
        return np.array([(s.east_m, s.north_m) for s in self.sensors], dtype=float)

    @cached_property
    def sensor_tree(self) -> cKDTree:
        """A k-d tree of ``xy_m``, built once: the evaluator and the mission builder ask it
        which sensor is near a point for every leg they fly."""
        return cKDTree(self.xy_m)

    @cached_property
    def ground_m(self) -> NDArray[np.float64] | None:
        """Each sensor's ground (n,), up from the base's; None on a flat field (all 0)."""
        ground = np.array([s.ground_m for s in self.sensors], dtype=float)
        return ground if ground.any() else None

    def flat(self) -> Problem:
        """The same field in the paper's model: every sensor on flat ground at the base's,
        as planners see a draped field (each altitude up from the ground under the copter)."""
        if self.ground_m is None and not self.draped:
            return self
        sensors = tuple(replace(s, ground_m=0.0) for s in self.sensors)
        return replace(self, sensors=sensors, draped=False, sight=None)

    @cached_property
    def data(self) -> NDArray[np.float64]:
        """V_i for every sensor, as an (n,) array."""
        return np.array([s.data for s in self.sensors], dtype=float)

    def with_vehicles(self, vehicles: int) -> Problem:
        """The same field flown by another number of copters."""
        return replace(self, fleet=replace(self.fleet, vehicles=vehicles))

    def with_speeds(self, horizontal_speed_m_s: float, vertical_speed_m_s: float) -> Problem:
        """The same field flown at other speeds."""
        fleet = replace(
            self.fleet,
            horizontal_speed_m_s=horizontal_speed_m_s,
            vertical_speed_m_s=vertical_speed_m_s,
        )
        return replace(self, fleet=fleet)

    def with_flight(self, flight: FlightRules) -> Problem:
        """The same field, flown by autopilots with these rules."""
        return replace(self, flight=flight)

    def with_wind(self, wind: Wind) -> Problem:
        """The same field, planned for (and flown in) this wind."""
        return replace(self, wind=wind)

    def with_position_error(self, position_error_m: float) -> Problem:
        """The same field with every disk shrunk by ``position_error_m`` (0: the paper's)."""
        return replace(self, position_error_m=position_error_m)
