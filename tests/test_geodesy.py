"""Tests for the base station's local east/north/up frame."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pyproj import Geod, Transformer

from ftpgcs.errors import ScenarioError
from ftpgcs.geodesy import LocalFrame

GEOD = Geod(ellps="WGS84")
CANBERRA = (-35.363262, 149.165237, 584.0)

bases = st.tuples(
    st.floats(-85.0, 85.0),
    st.floats(-180.0, 180.0),
    st.floats(-400.0, 5000.0),
)
# Points of a field: within 10 km of the base, up to 500 m above it.
local_points = st.tuples(
    st.floats(0.0, 10_000.0),
    st.floats(0.0, 2 * math.pi),
    st.floats(0.0, 500.0),
)


def _east_north(distance_m: float, bearing_rad: float) -> tuple[float, float]:
    return distance_m * math.sin(bearing_rad), distance_m * math.cos(bearing_rad)


@settings(max_examples=300, deadline=None)
@given(bases, local_points)
def test_local_geodetic_local_round_trip_is_below_a_millimetre(base, point):
    frame = LocalFrame(*base)
    distance_m, bearing_rad, up_m = point
    east_m, north_m = _east_north(distance_m, bearing_rad)

    back = frame.to_local(*frame.to_geodetic(east_m, north_m, up_m))

    assert math.dist(back, (east_m, north_m, up_m)) < 1e-3


@settings(max_examples=100, deadline=None)
@given(bases, st.lists(local_points, min_size=1, max_size=20))
def test_vectorised_round_trip_agrees_with_proj_topocentric(base, points):
    frame = LocalFrame(*base)
    lat0, lon0, alt0 = base
    east, north = np.array([_east_north(d, b) for d, b, _ in points]).T
    up = np.array([u for _, _, u in points])

    lat, lon, alt = frame.to_geodetic(east, north, up)
    # An independent exact ENU: PROJ's own topocentric conversion.
    topocentric = Transformer.from_pipeline(
        "+proj=pipeline +step +proj=unitconvert +xy_in=deg +xy_out=rad "
        "+step +proj=cart +ellps=WGS84 "
        f"+step +proj=topocentric +ellps=WGS84 +lon_0={lon0} +lat_0={lat0} +h_0={alt0}"
    )
    e2, n2, u2 = topocentric.transform(lon, lat, alt)

    assert lat.shape == east.shape
    assert np.max(np.sqrt((e2 - east) ** 2 + (n2 - north) ** 2 + (u2 - up) ** 2)) < 1e-3
    back = np.array(frame.to_local(lat, lon, alt))
    assert np.max(np.abs(back - np.array([east, north, up]))) < 1e-3


@pytest.mark.parametrize("lat0", [-85.0, -35.363262, 0.0, 51.5, 85.0])
@pytest.mark.parametrize(("east_m", "north_m", "azimuth_deg"), [(0, 1000, 0), (1000, 0, 90)])
def test_a_point_1_km_away_is_1_km_away_on_the_ellipsoid(lat0, east_m, north_m, azimuth_deg):
    # At height 0 the tangent plane and the ellipsoid agree to well under a millimetre at 1 km,
    # so the geodesic distance measures the frame's horizontal scale directly.
    frame = LocalFrame(lat0, 10.0, 0.0)
    lat, lon, alt = frame.to_geodetic(float(east_m), float(north_m))

    forward_deg, _, distance_m = GEOD.inv(10.0, lat0, lon, lat)

    assert distance_m == pytest.approx(1000.0, abs=1e-3)
    assert forward_deg % 360 == pytest.approx(azimuth_deg, abs=1e-4)
    assert alt == pytest.approx(1000.0**2 / (2 * 6.37e6), rel=0.01)  # the curvature drop


def test_a_known_point_from_canberra():
    frame = LocalFrame(*CANBERRA)
    lon, lat, _ = GEOD.fwd(CANBERRA[1], CANBERRA[0], 45.0, 1000.0)

    east_m, north_m, up_m = frame.to_local(lat, lon)

    # A geodesic on the ellipsoid, lifted to the base's 584 m, is longer by (R + h) / R.
    scale = 1 + 584.0 / 6.36e6
    assert east_m == pytest.approx(1000.0 * scale * math.sqrt(0.5), abs=0.01)
    assert north_m == pytest.approx(1000.0 * scale * math.sqrt(0.5), abs=0.01)
    assert up_m == pytest.approx(-0.0786, abs=0.001)


def test_up_is_metres_above_the_base():
    frame = LocalFrame(*CANBERRA)

    lat, lon, alt = frame.to_geodetic(0.0, 0.0, 60.0)

    assert (lat, lon) == pytest.approx(CANBERRA[:2], abs=1e-12)
    assert alt == pytest.approx(644.0, abs=1e-6)
    assert frame.to_local(*CANBERRA) == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)


def test_floats_give_floats_and_arrays_keep_their_shape():
    frame = LocalFrame(*CANBERRA)

    point = frame.to_geodetic(10.0, 20.0, 5.0)
    grid = frame.to_geodetic(np.zeros((2, 3)), np.arange(3.0), 5.0)
    local = frame.to_local(*point)

    assert all(type(x) is float for x in point + local)
    assert [a.shape for a in grid] == [(2, 3)] * 3
    assert grid[0][1, 2] == pytest.approx(frame.to_geodetic(0.0, 2.0, 5.0)[0], abs=1e-12)
    assert frame.to_local([point[0]], [point[1]])[0].shape == (1,)


def test_missing_altitude_is_the_base_altitude():
    frame = LocalFrame(*CANBERRA)
    lat, lon = -35.36, 149.17

    assert frame.to_local(lat, lon) == frame.to_local(lat, lon, CANBERRA[2])


def test_frames_compare_by_origin():
    assert LocalFrame(*CANBERRA) == LocalFrame(*CANBERRA)
    assert LocalFrame(*CANBERRA) != LocalFrame(0.0, 0.0, 0.0)
    assert repr(LocalFrame(1.0, 2.0, 3.0)) == "LocalFrame(lat_deg=1.0, lon_deg=2.0, alt_amsl_m=3.0)"


@pytest.mark.parametrize(
    ("base", "field", "words"),
    [
        ((90.5, 0.0, 0.0), "base.lat", "[-90, 90]"),
        ((-91.0, 0.0, 0.0), "base.lat", "[-90, 90]"),
        ((0.0, 180.5, 0.0), "base.lon", "[-180, 180]"),
        ((0.0, -181.0, 0.0), "base.lon", "[-180, 180]"),
        ((math.nan, 0.0, 0.0), "base.lat", "finite"),
        ((0.0, math.inf, 0.0), "base.lon", "finite"),
        ((0.0, 0.0, -math.inf), "base.alt_amsl_m", "finite"),
        (("-35", 0.0, 0.0), "base.lat", "must be a number, got '-35'"),
        ((0.0, True, 0.0), "base.lon", "must be a number, got True"),
        ((0.0, 0.0, None), "base.alt_amsl_m", "must be a number, got None"),
    ],
)
def test_a_bad_base_is_refused_naming_the_field(base, field, words):
    with pytest.raises(ScenarioError) as caught:
        LocalFrame(*base)

    assert caught.value.field == field
    assert words in str(caught.value)
    assert str(caught.value).startswith(f"{field}: ")


@pytest.mark.parametrize("base", [(90.0, 0.0, 0.0), (-90.0, 180.0, 0.0), (31.5, 35.5, -430.0)])
def test_edge_bases_are_accepted(base):
    frame = LocalFrame(*base)

    assert frame.to_local(*frame.to_geodetic(100.0, -50.0, 10.0)) == pytest.approx(
        (100.0, -50.0, 10.0), abs=1e-6
    )
