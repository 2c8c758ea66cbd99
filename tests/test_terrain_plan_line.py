"""`ftpgcs plan` over a DEM says the missions' least clearance (as `ftpgcs check` does, and in
plan.json); the speed-ups of the drape and the missions change nothing: the disk crossings
found for all legs at once are those of one leg at a time, and a renumbered item keeps its
other fields."""

from __future__ import annotations

import json
import math
import re
from dataclasses import fields, replace
from pathlib import Path

import numpy as np
import pytest

from ftpgcs.cli import main
from ftpgcs.items import WIRE_FIELDS, MissionItem
from ftpgcs.mission import _renumbered
from ftpgcs.planning.plan import Leg, LegKind
from ftpgcs.planning.problem import Fleet, Problem, Radio, Sensor
from ftpgcs.planning.terrain import _disk_crossings

EXAMPLE = Path(__file__).resolve().parents[1] / "missions" / "terrain" / "field.toml"
LINE = re.compile(
    r"terrain \((?P<dem>[^)]*)\): least clearance (?P<least>-?\d+\.\d) m over the ground, "
    r"23 m required \(clearance_m 20 \+ dem_error_m 3\), take-off and landing aside"
)


def test_plan_prints_the_least_clearance_that_check_finds(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["plan", str(EXAMPLE), "--out", str(out)]) == 0
    planned = LINE.search(capsys.readouterr().out)
    assert planned is not None
    files = sorted(str(p) for p in out.glob("vehicle-*.waypoints"))
    assert main(["check", str(EXAMPLE), *files]) == 0
    checked = LINE.search(capsys.readouterr().out)
    assert checked is not None

    # The same missions judged the same way: the same number, and above what is required.
    assert planned["least"] == checked["least"]
    assert float(planned["least"]) >= 23.0
    assert planned["dem"].endswith("field.tif")

    doc = json.loads((out / "plan.json").read_text())["terrain"]
    assert doc["least_clearance_m"] == pytest.approx(float(planned["least"]), abs=0.05)
    assert (doc["required_m"], doc["clearance_m"], doc["dem_error_m"]) == (23.0, 20.0, 3.0)
    assert doc["least_at"]["vehicle"] in (1, 2) and doc["least_at"]["leg"] >= 1
    # Near the example's base (a field of some kilometres).
    assert abs(doc["least_at"]["lat_deg"] - (-35.3632621)) < 0.05


def test_a_flat_plan_says_nothing_of_terrain(tmp_path, capsys):
    scenario = tmp_path / "flat.toml"
    scenario.write_text(
        'name = "flat"\n[base]\nlat = -35.3632621\nlon = 149.1652374\nalt_amsl_m = 584.0\n'
        "[radio]\nrange_m = 100.0\nbandwidth = 2.0\nref_snr_db = 80.0\npath_loss_exponent = 3.0\n"
        "[fleet]\nvehicles = 1\ncruise_alt_m = 60.0\nmin_alt_m = 10.0\n"
        "horizontal_speed_m_s = 10.0\nvertical_speed_m_s = 2.0\n"
        '[[sensors]]\nid = "a"\neast_m = 300.0\nnorth_m = 200.0\ndata = 2.0\n'
    )
    assert main(["plan", str(scenario), "--out", str(tmp_path / "out")]) == 0

    assert "terrain" not in capsys.readouterr().out
    assert "terrain" not in json.loads((tmp_path / "out" / "plan.json").read_text())


def _one_leg_at_a_time(xy: np.ndarray, r: float, leg: Leg) -> list[float]:
    """Every sensor tried against one leg: where it enters and leaves each disk."""
    (ax, ay, _), (bx, by, _) = leg.start, leg.end
    length = math.hypot(bx - ax, by - ay)
    dx, dy = (bx - ax) / length, (by - ay) / length
    out = []
    for cx, cy in xy:
        along = (cx - ax) * dx + (cy - ay) * dy
        off2 = (cx - ax) ** 2 + (cy - ay) ** 2 - along**2
        if off2 < r**2:
            half = math.sqrt(r**2 - off2)
            out += [t for t in ((along - half) / length, (along + half) / length) if 0 < t < 1]
    return sorted(out)


def test_the_crossings_of_all_legs_at_once_are_those_of_each_leg_alone():
    rng = np.random.default_rng(7)
    # A jittered 200 m grid (disks 160 m across must not overlap), 4 km a side.
    grid = np.stack(np.meshgrid(np.arange(20.0), np.arange(20.0)), axis=-1).reshape(-1, 2)
    at = (grid - 9.5) * 200.0 + rng.uniform(-15.0, 15.0, grid.shape)
    sensors = tuple(Sensor(f"s{i}", float(e), float(n), 1.0) for i, (e, n) in enumerate(at))
    problem = Problem(Radio(100.0, 2.0, 80.0, 3.0), Fleet(3, 60.0, 10.0, 10.0, 2.0), sensors)
    r = problem.full_disk_radius_m
    ends = rng.uniform(-2500.0, 2500.0, (60, 4))
    legs = [Leg(LegKind.TRANSIT, (a, b, 60.0), (c, d, 60.0), 0.0, None) for a, b, c, d in ends]
    # Short legs too, inside one disk and grazing it.
    s = problem.xy_m[0]
    legs += [
        Leg(LegKind.TRANSIT, (s[0] - 5, s[1], 60.0), (s[0] + 5, s[1], 60.0), 0.0, None),
        Leg(LegKind.TRANSIT, (s[0] - 500, s[1] + r - 1, 60.0), (s[0] + 500, s[1] + r - 1, 60.0)),
    ]

    found = _disk_crossings(problem, r, legs)

    crossed = 0
    for leg, mine in zip(legs, found, strict=True):
        assert sorted(mine) == _one_leg_at_a_time(problem.xy_m, r, leg)
        crossed += len(mine)
    assert crossed > 100  # the long legs cross many disks


def test_renumbering_an_item_keeps_every_other_field():
    values = {name: 7 + k for k, name in enumerate(WIRE_FIELDS)}
    item = MissionItem(**values)

    assert [f.name for f in fields(MissionItem)] == list(WIRE_FIELDS)
    assert _renumbered(item, 3) == replace(item, seq=3, current=0)
