"""Line of sight over a DEM: a sensor behind a ridge gives no data to a copter that cannot
see it, in the evaluator, in the missions built and in `ftpgcs check`."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from ftpgcs.cli import main
from ftpgcs.planning.evaluate import evaluate
from ftpgcs.planning.plan import Leg, LegKind
from ftpgcs.scenario import load_scenario
from tests.test_terrain import planned, scenario_file, write_dem

SENSOR = ("behind", 1000.0, 0.0)


def near_ridge(east: np.ndarray, north: np.ndarray) -> np.ndarray:
    """A 45 m ridge running north-south 40 m west of the sensor, 19 m wide at half height;
    flat ground elsewhere (the sensor's own ground is the base's)."""
    return np.asarray(45.0 * np.exp(-((east - 960.0) ** 2) / (2 * 8.0**2)) + 0 * north)


@pytest.fixture
def ridge_field(tmp_path: Path) -> Path:
    write_dem(tmp_path / "field.tif", near_ridge, pixel_m=5.0, box_m=(-300, -300, 1400, 300))
    return scenario_file(tmp_path, sensors=[SENSOR])


def test_the_ridge_hides_the_sensor_from_the_far_side_only(ridge_field):
    terrain = load_scenario(ridge_field).terrain
    assert terrain is not None
    sensor = np.array([[1000.0, 0.0, 0.0]] * 4)
    # 60 m up: from 930 m east the line passes the crest 34 m up, under its 45 m; from 950 m
    # it passes 48 m up; straight above and on the open side the view is clear.
    copters = np.array([[930.0, 0.0, 60.0], [950.0, 0.0, 60.0], [1000, 0, 60], [1060, 0, 60]])
    assert terrain.visible(copters, sensor).tolist() == [False, True, True, True]
    flat_sensor = np.array([[200.0, 0.0, 0.0], [1000.0, 0.0, 0.0]])
    assert terrain.may_hide(flat_sensor, 80.0, 10.0).tolist() == [False, True]


def test_the_evaluator_counts_data_only_where_the_copter_sees_the_sensor(ridge_field):
    problem = load_scenario(ridge_field).problem
    blind = replace(problem, sight=None)

    def data(a: float, b: float, p=problem) -> float:
        leg = Leg(LegKind.TRANSIT, (a, 0.0, 60.0), (b, 0.0, 60.0), 0.0, None)
        return float(evaluate(p, [[leg]]).collected[0, 0])

    # Across the disk's western edge, behind the ridge: nothing is seen.
    assert data(921.0, 940.0, blind) > 0.5
    assert data(921.0, 940.0) == 0.0
    # Across the open eastern side: every bit, as without the ridge.
    assert data(1000.0, 1079.0) == pytest.approx(data(1000.0, 1079.0, blind), rel=1e-12)
    # The whole crossing: the hidden stretch lost, no more.
    lost = data(921.0, 1079.0, blind) - data(921.0, 1079.0)
    assert data(921.0, 940.0, blind) < lost < data(921.0, 950.0, blind)


def test_missions_over_the_ridge_collect_what_they_see_and_check_agrees(
    ridge_field, tmp_path, capsys
):
    scenario, result, missions = planned(ridge_field)
    assert missions.robust.all_collected  # judged with the line of sight
    terrain = scenario.terrain
    # The planner stops at the disk's edge nearest the base, behind the ridge; the drape
    # moves the stop to where the copter sees the sensor.
    first = next(leg.end for leg in result.vehicles[0].legs if leg.kind == "hover")
    assert first[0] < 946.0
    turn = max((leg.end for leg in missions.legs[0]), key=lambda p: p[0])
    assert turn[0] > 946.0
    assert terrain.visible(np.array([turn]), np.array([[1000.0, 0.0, 0.0]]))[0]
    out = tmp_path / "plan"
    assert main(["plan", str(ridge_field), "--out", str(out)]) == 0
    capsys.readouterr()
    files = sorted(str(p) for p in out.glob("vehicle-*.waypoints"))
    assert main(["check", str(ridge_field), *files]) == 0
    assert "all 1 sensors' data collected" in capsys.readouterr().out
