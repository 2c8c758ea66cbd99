"""The planners in wind: one travel time (travel.py), routes flown the shorter way round, the
min-max over times in the wind, and still air exactly as before."""

from __future__ import annotations

import math
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from ftpgcs.autopilots import autopilot
from ftpgcs.cli import main
from ftpgcs.geodesy import LocalFrame
from ftpgcs.mission import Firmware, build_missions, flown_problem
from ftpgcs.planning import travel
from ftpgcs.planning.flight_time import airframe_of, leg_times_s
from ftpgcs.planning.plan import Leg, LegKind
from ftpgcs.planning.pps import ppsa
from ftpgcs.planning.problem import FlightRules, Problem
from ftpgcs.planning.route import legs_for
from ftpgcs.planning.solve import plan
from ftpgcs.planning.vrp import Visits, routing_model
from ftpgcs.planning.wind import Airframe, Wind
from tests.conftest import make_problem, random_field

ARDU = autopilot(Firmware.ARDUPILOT)
FRAME = LocalFrame(-35.363262, 149.165237, 584.0)


def _in_air(problem: Problem, air: Airframe, wind: Wind) -> Problem:
    return problem.with_flight(FlightRules(air=air)).with_wind(wind)


def _field(seed: int, n: int, m: int, size_m: float = 1200.0) -> Problem:
    rng = np.random.default_rng(seed)
    xy = random_field(rng, n, size_m) - 0.5 * size_m  # the base in the middle
    return make_problem(xy, rng.uniform(1, 3, n), vehicles=m)


def test_still_air_is_todays_cost_to_the_bit() -> None:
    p = _in_air(_field(1, 6, 1), airframe_of(ARDU.defaults), Wind(0.0, 270.0))
    a, b = (12.5, -40.25), (-310.0, 77.0)
    assert travel.horizontal_s(p, a, b) == math.hypot(b[0] - a[0], b[1] - a[1]) / 10.0
    leg = Leg(LegKind.TRANSIT, (*a, 60.0), (*b, 60.0))
    assert travel.leg_s(p, leg) == leg.duration_s(p.fleet)
    assert (travel.slowdown_matrix(p, p.xy_m) == 1.0).all()
    # A wind but no cap known: nothing changes either.
    q = _in_air(_field(1, 6, 1), Airframe(), Wind(10.0, 270.0))
    assert travel.horizontal_s(q, a, b) == travel.horizontal_s(p, a, b)


def test_a_leg_by_hand_both_ways() -> None:
    # Cap 12 m/s, v_f = 8, 10 m/s from the west: east at 8 (as commanded), west at 12 - 10.
    p = _in_air(_field(1, 3, 1), Airframe(12.0), Wind(10.0, 270.0)).with_speeds(8.0, 2.0)
    assert travel.horizontal_s(p, (0.0, 0.0), (100.0, 0.0)) == pytest.approx(12.5)
    assert travel.horizontal_s(p, (100.0, 0.0), (0.0, 0.0)) == pytest.approx(50.0)


@pytest.mark.parametrize("firmware", [Firmware.ARDUPILOT, Firmware.PX4])
@pytest.mark.parametrize("heading_deg", [0.0, 40.0, 90.0, 135.0, 180.0, 250.0, 300.0])
def test_it_stretches_a_leg_as_the_expected_time_does(
    firmware: Firmware, heading_deg: float
) -> None:
    # A 10 km leg, where acceleration is a small part: the planner's time in the wind over
    # its time in still air is the expected time's ratio for that leg.
    params = autopilot(firmware).defaults
    wind = Wind(7.0, 200.0)
    p = _in_air(_field(1, 3, 1), airframe_of(params), wind).with_speeds(8.0, 2.0)
    u = (math.sin(math.radians(heading_deg)), math.cos(math.radians(heading_deg)))
    end = (10_000.0 * u[0], 10_000.0 * u[1], 30.0)
    legs = [
        Leg(LegKind.TAKEOFF, (0.0, 0.0, 0.0), (0.0, 0.0, 30.0)),
        Leg(LegKind.TRANSIT, (0.0, 0.0, 30.0), end),
        Leg(LegKind.LAND, end, (end[0], end[1], 0.0)),
    ]
    calm = leg_times_s(legs, params, 8.0, 2.0)[1]
    windy = leg_times_s(legs, params, 8.0, 2.0, wind)[1]
    planner = travel.horizontal_s(p, (0.0, 0.0), end) / (10_000.0 / 8.0)
    assert planner == pytest.approx(windy / calm, rel=0.01)
    assert planner > 1.0 or windy / calm < 1.001  # a slower leg is slower in both


