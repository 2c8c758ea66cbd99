"""The simulated copter's flight, without any link: speed profiles, holds, take-off, landing."""

from __future__ import annotations

import ast
import math
from pathlib import Path

import pytest

from ftpgcs.sim import kinematics
from ftpgcs.sim.kinematics import (
    Behaviour,
    Cmd,
    Copter,
    Event,
    EventKind,
    Flavour,
    FlightParams,
    Item,
    LandedState,
    Tangent,
    fly_mission,
    profile_step,
)

HOME = (-35.363262, 149.165237, 584.0)
PLANE = Tangent(*HOME)
ARDUPILOT = FlightParams.for_flavour(Flavour.ARDUPILOT)
PX4 = FlightParams.for_flavour(Flavour.PX4)


def trapezoid_s(length_m: float, speed_m_s: float, accel_m_s2: float) -> float:
    """Rest to rest: accelerate, cruise, brake (a triangle when too short to cruise)."""
    if length_m >= speed_m_s**2 / accel_m_s2:
        return length_m / speed_m_s + speed_m_s / accel_m_s2
    return 2.0 * math.sqrt(length_m / accel_m_s2)


def nav(seq: int, command: int, east: float, north: float, alt: float, p1: float = 0.0) -> Item:
    lat, lon = PLANE.to_global(east, north)
    return Item(seq, command, 3, p1, 0.0, 0.0, 0.0, round(lat * 1e7), round(lon * 1e7), alt)


def speed(seq: int, kind: int, m_s: float) -> Item:
    return Item(seq, Cmd.DO_CHANGE_SPEED, 2, float(kind), m_s, -1.0)


def home_item() -> Item:
    lat, lon = PLANE.to_global(0.0, 0.0)
    return Item(0, Cmd.NAV_WAYPOINT, 0, x=round(lat * 1e7), y=round(lon * 1e7), z=HOME[2])


def leg_m(a: Item, b: Item) -> float:
    ea, na = PLANE.to_local(a.x / 1e7, a.y / 1e7)
    eb, nb = PLANE.to_local(b.x / 1e7, b.y / 1e7)
    return math.hypot(eb - ea, nb - na)


def reached(events: list[Event]) -> dict[int, float]:
    return {e.seq: e.time_s for e in events if e.kind is EventKind.REACHED and e.seq is not None}


def times(events: list[Event], kind: EventKind) -> list[float]:
    return [e.time_s for e in events if e.kind is kind]


# --- the speed profile ---------------------------------------------------------------------


def test_straight_100_m_leg_at_10_m_s_and_2_5_m_s2_takes_14_s() -> None:
    moved, v, used = profile_step(100.0, 0.0, 10.0, 2.5, 0.0, 60.0)
    assert (moved, v) == (100.0, 0.0)
    assert used == pytest.approx(10.0 + 4.0, abs=1e-12)


def test_short_leg_is_a_triangle() -> None:
    _, _, used = profile_step(10.0, 0.0, 10.0, 2.5, 0.0, 60.0)
    assert used == pytest.approx(2.0 * math.sqrt(10.0 / 2.5), abs=1e-12)


@pytest.mark.parametrize("dt", [0.01, 0.1, 0.37, 1.0, 3.3])
def test_profile_is_the_same_whatever_the_step(dt: float) -> None:
    remaining, v, t = 100.0, 0.0, 0.0
    peak = 0.0
    while remaining > 0:
        moved, v, used = profile_step(remaining, v, 10.0, 2.5, 0.0, dt)
        remaining -= moved
        t += used
        peak = max(peak, v)
    assert t == pytest.approx(14.0, abs=1e-9)
    assert peak == pytest.approx(10.0)


def test_profile_stops_at_the_mark_before_the_end() -> None:
    moved, v, used = profile_step(100.0, 0.0, 10.0, 2.5, 0.0, 60.0, mark_m=2.0)
    assert moved == pytest.approx(98.0)
    # Braking from 10 m/s at 2.5 m/s^2, the last 2 m take sqrt(2 * 2 / 2.5) s.
    assert used == pytest.approx(14.0 - math.sqrt(2 * 2.0 / 2.5))
    assert v == pytest.approx(math.sqrt(2 * 2.5 * 2.0))


