"""The wind triangle and the expected flight time in wind: by hand, both ways round, and calm."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from ftpgcs.autopilots import autopilot
from ftpgcs.errors import InputError, ScenarioError
from ftpgcs.planning.flight_time import AutopilotParams, expected_time_s, leg_time_s, wind_sweep
from ftpgcs.planning.plan import Leg, LegKind
from ftpgcs.planning.wind import (
    STILL_AIR,
    Wind,
    airspeed_cap_m_s,
    ground_speed_m_s,
    ground_speed_sideslip_m_s,
)

EAST, WEST, NORTH = (1.0, 0.0), (-1.0, 0.0), (0.0, 1.0)


def test_from_deg_is_where_it_blows_from() -> None:
    # From the north the air moves south; from the west (270) it moves east.
    assert Wind(5.0, 0.0).towards_m_s == pytest.approx((0.0, -5.0))
    assert Wind(5.0, 90.0).towards_m_s == pytest.approx((-5.0, 0.0))
    assert Wind(5.0, 270.0).towards_m_s == pytest.approx((5.0, 0.0))
    assert Wind(5.0, 270.0, 9.0).peak_towards_m_s == pytest.approx((9.0, 0.0))
    assert Wind(5.0, 270.0).peak_m_s == 5.0


def test_the_triangle_solved_by_hand() -> None:
    w = Wind(10.0, 270.0).towards_m_s  # 10 m/s towards the east
    assert ground_speed_m_s(EAST, 8.0, w, 12.0) == pytest.approx(8.0)  # downwind: as set
    assert ground_speed_m_s(WEST, 8.0, w, 12.0) == pytest.approx(2.0)  # 12 - 10 into it
    # Across it: the air vector (g, -6)... here g north, 6 east: g = sqrt(10^2 - 6^2).
    assert ground_speed_m_s(NORTH, 10.0, (6.0, 0.0), 10.0) == pytest.approx(8.0)
    # Quartering, 5 m/s from the north-east, flying east at the 10 m/s cap:
    # (g + 5/sqrt2)^2 + (5/sqrt2)^2 = 100, g = sqrt(87.5) - 3.5355 = 5.8186.
    quarter = Wind(5.0, 45.0).towards_m_s
    assert ground_speed_m_s(EAST, 10.0, quarter, 10.0) == pytest.approx(5.8186, abs=1e-4)
    # And the copter is never faster through the air than its cap at that ground speed.
    g = ground_speed_m_s(EAST, 10.0, quarter, 10.0)
    assert g is not None
    assert math.hypot(g - quarter[0], -quarter[1]) == pytest.approx(10.0)


def test_winds_it_cannot_fly_against() -> None:
    w = Wind(14.0, 270.0).towards_m_s
    assert ground_speed_m_s(WEST, 8.0, w, 12.0) is None  # head wind stronger than the copter
    assert ground_speed_m_s(NORTH, 8.0, w, 12.0) is None  # cross wind alone beyond the cap
    # A tail wind that blows it faster than commanded even leaning back at the cap.
    assert ground_speed_m_s(EAST, 1.0, w, 12.0) is None


def test_a_still_wind_is_todays_time_to_the_bit() -> None:
    for firmware in ("ardupilot", "px4"):
        p = autopilot(firmware).defaults
        today = expected_time_s(_tour(), p, 10.0, 2.0)
        for calm in (STILL_AIR, Wind(0.0, 123.0), Wind(0.0, 200.0, 4.0)):
            assert expected_time_s(_tour(), p, 10.0, 2.0, calm, IDS) == today


def test_an_upwind_leg_by_hand() -> None:
    p = autopilot("ardupilot").defaults  # cruise_factor 1, no drag term
    assert p.max_airspeed_m_s is not None
    leg = [Leg(LegKind.TRANSIT, (0, 0, 30), (-1000, 0, 30))]
    g = p.max_airspeed_m_s - 6.0  # 6 m/s from the west, flying west
    got = expected_time_s(leg, p, 10.0, 2.0, Wind(6.0, 270.0))
    assert got == pytest.approx(1000 / g + g / p.horizontal_accel_m_s2)
    assert got == pytest.approx(leg_time_s(1000, g, 0, 0, p.horizontal_accel_m_s2))
    back = [Leg(LegKind.TRANSIT, (-1000, 0, 30), (0, 0, 30))]
    assert expected_time_s(back, p, 10.0, 2.0, Wind(6.0, 270.0)) == pytest.approx(
        expected_time_s(back, p, 10.0, 2.0)  # downwind it flies as commanded
    )


IDS = ("s1", "s2", "s3")


def _tour(reverse: bool = False) -> list[Leg]:
    """Base, then sensors s1 (1000 m east) and s2 (800 m north of half-way), and back."""
    h, h0 = 40.0, 15.0
    stops = [(1000.0, 0.0, 0), (500.0, 800.0, 1)]
    if reverse:
        stops.reverse()
    legs = [Leg(LegKind.TAKEOFF, (0, 0, 0), (0, 0, h))]
    at = (0.0, 0.0)
    for x, y, s in stops:
        legs += [
            Leg(LegKind.TRANSIT, (*at, h), (x, y, h)),
            Leg(LegKind.DIVE, (x, y, h), (x, y, h0), sensor=s),
            Leg(LegKind.HOVER, (x, y, h0), (x, y, h0), hover_s=6.0, sensor=s),
            Leg(LegKind.CLIMB, (x, y, h0), (x, y, h), sensor=s),
        ]
        at = (x, y)
    legs += [
        Leg(LegKind.RETURN, (*at, h), (0, 0, h)),
        Leg(LegKind.LAND, (0, 0, h), (0, 0, 0)),
    ]
    return legs


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_a_tour_in_wind_is_not_the_same_flown_both_ways(firmware: str) -> None:
    p = autopilot(firmware).defaults
    wind = Wind(6.0, 250.0)
    still = expected_time_s(_tour(), p, 8.0, 2.0)
    assert expected_time_s(_tour(reverse=True), p, 8.0, 2.0) == pytest.approx(still)
    one = expected_time_s(_tour(), p, 8.0, 2.0, wind, IDS)
    other = expected_time_s(_tour(reverse=True), p, 8.0, 2.0, wind, IDS)
    assert one > still and other > still
    assert abs(one - other) > 5.0  # seconds: the long legs swap head and tail wind


def _capped(cap_m_s: float) -> AutopilotParams:
    return replace(autopilot("ardupilot").defaults, max_airspeed_m_s=cap_m_s)


def test_a_sensor_out_of_reach_is_named() -> None:
    legs = [
        Leg(LegKind.TAKEOFF, (0, 0, 0), (0, 0, 40)),
        Leg(LegKind.TRANSIT, (0, 0, 40), (0, 0, 40)),  # no move: not a horizontal leg
        Leg(LegKind.TRANSIT, (0, 0, 40), (-900, 0, 40)),  # west, into a wind from 270
        Leg(LegKind.HOVER, (-900, 0, 40), (-900, 0, 40), hover_s=5.0, sensor=2),
        Leg(LegKind.RETURN, (-900, 0, 40), (0, 0, 40)),
        Leg(LegKind.LAND, (0, 0, 40), (0, 0, 0)),
    ]
    with pytest.raises(InputError) as caught:
        expected_time_s(legs, _capped(12.0), 8.0, 2.0, Wind(14.0, 270.0), IDS)
    assert str(caught.value) == (
        "sensor 's3': it cannot be reached against a 14 m/s wind from 270 deg: the copter "
        "holds at most 12.0 m/s airspeed"
    )


def test_the_gust_decides_what_can_be_flown_and_the_mean_how_long() -> None:
    p = _capped(12.0)
    mean = expected_time_s(_tour(), p, 8.0, 2.0, Wind(5.0, 250.0), IDS)
    assert expected_time_s(_tour(), p, 8.0, 2.0, Wind(5.0, 250.0, 11.0), IDS) == mean
    # A gust past the cap: the leg to s2 (north-west, across the gust) cannot be flown.
    with pytest.raises(ScenarioError) as caught:
        expected_time_s(_tour(), p, 8.0, 2.0, Wind(5.0, 250.0, 12.5), IDS)
    assert caught.value.sensor == "s2"
    assert "it cannot be reached against a 5 m/s wind from 250 deg (gusts 12.5 m/s)" in str(
        caught.value
    )


def test_a_hover_it_cannot_hold_is_named() -> None:
    h = 30.0
    legs = [
        Leg(LegKind.TAKEOFF, (0, 0, 0), (0, 0, h)),
        Leg(LegKind.HOVER, (0, 0, h), (0, 0, h), hover_s=5.0, sensor=0),
        Leg(LegKind.LAND, (0, 0, h), (0, 0, 0)),
    ]
    with pytest.raises(ScenarioError) as caught:
        expected_time_s(legs, _capped(12.0), 8.0, 2.0, Wind(12.5, 0.0), IDS)
    assert str(caught.value) == (
        "sensor 's1': cannot hold position over it in a 12.5 m/s wind from 0 deg: the copter "
        "holds at most 12.0 m/s airspeed"
    )
    # Without a hover, the take-off and landing are what it cannot hold, at the base.
    with pytest.raises(ScenarioError, match="wind: cannot hold position over the base in"):
        expected_time_s([legs[0], legs[2]], _capped(12.0), 8.0, 2.0, Wind(12.5, 0.0), IDS)
    # At the cap exactly, it holds (at airspeed = wind): no extra time.
    held = expected_time_s(legs, _capped(12.0), 8.0, 2.0, Wind(12.0, 0.0), IDS)
    assert held == expected_time_s(legs, _capped(12.0), 8.0, 2.0)


def test_without_a_known_cap_the_wind_changes_nothing() -> None:
    p = replace(autopilot("ardupilot").defaults, max_airspeed_m_s=None)
    assert expected_time_s(_tour(), p, 8.0, 2.0, Wind(30.0, 0.0)) == expected_time_s(
        _tour(), p, 8.0, 2.0
    )


@pytest.mark.parametrize(
    ("args", "field"),
    [
        ((-1.0, 0.0), "wind.speed_m_s"),
        ((5.0, 360.0), "wind.from_deg"),
        ((5.0, -0.5), "wind.from_deg"),
        ((5.0, 10.0, 4.0), "wind.gust_m_s"),
        ((math.nan, 10.0), "wind.speed_m_s"),
    ],
)
def test_bad_winds_name_the_field(args: tuple[float, ...], field: str) -> None:
    with pytest.raises(ScenarioError) as caught:
        Wind(*args)
    assert caught.value.field == field


def test_the_sideslip_cap_by_hand() -> None:
    # cos^4 b + sin^4 b: 1 head-on or side-on, 1/2 at 45 deg.
    assert airspeed_cap_m_s(7.0, 0.0, 10.3, 0.17) == 10.3
    assert airspeed_cap_m_s(0.0, -7.0, 10.3, 0.17) == 10.3
    assert airspeed_cap_m_s(3.0, -3.0, 10.3, 0.17) == pytest.approx(10.3 * 0.5**-0.17)
    b = math.radians(60.0)
    along, across = math.cos(b), math.sin(b)
    want = 10.3 * (math.cos(b) ** 4 + math.sin(b) ** 4) ** -0.17
    assert airspeed_cap_m_s(along, across, 10.3, 0.17) == pytest.approx(want)
    assert airspeed_cap_m_s(along, across, 10.3, 0.0) == 10.3


def test_a_cross_wind_leg_flies_faster_with_the_sideslip_term() -> None:
    north, wind = (0.0, 1.0), (10.0, 0.0)  # 10 m/s from the west across a leg flown north
    isotropic = ground_speed_m_s(north, 8.0, wind, 10.3)
    assert isotropic == pytest.approx(math.sqrt(10.3**2 - 100.0))  # 2.47 m/s
    assert ground_speed_sideslip_m_s(north, 8.0, wind, 10.3, 0.0) == isotropic
    g = ground_speed_sideslip_m_s(north, 8.0, wind, 10.3, 0.17)
    assert g is not None and 4.0 < g < 4.2  # the air at b = atan(10 / g) to the track
    assert math.hypot(g, 10.0) == pytest.approx(airspeed_cap_m_s(g, -10.0, 10.3, 0.17))
    # Head-on the cap is the head-on one; downwind, as commanded; too strong, still refused.
    assert ground_speed_sideslip_m_s((-1.0, 0.0), 8.0, wind, 10.3, 0.17) == pytest.approx(0.3)
    assert ground_speed_sideslip_m_s((1.0, 0.0), 8.0, wind, 10.3, 0.17) == 8.0
    assert ground_speed_sideslip_m_s(north, 8.0, (11.0, 0.0), 10.3, 0.17) is None


def test_the_sideslip_term_changes_cross_wind_legs_only() -> None:
    p = replace(autopilot("ardupilot").defaults, sideslip_exponent=0.0)
    q = replace(p, sideslip_exponent=0.17)
    across = [Leg(LegKind.TRANSIT, (0, 0, 30), (0, 1000, 30))]
    head_on = [Leg(LegKind.TRANSIT, (0, 0, 30), (-1000, 0, 30))]
    wind = Wind(8.0, 270.0)
    assert expected_time_s(across, q, 8.0, 2.0, wind) < expected_time_s(across, p, 8.0, 2.0, wind)
    assert expected_time_s(head_on, q, 8.0, 2.0, wind) == expected_time_s(
        head_on, p, 8.0, 2.0, wind
    )
    assert expected_time_s(_tour(), q, 8.0, 2.0) == expected_time_s(_tour(), p, 8.0, 2.0)


# --- the plan's wind turned through every direction ----------------------------------------------


def _turned(legs: list[Leg], deg: float) -> list[Leg]:
    """``legs`` turned ``deg`` anticlockwise about the base (off the 10-degree grid)."""
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))

    def turn(q: tuple[float, float, float]) -> tuple[float, float, float]:
        return (c * q[0] - s * q[1], s * q[0] + c * q[1], q[2])

    return [replace(leg, start=turn(leg.start), end=turn(leg.end)) for leg in legs]


def _longest(legs: list[list[Leg]], p: AutopilotParams, wind: Wind) -> float:
    return max(expected_time_s(v, p, 8.0, 2.0, wind, IDS) for v in legs)


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_the_sweep_is_expected_time_s_in_each_wind(firmware: str) -> None:
    p = autopilot(firmware).defaults
    fleet = [_tour(), _tour(reverse=True)]
    wind = Wind(6.0, 255.0, 8.0)
    sweep = wind_sweep(fleet, p, 8.0, 2.0, wind, IDS)
    assert sweep.planned_s == _longest(fleet, p, wind)
    assert sweep.still_air_s == _longest(fleet, p, STILL_AIR)
    # Every 10 degrees, and the plan's own 255 among them.
    assert [d.from_deg for d in sweep.directions] == sorted([*range(0, 360, 10), 255])
    for d in sweep.directions:
        assert d.longest_s == _longest(fleet, p, Wind(6.0, d.from_deg, 8.0))
    assert sweep.refused == ()
    times = [d.longest_s for d in sweep.directions if d.longest_s is not None]
    assert sweep.worst.longest_s == max(times)
    # A wind slows every leg it touches: still air is the quickest, the worst the slowest.
    assert sweep.still_air_s < min(times) <= sweep.planned_s <= max(times)
    assert sweep.worst.from_deg == 90.0  # the 1000 m leg east flown into it


def test_the_worst_direction_is_the_max_over_directions() -> None:
    p = autopilot("ardupilot").defaults
    fleet = [_turned(_tour(), 23.0), _turned(_tour(reverse=True), 23.0)]
    wind = Wind(6.0, 255.0, 8.0)
    coarse = wind_sweep(fleet, p, 8.0, 2.0, wind, IDS)
    fine = wind_sweep(fleet, p, 8.0, 2.0, wind, IDS, step_deg=1.0)
    brute = {deg: _longest(fleet, p, Wind(6.0, float(deg), 8.0)) for deg in range(360)}
    worst_deg = max(brute, key=lambda deg: brute[deg])
    assert (fine.worst.from_deg, fine.worst.longest_s) == (worst_deg, brute[worst_deg])
    assert worst_deg == 67  # the long leg, turned to 67 deg, flown into the wind
    # Off the 10-degree grid the sweep finds a direction within 0.1 % of the true worst.
    assert coarse.worst.longest_s is not None
    assert 0.999 * brute[worst_deg] < coarse.worst.longest_s <= brute[worst_deg]


def test_a_direction_it_cannot_be_flown_from_is_said_not_raised() -> None:
    # One way east to s1, in a wind at the cap (the only wind the triangle flies from one
    # side and not the other): with the wind behind it flies; head-on it makes no headway.
    legs = [
        Leg(LegKind.TAKEOFF, (0, 0, 0), (0, 0, 30)),
        Leg(LegKind.TRANSIT, (0, 0, 30), (500, 0, 30)),
        Leg(LegKind.HOVER, (500, 0, 30), (500, 0, 30), hover_s=5.0, sensor=0),
        Leg(LegKind.LAND, (500, 0, 30), (500, 0, 0)),
    ]
    wind = Wind(12.0, 270.0)
    sweep = wind_sweep([legs], _capped(12.0), 8.0, 2.0, wind, IDS)
    assert sweep.planned_s == expected_time_s(legs, _capped(12.0), 8.0, 2.0, wind)
    by_deg = {d.from_deg: d for d in sweep.directions}
    assert by_deg[90.0].longest_s is None
    assert by_deg[90.0].refusal == (
        "sensor 's1': it cannot be reached against a 12 m/s wind from 90 deg: the copter holds "
        "at most 12.0 m/s airspeed"
    )
    assert by_deg[90.0] in sweep.refused
    # A tail wind part (from 190 to 350 deg): flown, and the worst is one of them.
    tail = [by_deg[float(deg)] for deg in range(190, 360, 10)]
    assert all(d.longest_s is not None for d in tail)
    assert sweep.worst.longest_s == max(d.longest_s or 0.0 for d in sweep.directions)
    assert sweep.worst not in sweep.refused
    # As `ftpgcs plan` says it: the worst flown, then where it cannot be flown and why.
    from ftpgcs.cli.plan import wind_lines

    flown, refused = wind_lines(sweep)
    worst = sweep.worst
    assert flown.endswith(
        f"from the worst direction it can be flown from ({worst.from_deg:g} deg) "
        f"{worst.longest_s:.1f} s"
    )
    where = ", ".join(f"{d.from_deg:g}" for d in sweep.refused)
    assert refused == f"wind: from {where} deg it cannot be flown: {sweep.refused[0].refusal}"
    assert "90" in where.split(", ")  # head-on: refused whatever the rounding
    with pytest.raises(ScenarioError):  # the plan's own wind is refused, as a plan in it is
        wind_sweep([legs], _capped(12.0), 8.0, 2.0, Wind(12.0, 90.0), IDS)
