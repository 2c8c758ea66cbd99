"""The simulated copter in a wind: ground speeds along legs, hovers held or drifted, and the
planner's expected time in that wind against the simulated flight (issue 20)."""

from __future__ import annotations

import math
import re
import statistics
import time
from collections.abc import Iterator
from contextlib import ExitStack
from pathlib import Path

import pytest

from ftpgcs.autopilots import autopilot
from ftpgcs.errors import InputError
from ftpgcs.link.commands import send_command
from ftpgcs.link.connection import VehicleLink
from ftpgcs.link.fleet import wait_heartbeat
from ftpgcs.link.transport import encoder
from ftpgcs.mission import Firmware, build_missions
from ftpgcs.planning.wind import Wind
from ftpgcs.scenario import load_scenario
from ftpgcs.sim.fleet import SimFleet, parse_wind
from ftpgcs.sim.kinematics import (
    Air,
    Cmd,
    Copter,
    Event,
    EventKind,
    Flavour,
    FlightParams,
    Item,
    Tangent,
)
from ftpgcs.telemetry.state import measured_wind
from tests.conftest import robust_plan
from tests.test_sim_vehicle import connect

DATA = Path(__file__).parent / "data"
HOME = (-35.363262, 149.165237, 584.0)
PLANE = Tangent(*HOME)
ARDUPILOT = FlightParams.for_flavour(Flavour.ARDUPILOT)
CAP_M_S = 10.3  # ArduCopter's max_airspeed_m_s (autopilots/ardupilot.py)


def nav(seq: int, command: int, east: float, north: float, alt: float) -> Item:
    lat, lon = PLANE.to_global(east, north)
    return Item(seq, command, 3, 0.0, 0.0, 0.0, 0.0, round(lat * 1e7), round(lon * 1e7), alt)


def out_and_back(east_m: float) -> list[Item]:
    """ArduCopter: home, up to 30 m, east_m east and back, land."""
    lat, lon = PLANE.to_global(0.0, 0.0)
    home = Item(0, Cmd.NAV_WAYPOINT, 0, x=round(lat * 1e7), y=round(lon * 1e7), z=HOME[2])
    return [
        home,
        nav(1, Cmd.NAV_WAYPOINT, 0.0, 0.0, 30.0),
        nav(2, Cmd.NAV_WAYPOINT, east_m, 0.0, 30.0),
        nav(3, Cmd.NAV_WAYPOINT, 0.0, 0.0, 30.0),
        nav(4, Cmd.NAV_LAND, 0.0, 0.0, 0.0),
    ]


def fly(items: list[Item], air: Air | None, max_s: float = 3000.0) -> tuple[Copter, list[Event]]:
    copter = Copter(ARDUPILOT, PLANE)
    copter.set_air(air)
    copter.set_mission(items)
    copter.arm()
    copter.takeoff(30.0)
    copter.start_mission()
    events: list[Event] = []
    while copter.time_s < max_s and not (copter.mission_finished and not copter.armed):
        events += copter.advance(1.0)
    return copter, events


def reached(events: list[Event]) -> dict[int, float]:
    return {e.seq: e.time_s for e in events if e.kind is EventKind.REACHED and e.seq is not None}


def test_a_calm_wind_flies_exactly_as_still_air() -> None:
    still, still_events = fly(out_and_back(300.0), None)
    calm, calm_events = fly(out_and_back(300.0), Air((0.0, 0.0), CAP_M_S, 0.17))
    assert calm_events == still_events
    assert calm.flown_s == still.flown_s
    assert calm.position_m == still.position_m


def test_a_leg_into_the_wind_makes_the_cap_less_the_wind_and_downwind_is_as_commanded() -> None:
    # 8 m/s towards the east: out (east) is downwind, back (west) head-on.
    _, still = fly(out_and_back(300.0), None)
    _, windy = fly(out_and_back(300.0), Air((8.0, 0.0), CAP_M_S, 0.17))
    s, w = reached(still), reached(windy)
    # Downwind at 10 m/s commanded (the triangle allows more): 300 m in 30 s + 4 s of
    # accelerating and braking at 2.5 m/s^2, as in still air (the leg is 300 m to the
    # stored items' 1e-7 degree).
    assert w[2] - w[1] == pytest.approx(s[2] - s[1], abs=1e-9)
    assert w[2] - w[1] == pytest.approx(34.0, abs=0.01)
    # Head-on the copter flies at its 10.3 m/s airspeed: 2.3 m/s over the ground.
    assert w[3] - w[2] == pytest.approx(300.0 / 2.3 + 2.3 / 2.5, abs=0.01)
    # Climbs, hovers and the landing are as in still air.
    assert w[1] == pytest.approx(s[1], abs=1e-9)
    assert w[4] - w[3] == pytest.approx(s[4] - s[3], abs=1e-6)