def test_profile_arrives_at_an_end_speed() -> None:
    # 20 m down at 1.5 m/s, accel 1, arriving at 0.5 m/s (ArduCopter's LAND_ALT_LOW).
    moved, v, used = profile_step(20.0, 0.0, 1.5, 1.0, 0.5, 60.0)
    assert moved == 20.0
    assert v == pytest.approx(0.5)
    cruise_m = 20.0 - 1.5**2 / 2 - (1.5**2 - 0.5**2) / 2
    assert used == pytest.approx(1.5 + cruise_m / 1.5 + 1.0)


# --- geodesy -------------------------------------------------------------------------------


def test_tangent_round_trip_and_distance() -> None:
    east, north = PLANE.to_local(HOME[0] + 0.01, HOME[1])
    assert east == pytest.approx(0.0, abs=1e-6)
    assert north == pytest.approx(1109.5, abs=0.1)  # one hundredth of a degree of latitude
    for e, n in [(0.0, 0.0), (1234.5, -678.9), (-3000.0, 2500.0)]:
        lat, lon = PLANE.to_global(e, n)
        assert PLANE.to_local(lat, lon) == pytest.approx((e, n), abs=1e-6)


def test_kinematics_shares_no_code_with_the_planner() -> None:
    # A package now: each of its modules imports only its siblings (relative imports), but
    # air.py, which flies the one wind triangle (planning/wind.py, issue 20) and nothing else.
    modules = sorted(Path(kinematics.__file__).parent.glob("*.py"))
    assert len(modules) > 1
    for module in modules:
        tree = ast.parse(module.read_text())
        imported = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                imported |= {a.name for a in node.names}
            elif isinstance(node, ast.ImportFrom):
                imported.add("." * node.level + (node.module or ""))
        outside = {m for m in imported if m.startswith(("ftpgcs", ".."))}
        allowed = {"ftpgcs.planning.wind"} if module.name == "air.py" else set()
        assert outside == allowed, (module.name, imported)


# --- legs in a mission ---------------------------------------------------------------------


def airborne(params: FlightParams, alt_m: float = 60.0) -> Copter:
    """A copter hovering at ``alt_m`` over home after a take-off command."""
    copter = Copter(params, PLANE)
    assert copter.arm() and copter.takeoff(alt_m)
    events = copter.advance(200.0)
    assert times(events, EventKind.TAKEOFF_COMPLETE)
    assert copter.landed_state is LandedState.IN_AIR
    copter.time_s = 0.0  # measure from here
    return copter


def test_horizontal_leg_in_a_mission_takes_the_trapezoid_time() -> None:
    copter = airborne(ARDUPILOT)
    items = [home_item(), nav(1, Cmd.NAV_WAYPOINT, 0, 0, 60), nav(2, Cmd.NAV_WAYPOINT, 100, 0, 60)]
    copter.set_mission(items)
    copter.start_mission()
    got = reached(copter.advance(60.0))
    assert got[2] - got[1] == pytest.approx(trapezoid_s(leg_m(items[1], items[2]), 10.0, 2.5))
    assert got[2] - got[1] == pytest.approx(14.0, abs=1e-3)
    assert copter.position_m[0] == pytest.approx(100.0, abs=0.02)


def test_vertical_descent_50_m_at_1_5_m_s_with_1_m_s2() -> None:
    copter = airborne(ARDUPILOT)
    items = [home_item(), nav(1, Cmd.NAV_WAYPOINT, 0, 0, 60), nav(2, Cmd.NAV_WAYPOINT, 0, 0, 10)]
    copter.set_mission(items)
    copter.start_mission()
    got = reached(copter.advance(100.0))
    assert got[2] - got[1] == pytest.approx(50.0 / 1.5 + 1.5 / 1.0)
    assert copter.altitude_m == pytest.approx(10.0)