def test_the_matrix_is_the_scalar_time() -> None:
    p = _in_air(_field(2, 12, 2), airframe_of(ARDU.defaults), Wind(9.0, 30.0))
    matrix = travel.slowdown_matrix(p, p.xy_m)
    for i, j in [(0, 1), (1, 0), (3, 7), (7, 3), (11, 4)]:
        d = p.xy_m[j] - p.xy_m[i]
        assert matrix[i, j] == pytest.approx(travel.slowdown(p, float(d[0]), float(d[1])), 1e-3)
    assert not np.allclose(matrix, matrix.T)


def test_the_routing_is_asymmetric_in_wind_and_todays_in_still_air() -> None:
    still = flown_problem(_field(3, 10, 2), ARDU, ARDU.defaults)
    visits = Visits.of(still, ppsa(still))
    calm = routing_model(still, visits).travel_s
    assert np.array_equal(calm, calm.T)
    bare = routing_model(_field(3, 10, 2).with_position_error(still.position_error_m), visits)
    assert np.array_equal(calm, bare.travel_s)
    windy = routing_model(still.with_wind(Wind(8.0, 90.0)), visits).travel_s
    assert not np.allclose(windy, windy.T)
    # From the east: flying west (into it) is slower than flying east.
    east = int(np.argmax(still.xy_m[:, 0])) + 1
    assert windy[east, 0] < windy[0, east]


def test_still_air_plans_do_not_see_the_airframe() -> None:
    base = _field(4, 14, 2)
    known = _in_air(base, airframe_of(ARDU.defaults), Wind(0.0, 90.0))
    assert plan(known) == plan(base.with_flight(FlightRules()))


def _longest_expected_s(flight_plan, problem: Problem) -> float:
    built = build_missions(flight_plan, problem, FRAME, Firmware.ARDUPILOT, ARDU.defaults)
    return max(built.expected_time_s)


def test_every_route_is_flown_the_shorter_way_round() -> None:
    problem = flown_problem(_field(5, 16, 2).with_wind(Wind(9.0, 250.0)), ARDU, ARDU.defaults)
    result = plan(problem)
    for vehicle in result.vehicles:
        stops = [leg.end[:2] for leg in vehicle.legs if leg.kind is LegKind.TRANSIT]
        path = [(0.0, 0.0), *stops, (0.0, 0.0)]
        assert travel.path_s(problem, path) <= travel.path_s(problem, path[::-1]) + 1e-9
        assert vehicle.predicted_time_s == pytest.approx(travel.legs_s(problem, vehicle.legs))


def test_a_wind_aware_plan_is_shorter_in_the_wind() -> None:
    # 10 m/s from the west against ArduCopter's 10.3 m/s: upwind legs crawl at 0.3 m/s.
    field = _field(6, 14, 2, 1500.0)
    wind = Wind(10.0, 270.0)
    still_plan = plan(flown_problem(field, ARDU, ARDU.defaults))
    windy = field.with_wind(wind)
    wind_plan = plan(flown_problem(windy, ARDU, ARDU.defaults))
    planned = _longest_expected_s(wind_plan, windy)
    naive = _longest_expected_s(still_plan, windy)
    assert planned < 0.8 * naive
    # And it is still a plan for the same field: in still air it is no shorter.
    assert _longest_expected_s(wind_plan, field) >= 0.99 * _longest_expected_s(still_plan, field)


def test_the_balanced_split_times_out_and_back_apart() -> None:
    from ftpgcs.planning.balanced import _times
    from ftpgcs.planning.ftpsa import ftpsa_tour

    field = _field(7, 8, 2)
    tour = ftpsa_tour(field)
    out, back, _, _ = _times(tour, field)
    assert out is back  # still air: one array, as before
    windy = _in_air(field, Airframe(12.0), Wind(8.0, 0.0))
    out, back, _, _ = _times(tour, windy)
    north = [k for k, s in enumerate(tour.stops) if s.north_m > 100.0]
    assert north and all(out[k] > back[k] for k in north)  # out to the north is upwind


def test_a_reversed_route_keeps_its_stops() -> None:
    p = _in_air(_field(8, 5, 1), Airframe(11.0), Wind(9.0, 90.0))
    from ftpgcs.planning.route import Stop

    route = [Stop(300.0, 0.0), Stop(300.0, 300.0), Stop(0.0, 300.0)]
    flown = travel.oriented(p, route)
    assert sorted((s.east_m, s.north_m) for s in flown) == sorted(
        (s.east_m, s.north_m) for s in route
    )
    assert travel.route_path_s(p, flown) <= travel.route_path_s(p, route)
    assert legs_for(flown, p.fleet)[0].kind is LegKind.TAKEOFF
    assert travel.oriented(replace(p, wind=Wind()), route) == route


