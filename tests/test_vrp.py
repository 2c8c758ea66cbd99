"""The default planner (vrp): fleet routes from a min-max routing, judged as flown."""

from __future__ import annotations

import itertools
from dataclasses import replace

import numpy as np
import pytest

from ftpgcs.errors import ScenarioError
from ftpgcs.planning import solve
from ftpgcs.planning.evaluate import evaluate
from ftpgcs.planning.flown import deepen_stops, fit_stops, flown_times_s
from ftpgcs.planning.ftpsa import ftpsa_tour
from ftpgcs.planning.hovers import fit_hovers
from ftpgcs.planning.pps import BOUNDED_GRID_N, paper_grid, ppsa
from ftpgcs.planning.problem import FlightRules, Problem, Radio
from ftpgcs.planning.route import Stop, legs_for
from ftpgcs.planning.solve import DEFAULT_ALGORITHM, plan_ftpm, plan_vrp
from ftpgcs.planning.tour import shortest_tspn
from ftpgcs.planning.tspn import solve_tspn
from ftpgcs.planning.vrp import Visits, partitions, rebalance, routing_model
from tests.conftest import make_problem, random_field

ARDUPILOT_LIKE = FlightRules(acceptance_radius_m=2.0, min_stop_s=1.0, hover_step_s=1.0)
HOVER_RADIO = Radio(range_m=100.0, bandwidth=0.05, ref_snr_db=80.0, path_loss_exponent=3.0)


def _field(seed: int, n: int, m: int, hover_heavy: bool = False) -> Problem:
    rng = np.random.default_rng(seed)
    xy = random_field(rng, n, 2000.0) - 1000.0  # base at the centre
    if hover_heavy:
        return make_problem(xy, rng.uniform(20, 40, n), vehicles=m, radio=HOVER_RADIO)
    return make_problem(xy, rng.uniform(1, 3, n), vehicles=m)


def _as_flown(p: Problem, plan: solve.FlightPlan) -> float:
    return max(flown_times_s(p, [v.legs for v in plan.vehicles]))


def test_vrp_is_the_default() -> None:
    assert DEFAULT_ALGORITHM == "vrp"
    assert solve.ALGORITHMS[DEFAULT_ALGORITHM] is plan_vrp


@pytest.mark.parametrize(
    ("seed", "n", "m", "hover_heavy"),
    [(1, 12, 1, False), (2, 14, 3, False), (3, 10, 5, False), (4, 8, 2, True), (5, 9, 3, True)],
)
def test_collects_everything_and_is_never_longer_than_ftpm_as_flown(
    seed: int, n: int, m: int, hover_heavy: bool
) -> None:
    p = _field(seed, n, m, hover_heavy).with_position_error(2.5).with_flight(ARDUPILOT_LIKE)
    got, ftpm = plan_vrp(p), plan_ftpm(p)
    result = evaluate(p, got)
    assert result.all_collected and result.violations == ()
    assert len(got.vehicles) == m
    assert got.lower_bound_s <= got.max_time_s
    assert _as_flown(p, got) <= _as_flown(p, ftpm) + 1e-9


def test_on_a_fleet_it_beats_ftpm_clearly() -> None:
    # Not a guarantee, a measurement that must not regress: on Fig. 7-like fields with three
    # copters the routed fleet has been 10-20 % shorter than FTPM's cut tour.
    ratios = []
    for seed in range(3):
        p = _field(seed, 20, 3).with_position_error(2.5).with_flight(ARDUPILOT_LIKE)
        ratios.append(_as_flown(p, plan_vrp(p)) / _as_flown(p, plan_ftpm(p)))
    assert float(np.median(ratios)) < 0.95


def test_more_copters_than_sensors_leaves_some_on_the_ground() -> None:
    p = _field(12, 4, 7).with_position_error(2.5).with_flight(ARDUPILOT_LIKE)
    got = plan_vrp(p)
    assert len(got.vehicles) == 7
    assert sum(1 for v in got.vehicles if not v.legs) >= 3
    assert evaluate(p, got).all_collected