def test_a_leg_up_and_across_respects_both_limits() -> None:
    copter = airborne(ARDUPILOT, 10.0)
    # 40 m east and 30 m up: speed along the line min(10 / 0.8, 2.5 / 0.6) = 4.17 m/s.
    items = [home_item(), nav(1, Cmd.NAV_WAYPOINT, 0, 0, 10), nav(2, Cmd.NAV_WAYPOINT, 40, 0, 40)]
    copter.set_mission(items)
    copter.start_mission()
    events: list[Event] = []
    peak_up = peak_across = 0.0
    while copter.current_seq < 3:
        events += copter.advance(0.05)
        peak_across = max(peak_across, math.hypot(*copter.velocity_m_s[:2]))
        peak_up = max(peak_up, copter.velocity_m_s[2])
    got = reached(events)
    length = math.hypot(leg_m(items[1], items[2]), 30.0)
    v_line = min(10.0 / 0.8, 2.5 / 0.6)
    a_line = min(2.5 / 0.8, 1.0 / 0.6)
    assert got[2] - got[1] == pytest.approx(trapezoid_s(length, v_line, a_line), abs=1e-3)
    assert peak_up == pytest.approx(2.5, abs=1e-3)  # WPNAV_SPEED_UP is the binding limit
    assert peak_across == pytest.approx(v_line * 0.8, abs=1e-3)


@pytest.mark.parametrize(
    ("params", "p1", "hold_s"),
    [(ARDUPILOT, 7.9, 7.0), (ARDUPILOT, 5.0, 5.0), (PX4, 7.9, 7.9)],
)
def test_loiter_holds_after_arriving(params: FlightParams, p1: float, hold_s: float) -> None:
    copter = airborne(params)
    first = 1 if params.home_is_item_zero else 0
    items = [home_item()] if first else []
    items += [
        nav(first, Cmd.NAV_WAYPOINT, 0, 0, 60),
        nav(first + 1, Cmd.NAV_LOITER_TIME, 0, 200, 60, p1),
        nav(first + 2, Cmd.NAV_WAYPOINT, 0, 0, 60),
    ]
    copter.set_mission(items)
    copter.start_mission()
    positions = []
    events: list[Event] = []
    while copter.current_seq < len(items):
        events += copter.advance(0.1)
        positions.append((copter.time_s, copter.position_m[1]))
    got = reached(events)
    v = params.speed_xy_m_s
    a = params.accel_xy_m_s2
    leg = trapezoid_s(leg_m(items[-3], items[-2]), v, a)
    early = 0.0
    if params.reach_on_radius:
        # PX4 counts the hold from entering the acceptance radius (2 m before the point),
        # where it is still braking.
        early = math.sqrt(2 * params.acceptance_radius_m / a)
    assert got[first + 1] - got[first] == pytest.approx(leg - early + hold_s, abs=1e-6)
    # It hovers at the point during the hold, and leaves only after it.
    t_reach = got[first + 1]
    # (PX4 is still braking for ``early`` seconds into the hold.)
    during = [n for t, n in positions if t_reach - hold_s + max(1.5, early + 0.2) < t <= t_reach]
    assert during and all(n == pytest.approx(200.0, abs=0.02) for n in during)
    # The return leg starts from rest at the point, after the hold.
    assert got[first + 2] - got[first + 1] == pytest.approx(leg - early, abs=1e-6)


def test_waypoint_hold_on_ardupilot_reports_arrival_and_end() -> None:
    copter = airborne(ARDUPILOT)
    items = [
        home_item(),
        nav(1, Cmd.NAV_WAYPOINT, 0, 0, 60),
        nav(2, Cmd.NAV_WAYPOINT, 0, 100, 60, 3),
    ]
    copter.set_mission(items)
    copter.start_mission()
    events = copter.advance(60.0)
    arrived = [e for e in events if e.kind is EventKind.ARRIVED]
    got = reached(events)
    assert [e.seq for e in arrived] == [2]
    assert got[2] - arrived[0].time_s == pytest.approx(3.0)


# --- take-off and landing ------------------------------------------------------------------


def test_takeoff_profiles() -> None:
    ardu = Copter(ARDUPILOT, PLANE)
    ardu.arm()
    ardu.takeoff(30.0)
    assert ardu.landed_state is LandedState.TAKEOFF
    done = times(ardu.advance(60.0), EventKind.TAKEOFF_COMPLETE)
    assert done == [pytest.approx(trapezoid_s(30.0, 2.5, 1.0))]  # WPNAV_SPEED_UP, _ACCEL_Z

    px4 = Copter(PX4, PLANE)
    px4.set_mission([nav(0, Cmd.NAV_TAKEOFF, 0, 0, 30), nav(1, Cmd.NAV_WAYPOINT, 0, 0, 30)])
    px4.arm()
    px4.start_mission()
    events = px4.advance(60.0)
    climb = trapezoid_s(30.0, 1.5, 4.0)  # MPC_TKO_SPEED, MPC_ACC_UP_MAX
    # Reached inside NAV_MC_ALT_RAD (0.8 m) while still climbing at 1.5 m/s.
    assert reached(events)[0] == pytest.approx(climb - 1.5 / 4.0 - (0.8 - 1.5**2 / 8) / 1.5)
    assert reached(events)[1] == pytest.approx(climb)