def test_a_cross_wind_slows_the_leg_by_the_triangle() -> None:
    # 9 m/s from the south across an east leg: sqrt(10.3^2 - 9^2) = 5.01 m/s isotropic; the
    # sideslip exponent 0 keeps it at that.
    _, windy = fly(out_and_back(300.0), Air((0.0, 9.0), CAP_M_S, 0.0))
    w = reached(windy)
    g = math.sqrt(CAP_M_S**2 - 81.0)
    assert w[2] - w[1] == pytest.approx(300.0 / g + g / 2.5, abs=0.01)
    assert w[3] - w[2] == pytest.approx(300.0 / g + g / 2.5, abs=0.01)


def test_past_its_limit_the_copter_drifts_downwind_and_says_so_once() -> None:
    copter = Copter(ARDUPILOT, PLANE)
    copter.set_air(Air((-14.0, 0.0), CAP_M_S, 0.17))  # 14 m/s towards the west
    copter.arm()
    copter.takeoff(30.0)
    events = copter.advance(40.0)
    # Up in 14.5 s (as in still air) while blown west at 14 - 10.3 = 3.7 m/s all along.
    assert [e.kind for e in events].count(EventKind.DRIFTING) == 1
    assert copter.position_m == pytest.approx((-3.7 * 40.0, 0.0, 30.0), abs=1e-6)
    assert copter.advance(10.0) == []  # said once
    assert copter.position_m[0] == pytest.approx(-3.7 * 50.0, abs=1e-6)


def test_a_leg_it_cannot_fly_makes_no_headway() -> None:
    copter, events = fly(out_and_back(-300.0), Air((14.0, 0.0), CAP_M_S, 0.0), max_s=200.0)
    # Westward into 14 m/s: never reached, blown east instead.
    assert 2 not in reached(events)
    assert EventKind.DRIFTING in [e.kind for e in events]
    assert copter.position_m[0] > 100.0


@pytest.mark.parametrize("firmware", [Firmware.ARDUPILOT, Firmware.PX4])
@pytest.mark.parametrize("from_deg", [0.0, 90.0, 250.0])
def test_the_planners_expected_time_in_wind_agrees_with_the_simulated_flight(
    firmware: Firmware, from_deg: float
) -> None:
    # The same missions, built for a 6 m/s wind, flown by the simulated copter in it, with
    # the firmware's airspeed limit: the planner's model (corners, settling, calibrated on
    # SITL) and the simulator's (full stops, none) differ in still air by up to 5 %; the wind
    # must not widen that (measured: ArduCopter -1.9 to -2.6 %, PX4 -0.8 to -1.1 %).
    scenario = load_scenario(DATA / "small.toml")
    wind = Wind(6.0, from_deg)
    problem = scenario.problem.with_wind(wind)
    built = build_missions(robust_plan(problem), problem, scenario.frame, firmware)
    limits = autopilot(firmware).defaults
    assert limits.max_airspeed_m_s is not None
    air = Air(wind.towards_m_s, limits.max_airspeed_m_s, limits.sideslip_exponent)
    params = FlightParams.for_flavour(firmware)
    home = (scenario.frame.lat_deg, scenario.frame.lon_deg, scenario.frame.alt_amsl_m)
    plane = Tangent(*home)
    for mission, expected_s in zip(built.missions, built.expected_time_s, strict=True):
        items = [
            Item(i.seq, i.command, i.frame, i.param1, i.param2, i.param3, i.param4, i.x, i.y, i.z)
            for i in mission.items
        ]
        copter = Copter(params, plane)
        copter.set_air(air)
        copter.set_mission(items)
        copter.arm()
        if firmware is Firmware.ARDUPILOT:  # PX4 lifts off on the mission's NAV_TAKEOFF
            copter.takeoff(scenario.problem.fleet.cruise_alt_m)
        copter.start_mission()
        while copter.time_s < 5000.0 and not (copter.mission_finished and not copter.armed):
            copter.advance(1.0)
        assert copter.mission_finished and not copter.armed
        assert copter.flown_s == pytest.approx(expected_s, rel=0.05)


# --- over MAVLink: the wind estimate, as each firmware sends it ----------------------------

SPEEDUP = 50.0


@pytest.fixture
def stack() -> Iterator[ExitStack]:
    with ExitStack() as s:
        yield s


