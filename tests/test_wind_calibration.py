"""What ArduCopter SITL did in simulated wind (tests/data/sitl_flights/wind/), as numbers.

The flights were flown by ``python3 -m ftpgcs.bench.wind_calibration``; no SITL runs here.
The wind triangle: along a leg of heading u in a wind w (towards), the ground speed is the
largest g <= v with |g u - w| <= V_AIR_MAX; SITL's wind at ALT_M is SIM_WIND_SPD * sqrt(30/60).
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from ftpgcs.bench.wind_calibration import (
    LegRow,
    airspeed_m_s,
    limited,
    read_csv,
    summary,
    wind_at_alt_m_s,
    wind_components,
)

DATA = Path(__file__).parent / "data" / "sitl_flights" / "wind" / "wind_legs.csv"
V_AIR_MAX_M_S = 10.3
"""ArduCopter SITL's largest airspeed at its defaults (ANGLE_MAX 30 deg), flown head-on."""
SCALE = math.sqrt(30.0 / 60.0)


@pytest.fixture(scope="module")
def rows() -> list[LegRow]:
    return read_csv(DATA)


def triangle_m_s(row: LegRow, v_air_max: float = V_AIR_MAX_M_S, scale: float = SCALE) -> float:
    along, across = row.wind_along_m_s * scale, row.wind_across_m_s * scale
    if abs(across) >= v_air_max:
        return -math.inf
    return min(row.commanded_m_s, along + math.sqrt(v_air_max**2 - across**2))


def legs(rows: list[LegRow], **match: float) -> list[LegRow]:
    # A stalled row is a leg (300 m) or, once, the descent (30 m) given up after 150 s.
    out = [r for r in rows if r.kind in ("leg", "stalled") and r.distance_m > 100.0]
    return [r for r in out if all(getattr(r, k) == v for k, v in match.items())]


def test_the_kept_data_is_small_and_complete(rows: list[LegRow]) -> None:
    size = sum(p.stat().st_size for p in DATA.parent.iterdir())
    assert size < 100_000
    winds = {(r.wind_from_deg, r.wind_m_s) for r in rows}
    assert {(0.0, 0.0), (0.0, 5.0), (0.0, 10.0), (250.0, 5.0), (250.0, 10.0)} <= winds
    assert {r.commanded_m_s for r in rows} == {8.0, 12.0}
    assert len({r.heading_deg for r in legs(rows)}) == 8


def test_wind_components_follow_from_convention() -> None:
    # SIM_WIND_DIR is where the wind comes from: from the north, a leg north is upwind.
    assert wind_components(0.0, 10.0, 0.0) == pytest.approx((-10.0, 0.0), abs=1e-9)
    assert wind_components(250.0, 5.0, 270.0)[0] == pytest.approx(-4.698, abs=1e-3)
    assert wind_at_alt_m_s(10.0, 30.0) == pytest.approx(7.071, abs=1e-3)
    assert wind_at_alt_m_s(10.0, 80.0) == 10.0


def test_still_air_flies_8_m_s_as_commanded(rows: list[LegRow]) -> None:
    flown = legs(rows, wind_m_s=0.0, commanded_m_s=8.0)
    assert len(flown) == 8
    for r in flown:
        assert r.steady_ground_m_s == pytest.approx(8.0, abs=0.05)
        assert r.steady_lean_deg < 25.0


def test_still_air_caps_12_m_s_at_v_air_max_and_angle_max(rows: list[LegRow]) -> None:
    # Commanded 12 m/s, still air: the copter leans to ANGLE_MAX (30 deg) and makes 10.3 m/s.
    for r in legs(rows, wind_m_s=0.0, commanded_m_s=12.0):
        assert r.steady_ground_m_s == pytest.approx(V_AIR_MAX_M_S, abs=0.1)
        assert r.steady_lean_deg == pytest.approx(30.0, abs=0.2)


def test_sim_wind_dir_is_where_the_wind_comes_from(rows: list[LegRow]) -> None:
    north = legs(rows, wind_from_deg=0.0, wind_m_s=10.0, commanded_m_s=8.0, heading_deg=0.0)
    south = legs(rows, wind_from_deg=0.0, wind_m_s=10.0, commanded_m_s=8.0, heading_deg=180.0)
    assert north[0].steady_ground_m_s < 4.0
    assert south[0].steady_ground_m_s == pytest.approx(8.0, abs=0.05)


def test_head_wind_legs_fit_the_triangle_with_the_wind_scaled_to_30_m(
    rows: list[LegRow],
) -> None:
    head_on = [
        r
        for r in legs(rows)
        if r.wind_m_s > 0.0 and abs(r.wind_across_m_s) < 0.01 and r.wind_along_m_s < 0.0
    ]
    assert len(head_on) >= 6
    for r in head_on:
        assert r.steady_ground_m_s == pytest.approx(triangle_m_s(r), abs=0.2)
        # The wind unscaled (as SIM_WIND_SPD says) would predict far less ground speed.
        assert r.steady_ground_m_s - triangle_m_s(r, scale=1.0) > 1.0
    # At 15 m/s (10.6 m/s at 30 m, above v_air_max) it is blown backwards, as the triangle says.
    assert min(r.steady_ground_m_s for r in head_on) < 0.0