def test_px4_takeoff_flies_to_the_items_position_ardupilot_climbs_straight_up() -> None:
    for params, north in [(PX4, 50.0), (ARDUPILOT, 0.0)]:
        copter = Copter(params, PLANE)
        first = [home_item()] if params.home_is_item_zero else []
        n0 = len(first)
        copter.set_mission([*first, nav(n0, Cmd.NAV_TAKEOFF, 0, 50, 20)])
        copter.arm()
        copter.start_mission()
        copter.advance(120.0)
        assert copter.mission_finished
        assert copter.position_m[1] == pytest.approx(north, abs=0.02)


def test_ardupilot_landing_profile() -> None:
    copter = airborne(ARDUPILOT, 30.0)
    copter.land()
    assert copter.behaviour is Behaviour.LAND
    speeds = []
    events: list[Event] = []
    while copter.armed:
        events += copter.advance(0.05)
        speeds.append((copter.altitude_m, -copter.velocity_m_s[2]))
    # 30 -> 10 m at WPNAV_SPEED_DN 1.5 m/s (accel 1), arriving at LAND_SPEED 0.5, then 10 m at 0.5.
    to_low = 1.5 + (20.0 - 1.5**2 / 2 - (1.5**2 - 0.5**2) / 2) / 1.5 + 1.0
    touchdown = to_low + 10.0 / 0.5
    assert times(events, EventKind.TOUCHDOWN) == [pytest.approx(touchdown)]
    assert times(events, EventKind.LANDED) == [pytest.approx(touchdown + 1.0)]
    assert times(events, EventKind.DISARMED) == [pytest.approx(touchdown + 1.5)]
    assert max(v for h, v in speeds if h > 12) == pytest.approx(1.5)
    assert all(v == pytest.approx(0.5) for h, v in speeds if 0.1 < h < 9.9)
    assert copter.on_ground and copter.altitude_m == 0.0


def test_px4_landing_blends_from_descent_to_land_speed() -> None:
    copter = airborne(PX4, 30.0)
    copter.land()
    speeds = []
    events: list[Event] = []
    while copter.armed:
        events += copter.advance(0.05)
        speeds.append((copter.altitude_m, -copter.velocity_m_s[2]))
    assert max(v for h, v in speeds if h > 11) == pytest.approx(1.5)
    assert all(v == pytest.approx(0.7) for h, v in speeds if 0.1 < h < 4.9)
    assert all(0.7 - 1e-9 <= v <= 1.5 + 1e-9 for h, v in speeds if 5.5 < h < 9.5)
    touchdown = times(events, EventKind.TOUCHDOWN)[0]
    # Bounded by the whole way at 1.5 m/s below 10 m, and at 0.7 m/s below 10 m.
    above = 20.0 / 1.5
    assert above + 5 / 0.7 + 5 / 1.5 < touchdown < above + 10 / 0.7 + 1.0
    assert times(events, EventKind.DISARMED)[0] == pytest.approx(touchdown + 1.5 + 2.0)


def test_hold_brakes_to_a_stop() -> None:
    copter = airborne(ARDUPILOT)
    items = [home_item(), nav(1, Cmd.NAV_WAYPOINT, 0, 0, 60), nav(2, Cmd.NAV_WAYPOINT, 500, 0, 60)]
    copter.set_mission(items)
    copter.start_mission()
    copter.advance(20.0)
    assert copter.velocity_m_s[0] == pytest.approx(10.0)
    x = copter.position_m[0]
    copter.hold()
    copter.advance(10.0)
    assert copter.velocity_m_s == (0.0, 0.0, 0.0)
    assert copter.position_m[0] == pytest.approx(x + 10.0**2 / (2 * 2.5))
    copter.start_mission()  # resumes the leg from where it stopped
    assert 2 in reached(copter.advance(60.0))


