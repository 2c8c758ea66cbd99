"""The mission origin's local east/north/up frame in metres, and its exact conversion to WGS84."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import overload

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pyproj import Transformer

from ftpgcs.errors import ScenarioError

FloatArray = NDArray[np.float64]

# WGS84 as latitude, longitude, ellipsoidal height, and WGS84 Earth-centred Earth-fixed metres.
# Both are the same datum, so the transformation between them is an exact conversion.
_GEODETIC_3D = "EPSG:4979"
_ECEF = "EPSG:4978"
_POINTS_KEPT = 65536  # then forgotten at once: a bound on the memory of a long flight


def check_origin(lat_deg: float, lon_deg: float, alt_amsl_m: float) -> None:
    """Raise ScenarioError, naming the ``base.*`` field, unless the point can be a frame origin.

    >>> check_origin(-35.36, 149.17, 584.0)
    >>> check_origin(91.0, 0.0, 0.0)
    Traceback (most recent call last):
    ...
    ftpgcs.errors.ScenarioError: base.lat: must be in [-90, 90] degrees, got 91.0
    """
    for name, value in (
        ("base.lat", lat_deg),
        ("base.lon", lon_deg),
        ("base.alt_amsl_m", alt_amsl_m),
    ):
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ScenarioError(f"must be a number, got {value!r}", field=name)
        if not math.isfinite(value):
            raise ScenarioError(f"must be a finite number, got {value!r}", field=name)
    if not -90.0 <= lat_deg <= 90.0:
        raise ScenarioError(f"must be in [-90, 90] degrees, got {lat_deg!r}", field="base.lat")
    if not -180.0 <= lon_deg <= 180.0:
        raise ScenarioError(f"must be in [-180, 180] degrees, got {lon_deg!r}", field="base.lon")


@dataclass(frozen=True)
class LocalFrame:
    """East/north/up metres from the base station, tangent to the WGS84 ellipsoid at the base.

    The conversion is exact (geodetic -> ECEF by PROJ, then a rotation), not a flat-earth
    approximation, so horizontal distances are right across the whole field. ``up_m`` is along
    the base's vertical, so a point on the ground at the base's altitude ``d`` metres away has
    ``up_m`` of about ``-d**2 / (2 * 6.4e6)``: 8 cm at 1 km, 8 m at 10 km.

    Altitudes are taken as heights above the ellipsoid. Calling them AMSL is off by the geoid
    undulation (under 110 m), which scales horizontal distances by under 2e-5: 2 cm at 1 km.

    >>> frame = LocalFrame(-35.363262, 149.165237, 584.0)
    >>> lat, lon, alt = frame.to_geodetic(0.0, 1000.0)
    >>> round(lat, 6), round(lon, 6), round(alt, 3)
    (-35.35425, 149.165237, 584.079)
    >>> [round(x, 6) for x in frame.to_local(lat, lon, alt)]
    [0.0, 1000.0, 0.0]
    """

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    _transformer: Transformer = field(init=False, repr=False, compare=False)
    _origin_ecef_m: FloatArray = field(init=False, repr=False, compare=False)
    # Rows are the east, north and up unit vectors in ECEF; ENU = rotation @ (ECEF - origin).
    _rotation: FloatArray = field(init=False, repr=False, compare=False)
    # Points already converted by to_local: the mission builder and the checks convert every
    # item of every mission several times (30,000 conversions on a field of 10,000 sensors).
    _points: dict[tuple[float, float, float], tuple[float, float, float]] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        check_origin(self.lat_deg, self.lon_deg, self.alt_amsl_m)
        transformer = Transformer.from_crs(_GEODETIC_3D, _ECEF, always_xy=True)
        origin = np.array(transformer.transform(self.lon_deg, self.lat_deg, self.alt_amsl_m))
        phi, lam = math.radians(self.lat_deg), math.radians(self.lon_deg)
        sin_phi, cos_phi, sin_lam, cos_lam = (
            math.sin(phi),
            math.cos(phi),
            math.sin(lam),
            math.cos(lam),
        )
        rotation = np.array(
            [
                [-sin_lam, cos_lam, 0.0],
                [-sin_phi * cos_lam, -sin_phi * sin_lam, cos_phi],
                [cos_phi * cos_lam, cos_phi * sin_lam, sin_phi],
            ]
        )
        # Frozen: the derived state is set once here and never changes.
        object.__setattr__(self, "_transformer", transformer)
        object.__setattr__(self, "_origin_ecef_m", origin)
        object.__setattr__(self, "_rotation", rotation)

    @overload
    def to_geodetic(
        self, east_m: float, north_m: float, up_m: float = 0.0
    ) -> tuple[float, float, float]: ...

    @overload
    def to_geodetic(
        self, east_m: ArrayLike, north_m: ArrayLike, up_m: ArrayLike = 0.0
    ) -> tuple[FloatArray, FloatArray, FloatArray]: ...

    def to_geodetic(
        self, east_m: ArrayLike, north_m: ArrayLike, up_m: ArrayLike = 0.0
    ) -> tuple[float, float, float] | tuple[FloatArray, FloatArray, FloatArray]:
        """(lat_deg, lon_deg, alt_amsl_m) of local points; arrays broadcast, floats give floats."""
        enu = np.stack(
            np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (east_m, north_m, up_m)))
        )
        ecef = np.einsum("ji,j...->i...", self._rotation, enu)
        ecef += self._origin_ecef_m.reshape((3,) + (1,) * (enu.ndim - 1))
        lon, lat, alt = self._transformer.transform(ecef[0], ecef[1], ecef[2], direction="INVERSE")
        return _same_kind(enu.ndim == 1, lat, lon, alt)

    @overload
    def on_field(self, east_m: float, north_m: float) -> tuple[float, float]: ...

    @overload
    def on_field(self, east_m: ArrayLike, north_m: ArrayLike) -> tuple[FloatArray, FloatArray]: ...

    def on_field(
        self, east_m: ArrayLike, north_m: ArrayLike
    ) -> tuple[float, float] | tuple[FloatArray, FloatArray]:
        """(lat_deg, lon_deg) of the point on the field (at the base's altitude) whose local
        east/north are these: the exact inverse of ``to_local(lat, lon)``.

        ``to_geodetic(e, n, 0)`` is the point on the tangent plane, which lies above the field
        by the curvature drop (8 m at 10 km); read back at the field's altitude its east/north
        differ by the drop times the angle from the base: 3.4 m at 65 km, enough to move a
        waypoint out of a sensor's disk. So the point is found on the base's vertical through
        (e, n) where its height is the field's; Newton's steps on ``up``, whose height changes
        almost one for one with it, converge to well under a millimetre in three.

        >>> frame = LocalFrame(-35.363262, 149.165237, 584.0)
        >>> lat, lon = frame.on_field(-300.0, 65536.0)
        >>> [round(x, 4) for x in frame.to_local(lat, lon)[:2]]
        [-300.0, 65536.0]
        """
        e = np.asarray(east_m, dtype=float)
        n = np.asarray(north_m, dtype=float)
        up = np.zeros(np.broadcast(e, n).shape)
        for _ in range(3):
            lat, lon, alt = self.to_geodetic(e, n, up)
            up = up - (np.asarray(alt) - self.alt_amsl_m)
        lat, lon, _ = self.to_geodetic(e, n, up)
        if np.ndim(lat) == 0:
            return float(np.asarray(lat)), float(np.asarray(lon))
        return np.asarray(lat, dtype=np.float64), np.asarray(lon, dtype=np.float64)

    @overload
    def to_local(
        self, lat_deg: float, lon_deg: float, alt_amsl_m: float | None = None
    ) -> tuple[float, float, float]: ...

    @overload
    def to_local(
        self, lat_deg: ArrayLike, lon_deg: ArrayLike, alt_amsl_m: ArrayLike | None = None
    ) -> tuple[FloatArray, FloatArray, FloatArray]: ...

    def to_local(
        self, lat_deg: ArrayLike, lon_deg: ArrayLike, alt_amsl_m: ArrayLike | None = None
    ) -> tuple[float, float, float] | tuple[FloatArray, FloatArray, FloatArray]:
        """(east_m, north_m, up_m) of WGS84 points; a missing altitude is the base's altitude.

        A point given without altitude is on the field, which our model takes to be flat at the
        base's altitude; its ``up_m`` is then the small curvature drop, not exactly 0.
        """
        alt = self.alt_amsl_m if alt_amsl_m is None else alt_amsl_m
        key = (lat_deg, lon_deg, alt)
        if all(type(v) is float for v in key):  # a point: asked for again, it is known
            known = self._points.get(key)  # type: ignore[arg-type]
            if known is not None:
                return known
            point = self._to_local(lat_deg, lon_deg, alt)
            if len(self._points) >= _POINTS_KEPT:
                self._points.clear()
            self._points[key] = point  # type: ignore[index, assignment]
            return point
        return self._to_local(lat_deg, lon_deg, alt)

    def field_points_to_local(
        self, lat_lon_deg: Sequence[tuple[float, float]]
    ) -> list[tuple[float, float, float]]:
        """``to_local(lat, lon)`` of each point (on the field, at the base's altitude), to the
        last bit, and remembered as it remembers them; the geodetic step is made once for all.

        A mission's thousands of waypoints converted one call each spent most of their time in
        the per-call cost of PROJ. Only that step is batched: the rotation stays one point at
        a time, because NumPy sums an array's rows in another order than a single point's.
        """
        alt = self.alt_amsl_m
        known = self._points
        todo = [p for p in dict.fromkeys(lat_lon_deg) if (p[0], p[1], alt) not in known]
        if todo:
            lat, lon = np.array(todo, dtype=float).reshape(-1, 2).T
            xs, ys, zs = self._transformer.transform(lon, lat, np.full(len(todo), alt))
            for point, x, y, z in zip(todo, xs.tolist(), ys.tolist(), zs.tolist(), strict=True):
                ecef = np.array([x, y, z]) - self._origin_ecef_m
                east, north, up = np.einsum("ij,j...->i...", self._rotation, ecef)
                if len(known) >= _POINTS_KEPT:
                    known.clear()
                known[(point[0], point[1], alt)] = (float(east), float(north), float(up))
        return [self.to_local(lat, lon) for lat, lon in lat_lon_deg]

    def _to_local(
        self, lat_deg: ArrayLike, lon_deg: ArrayLike, alt: ArrayLike
    ) -> tuple[float, float, float] | tuple[FloatArray, FloatArray, FloatArray]:
        geo = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in (lon_deg, lat_deg, alt)))
        ecef = np.stack(self._transformer.transform(geo[0], geo[1], geo[2]))
        ecef -= self._origin_ecef_m.reshape((3,) + (1,) * (ecef.ndim - 1))
        east, north, up = np.einsum("ij,j...->i...", self._rotation, ecef)
        return _same_kind(ecef.ndim == 1, east, north, up)


def _same_kind(
    scalar: bool, a: ArrayLike, b: ArrayLike, c: ArrayLike
) -> tuple[float, float, float] | tuple[FloatArray, FloatArray, FloatArray]:
    # Callers that pass floats get floats back, so a waypoint is not a 0-d array downstream.
    if scalar:
        return float(np.asarray(a)), float(np.asarray(b)), float(np.asarray(c))
    return (
        np.asarray(a, dtype=np.float64),
        np.asarray(b, dtype=np.float64),
        np.asarray(c, dtype=np.float64),
    )
