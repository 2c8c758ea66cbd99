"""PPSA (Algorithm 1) against a hand-written loop of the paper's formulas, Theorem 2, and bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ftpgcs.planning.pps import paper_grid, pps_lower_bound, pps_upper_bound, ppsa, uniform_grid
from ftpgcs.planning.radio import rate
from tests.conftest import PAPER_RADIO, make_problem


def _algorithm1_by_hand(V: float, n: int, R: float, h: float, h0: float, vf: float, vh: float):
    """Algorithm 1 written out literally with plain loops, with the geometry fix at l = tau."""
    W, g, a = 2.0, 1e8, 3.0
    r = math.sqrt(R * R - h * h)
    delta = r / (6 * n)
    eta = delta / vf * vh
    tau = math.ceil((h - h0) / eta)

    def alt(l: int) -> float:
        return h0 if l == tau else h - l * eta  # node tau sits on the cylinder's floor

    def C(t: int, l: int) -> float:
        return 0.5 * W * math.log2(1 + g / ((r - t * delta) ** 2 + alt(l) ** 2) ** (a / 2))

    best = (math.inf, -1, -1, 0.0)
    for t in range(6 * n + 1):
        horizontal = sum(2 * delta / vf * C(k, 0) for k in range(t))
        for l in range(tau + 1):
            if l < tau:
                vertical = sum(2 * eta / vh * C(t, j) for j in range(l))
            else:
                vertical = sum(2 * eta / vh * C(t, j) for j in range(l - 1))
                vertical += 2 * (h - h0 - (l - 1) * eta) / vh * C(t, l - 1)
            got = horizontal + vertical
            if got >= V:
                continue  # E = M
            depth = h - alt(l)
            E = 2 * (t * delta / vf + depth / vh) + (V - got) / C(t, l)
            if best[0] > E:
                best = (E, t, l, got)
    E, t, l, got = best
    return E, t * delta, h - alt(l), got


@pytest.mark.parametrize("V", [0.5, 3.0, 40.0, 400.0, 5000.0])
def test_ppsa_matches_the_algorithm_written_out(V: float) -> None:
    p = make_problem([(0.0, 0.0)], [V])
    s = ppsa(p)
    E, depth, dive, got = _algorithm1_by_hand(V, 1, 100.0, 60.0, 10.0, 10.0, 2.0)
    assert s.time_s[0] == pytest.approx(E, rel=1e-12)
    assert s.depth_m[0] == pytest.approx(depth)
    assert s.dive_m[0] == pytest.approx(dive)
    assert s.flight_data[0] == pytest.approx(got, rel=1e-12, abs=1e-12)
    assert s.hover_s[0] == pytest.approx(E - 2 * depth / 10.0 - 2 * dive / 2.0, rel=1e-9)


def test_small_data_hovers_at_the_entry_point() -> None:
    # Worked by hand: 0.5 units at the disk's edge (d = R = 100 m, C = log2(101) = 6.658/s)
    # take 0.0751 s; any step inward costs 2 * 13.3 m / 10 m/s = 2.67 s, so PPSA stays at b.
    s = ppsa(make_problem([(0.0, 0.0)], [0.5]), paper_grid(make_problem([(0.0, 0.0)], [0.5])))
    assert s.depth_m[0] == 0.0 and s.dive_m[0] == 0.0
    assert s.hover_s[0] == pytest.approx(0.5 / math.log2(101.0), rel=1e-12)


def test_large_data_dives_to_the_floor_not_to_h_minus_h0() -> None:
    # With 5000 units the best is the centre of the disk at h0 = 10 m, right above the sensor.
    # The pseudo-code writes that hover's altitude as h - h0 = 50 m; Fig. 3's geometry puts it
    # at h0 = 10 m, which is what we fly.
    p = make_problem([(0.0, 0.0)], [5000.0])
    s = ppsa(p)
    assert s.depth_m[0] == pytest.approx(p.disk_radius_m)
    assert 60.0 - s.dive_m[0] == pytest.approx(10.0)
    c_floor = float(rate(10.0, PAPER_RADIO))
    assert s.hover_s[0] == pytest.approx((5000.0 - s.flight_data[0]) / c_floor, rel=1e-12)


@settings(max_examples=25, deadline=None)
@given(
    data=st.floats(0.1, 3000.0),
    n=st.integers(1, 12),
    h=st.floats(20.0, 90.0),
    h0_frac=st.floats(0.05, 0.9),
    vf=st.floats(3.0, 20.0),
    vh=st.floats(0.5, 7.0),
)
def test_theorem_2_ppsa_is_within_r_over_n_vf_of_a_fine_search(
    data: float, n: int, h: float, h0_frac: float, vf: float, vh: float
) -> None:
    p = make_problem(
        [(0.0, 0.0)],
        [data],
        cruise_alt_m=h,
        min_alt_m=h * h0_frac,
        horizontal_speed_m_s=vf,
        vertical_speed_m_s=vh,
    )
    r = p.disk_radius_m
    s = ppsa(p, paper_grid(p, grid_n=n))
    fine = pps_upper_bound(p, uniform_grid(p, 1200, 600))[0]
    low = pps_lower_bound(p, uniform_grid(p, 600, 300))[0]
    assert s.time_s[0] <= fine + r / (n * vf) + 1e-9
    # And no grid beats what is provably the least any visit can take.
    assert low <= s.time_s[0] + 1e-9
    assert low <= fine + 1e-9


def test_ppsa_accounts_in_flight_data_low() -> None:
    # PPSA's V_{t,l} must never exceed the true data of its round trip (outer-end rates).
    p = make_problem([(0.0, 0.0)], [200.0])
    g = paper_grid(p, grid_n=2)
    assert np.all(g.data_out <= g.data_in + 1e-12)
    s = ppsa(p, g)
    assert s.flight_data[0] < 200.0 and s.hover_s[0] > 0


def test_pps_is_the_same_for_every_entry_direction() -> None:
    # The grid only depends on V: two sensors with equal data get equal plans.
    p = make_problem([(0.0, 0.0), (500.0, 200.0)], [7.0, 7.0])
    s = ppsa(p)
    assert s.time_s[0] == s.time_s[1] and s.depth_m[0] == s.depth_m[1]


def test_the_paper_grid_refuses_to_exhaust_the_machine() -> None:
    from ftpgcs.errors import PlanningError

    p = make_problem([(0.0, 0.0)], [1.0])
    with pytest.raises(PlanningError, match="algorithm balanced"):
        paper_grid(p, grid_n=1000)  # 112 million nodes for the paper's Fig. 7 fleet


@pytest.mark.parametrize("data_range", [(1.0, 3.0), (20.0, 40.0), (2.0, 2.0)])
def test_searches_over_few_cells_equal_the_search_over_every_cell(
    data_range: tuple[float, float],
) -> None:
    # The per-sensor minima prune cells by ranges of V; the result must be the full search's,
    # bit for bit, down to which cell wins a tie (equal data: every sensor ties).
    rng = np.random.default_rng(11)
    n = 300
    xy = np.stack([np.arange(n) * 200.0, np.zeros(n)], axis=1)
    data = rng.uniform(*data_range, n)
    p = make_problem(xy, data, radio=PAPER_RADIO)
    g = paper_grid(p, 20)
    inv_rate = 1.0 / g.rate
    base = g.travel_s - g.data_out * inv_rate
    s = ppsa(p, g)
    for i, v in enumerate(p.data):
        cost = np.where(g.data_out < v, base + v * inv_rate, np.inf)
        k = int(np.argmin(cost))
        t, l = np.unravel_index(k, cost.shape)
        assert (s.time_s[i], s.depth_m[i], s.dive_m[i]) == (cost.flat[k], g.x_m[t], g.w_m[l])
    u = uniform_grid(p, 120, 80)
    lower = pps_lower_bound(p, u)
    upper = pps_upper_bound(p, u)
    near, far_data, far_inv = u.travel_s[:-1, :-1], u.data_in[1:, 1:], 1.0 / u.rate[1:, 1:]
    for i, v in enumerate(p.data):
        assert lower[i] == np.min(near + np.maximum(v - far_data, 0.0) * far_inv)
        assert upper[i] == np.min(u.travel_s + np.maximum(v - u.data_out, 0.0) * (1.0 / u.rate))