def test_partitions_give_every_sensor_to_exactly_one_copter() -> None:
    p = _field(7, 15, 3).with_position_error(2.5)
    pps = ppsa(p, paper_grid(p, BOUNDED_GRID_N))
    model = routing_model(p, Visits.of(p, pps))
    found = partitions(model, 3)
    assert found
    for shares in found:
        assert len(shares) <= 3
        assert sorted(i for share in shares for i in share) == list(range(p.n))

    def longest(shares: list[list[int]]) -> float:
        times = []
        for share in shares:
            path = [0, *(i + 1 for i in share), 0]
            travel = sum(model.travel_s[a, b] for a, b in itertools.pairwise(path))
            times.append(model.fixed_s + travel + float(model.service_s[share].sum()))
        return max(times)

    bounds = [longest(shares) for shares in found]
    assert bounds == sorted(bounds, reverse=True)  # the tightest comes last


def _exact_time(p: Problem, route: list[Stop]) -> float:
    """The route flown as drawn, its copter alone on the field of its own sensors, with its
    hovers sized by the evaluator."""
    sensors = [s.sensor for s in route if s.sensor is not None]
    local = {sensor: k for k, sensor in enumerate(sensors)}
    sub = replace(p, sensors=tuple(p.sensors[i] for i in sensors))
    mine = [replace(s, sensor=local[s.sensor]) for s in route if s.sensor is not None]
    fitted = fit_hovers(sub, [legs_for(mine, sub.fleet)], keep_unneeded=True)
    return fitted.result.vehicle_time_s[0]


def test_rebalance_moves_work_off_an_overloaded_copter_exactly() -> None:
    p = _field(8, 10, 3).with_position_error(2.5)
    pps = ppsa(p, paper_grid(p, BOUNDED_GRID_N))
    everything, route = solve._share_cost(p, pps)(list(range(p.n)))
    routes, times = rebalance(
        p, Visits.of(p, pps), [route, [], []], [everything, 0.0, 0.0], solve._retoured(p, pps)
    )
    assert max(times) < 0.8 * everything
    assert sorted(s.sensor for r in routes for s in r) == list(range(p.n))
    for r, t in zip(routes, times, strict=True):
        # Every time is the route flown exactly, not the estimate that chose the move.
        assert t == pytest.approx(_exact_time(p, r) if r else 0.0, rel=1e-9)


@pytest.mark.parametrize("seed", range(4))
def test_the_shortest_tour_is_never_longer_and_touches_every_disk(seed: int) -> None:
    p = _field(seed, 30, 1)
    r = p.disk_radius_m
    ours = solve_tspn(p.xy_m, r, np.zeros(2))
    best = shortest_tspn(p.xy_m, r, np.zeros(2))
    assert best.length_m <= ours.length_m + 1e-9
    assert sorted(best.order.tolist()) == list(range(p.n))
    gaps = np.hypot(*(best.points_m - p.xy_m[best.order]).T)
    assert np.all(gaps <= r + 1e-6)