def test_rtl_climbs_returns_and_lands_at_home() -> None:
    copter = airborne(ARDUPILOT, 8.0)
    items = [home_item(), nav(1, Cmd.NAV_WAYPOINT, 300, 400, 8)]
    copter.set_mission(items)
    copter.start_mission()
    copter.advance(120.0)
    assert copter.mission_finished and copter.airborne  # mission end in the air: hover
    copter.rtl()
    top = 0.0
    while copter.armed:
        copter.advance(0.5)
        top = max(top, copter.altitude_m)
    assert top == pytest.approx(15.0)  # RTL_ALT
    assert copter.position_m == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)


# --- DO_CHANGE_SPEED -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("params", "kind", "m_s", "across", "down"),
    [
        (ARDUPILOT, 1, 5.0, 5.0, 1.5),
        (ARDUPILOT, 0, 5.0, 5.0, 1.5),
        (ARDUPILOT, 3, 2.5, 10.0, 2.5),
        (ARDUPILOT, 1, -1.0, 10.0, 1.5),
        (PX4, 1, 8.0, 8.0, 1.5),
        (PX4, 3, 8.0, 8.0, 1.5),  # PX4 reads any type as its cruise speed
        (PX4, 1, 20.0, 12.0, 1.5),  # capped at MPC_XY_VEL_MAX
    ],
)
def test_change_speed(
    params: FlightParams, kind: int, m_s: float, across: float, down: float
) -> None:
    copter = airborne(params)
    first = [home_item()] if params.home_is_item_zero else []
    n = len(first)
    items = [
        *first,
        nav(n, Cmd.NAV_WAYPOINT, 0, 0, 60),
        speed(n + 1, kind, m_s),
        nav(n + 2, Cmd.NAV_WAYPOINT, 200, 0, 60),
        nav(n + 3, Cmd.NAV_WAYPOINT, 200, 0, 20),
    ]
    copter.set_mission(items)
    copter.start_mission()
    peak = [0.0, 0.0]
    while not copter.mission_finished:
        copter.advance(0.1)
        peak[0] = max(peak[0], math.hypot(*copter.velocity_m_s[:2]))
        peak[1] = max(peak[1], -copter.velocity_m_s[2])
    assert peak == pytest.approx([across, down])


def test_ardupilot_climb_speed_change_and_zero_means_here() -> None:
    copter = airborne(ARDUPILOT, 10.0)
    x, y = round(PLANE.to_global(0, 0)[0] * 1e7), round(PLANE.to_global(0, 0)[1] * 1e7)
    items = [
        home_item(),
        speed(1, 2, 1.0),
        Item(2, Cmd.NAV_WAYPOINT, 3, x=0, y=0, z=40.0),  # lat = lon = 0: "here"
        Item(3, Cmd.NAV_WAYPOINT, 3, x=x, y=y, z=0.0),  # alt = 0: "keep the altitude"
    ]
    copter.set_mission(items)
    copter.start_mission()
    events = copter.advance(100.0)
    got = reached(events)
    assert got[2] - got[1] == pytest.approx(30.0 / 1.0 + 1.0 / 1.0)
    assert copter.altitude_m == pytest.approx(40.0)


# --- a whole mission -----------------------------------------------------------------------


def small_mission(params: FlightParams) -> list[Item]:
    first = [home_item(), speed(1, 1, 10.0), speed(2, 2, 2.0), speed(3, 3, 2.0)]
    if not params.home_is_item_zero:
        first = [speed(0, 1, 10.0)]
    n = len(first)
    return [
        *first,
        nav(n, Cmd.NAV_TAKEOFF, 0, 0, 60),
        nav(n + 1, Cmd.NAV_LOITER_TIME, 400, 300, 60, 12),
        nav(n + 2, Cmd.NAV_WAYPOINT, 400, 300, 20),
        nav(n + 3, Cmd.NAV_LOITER_TIME, 400, 300, 20, 8.5),
        nav(n + 4, Cmd.NAV_WAYPOINT, 400, 300, 60),
        nav(n + 5, Cmd.NAV_WAYPOINT, 0, 0, 60),
        nav(n + 6, Cmd.NAV_LAND, 0, 0, 0),
    ]


