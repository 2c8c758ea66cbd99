"""The rate model and the data gathered along legs, against direct numerical integration."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from ftpgcs.planning.radio import leg_data, rate
from tests.conftest import PAPER_RADIO

R, H, H0 = 100.0, 60.0, 10.0
r = math.sqrt(R * R - H * H)


def test_rate_matches_the_formula() -> None:
    # gamma0 = 80 dB = 1e8; at 100 m with alpha = 3: 1e8 / 1e6 = 100.
    assert float(rate(100.0, PAPER_RADIO)) == pytest.approx(0.5 * 2.0 * math.log2(101.0))
    assert float(rate(10.0, PAPER_RADIO)) == pytest.approx(math.log2(1 + 1e5))
    assert np.all(np.diff(rate(np.array([10.0, 50.0, 100.0]), PAPER_RADIO)) < 0)


def test_hover_gathers_rate_times_duration() -> None:
    got = leg_data(
        (30.0, 40.0, 20.0), (30.0, 40.0, 20.0), 7.5, np.zeros((1, 2)), PAPER_RADIO, r, H0, H
    )
    assert got[0] == pytest.approx(float(rate(math.sqrt(2500 + 400), PAPER_RADIO)) * 7.5)


def test_horizontal_leg_through_a_cylinder_matches_quad() -> None:
    # A leg from 200 m west to 200 m east at y = 30 m, flown in 40 s (10 m/s).
    start, end, duration = (-200.0, 30.0, H), (200.0, 30.0, H), 40.0
    got = leg_data(start, end, duration, np.zeros((1, 2)), PAPER_RADIO, r, H0, H)[0]
    half = math.sqrt(r * r - 30.0**2)  # chord half-length inside the disk

    def along(x: float) -> float:
        return float(rate(math.sqrt(x * x + 30.0**2 + H * H), PAPER_RADIO))

    expected = quad(along, -half, half, epsabs=1e-12)[0] / 10.0
    assert got == pytest.approx(expected, rel=1e-9)


def test_vertical_dive_matches_quad() -> None:
    # A dive from h to h0 at 25 m from the sensor, at 2 m/s.
    got = leg_data((25.0, 0.0, H), (25.0, 0.0, H0), 25.0, np.zeros((1, 2)), PAPER_RADIO, r, H0, H)[
        0
    ]
    expected = quad(lambda z: float(rate(math.hypot(25.0, z), PAPER_RADIO)), H0, H)[0] / 2.0
    assert got == pytest.approx(expected, rel=1e-9)


def test_nothing_is_gathered_outside_the_cylinder() -> None:
    sensors = np.array([[0.0, 0.0]])
    # Passing at 85 m horizontally: outside the 80 m disk.
    assert (
        leg_data((-300.0, 85.0, H), (300.0, 85.0, H), 60.0, sensors, PAPER_RADIO, r, H0, H)[0] == 0
    )
    # Hovering below h0 is outside the cylinder (the paper's model has no data there).
    assert leg_data((0.0, 0.0, 5.0), (0.0, 0.0, 5.0), 10.0, sensors, PAPER_RADIO, r, H0, H)[0] == 0
    # A take-off climb through the cylinder only counts from h0 up.
    climb = leg_data((0.0, 0.0, 0.0), (0.0, 0.0, H), 30.0, sensors, PAPER_RADIO, r, H0, H)[0]
    expected = quad(lambda z: float(rate(z, PAPER_RADIO)), H0, H)[0] / 2.0
    assert climb == pytest.approx(expected, rel=1e-6)


def test_legs_gather_for_several_sensors_at_once() -> None:
    sensors = np.array([[0.0, 0.0], [500.0, 0.0], [250.0, 300.0]])
    got = leg_data((-100.0, 0.0, H), (600.0, 0.0, H), 70.0, sensors, PAPER_RADIO, r, H0, H)
    assert got[0] == pytest.approx(got[1], rel=1e-9)  # same chord through each
    assert got[2] == 0.0