def test_large_fields_skip_the_routing_and_ftpm_and_still_plan(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(solve, "VRP_MAX_N", 4)
    monkeypatch.setattr(solve, "FTPM_CHECK_MAX_N", 4)
    calls: list[int] = []
    monkeypatch.setattr(solve, "partitions", lambda *a: calls.append(1) or [])
    p = _field(9, 12, 3).with_position_error(2.5)
    got = plan_vrp(p)
    assert calls == []
    assert evaluate(p, got).all_collected


def test_small_fleets_route_with_four_models_and_gain_on_a_seeded_field(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # A measurement that must not regress, not a guarantee: with s = 0.75 and 0.25 besides
    # 0.5 and 0 (and the moves from each model's best) seed 1 flies 402.4 s -> 400.7 s as
    # flown; seed 2 is the same plan either way.
    got = {}
    for seed in (1, 2):
        p = _field(seed, 30, 3).with_position_error(2.5).with_flight(ARDUPILOT_LIKE)
        four = plan_vrp(p)
        assert evaluate(p, four).all_collected
        with monkeypatch.context() as patch:
            patch.setattr(solve, "SMALL_FLEET", 0)  # two models, as for larger fleets
            two = plan_vrp(p)
        got[seed] = (_as_flown(p, four), _as_flown(p, two))
    assert got[1][0] < got[1][1] - 1.0
    assert got[2][0] <= got[2][1] + 1e-6


def test_large_fleets_plan_without_splitting_a_tour(monkeypatch: pytest.MonkeyPatch) -> None:
    def no_tours(*_: object) -> list[object]:
        raise AssertionError("a fleet of 5 on 14 sensors should not split a tour")

    monkeypatch.setattr(solve, "candidate_tours", no_tours)
    p = _field(3, 14, 5).with_position_error(2.5).with_flight(ARDUPILOT_LIKE)
    got = plan_vrp(p)
    assert evaluate(p, got).all_collected
    assert _as_flown(p, got) <= _as_flown(p, plan_ftpm(p)) + 1e-9


def test_split_tours_stand_in_when_the_routing_finds_nothing(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(solve, "partitions", lambda *a, **k: [])
    p = _field(3, 14, 5).with_position_error(2.5).with_flight(ARDUPILOT_LIKE)
    got = plan_vrp(p)
    assert evaluate(p, got).all_collected
    assert sum(1 for v in got.vehicles if v.legs) > 1  # a split tour, not one copter


def test_flown_times_equal_the_plan_where_the_copter_flies_what_is_drawn() -> None:
    p = _field(10, 8, 2)
    got = plan_vrp(p)
    assert flown_times_s(p, [v.legs for v in got.vehicles]) == pytest.approx(
        [v.predicted_time_s for v in got.vehicles], abs=1e-6
    )


def test_short_stops_are_moved_deeper_until_the_legs_gather_the_data() -> None:
    # One sensor whose visit sits 1 m inside its (shrunk) disk: passing by there gathers too
    # little once the corner is cut, so it is a stop; 4-6 m deeper the legs gather it all.
    p = make_problem([(500.0, 0.0)], [3.0]).with_position_error(2.5).with_flight(ARDUPILOT_LIKE)
    r = p.disk_radius_m
    edge = [Stop(500.0 - r + 1.0, 0.0, sensor=0, hover_alt_m=60.0, hover_s=0.5)]
    before = fit_stops(p, [legs_for(edge, p.fleet)], 2.0)
    assert before.stops[0]
    deeper = deepen_stops(p, [edge], worth_s=3.0)
    after = fit_stops(p, [legs_for(deeper[0], p.fleet)], 2.0)
    assert not after.stops[0]
    assert deeper[0][0].east_m > edge[0].east_m  # towards the sensor


def test_flight_rules_round_stops_and_refuse_nonsense() -> None:
    assert ARDUPILOT_LIKE.stop_s(0.2) == 1.0
    assert ARDUPILOT_LIKE.stop_s(3.01) == 4.0
    assert FlightRules(min_stop_s=1.5, hover_step_s=0.1).stop_s(2.02) == pytest.approx(2.1)
    with pytest.raises(ScenarioError, match="acceptance_radius_m"):
        FlightRules(acceptance_radius_m=-1.0)


def test_ftpsa_tour_takes_the_tour_it_is_given() -> None:
    p = _field(11, 12, 1)
    pps = ppsa(p, paper_grid(p, BOUNDED_GRID_N))
    mine = ftpsa_tour(p, pps, shortest_tspn)
    assert sorted(s.sensor for s in mine.stops) == list(range(p.n))
