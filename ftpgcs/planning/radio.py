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

from ftpgcs.planning.problem import Radio, Sight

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
    """Per (leg, sensor) row, the interval [s0, s1] of the leg inside the sensor's cylinder.

    ``start`` and ``end`` are (k, 3), ``sensor_xy`` is (k, 2); s0 >= s1: no part inside.
    """
    tol = 1e-9
    delta = end - start
    rel = start[:, :2] - sensor_xy
    a = delta[:, 0] ** 2 + delta[:, 1] ** 2
    b = 2.0 * (rel[:, 0] * delta[:, 0] + rel[:, 1] * delta[:, 1])
    c = np.einsum("ij,ij->i", rel, rel) - (r_m + tol) ** 2
    moving = a > 0.0
    two_a = np.where(moving, 2 * a, 1.0)
    disc = b * b - 4.0 * a * c
    root = np.sqrt(np.maximum(disc, 0.0))
    crosses = disc >= 0
    lo = np.where(moving & crosses, np.maximum(0.0, (-b - root) / two_a), 0.0)
    lo = np.where(moving & ~crosses, 1.0, lo)
    hi = np.where(moving, np.where(crosses, np.minimum(1.0, (-b + root) / two_a), 0.0), 1.0)
    hi = np.where(~moving & (c > 0.0), 0.0, hi)  # standing outside the disk
    dz = delta[:, 2]
    vertical = dz != 0.0
    safe_dz = np.where(vertical, dz, 1.0)
    z_lo = (h0_m - tol - start[:, 2]) / safe_dz
    z_hi = (h_m + tol - start[:, 2]) / safe_dz
    lo = np.where(vertical, np.maximum(lo, np.minimum(z_lo, z_hi)), lo)
    hi = np.where(vertical, np.minimum(hi, np.maximum(z_lo, z_hi)), hi)
    level = (h0_m - tol <= start[:, 2]) & (start[:, 2] <= h_m + tol)
    hi = np.where(~vertical & ~level, 0.0, hi)
    return np.asarray(lo), np.asarray(hi)


_PAIRS_PER_BLOCK = 4096  # (leg, sensor) rows integrated at once: 4096 x 96 nodes, a few MB


def pair_data(
    start_m: FloatArray,
    end_m: FloatArray,
    duration_s: FloatArray,
    sensor_xy_m: FloatArray,
    radio: Radio,
    r_m: float,
    h0_m: float,
    h_m: float,
    sensor_ground_m: FloatArray | None = None,
    sight: Sight | None = None,
) -> FloatArray:
    """Per row, the data one sensor gives on one straight leg flown at constant speed.

    Rows are (leg, sensor) pairs: ``start_m`` and ``end_m`` (k, 3), ``duration_s`` (k,),
    ``sensor_xy_m`` (k, 2). A hover is a leg with ``start == end``. This is ``leg_data`` for
    many legs at once, with the same arithmetic row by row. With ``sensor_ground_m`` (k,),
    each sensor stands on its own ground: heights (and its cylinder) are measured from it.
    With ``sight``, the rate is 0 wherever the copter does not see the sensor.
    """
    start = np.asarray(start_m, dtype=float).reshape(-1, 3)
    end = np.asarray(end_m, dtype=float).reshape(-1, 3)
    base = np.zeros(len(start))  # each row's sensor's ground
    if sensor_ground_m is not None:
        base = np.asarray(sensor_ground_m, dtype=float).reshape(-1)
        lift = np.zeros((len(start), 3))
        lift[:, 2] = base
        start, end = start - lift, end - lift
    duration = np.asarray(duration_s, dtype=float).reshape(-1)
    sensors = np.asarray(sensor_xy_m, dtype=float).reshape(-1, 2)
    out = np.zeros(len(sensors))
    if len(sensors) == 0:
        return out
    lo, hi = _clip_to_cylinder(start, end, sensors, r_m, h0_m, h_m)
    live = (duration > 0.0) & (hi > lo)
    still = np.all(start == end, axis=1)
    hover = np.flatnonzero(live & still)
    if len(hover):
        s = start[hover]
        d = np.sqrt(np.sum((sensors[hover] - s[:, :2]) ** 2, axis=1) + s[:, 2] ** 2)
        out[hover] = rate(d, radio) * duration[hover]
        if sight is not None:
            seen = _seen(sight, s, sensors[hover], base[hover])
            out[hover] = np.where(seen, out[hover], 0.0)
    moving = np.flatnonzero(live & ~still)
    fractions = np.linspace(0.0, 1.0, _PANELS + 1)[None, :]
    for at in range(0, len(moving), _PAIRS_PER_BLOCK):
        rows = moving[at : at + _PAIRS_PER_BLOCK]
        # Gauss-Legendre on _PANELS equal panels of [lo, hi], for every row at once.
        edges = lo[rows, None] + (hi - lo)[rows, None] * fractions
        half = 0.5 * (edges[:, 1:] - edges[:, :-1])  # (k, P)
        mid = 0.5 * (edges[:, 1:] + edges[:, :-1])
        s = mid[:, :, None] + half[:, :, None] * _NODES[None, None, :]  # (k, P, N)
        a = start[rows][:, None, None, :]
        points = a + s[..., None] * (end[rows] - start[rows])[:, None, None, :]
        rel = points[..., :2] - sensors[rows][:, None, None, :]
        d = np.sqrt(np.sum(rel**2, axis=-1) + points[..., 2] ** 2)
        weighted = rate(d, radio) * _WEIGHTS[None, None, :] * half[:, :, None]
        if sight is not None:
            # Each quadrature node counts where it sees its sensor: a ridge's edge is
            # resolved to a node, 1/96 of the chord (a metre or two).
            nodes = points.reshape(len(rows), -1, 3)
            seen = _seen(
                sight,
                nodes.reshape(-1, 3),
                np.repeat(sensors[rows], nodes.shape[1], axis=0),
                np.repeat(base[rows], nodes.shape[1]),
            )
            weighted = weighted * seen.reshape(weighted.shape)
        out[rows] = np.sum(weighted, axis=(1, 2)) * duration[rows]
    return out


