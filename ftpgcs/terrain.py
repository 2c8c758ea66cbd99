"""Reads a DEM (a GeoTIFF in any CRS) into a terrain grid in the base's local metres.

rasterio reads the raster, pyproj takes the grid's points from the base's local frame to the
raster's CRS, and the heights are sampled bilinearly between pixel centres. The grid is
laid over the field at the DEM's own resolution, so planning (planning/terrain.py) samples
legs as finely as the data allows and never sees a file, a CRS or a projection.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ftpgcs.errors import ScenarioError
from ftpgcs.geodesy import LocalFrame
from ftpgcs.planning.terrain import Terrain

FloatArray = NDArray[np.float64]

MAX_GRID_NODES = 4_000_000
"""A field wider than this many DEM pixels is sampled more coarsely (32 MB of heights)."""

_FIELD = "terrain.dem"


@dataclass(frozen=True)
class Raster:
    """The first band of a DEM with what it takes to sample it."""

    heights_m: FloatArray
    """(rows, cols); NaN where the file says no data."""
    to_pixel: tuple[float, float, float, float, float, float]
    """The inverse affine transform: CRS x, y -> column, row (pixel corners)."""
    crs_wkt: str
    source: str


def read_raster(path: Path) -> Raster:
    """The DEM at ``path``, or one ScenarioError (field terrain.dem) saying what is wrong."""
    import rasterio
    from rasterio.errors import RasterioError

    source = str(path)
    if not path.is_file():
        raise ScenarioError(f"{source}: file not found", field=_FIELD)
    try:
        with rasterio.open(path) as dem:
            if dem.crs is None:
                raise ScenarioError(f"{source}: has no coordinate reference system", field=_FIELD)
            crs_wkt = dem.crs.to_wkt()
            band = dem.read(1, masked=True).astype(float)
            inverse = ~dem.transform
    except RasterioError as error:
        raise ScenarioError(f"{source}: cannot be read as a DEM: {error}", field=_FIELD) from None
    heights = np.asarray(band.filled(np.nan), dtype=float)
    heights[~np.isfinite(heights)] = np.nan
    if heights.shape[0] < 2 or heights.shape[1] < 2:
        raise ScenarioError(f"{source}: needs at least 2 x 2 pixels", field=_FIELD)
    a, b, c, d, e, f = (float(v) for v in tuple(inverse)[:6])
    return Raster(heights, (a, b, c, d, e, f), crs_wkt, source)


class Dem:
    """A DEM opened for sampling: heights at WGS84 points (bilinear between pixel centres)."""

    def __init__(self, raster: Raster) -> None:
        from pyproj import CRS, Transformer
        from pyproj.exceptions import CRSError, ProjError

        self.raster = raster
        try:
            crs = CRS.from_wkt(raster.crs_wkt)
            self.transformer = Transformer.from_crs("EPSG:4326", crs, always_xy=True)
        except (CRSError, ProjError) as error:
            raise ScenarioError(
                f"{raster.source}: its coordinate reference system cannot be used: {error}",
                field=_FIELD,
            ) from None

    def heights(self, lat: FloatArray, lon: FloatArray) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Heights (NaN: no data or outside) and which points lie outside the raster."""
        x, y = self.transformer.transform(lon, lat)
        a, b, c, d, e, f = self.raster.to_pixel
        col = a * x + b * y + c - 0.5  # from pixel corners to pixel centres
        row = d * x + e * y + f - 0.5
        z = self.raster.heights_m
        rows, cols = z.shape
        outside = ~(
            np.isfinite(col) & np.isfinite(row) & (col >= -0.5) & (row >= -0.5)
            & (col <= cols - 0.5) & (row <= rows - 0.5)
        )  # fmt: skip
        # Half a pixel at the rim is the rim pixel's own height (clamped): it covers it.
        cf = np.clip(np.where(outside, 0.0, col), 0.0, cols - 1.0)
        rf = np.clip(np.where(outside, 0.0, row), 0.0, rows - 1.0)
        i = np.minimum(np.floor(cf).astype(int), cols - 2)
        j = np.minimum(np.floor(rf).astype(int), rows - 2)
        tx, ty = cf - i, rf - j
        top = z[j, i] * (1 - tx) + z[j, i + 1] * tx
        bottom = z[j + 1, i] * (1 - tx) + z[j + 1, i + 1] * tx
        out = top * (1 - ty) + bottom * ty
        return np.where(outside, np.nan, out), outside

    def pixel_m(self, frame: LocalFrame) -> float:
        """The raster's pixel size in metres at the base (the smaller side)."""
        lat, lon = frame.lat_deg, frame.lon_deg
        x, y = self.transformer.transform(lon, lat)
        a, b, _, d, e, _ = self.raster.to_pixel
        # Pixel -> CRS is the forward transform; step one pixel each way and measure.
        det = a * e - b * d
        fwd = np.array([[e, -b], [-d, a]]) / det
        sizes = []
        for dc, dr in ((1.0, 0.0), (0.0, 1.0)):
            dx, dy = fwd @ np.array([dc, dr])
            lon2, lat2 = self.transformer.transform(x + dx, y + dy, direction="INVERSE")
            east, north, _ = frame.to_local(float(lat2), float(lon2))
            sizes.append(math.hypot(east, north))
        return max(min(sizes), 0.01)


def open_dem(path: Path) -> Dem:
    """The DEM at ``path``, ready to sample, or one ScenarioError saying what is wrong."""
    return Dem(read_raster(path))


def terrain_grid(
    dem: Dem,
    frame: LocalFrame,
    field_xy_m: FloatArray,
    margin_m: float,
    clearance_m: float,
    dem_error_m: float,
) -> Terrain:
    """A terrain grid over the field: the box around ``field_xy_m`` (n, 2 local metres: the
    base and the sensors) widened by ``margin_m`` (a disk's radius: legs stay within it), at
    the DEM's resolution, heights up from the base's altitude."""
    step = dem.pixel_m(frame)
    low = field_xy_m.min(axis=0) - margin_m - 2 * step
    high = field_xy_m.max(axis=0) + margin_m + 2 * step
    span = high - low
    while (span[0] / step + 2) * (span[1] / step + 2) > MAX_GRID_NODES:
        step *= 2.0
    cols = math.ceil(span[0] / step) + 1
    rows = math.ceil(span[1] / step) + 1
    east = low[0] + step * np.arange(cols)
    north = low[1] + step * np.arange(rows)
    ee, nn = np.meshgrid(east, north)
    lat, lon = frame.on_field(ee.ravel(), nn.ravel())
    heights, _ = dem.heights(np.asarray(lat), np.asarray(lon))
    grid = heights.reshape(rows, cols) - frame.alt_amsl_m
    return Terrain(
        float(low[0]), float(low[1]), step, grid, clearance_m, dem_error_m, dem.raster.source
    )
