"""Mission items per firmware, and the files read by pymavlink and MAVSDK as we wrote them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ftpgcs.autopilots import autopilot
from ftpgcs.errors import InputError
from ftpgcs.formats.qgcplan import qgc_plan_text, read_qgc_plan, write_qgc_plan
from ftpgcs.formats.waypoints import read_waypoints, waypoints_text, write_waypoints
from ftpgcs.mission import (
    POSITIONAL,
    Firmware,
    MavCmd,
    MavFrame,
    build_missions,
    deg_e7,
    fly_missions,
    mission_legs,
)
from ftpgcs.planning.plan import LegKind
from ftpgcs.planning.problem import Problem, Sensor
from ftpgcs.scenario import Scenario, load_scenario
from tests.conftest import robust_plan
from tests.peers import (
    MAV_AUTOPILOT_ARDUPILOTMEGA,
    mavsdk_qgc_plan,
    mavsdk_waypoints,
    pymavlink_waypoints,
)

DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def small() -> Scenario:
    return load_scenario(DATA / "small.toml")


@pytest.fixture(scope="module")
def heavy(small: Scenario) -> Scenario:
    """The small field with 200 times the data: the copters dive and hover."""
    p = small.problem
    sensors = tuple(Sensor(s.id, s.east_m, s.north_m, s.data * 200) for s in p.sensors)
    return Scenario("heavy", small.base, Problem(p.radio, p.fleet, sensors), small.frame)


@pytest.mark.parametrize("firmware", list(Firmware))
@pytest.mark.parametrize("which", ["small", "heavy"])
def test_missions_as_written_collect_everything_in_plan_time(request, which, firmware) -> None:
    scenario: Scenario = request.getfixturevalue(which)
    p = scenario.problem
    fp = robust_plan(p)
    fleet_missions = build_missions(fp, p, scenario.frame, firmware)
    result = fleet_missions.evaluation
    assert result.all_collected and result.violations == ()
    for vehicle, mission_s in zip(fp.vehicles, fleet_missions.mission_time_s, strict=True):
        # Rounding hovers up (whole seconds on ArduCopter, tenths on PX4) only adds time. On
        # PX4 the hovers are also sized for its 3 m/s climb (the mission cannot slow it to
        # the plan's 2 m/s), which gathers less on the way up: the hover makes up for it.
        hovers = sum(1 for leg in vehicle.legs if leg.kind is LegKind.HOVER)
        # A corner cut by the acceptance radius (2 m) flies up to 2 x 2 m less inside a
        # disk: at most that much flight time, at the hover's rate or better, is made up.
        high_cut = hovers * 2 * 2.0 / p.fleet.horizontal_speed_m_s
        # A hover that must be a stop is at least the firmware's shortest held hover (1 s on
        # ArduCopter; 1.5 s on PX4, which flies through shorter ones).
        high = vehicle.predicted_time_s + hovers * autopilot(firmware).min_hover_s
        if firmware is Firmware.PX4:
            climbs = sum(leg.vertical_m for leg in vehicle.legs if leg.kind is LegKind.CLIMB)
            high += climbs / p.fleet.vertical_speed_m_s
        assert vehicle.predicted_time_s - 0.05 <= mission_s <= high + high_cut


def test_ardupilot_items_follow_the_field_notes(heavy: Scenario) -> None:
    p = heavy.problem
    missions = build_missions(robust_plan(p), p, heavy.frame, Firmware.ARDUPILOT).missions
    h = p.fleet.cruise_alt_m
    for mission in missions:
        items = mission.items
        assert [i.seq for i in items] == list(range(len(items)))
        home = items[0]
        assert (home.frame, home.command, home.current) == (MavFrame.GLOBAL, MavCmd.NAV_WAYPOINT, 1)
        assert home.z == pytest.approx(heavy.base.alt_amsl_m)
        speeds = [(i.param1, i.param2) for i in items if i.command == MavCmd.DO_CHANGE_SPEED]
        assert speeds == [(1, 10.0), (2, 2.0), (3, 2.0)]
        takeoff = next(i for i in items if i.command == MavCmd.NAV_TAKEOFF)
        land = items[-1]
        assert land.command == MavCmd.NAV_LAND
        base = (deg_e7(heavy.base.lat_deg), deg_e7(heavy.base.lon_deg))
        assert (takeoff.x, takeoff.y) == base and (land.x, land.y) == base
        assert takeoff.z == pytest.approx(h)
        for i in items[1:]:
            if i.command in POSITIONAL:
                assert (i.x, i.y) != (0, 0), "lat = lon = 0 means 'here' to ArduCopter"
                assert i.frame == MavFrame.GLOBAL_RELATIVE_ALT
                if i.command != MavCmd.NAV_LAND:
                    assert i.z > 0, "altitude 0 means 'keep altitude' to ArduCopter"
        for k, i in enumerate(items):
            if i.command == MavCmd.NAV_LOITER_TIME:
                assert i.param1 == int(i.param1) >= 1  # whole seconds, as ArduCopter stores them
                if i.z < h - 1e-3:
                    dive, climb = items[k - 1], items[k + 1]
                    above = items[k - 2]
                    # Straight down from the cruise waypoint above, and straight back up.
                    assert (above.x, above.y, above.z) == (i.x, i.y, pytest.approx(h))
                    assert (dive.command, dive.x, dive.y, dive.z) == (16, i.x, i.y, i.z)
                    assert (climb.command, climb.x, climb.y) == (16, i.x, i.y)
                    assert climb.z == pytest.approx(h)


def test_px4_has_no_home_item_and_only_a_ground_speed(heavy: Scenario) -> None:
    p = heavy.problem
    missions = build_missions(robust_plan(p), p, heavy.frame, Firmware.PX4).missions
    for mission in missions:
        assert mission.items[0].command == MavCmd.DO_CHANGE_SPEED
        assert [i.param1 for i in mission.items if i.command == MavCmd.DO_CHANGE_SPEED] == [1]
        assert not any(i.is_home for i in mission.items)


def test_no_dives_where_the_hover_is_at_cruise_altitude(small: Scenario) -> None:
    p = small.problem
    for mission in build_missions(robust_plan(p), p, small.frame, Firmware.ARDUPILOT).missions:
        flying = [i for i in mission.items if i.command in (16, 19) and not i.is_home]
        assert all(i.z == pytest.approx(60.0) for i in flying)


def test_waypoints_file_is_the_strict_form(small: Scenario, tmp_path: Path) -> None:
    p = small.problem
    mission = build_missions(robust_plan(p), p, small.frame).missions[0]
    path = tmp_path / "v.waypoints"
    write_waypoints(path, mission)
    raw = path.read_bytes()
    assert b"\r" not in raw and raw.endswith(b"\n") and b"\n\n" not in raw
    lines = raw.decode().split("\n")[:-1]
    assert lines[0] == "QGC WPL 110"
    for line in lines[1:]:
        fields = line.split("\t")
        assert len(fields) == 12 and " " not in line and not line.startswith("#")
        for coordinate in fields[8:10]:
            assert len(coordinate.split(".")[1]) >= 7
    assert lines[1].split("\t")[:4] == ["0", "1", "0", "16"]  # line 0 = home


@pytest.mark.parametrize("firmware", list(Firmware))
def test_real_parsers_read_our_waypoints_as_written(heavy: Scenario, tmp_path, firmware) -> None:
    p = heavy.problem
    for mission in build_missions(robust_plan(p), p, heavy.frame, firmware).missions:
        path = tmp_path / f"vehicle-{mission.vehicle}.waypoints"
        write_waypoints(path, mission)
        ours = [mission.home_item, *mission.flight_items]
        for peer in (mavsdk_waypoints(path), pymavlink_waypoints(path)):
            assert len(peer) == len(ours)
            for k, (got, want) in enumerate(zip(peer, ours, strict=True)):
                assert got.seq == k
                assert (got.frame, got.command, got.autocontinue) == (
                    want.frame,
                    want.command,
                    want.autocontinue,
                )
                assert (got.x, got.y) == (want.x, want.y)
                assert got.z == pytest.approx(want.z, abs=1e-4)
                assert got.params == pytest.approx(
                    (want.param1, want.param2, want.param3, want.param4), abs=1e-6
                )


def test_mavsdk_for_an_ardupilot_target_adds_its_second_home(small: Scenario, tmp_path) -> None:
    # The field notes' warning, checked: MAVSDK's WPL importer prepends a copy of line 0.
    p = small.problem
    mission = build_missions(robust_plan(p), p, small.frame).missions[0]
    path = tmp_path / "v.waypoints"
    write_waypoints(path, mission)
    peer = mavsdk_waypoints(path, MAV_AUTOPILOT_ARDUPILOTMEGA)
    assert len(peer) == len(mission.items) + 1
    assert (
        (peer[0].x, peer[0].y) == (peer[1].x, peer[1].y) == (mission.items[0].x, mission.items[0].y)
    )


@pytest.mark.parametrize("firmware", list(Firmware))
def test_mavsdk_reads_our_plan_files_as_written(heavy: Scenario, tmp_path, firmware) -> None:
    p = heavy.problem
    for mission in build_missions(robust_plan(p), p, heavy.frame, firmware).missions:
        path = tmp_path / f"vehicle-{mission.vehicle}.plan"
        write_qgc_plan(path, mission)
        peer = mavsdk_qgc_plan(path)
        ours = mission.flight_items
        assert len(peer) == len(ours)
        for got, want in zip(peer, ours, strict=True):
            assert (got.frame, got.command, got.x, got.y) == (
                want.frame,
                want.command,
                want.x,
                want.y,
            )
            assert got.z == pytest.approx(want.z, abs=1e-4)
            assert got.params[0] == pytest.approx(want.param1, abs=1e-6)


@pytest.mark.parametrize("firmware", list(Firmware))
def test_files_read_back_pass_the_evaluator(heavy: Scenario, tmp_path, firmware) -> None:
    p = heavy.problem
    built = build_missions(robust_plan(p), p, heavy.frame, firmware)
    from_waypoints, from_plan = [], []
    for mission in built.missions:
        wp = tmp_path / f"vehicle-{mission.vehicle}.waypoints"
        qp = tmp_path / f"vehicle-{mission.vehicle}.plan"
        write_waypoints(wp, mission)
        write_qgc_plan(qp, mission)
        from_waypoints.append(read_waypoints(wp, firmware, mission.vehicle))
        from_plan.append(read_qgc_plan(qp, mission.vehicle))
        assert from_waypoints[-1].items == mission.items
        assert from_plan[-1].items == mission.items
    for missions in (from_waypoints, from_plan):
        result = fly_missions(missions, heavy.frame, p)
        assert result.all_collected and result.violations == ()
        assert result.vehicle_time_s == pytest.approx(built.mission_time_s, abs=1e-6)
        # No diagonal legs inside any data-collection area: every leg is level or vertical.
        for mission in missions:
            for leg in mission_legs(mission, heavy.frame, p).legs:
                assert leg.horizontal_m < 1e-3 or leg.vertical_m < 1e-3


def test_a_hover_shorter_than_a_second_becomes_one_on_ardupilot(small: Scenario) -> None:
    p = small.problem
    fp = robust_plan(p)
    planned = [leg.hover_s for v in fp.vehicles for leg in v.legs if leg.kind is LegKind.HOVER]
    assert planned and all(0 < s < 1 for s in planned if s > 0)
    missions = build_missions(fp, p, small.frame, Firmware.ARDUPILOT).missions
    loiters = [i.param1 for m in missions for i in m.items if i.command == MavCmd.NAV_LOITER_TIME]
    assert loiters and set(loiters) == {1.0}


def test_bad_waypoints_files_are_refused_with_the_line(tmp_path: Path) -> None:
    cases = {
        "QGC WPL 100\n": "line 1",
        "QGC WPL 110\n0 1 0 16 0 0 0 0 1 2 3 1\n": "line 2: expected 12 tab-separated",
        "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\tx\t2\t3\t1\n": "line 2",
        "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t95\t2\t3\t1\n": "out of range",
        "QGC WPL 110\n": "no home",
    }
    for text, expected in cases.items():
        path = tmp_path / "bad.waypoints"
        path.write_text(text)
        with pytest.raises(InputError, match=expected):
            read_waypoints(path, Firmware.ARDUPILOT)


def test_bad_plan_files_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "bad.plan"
    for text, expected in [
        ("{", "not JSON"),
        ('{"fileType": "Fence"}', "not a QGroundControl plan"),
        ('{"fileType": "Plan", "mission": {}}', "malformed"),
    ]:
        path.write_text(text)
        with pytest.raises(InputError, match=expected):
            read_qgc_plan(path)


def test_lat_lon_round_to_the_nearest_1e7_degree() -> None:
    assert deg_e7(-35.36326249) == -353632625
    assert deg_e7(12.00000004) == 120000000
    values = np.random.default_rng(1).uniform(-180, 180, 1000)
    assert all(abs(deg_e7(v) / 1e7 - v) <= 0.5e-7 + 1e-12 for v in values)


def test_mission_files_are_golden(small: Scenario) -> None:
    p = small.problem
    missions = build_missions(robust_plan(p), p, small.frame, Firmware.ARDUPILOT).missions
    for mission in missions:
        for suffix, text in (
            ("waypoints", waypoints_text(mission)),
            ("plan", qgc_plan_text(mission)),
        ):
            golden = DATA / "golden" / f"small-vehicle-{mission.vehicle}.{suffix}"
            assert text == golden.read_text(), (
                f"{golden.name} differs; if the change is intended, regenerate with "
                "python -m tests.make_golden"
            )


def test_positions_converted_together_are_those_converted_one_by_one() -> None:
    # mission_legs converts a mission's waypoints in one go: the legs, hovers and times it
    # gives must be the ones the conversion of each point alone would give, to the last bit.
    from ftpgcs.geodesy import LocalFrame

    rng = np.random.default_rng(7)
    lat = np.round((-35.36 + rng.uniform(-0.05, 0.05, 500)) * 1e7) / 1e7
    lon = np.round((149.16 + rng.uniform(-0.05, 0.05, 500)) * 1e7) / 1e7
    points = list(zip(lat.tolist(), lon.tolist(), strict=True))
    points.append(points[3])  # a point twice, as a hover after its waypoint
    together = LocalFrame(-35.363262, 149.165237, 584.0).field_points_to_local(points)
    alone = LocalFrame(-35.363262, 149.165237, 584.0)
    assert together == [alone.to_local(p[0], p[1]) for p in points]
    assert all(type(c) is float for point in together for c in point)