def _seen(
    sight: Sight, lifted_m: FloatArray, sensor_xy_m: FloatArray, ground_m: FloatArray
) -> NDArray[np.bool_]:
    """``sight`` of copter points given up from each sensor's ground (as ``pair_data``
    flies them), back in the grid's heights."""
    copter = lifted_m.copy()
    copter[:, 2] += ground_m
    return sight.visible(copter, np.column_stack([sensor_xy_m, ground_m]))


def leg_data(
    start_m: ArrayLike,
    end_m: ArrayLike,
    duration_s: float,
    sensor_xy_m: FloatArray,
    radio: Radio,
    r_m: float,
    h0_m: float,
    h_m: float,
    sensor_ground_m: FloatArray | None = None,
) -> FloatArray:
    """Data gathered from each sensor while flying a straight leg at constant speed.

    ``start_m`` and ``end_m`` are (east, north, up) points; ``sensor_xy_m`` is (k, 2). A hover
    is a leg with ``start == end``. ``sensor_ground_m`` (k,): as in ``pair_data``.
    """
    start = np.asarray(start_m, dtype=float).reshape(3)
    end = np.asarray(end_m, dtype=float).reshape(3)
    sensors = np.asarray(sensor_xy_m, dtype=float).reshape(-1, 2)
    k = len(sensors)
    return pair_data(
        np.broadcast_to(start, (k, 3)),
        np.broadcast_to(end, (k, 3)),
        np.full(k, float(duration_s)),
        sensors,
        radio,
        r_m,
        h0_m,
        h_m,
        sensor_ground_m,
    )


def hover_rate(point_m: ArrayLike, sensor_xy_m: ArrayLike, radio: Radio) -> float:
    """C at a hover point for one sensor, ignoring the cylinder test (the caller knows it is in)."""
    p = np.asarray(point_m, dtype=float)
    s = np.asarray(sensor_xy_m, dtype=float)
    return float(rate(math.hypot(p[0] - s[0], p[1] - s[1], p[2]), radio))


def hover_rates(
    points_m: FloatArray,
    sensor_xy_m: FloatArray,
    radio: Radio,
    sensor_ground_m: FloatArray | None = None,
) -> FloatArray:
    """C at each (k, 3) hover point for its (k, 2) sensor, as ``pair_data`` computes it
    (with ``sensor_ground_m``, heights measured from each sensor's ground)."""
    p = np.asarray(points_m, dtype=float).reshape(-1, 3)
    s = np.asarray(sensor_xy_m, dtype=float).reshape(-1, 2)
    z = p[:, 2] if sensor_ground_m is None else p[:, 2] - np.asarray(sensor_ground_m).reshape(-1)
    return rate(np.sqrt(np.sum((s - p[:, :2]) ** 2, axis=1) + z**2), radio)
