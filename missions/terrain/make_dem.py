"""Writes field.tif, the bundled example's DEM: hills and a valley around the base, in UTM.

Run from anywhere: ``python3 missions/terrain/make_dem.py``. The ground is a sum of smooth
hills given in metres east/north of the base (the scenario's [base]), sampled on a 20 m UTM
zone 55S grid (EPSG:32755) and stored as float32 with deflate: the file stays small enough
to commit, and a projected CRS shows that a DEM need not be in latitude/longitude.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import rasterio
from affine import Affine
from pyproj import Transformer

HERE = Path(__file__).resolve().parent
BASE_LAT, BASE_LON, BASE_ALT_M = -35.363262, 149.165237, 584.0
PIXEL_M = 20.0
BOX_M = (-500.0, -500.0, 2500.0, 2500.0)  # west, south, east, north of the base
# (east_m, north_m, height_m, width_m): hills up, a valley down.
HILLS = (
    (1100.0, 1000.0, 96.0, 260.0),
    (300.0, 1700.0, 45.0, 220.0),
    (1800.0, 300.0, -68.0, 300.0),
    (1900.0, 1800.0, 30.0, 350.0),
)


def ground_m(east: np.ndarray, north: np.ndarray) -> np.ndarray:
    """Height above the base's altitude at local (east, north) metres."""
    z = np.zeros(np.broadcast(east, north).shape)
    for e0, n0, height, width in HILLS:
        z += height * np.exp(-((east - e0) ** 2 + (north - n0) ** 2) / (2 * width**2))
    return z


def main() -> None:
    to_utm = Transformer.from_crs("EPSG:4326", "EPSG:32755", always_xy=True)
    x0, y0 = to_utm.transform(BASE_LON, BASE_LAT)
    west, south, east, north = BOX_M
    # A UTM grid is nearly aligned with east/north here (convergence well under 1 degree),
    # so the box in UTM metres about the base covers the local box with a pixel to spare.
    cols = int((east - west) / PIXEL_M) + 2
    rows = int((north - south) / PIXEL_M) + 2
    left, top = x0 + west - PIXEL_M, y0 + north + PIXEL_M
    xs = left + (np.arange(cols) + 0.5) * PIXEL_M
    ys = top - (np.arange(rows) + 0.5) * PIXEL_M
    xx, yy = np.meshgrid(xs, ys)
    # East/north of each pixel about the base: an azimuthal equidistant projection centred
    # there agrees with the scenario's tangent plane to centimetres over this field.
    local = f"+proj=aeqd +lat_0={BASE_LAT} +lon_0={BASE_LON} +ellps=WGS84 +units=m"
    e, n = Transformer.from_crs("EPSG:32755", local, always_xy=True).transform(xx, yy)
    z = (BASE_ALT_M + ground_m(e, n)).astype("float32")
    profile = {
        "driver": "GTiff",
        "height": rows,
        "width": cols,
        "count": 1,
        "dtype": "float32",
        "crs": "EPSG:32755",
        "transform": Affine(PIXEL_M, 0.0, left, 0.0, -PIXEL_M, top),
        "nodata": -9999.0,
        "compress": "deflate",
        "predictor": 3,
    }
    with rasterio.open(HERE / "field.tif", "w", **profile) as dem:
        dem.write(z, 1)
    print(f"wrote {HERE / 'field.tif'}: {cols} x {rows} pixels, {z.min():.1f} to {z.max():.1f} m")


if __name__ == "__main__":
    main()