def ask_rate(link: VehicleLink, message_id: int, hz: float) -> None:
    """SET_MESSAGE_INTERVAL, as the monitor asks (telemetry/monitor.py)."""
    link.send(
        encoder.command_long_encode(
            link.sysid, 1, 511, 0, float(message_id), 1e6 / hz, 0, 0, 0, 0, 0
        )
    )


def fly_up(link: VehicleLink, firmware: Firmware) -> None:
    if firmware is Firmware.ARDUPILOT:
        send_command(link, 176, (1.0, 4.0))  # GUIDED
    send_command(link, 400, (1.0,))
    send_command(link, 22, (0, 0, 0, 0, 0, 0, 10.0))


@pytest.mark.parametrize("firmware", [Firmware.ARDUPILOT, Firmware.PX4])
def test_the_simulated_autopilot_sends_its_wind_estimate_at_the_rate_asked(
    firmware: Firmware, stack: ExitStack
) -> None:
    home = HOME
    fleet = SimFleet(
        1, home, firmware=firmware, speedup=SPEEDUP, free_ports=True, wind=Wind(8.0, 270.0)
    )
    vehicle = stack.enter_context(fleet).vehicles[0]
    link, heard = connect(stack, vehicle.gcs_url, 1)
    wait_heartbeat(link, 5.0)
    own, other = ("WIND", "WIND_COV") if firmware is Firmware.ARDUPILOT else ("WIND_COV", "WIND")
    time.sleep(0.2)
    assert heard.of(own) == []  # not asked: not sent
    ask_rate(link, 168, 2.0)
    ask_rate(link, 231, 2.0)
    assert heard.wait_for(lambda h: bool(h.of(own)), 2.0)  # on the ground, at once
    asked = time.monotonic()
    fly_up(link, firmware)
    assert vehicle.wait_until(lambda s: s.relative_alt_m > 9.9, 10.0) is not None
    time.sleep(20.0 / SPEEDUP)  # 20 simulated seconds hovering
    estimates = heard.of(own)
    assert heard.of(other) == []  # each firmware sends its own message only
    winds = [measured_wind(m) for m in estimates]
    flying = [w for w in winds if w is not None]
    # On the ground no estimate (ArduPilot 0 m/s from -180, PX4 NaN); in the air the wind,
    # from 270 deg, within the estimator's noise.
    assert winds[0] is None
    assert len(flying) >= 30
    assert statistics.mean(w.speed_m_s for w in flying) == pytest.approx(8.0, abs=0.3)
    assert statistics.mean(w.from_deg for w in flying) == pytest.approx(270.0, abs=2.0)
    assert 0.05 < statistics.stdev(w.speed_m_s for w in flying) < 0.6
    if firmware is Firmware.ARDUPILOT:
        # where it comes from, -180..180 (atan2): from the west is -90
        assert estimates[-1].direction == pytest.approx(-90.0, abs=10.0)
    else:
        # the air's velocity north and east: towards the east
        assert estimates[-1].wind_y == pytest.approx(8.0, abs=1.5)
        assert estimates[-1].wind_x == pytest.approx(0.0, abs=1.5)
    # At the rate asked: two a simulated second, against the 1 Hz HEARTBEAT.
    ratio = len(heard.of(own, asked)) / len(heard.of("HEARTBEAT", asked))
    assert ratio == pytest.approx(2.0, rel=0.15)


def test_the_sims_wind_option_takes_speed_and_direction_or_one_clear_error() -> None:
    assert parse_wind("8,270") == Wind(8.0, 270.0)
    for bad, says in [
        ("8", "expected SPEED,FROM_DEG"),
        ("8,west", "expected SPEED,FROM_DEG"),
        ("-1,270", "must be >= 0"),
        ("8,360", "must be in [0, 360)"),
        ("nan,0", "finite"),
    ]:
        with pytest.raises(InputError, match=re.escape(says)) as caught:
            parse_wind(bad)
        assert str(caught.value).startswith(f"--wind {bad!r}: ")


def test_a_gust_beyond_the_limit_is_warned_of_over_mavlink(stack: ExitStack) -> None:
    fleet = SimFleet(1, HOME, speedup=SPEEDUP, free_ports=True, wind=Wind(14.0, 90.0))
    vehicle = stack.enter_context(fleet).vehicles[0]
    link, heard = connect(stack, vehicle.gcs_url, 1)
    wait_heartbeat(link, 5.0)
    fly_up(link, Firmware.ARDUPILOT)
    assert heard.wait_for(lambda h: any("cannot hold" in m.text for m in h.of("STATUSTEXT")), 5)
    warning = next(m for m in heard.of("STATUSTEXT") if "cannot hold" in m.text)
    assert (
        warning.severity == 4 and warning.text == "Wind 14.0 m/s too strong: cannot hold position"
    )