SMALL = Path(__file__).parent / "data" / "small.toml"


def _scenario(tmp_path: Path, tables: str) -> Path:
    text = SMALL.read_text()
    at = text.index("[[sensors]]")
    path = tmp_path / "windy.toml"
    path.write_text(text[:at] + tables + "\n\n" + text[at:])
    return path


def test_a_sensor_beyond_the_endurance_in_the_wind_is_refused_with_its_numbers(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    limits = "[limits]\nmax_flight_time_s = 1500.0\n\n"
    # s1 is 1,246 m out to the north-north-east: into a 10 m/s wind from 30 deg, ArduCopter's
    # 10.3 m/s leaves it a crawl.
    path = _scenario(tmp_path, limits + "[wind]\nspeed_m_s = 10\nfrom_deg = 30")
    assert main(["plan", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "sensor 's1': its round trip from the base alone takes" in err
    assert "in a 10 m/s wind from 30 deg (out " in err and "over limits.max_flight_time_s" in err
    total = float(re.search(r"alone takes ([\d,]+) s", err)[1].replace(",", ""))  # type: ignore[index]
    assert total > 1500.0
    assert not (tmp_path / "out").exists()
    # The same limit in a wind it can fly within: planned.
    path = _scenario(tmp_path, limits + "[wind]\nspeed_m_s = 5\nfrom_deg = 30")
    assert main(["plan", str(path), "--out", str(tmp_path / "calmer")]) == 0


def test_a_wind_beyond_the_copter_is_refused_before_anything_is_written(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = _scenario(tmp_path, "[wind]\nspeed_m_s = 11\nfrom_deg = 30")
    assert main(["plan", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "cannot be reached against an 11 m/s wind from 30 deg" in err
    assert "at most 10.3 m/s airspeed" in err
    assert not (tmp_path / "out").exists()


def test_a_plan_read_back_into_stops_flies_the_same_legs() -> None:
    from ftpgcs.planning.route import stops_of

    p = flown_problem(_field(9, 10, 2), ARDU, ARDU.defaults)
    for vehicle in plan(p).vehicles:
        legs = [leg for leg in vehicle.legs if leg.kind is not LegKind.HOVER or leg.hover_s > 0]
        assert legs_for(stops_of(vehicle.legs), p.fleet) == tuple(legs)


def test_in_a_wind_the_plan_is_never_longer_than_the_still_air_plan_in_it() -> None:
    # A field where routing on the wind's times alone found a plan 14 % longer in the wind
    # than the still-air plan: that plan is a candidate too.
    from ftpgcs.bench.scale import Case, scale_problem
    from ftpgcs.planning.flown import flown_times_s

    field = scale_problem(Case(12, 2), 2024)
    windy = flown_problem(field.with_wind(Wind(10.0, 270.0)), ARDU, ARDU.defaults)
    still = plan(flown_problem(field, ARDU, ARDU.defaults))
    aware = plan(windy)
    naive = max(flown_times_s(windy, [v.legs for v in still.vehicles]))
    assert max(flown_times_s(windy, [v.legs for v in aware.vehicles])) <= naive + 1e-6
    assert _longest_expected_s(aware, field.with_wind(windy.wind)) <= _longest_expected_s(
        still, field.with_wind(windy.wind)
    )


def test_the_re_planner_times_its_routes_in_the_wind() -> None:
    from ftpgcs.planning.replan import Flying, replan

    field = flown_problem(_field(10, 8, 2), ARDU, ARDU.defaults)
    flying = [Flying(1, (0.0, 0.0, 60.0))]
    orphans = list(range(field.n))
    calm = replan(field, flying, orphans)
    assert calm.time_s == calm.evaluation.vehicle_time_s  # still air: the paper's model
    windy = field.with_wind(Wind(9.0, 45.0))
    result = replan(windy, flying, orphans)
    (legs,) = result.legs
    assert result.time_s[0] == pytest.approx(travel.legs_s(windy, legs))
    assert result.time_s[0] > calm.time_s[0] * 1.05  # the wind costs the re-plan time
    # A wind with no cap known to the planner changes nothing.
    bare = replace(windy, flight=replace(windy.flight, air=Airframe()))
    assert replan(bare, flying, orphans).time_s == calm.time_s
