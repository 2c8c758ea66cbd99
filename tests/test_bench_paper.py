"""Tests for the Section VI benchmark: random fields, and a tiny run's CSV, PNG and summary."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.distance import pdist

from ftpgcs.bench.paper import FIG7, FIGURES, METRICS, random_instance, run, summary
from ftpgcs.errors import InputError
from ftpgcs.planning.problem import Fleet, Radio

RADIO = Radio(100.0, 2.0, 80.0, 3.0)
FLEET = Fleet(1, 60.0, 10.0, 10.0, 2.0)
R_DISK_M = 80.0  # sqrt(100^2 - 60^2)


def _instance(seed: int, n: int = 80, **kwargs: object) -> np.ndarray:
    rng = np.random.default_rng(seed)
    problem = random_instance(rng, n, RADIO, FLEET, (1.0, 3.0), **kwargs)  # type: ignore[arg-type]
    return np.column_stack([problem.xy_m, problem.data])


def test_random_instance_has_n_sensors_with_disjoint_disks_in_the_field() -> None:
    rows = _instance(1)
    assert len(rows) == 80
    assert pdist(rows[:, :2]).min() >= 2 * R_DISK_M
    assert rows[:, :2].min() >= 0.0 and rows[:, :2].max() <= 2000.0
    assert rows[:, 2].min() >= 1.0 and rows[:, 2].max() <= 3.0


def test_random_instance_is_reproducible_and_depends_on_the_seed() -> None:
    np.testing.assert_array_equal(_instance(7), _instance(7))
    assert not np.array_equal(_instance(7), _instance(8))


def test_random_instance_centre_base_centres_the_field_on_the_origin() -> None:
    corner, centre = _instance(3, n=20), _instance(3, n=20, base="centre")
    np.testing.assert_allclose(centre[:, :2], corner[:, :2] - 1000.0)
    np.testing.assert_array_equal(centre[:, 2], corner[:, 2])


def test_random_instance_names_n_when_the_sensors_do_not_fit() -> None:
    # Centres 160 m apart in a 200 m square: at most four fit.
    with pytest.raises(ValueError, match="n = 10"):
        _instance(0, n=10, field_m=200.0)


def test_figure_settings_follow_section_vi() -> None:
    assert FIG7.series == (1, 3, 5, 7, 9)
    assert FIG7.xs == tuple(float(n) for n in range(20, 81, 5))
    fig8 = FIGURES[8].point((5.0, 6.0), 7.0)
    assert (fig8.sensors, fig8.horizontal_speed_m_s, fig8.vertical_speed_m_s) == (60, 15.0, 7.0)
    assert (fig8.data_range, fig8.vehicles, fig8.bandwidth) == ((5.0, 6.0), (5,), 2.0)
    fig9 = FIGURES[9].point(60.0, 20.0)
    assert math.sqrt(fig9.range_m**2 - fig9.cruise_alt_m**2) == pytest.approx(math.sqrt(1100))
    assert (fig9.sensors, fig9.vehicles, fig9.horizontal_speed_m_s) == (30, (3,), 20.0)
    fig10 = FIGURES[10].point(90.0, 1.0)
    assert (fig10.cruise_alt_m, fig10.bandwidth, fig10.data_range) == (90.0, 1.0, (5.0, 6.0))


def _rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


@pytest.fixture(scope="module")
def tiny_fig7(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("fig7")
    seen: list[tuple[int, int]] = []
    path = run(
        fig=7,
        instances=2,
        seed=11,
        jobs=1,
        out_dir=out,
        progress=lambda done, total: seen.append((done, total)),
        xs=[20],
        series=[1, 3],
    )
    assert seen == [(1, 2), (2, 2)]  # one call per field: both m share it
    return path


def test_run_writes_one_row_per_point_with_every_column(tiny_fig7: Path) -> None:
    rows = _rows(tiny_fig7)
    assert [(r["series_name"], r["series_value"], r["x_name"], r["x_value"]) for r in rows] == [
        ("m", "1", "n", "20"),
        ("m", "3", "n", "20"),
    ]
    for metric in METRICS:
        assert f"mean_{metric}" in rows[0] and f"median_{metric}" in rows[0]
    assert all(r["fig"] == "7" and r["instances"] == "2" for r in rows)


def test_run_numbers_are_consistent(tiny_fig7: Path) -> None:
    for r in _rows(tiny_fig7):
        assert float(r["mean_e_max_s"]) >= float(r["mean_e_min_s"]) > 0.0
        assert float(r["mean_plan_s"]) > 0.0
    instances = _rows(tiny_fig7.with_name("fig7_instances.csv"))
    assert len(instances) == 4
    for r in instances:
        e_max, e_min = float(r["e_max_s"]), float(r["e_min_s"])
        assert e_max >= e_min > 0.0
        # Our bound is provable, so no plan beats it.
        assert e_max / float(r["our_lb_s"]) >= 1.0 - 1e-9
        assert float(r["paper_lb_s"]) > 0.0
    # One copter: its only mission is both the longest and the shortest.
    single = [r for r in instances if r["vehicles"] == "1"]
    assert all(r["e_max_s"] == r["e_min_s"] for r in single)


def test_run_draws_a_non_empty_png(tiny_fig7: Path) -> None:
    png = tiny_fig7.with_suffix(".png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert png.stat().st_size > 1000


def test_summary_gives_a_line_per_fleet_size(tiny_fig7: Path) -> None:
    text = summary(tiny_fig7)
    assert text.startswith("Fig. 7")
    assert "m = 1: E_max / paper LB" in text and "m = 3: E_max / paper LB" in text
    assert "< 3" in text


def test_run_does_not_depend_on_jobs(tiny_fig7: Path, tmp_path: Path) -> None:
    path = run(fig=7, instances=2, seed=11, jobs=2, out_dir=tmp_path, xs=[20], series=[1, 3])
    timing = {"mean_plan_s", "median_plan_s"}
    strip = [{k: v for k, v in r.items() if k not in timing} for r in _rows(path)]
    assert strip == [{k: v for k, v in r.items() if k not in timing} for r in _rows(tiny_fig7)]


def test_run_other_figures_plot_one_series_per_value(tmp_path: Path) -> None:
    path = run(fig=8, instances=1, seed=3, jobs=1, out_dir=tmp_path, xs=[7], series=[(5.0, 6.0)])
    (row,) = _rows(path)
    assert (row["series_name"], row["series_value"], row["x_name"]) == ("V_range", "5-6", "v_h_m_s")
    assert float(row["mean_e_max_over_our_lb"]) >= 1.0 - 1e-9
    assert path.with_suffix(".png").stat().st_size > 1000
    assert "V in [5, 6] MB" in summary(path)


def test_run_rejects_an_unknown_figure(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="fig"):
        run(fig=6, instances=1, seed=0, jobs=1, out_dir=tmp_path)
