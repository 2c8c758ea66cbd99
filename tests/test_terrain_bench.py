"""`ftpgcs bench terrain` as a user runs it: its seeded fields, its tables, its bad options."""

from __future__ import annotations

import numpy as np

from ftpgcs.bench import terrain
from ftpgcs.cli import main
from ftpgcs.scenario import load_scenario


def test_a_seeded_field_is_the_same_sensors_with_and_without_its_dem(tmp_path):
    with_dem, flat = terrain.write_field(tmp_path, 50, 3, 7, 45.0, 200.0)
    hilly, level = load_scenario(with_dem), load_scenario(flat)
    assert hilly.terrain is not None and level.terrain is None
    assert [s.id for s in hilly.problem.sensors] == [s.id for s in level.problem.sensors]
    assert np.allclose(hilly.problem.xy_m, level.problem.xy_m)
    grounds = hilly.problem.ground_m
    assert grounds is not None and np.ptp(grounds) > 20.0
    # Both fly the same h0: the clearance the DEM imposes, so the planners' problems match.
    assert level.problem.fleet.min_alt_m == hilly.terrain.margin_m == 23.0
    # A 200 m grid, jittered by 15 m: neighbours stay 170 m or more apart.
    nearest, _ = hilly.problem.sensor_tree.query(hilly.problem.xy_m, k=2)
    assert nearest[:, 1].min() >= 170.0


def test_bench_terrain_prints_the_loss_and_the_time_tables(capsys):
    assert main(["bench", "terrain", "--sizes", "30", "--repeats", "1", "--fields", "1"]) == 0
    out = capsys.readouterr().out
    # Seed 2024's steep field planned flat: most sensors below or above the copter's
    # cylinders, and legs into the hills (as measured: 13 of 16, 8 legs).
    assert "flat plans judged on the ground: 13 of 16 sensors lost, 8 of 18 legs too low" in out
    assert "target: a DEM adds under 20% to the command: " in out
    row = next(line for line in out.splitlines() if line.strip().startswith("30 "))
    assert "%" in row


def test_bad_sizes_are_one_error(capsys):
    assert main(["bench", "terrain", "--sizes", "many"]) == 2
    assert "--sizes 'many'" in capsys.readouterr().err
    assert main(["bench", "terrain", "--sizes", "0"]) == 2