@pytest.mark.parametrize("params", [ARDUPILOT, PX4], ids=["ardupilot", "px4"])
def test_whole_mission_reaches_items_in_order_and_ends_disarmed_at_home(
    params: FlightParams,
) -> None:
    items = small_mission(params)
    takeoff = 60.0 if params.home_is_item_zero else None
    copter, events = fly_mission(params, PLANE, items, takeoff, step_s=0.5)
    first = 1 if params.home_is_item_zero else 0
    assert [e.seq for e in events if e.kind is EventKind.REACHED] == list(range(first, len(items)))
    assert [e.seq for e in events if e.kind is EventKind.SKIPPED] == ([0] if first else [])
    kinds = [e.kind for e in events]
    assert kinds[-4:] == [
        EventKind.LANDED,
        EventKind.REACHED,
        EventKind.MISSION_COMPLETE,
        EventKind.DISARMED,
    ]
    assert not copter.armed and copter.on_ground and copter.mission_finished
    assert copter.position_m == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)
    # The flight, leg by leg, at the mission's speeds (PX4: its own vertical speeds).
    d = math.hypot(400.0, 300.0)
    if params.home_is_item_zero:
        up, down, climb_speed = 2.0, 2.0, 2.0
        hovers = 12.0 + 8.0  # whole seconds
        # 60 -> 10 m at WPNAV_SPEED_DN 1.5 m/s, not the mission's 2 (as SITL flies NAV_LAND;
        # accel 1) into LAND_SPEED 0.5, then 10 m at 0.5.
        land = 1.5 + (50.0 - 1.125 - (2.25 - 0.25) / 2) / 1.5 + 1.0 + 10.0 / 0.5
        a_up = a_down = 1.0
    else:
        up, down, climb_speed = 3.0, 1.5, 1.5
        hovers = 0.0  # counted from the acceptance radius, below
        land = None
        a_up, a_down = 4.0, 3.0
    expected = (
        trapezoid_s(60.0, climb_speed, a_up)
        + 2 * trapezoid_s(d, 10.0, params.accel_xy_m_s2)
        + trapezoid_s(40.0, down, a_down)
        + trapezoid_s(40.0, up, a_up)
    )
    if land is not None:
        assert copter.flown_s == pytest.approx(expected + hovers + land, abs=1e-3)
    else:
        # Holds start at the acceptance radius (up to ~1.2 s early); landing from 60 m takes
        # 50 m at 1.5 m/s, a 5 m blend and 5 m at 0.7 m/s.
        land_low, land_high = 50 / 1.5 + 5 / 1.5 + 5 / 0.7, 50 / 1.5 + 10 / 0.7 + 1.0
        assert expected + 20.5 - 3.0 + land_low < copter.flown_s
        assert copter.flown_s < expected + 20.5 + land_high


def test_step_size_does_not_change_the_flight() -> None:
    items = small_mission(ARDUPILOT)
    _, coarse = fly_mission(ARDUPILOT, PLANE, items, 60.0, step_s=7.3)
    _, fine = fly_mission(ARDUPILOT, PLANE, items, 60.0, step_s=0.05)
    assert [(e.kind, e.seq) for e in coarse] == [(e.kind, e.seq) for e in fine]
    assert [e.time_s for e in coarse] == pytest.approx([e.time_s for e in fine], abs=1e-6)


def test_arming_and_take_off_rules() -> None:
    copter = Copter(ARDUPILOT, PLANE)
    assert not copter.takeoff(10.0)  # disarmed
    assert copter.arm() and copter.home_m == (0.0, 0.0, 0.0)
    assert copter.takeoff(10.0)
    copter.advance(2.0)
    assert not copter.disarm()  # in the air, not forced
    assert copter.disarm(force=True) and copter.on_ground and copter.altitude_m == 0.0


def test_params_validate_themselves() -> None:
    with pytest.raises(ValueError, match="speed_xy_m_s"):
        FlightParams(**{**ARDUPILOT.__dict__, "speed_xy_m_s": 0.0})
    with pytest.raises(ValueError, match="land_alt_low_m"):
        FlightParams(**{**PX4.__dict__, "land_alt_low_m": 20.0})
