"""The simulator's own local tangent plane: WGS84 degrees <-> east/north metres at an origin.

Its own, not ``ftpgcs.geodesy``'s (pyproj): the simulator checks the planner and shares no
code with it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

Vec = tuple[float, float, float]
"""East, north, up metres (positions) or metres per second (velocities)."""

_WGS84_A = 6378137.0
_WGS84_F = 1.0 / 298.257223563
_WGS84_E2 = _WGS84_F * (2.0 - _WGS84_F)


@dataclass(frozen=True)
class Tangent:
    """East/north metres on the plane tangent to WGS84 at an origin, at the origin's height.

    Points go to Earth-centred coordinates and are rotated into the origin's east/north/up;
    the small drop of the surface below the plane (0.08 m at 1 km) is left out, since heights
    come from the items' altitudes. Horizontal distances over a few km agree with the
    ellipsoid's to well under a millimetre.

    >>> plane = Tangent(-35.363262, 149.165237, 584.0)
    >>> east, north = plane.to_local(-35.363262 + 0.01, 149.165237 + 0.01)
    >>> round(east, 2), round(north, 2)
    (909.02, 1109.53)
    >>> lat, lon = plane.to_global(east, north)
    >>> round(lat, 9), round(lon, 9)
    (-35.353262, 149.175237)
    """

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float

    def _ecef(self, lat_deg: float, lon_deg: float) -> tuple[float, float, float]:
        lat, lon = math.radians(lat_deg), math.radians(lon_deg)
        n = _WGS84_A / math.sqrt(1.0 - _WGS84_E2 * math.sin(lat) ** 2)
        h = self.alt_amsl_m
        return (
            (n + h) * math.cos(lat) * math.cos(lon),
            (n + h) * math.cos(lat) * math.sin(lon),
            (n * (1.0 - _WGS84_E2) + h) * math.sin(lat),
        )

    def to_local(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        x0, y0, z0 = self._ecef(self.lat_deg, self.lon_deg)
        x, y, z = self._ecef(lat_deg, lon_deg)
        dx, dy, dz = x - x0, y - y0, z - z0
        lat0, lon0 = math.radians(self.lat_deg), math.radians(self.lon_deg)
        east = -math.sin(lon0) * dx + math.cos(lon0) * dy
        north = (
            -math.sin(lat0) * math.cos(lon0) * dx
            - math.sin(lat0) * math.sin(lon0) * dy
            + math.cos(lat0) * dz
        )
        return east, north

    def to_global(self, east_m: float, north_m: float) -> tuple[float, float]:
        """The inverse of ``to_local``, by Newton's method from a flat-earth guess."""
        lat, lon = self.lat_deg, self.lon_deg
        for _ in range(8):
            e, n = self.to_local(lat, lon)
            phi = math.radians(lat)
            w = math.sqrt(1.0 - _WGS84_E2 * math.sin(phi) ** 2)
            m_radius = _WGS84_A * (1.0 - _WGS84_E2) / w**3 + self.alt_amsl_m
            n_radius = _WGS84_A / w + self.alt_amsl_m
            d_lat = (north_m - n) / m_radius
            d_lon = (east_m - e) / (n_radius * math.cos(phi))
            lat += math.degrees(d_lat)
            lon += math.degrees(d_lon)
            if abs(d_lat) < 1e-15 and abs(d_lon) < 1e-15:
                break
        return lat, (lon + 180.0) % 360.0 - 180.0
