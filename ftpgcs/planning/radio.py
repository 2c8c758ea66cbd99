"""The paper's link model: the rate C(d) and the data a copter gathers on a straight leg or a hover.

Data is only gathered inside a sensor's data-collection cylinder Omega(s_i): horizontal distance
at most r = sqrt(R^2 - h^2), altitude between h0 and h (the paper's conditions (2) and (3)).
Counting nothing outside it keeps every estimate conservative for a real radio (whose range
R covers the whole cylinder) and keeps the lower bounds in ``bounds.py`` honest.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ftpgcs.planning.problem import Radio

FloatArray = NDArray[np.float64]

# Composite Gauss-Legendre: a chord through a cylinder is at most 2R long, split in panels.
_PANELS = 8
_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(12)


def rate(distance_m: ArrayLike, radio: Radio) -> FloatArray:
    """C(d) = W/2 * log2(1 + gamma0 / d^alpha), in data units per second.

    >>> from ftpgcs.planning.problem import Radio
    >>> round(float(rate(100.0, Radio(100.0, 2.0, 80.0, 3.0))), 6)
    6.658211
    """
    d = np.asarray(distance_m, dtype=float)
    with np.errstate(divide="ignore"):
        snr = radio.ref_snr / d**radio.path_loss_exponent
    return np.asarray(0.5 * radio.bandwidth * np.log2(1.0 + snr), dtype=float)


def _clip_to_cylinder(
    start: FloatArray, end: FloatArray, sensor_xy: FloatArray, r_m: float, h0_m: float, h_m: float
) -> tuple[FloatArray, FloatArray]:
    """Parameter interval [s0, s1] of the segment inside each sensor's cylinder (s0 >= s1: none)."""
    tol = 1e-9
    delta = end - start
    rel = start[None, :2] - sensor_xy  # (k, 2)
    a = float(delta[0] ** 2 + delta[1] ** 2)
    lo = np.zeros(len(sensor_xy))
    hi = np.ones(len(sensor_xy))
    if a > 0.0:
        b = 2.0 * (rel @ delta[:2])
        c = np.einsum("ij,ij->i", rel, rel) - (r_m + tol) ** 2
        disc = b * b - 4.0 * a * c
        root = np.sqrt(np.maximum(disc, 0.0))
        lo = np.where(disc >= 0, np.maximum(lo, (-b - root) / (2 * a)), 1.0)
        hi = np.where(disc >= 0, np.minimum(hi, (-b + root) / (2 * a)), 0.0)
    else:
        inside = np.einsum("ij,ij->i", rel, rel) <= (r_m + tol) ** 2
        hi = np.where(inside, hi, 0.0)
    dz = float(delta[2])
    if dz != 0.0:
        z_lo = (h0_m - tol - start[2]) / dz
        z_hi = (h_m + tol - start[2]) / dz
        z0, z1 = min(z_lo, z_hi), max(z_lo, z_hi)
        lo, hi = np.maximum(lo, z0), np.minimum(hi, z1)
    elif not h0_m - tol <= start[2] <= h_m + tol:
        hi = np.zeros_like(hi)
    return lo, hi


def leg_data(
    start_m: ArrayLike,
    end_m: ArrayLike,
    duration_s: float,
    sensor_xy_m: FloatArray,
    radio: Radio,
    r_m: float,
    h0_m: float,
    h_m: float,
) -> FloatArray:
    """Data gathered from each sensor while flying a straight leg at constant speed.

    ``start_m`` and ``end_m`` are (east, north, up) points; ``sensor_xy_m`` is (k, 2). A hover
    is a leg with ``start == end``.
    """
    start = np.asarray(start_m, dtype=float)
    end = np.asarray(end_m, dtype=float)
    sensors = np.asarray(sensor_xy_m, dtype=float).reshape(-1, 2)
    out = np.zeros(len(sensors))
    if duration_s <= 0.0 or len(sensors) == 0:
        return out
    lo, hi = _clip_to_cylinder(start, end, sensors, r_m, h0_m, h_m)
    live = np.flatnonzero(hi > lo)
    if len(live) == 0:
        return out
    if np.array_equal(start, end):
        d = np.sqrt(np.sum((sensors[live] - start[:2]) ** 2, axis=1) + start[2] ** 2)
        out[live] = rate(d, radio) * duration_s
        return out
    # Gauss-Legendre on _PANELS equal panels of [lo, hi], for every live sensor at once.
    edges = lo[live, None] + (hi - lo)[live, None] * np.linspace(0.0, 1.0, _PANELS + 1)[None, :]
    half = 0.5 * (edges[:, 1:] - edges[:, :-1])  # (k, P)
    mid = 0.5 * (edges[:, 1:] + edges[:, :-1])
    s = mid[:, :, None] + half[:, :, None] * _NODES[None, None, :]  # (k, P, N)
    points = start[None, None, None, :] + s[..., None] * (end - start)[None, None, None, :]
    rel = points[..., :2] - sensors[live][:, None, None, :]
    d = np.sqrt(np.sum(rel**2, axis=-1) + points[..., 2] ** 2)
    integral = np.sum(rate(d, radio) * _WEIGHTS[None, None, :] * half[:, :, None], axis=(1, 2))
    out[live] = integral * duration_s
    return out


def hover_rate(point_m: ArrayLike, sensor_xy_m: ArrayLike, radio: Radio) -> float:
    """C at a hover point for one sensor, ignoring the cylinder test (the caller knows it is in)."""
    p = np.asarray(point_m, dtype=float)
    s = np.asarray(sensor_xy_m, dtype=float)
    return float(rate(math.hypot(p[0] - s[0], p[1] - s[1], p[2]), radio))