def test_small_cross_winds_fit_the_triangle(rows: list[LegRow]) -> None:
    for r in limited(rows):
        if abs(r.wind_across_m_s) * SCALE < 1.6:
            assert r.steady_ground_m_s == pytest.approx(triangle_m_s(r), abs=0.25)


def test_the_triangle_never_overestimates_ground_speed(rows: list[LegRow]) -> None:
    # With a cross wind SITL's copter flies faster than the triangle: its drag is computed per
    # body axis, and a sideslip spreads the air speed over two axes.
    for r in legs(rows):
        if r.kind == "leg":
            assert r.steady_ground_m_s >= triangle_m_s(r) - 0.2
    worst = max(airspeed_m_s(r) for r in limited(rows))
    assert V_AIR_MAX_M_S + 0.3 < worst < V_AIR_MAX_M_S + 1.5


def test_unlimited_legs_fly_as_commanded(rows: list[LegRow]) -> None:
    free = [r for r in legs(rows) if triangle_m_s(r) >= r.commanded_m_s and r.kind == "leg"]
    assert len(free) >= 20
    for r in free:
        assert r.steady_ground_m_s == pytest.approx(r.commanded_m_s, abs=0.1)


def test_hover_holds_position_below_the_limit(rows: list[LegRow]) -> None:
    held = [r for r in rows if r.kind == "hover" and r.wind_m_s * SCALE < V_AIR_MAX_M_S]
    assert len(held) >= 10
    for r in held:
        assert r.max_offset_m < 2.0
        assert r.time_s == pytest.approx(30.0, abs=0.5)


def test_climb_and_descent_take_the_same_time_below_the_limit(rows: list[LegRow]) -> None:
    # Up to 60 m the wind grows to SIM_WIND_SPD; below v_air_max it changes nothing vertical.
    for kind, still_s in (("climb", 15.5), ("descent", 22.1)):
        for r in (r for r in rows if r.kind == kind and r.wind_m_s <= 10.0):
            assert r.time_s == pytest.approx(still_s, abs=0.6)
            assert r.max_offset_m < 2.0


def test_above_the_limit_at_60_m_the_climb_is_blown_off(rows: list[LegRow]) -> None:
    # At 13-14 m/s (full strength at 60 m, above v_air_max) the copter drifts downwind while
    # it climbs, and the descent back to 30 m has to fly home against the wind.
    strong = [r for r in rows if r.kind == "climb" and r.wind_m_s >= 13.0]
    assert strong
    for r in strong:
        assert r.max_offset_m > 5.0
    for r in (r for r in rows if r.kind == "descent" and r.wind_m_s >= 13.0):
        assert r.time_s > 30.0 or math.isnan(r.time_s)


def sideslip_limit_m_s(row: LegRow) -> tuple[float, float]:
    """(airspeed flown, v_air_max at its sideslip angle by the per-axis drag fit)."""
    along = row.steady_ground_m_s - row.wind_along_m_s * SCALE
    across = row.wind_across_m_s * SCALE
    b = math.atan2(abs(across), along)
    return math.hypot(along, across), V_AIR_MAX_M_S * (math.cos(b) ** 4 + math.sin(b) ** 4) ** -0.17


def test_the_airspeed_limit_grows_with_sideslip_as_fitted(rows: list[LegRow]) -> None:
    checked = [r for r in limited(rows) if r.wind_m_s > 0.0]
    assert len(checked) >= 30
    for r in checked:
        flown, fitted = sideslip_limit_m_s(r)
        assert flown == pytest.approx(fitted, abs=0.12)


def test_leg_times_against_the_triangle(rows: list[LegRow]) -> None:
    # A leg from stop to stop takes d / g plus 0.5-7 s of acceleration and braking; where the
    # triangle underestimates g (cross winds) it overestimates the time (by 45 % at 13 m/s).
    for r in (r for r in legs(rows) if r.kind == "leg"):
        extra_s = r.time_s - r.distance_m / r.steady_ground_m_s
        assert 0.5 < extra_s < 7.5
    cross = [
        r for r in limited(rows) if abs(r.wind_across_m_s) * SCALE > 6.0 and triangle_m_s(r) < 6.0
    ]
    assert cross
    ratios = [r.time_s / (r.distance_m / triangle_m_s(r)) for r in cross]
    assert max(ratios) < 0.9
    assert min(ratios) < 0.6


def test_summary_names_the_airspeed_limit(rows: list[LegRow]) -> None:
    text = summary(rows)
    assert "wind at 30 m = 0.7071 x SIM_WIND_SPD" in text
    assert "commanded 8 m/s, cross wind < 1.6 m/s: airspeed when limited 10." in text
