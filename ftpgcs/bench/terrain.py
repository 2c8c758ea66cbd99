"""`ftpgcs bench terrain`: what a DEM costs in planning time, and what a flat plan loses on hills.

Two measurements (issue 21):

- Time: seeded fields of N sensors (a jittered 200 m grid, so 170 m or more apart) on
  rolling hills, written as a GeoTIFF in UTM (30 m pixels) and a scenario with [terrain];
  the same field without it, flat, with the h0 the DEM imposes (clearance_m + dem_error_m),
  so that the planners get the same problem. Each is timed as `ftpgcs plan` (the whole
  command, a process of its own, writing its files) and as the planner alone (``solve.plan`` on
  ``mission.planning_problem``), CPU seconds, the median of ``repeats`` runs. Target: a DEM
  adds under TARGET_EXTRA of the flat field's time.
- Loss: seeded small fields on steep hills (up to about 100 m above and below the base, as in
  missions/terrain/), planned as if flat (no [terrain]), and the missions judged on the DEM
  as `ftpgcs check` does: sensors not collected (in 3-D, with line of sight) and legs that
  come closer to the ground than the clearance.
"""

from __future__ import annotations

import math
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ftpgcs.autopilots import autopilot
from ftpgcs.bench.suite import SUITE_BASE
from ftpgcs.mission import Firmware, mission_clearances, planning_problem, robust_check
from ftpgcs.mission import scenario_missions as build_for
from ftpgcs.planning.solve import DEFAULT_ALGORITHM, plan
from ftpgcs.scenario import load_scenario

TARGET_EXTRA = 0.20
"""A DEM may add at most this fraction of the flat field's planning time."""
SIZES = (1_000, 10_000)
REPEATS = 3
SPACING_M = 200.0
PIXEL_M = 30.0
CLEARANCE_M, DEM_ERROR_M = 20.0, 3.0
LOSS_FIELDS = 6
LOSS_SENSORS = 16


@dataclass(frozen=True)
class TimeRow:
    sensors: int
    vehicles: int
    flat_command_s: float
    dem_command_s: float
    flat_planner_s: float
    dem_planner_s: float

    @property
    def command_extra(self) -> float:
        return self.dem_command_s / self.flat_command_s - 1.0

    @property
    def planner_extra(self) -> float:
        return self.dem_planner_s / self.flat_planner_s - 1.0


@dataclass(frozen=True)
class LossRow:
    seed: int
    sensors: int
    lost: int
    """Sensors the flat plan's missions do not collect on the real ground."""
    legs: int
    too_low: int
    """Legs closer to the ground than clearance_m + dem_error_m (or into it)."""
    least_clearance_m: float


def _hills(rng: np.random.Generator, half_m: float, count: int, tall_m: float) -> np.ndarray:
    """(count, 4) hills: east, north, height (negative: a valley), width."""
    return np.column_stack(
        [
            rng.uniform(-half_m, half_m, count),
            rng.uniform(-half_m, half_m, count),
            rng.uniform(-tall_m, tall_m, count),
            rng.uniform(250.0, 700.0, count),
        ]
    )


def _ground_m(hills: np.ndarray, east: np.ndarray, north: np.ndarray) -> np.ndarray:
    z = np.zeros(np.broadcast(east, north).shape)
    for e0, n0, height, width in hills:
        z += height * np.exp(-((east - e0) ** 2 + (north - n0) ** 2) / (2 * width**2))
    return z


def write_field(
    directory: Path, sensors: int, vehicles: int, seed: int, tall_m: float, spacing_m: float
) -> tuple[Path, Path]:
    """A seeded field: field.tif (UTM zone 55S) and two scenarios, with [terrain] and flat
    (the same sensors and the same h0). Returns (terrain scenario, flat scenario)."""
    import rasterio
    from affine import Affine
    from pyproj import Transformer

    rng = np.random.default_rng(seed)
    side = math.ceil(math.sqrt(sensors))
    half_m = 0.5 * side * spacing_m
    hills = _hills(rng, half_m, max(6, round(side * side * spacing_m**2 / 1.0e6)), tall_m)
    k = np.arange(sensors)
    east = (k % side - (side - 1) / 2) * spacing_m + rng.uniform(-15.0, 15.0, sensors)
    north = (k // side - (side - 1) / 2) * spacing_m + rng.uniform(-15.0, 15.0, sensors)
    base = SUITE_BASE
    base_alt_m = base.alt_amsl_m + float(_ground_m(hills, np.zeros(1), np.zeros(1))[0])
    # The raster: a UTM grid a disk and two pixels wider than the field all round.
    to_utm = Transformer.from_crs("EPSG:4326", "EPSG:32755", always_xy=True)
    x0, y0 = to_utm.transform(base.lon_deg, base.lat_deg)
    reach = half_m + 150.0 + 2 * PIXEL_M
    cols = rows = math.ceil(2 * reach / PIXEL_M)
    left, top = x0 - reach, y0 + reach
    xs = left + (np.arange(cols) + 0.5) * PIXEL_M
    ys = top - (np.arange(rows) + 0.5) * PIXEL_M
    xx, yy = np.meshgrid(xs, ys)
    local = f"+proj=aeqd +lat_0={base.lat_deg} +lon_0={base.lon_deg} +ellps=WGS84 +units=m"
    e, n = Transformer.from_crs("EPSG:32755", local, always_xy=True).transform(xx, yy)
    z = (base.alt_amsl_m + _ground_m(hills, e, n)).astype("float32")
    profile = {
        "driver": "GTiff", "height": rows, "width": cols, "count": 1, "dtype": "float32",
        "crs": "EPSG:32755", "transform": Affine(PIXEL_M, 0.0, left, 0.0, -PIXEL_M, top),
        "nodata": -9999.0, "compress": "deflate",
    }  # fmt: skip
    with rasterio.open(directory / "field.tif", "w", **profile) as dem:
        dem.write(z, 1)
    data = rng.uniform(1.0, 3.0, sensors)
    rows_csv = "".join(f"s{i},{east[i]:.2f},{north[i]:.2f},{data[i]:.3f}\n" for i in range(sensors))
    (directory / "sensors.csv").write_text("id,east_m,north_m,data\n" + rows_csv)
    head = (
        f'name = "terrain-{sensors}-{seed}"\nsensors_file = "sensors.csv"\n'
        f"[base]\nlat = {base.lat_deg}\n"
        f"lon = {base.lon_deg}\nalt_amsl_m = {base_alt_m:.3f}\n"
        "[radio]\nrange_m = 100.0\nbandwidth = 2.0\nref_snr_db = 80.0\npath_loss_exponent = 3.0\n"
        f"[fleet]\nvehicles = {vehicles}\ncruise_alt_m = 60.0\n"
        f"min_alt_m = {CLEARANCE_M + DEM_ERROR_M}\n"
        "horizontal_speed_m_s = 10.0\nvertical_speed_m_s = 2.0\n"
    )
    terrain = (
        f'[terrain]\ndem = "field.tif"\nclearance_m = {CLEARANCE_M}\ndem_error_m = {DEM_ERROR_M}\n'
    )
    with_dem, flat = directory / "terrain.toml", directory / "flat.toml"
    with_dem.write_text(head + terrain)
    flat.write_text(head)
    return with_dem, flat


def _command_s(scenario: Path, out: Path) -> float:
    """CPU seconds of `ftpgcs plan SCENARIO --out OUT`, run as a user runs it (imports and
    all), from the kernel's count for children."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    run = subprocess.run(
        [sys.executable, "-m", "ftpgcs", "plan", str(scenario), "--out", str(out)],
        capture_output=True,
        text=True,
        check=False,
    )
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if run.returncode != 0:
        raise RuntimeError(f"ftpgcs plan {scenario} exited {run.returncode}: {run.stderr}")
    return (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def _planner_s(scenario: Path) -> float:
    loaded = load_scenario(scenario)
    problem = planning_problem(loaded, Firmware.ARDUPILOT)
    start = time.process_time()
    plan(problem, DEFAULT_ALGORITHM)
    return time.process_time() - start


def time_rows(
    sizes: Sequence[int] = SIZES,
    repeats: int = REPEATS,
    seed: int = 2024,
    progress: Callable[[str], None] = lambda line: None,
) -> list[TimeRow]:
    out = []
    for n in sizes:
        vehicles = max(10, n // 100)
        with tempfile.TemporaryDirectory(prefix="ftpgcs-bench-terrain-") as tmp:
            folder = Path(tmp)
            with_dem, flat = write_field(folder, n, vehicles, seed, 45.0, SPACING_M)
            times: dict[str, list[float]] = {k: [] for k in ("fc", "dc", "fp", "dp")}
            for r in range(repeats):
                times["fc"].append(_command_s(flat, folder / f"flat-{r}"))
                times["dc"].append(_command_s(with_dem, folder / f"dem-{r}"))
                times["fp"].append(_planner_s(flat))
                times["dp"].append(_planner_s(with_dem))
                progress(
                    f"{n} sensors, run {r + 1}/{repeats}: command {times['fc'][-1]:.1f} s flat, "
                    f"{times['dc'][-1]:.1f} s with the DEM; planner {times['fp'][-1]:.1f} / "
                    f"{times['dp'][-1]:.1f} s"
                )
        med = {k: statistics.median(v) for k, v in times.items()}
        out.append(TimeRow(n, vehicles, med["fc"], med["dc"], med["fp"], med["dp"]))
    return out


def loss_rows(
    fields: int = LOSS_FIELDS,
    sensors: int = LOSS_SENSORS,
    seed: int = 2024,
    progress: Callable[[str], None] = lambda line: None,
) -> list[LossRow]:
    """Flat plans of seeded steep fields, judged on their DEM."""
    out = []
    firmware = Firmware.ARDUPILOT
    for s in range(seed, seed + fields):
        with tempfile.TemporaryDirectory(prefix="ftpgcs-bench-terrain-") as tmp:
            with_dem, flat = write_field(Path(tmp), sensors, 2, s, 120.0, 400.0)
            real, assumed = load_scenario(with_dem), load_scenario(flat)
            missions = build_for(
                assumed, plan(planning_problem(assumed, firmware), DEFAULT_ALGORITHM), firmware
            ).missions
            terrain = real.terrain
            assert terrain is not None
            params = autopilot(firmware).params(dict(real.autopilot))
            judged = robust_check(missions, real.frame, real.problem, params)
            lows = mission_clearances(missions, real.frame, real.problem, terrain)
            gaps = [low.clearance_m for low, _ in lows]
            too_low = sum(1 for g in gaps if not g >= terrain.margin_m - 0.01)
            row = LossRow(s, sensors, len(judged.short), len(gaps), too_low, min(gaps))
            progress(
                f"field {s}: {row.lost} of {sensors} sensors lost, {too_low} of {len(gaps)} "
                f"legs too low (least {row.least_clearance_m:.1f} m)"
            )
            out.append(row)
    return out


def format_times(rows: Sequence[TimeRow]) -> str:
    lines = [
        "sensors  vehicles  command flat / DEM (s)  extra   planner flat / DEM (s)  extra",
    ]
    for r in rows:
        lines.append(
            f"{r.sensors:7d}  {r.vehicles:8d}  {r.flat_command_s:10.1f} / {r.dem_command_s:6.1f}"
            f"  {r.command_extra:+6.1%}  {r.flat_planner_s:10.1f} / {r.dem_planner_s:6.1f}"
            f"  {r.planner_extra:+6.1%}"
        )
    worst = max((r.command_extra for r in rows), default=0.0)
    verdict = "met" if worst < TARGET_EXTRA else "NOT met"
    lines.append(f"target: a DEM adds under {TARGET_EXTRA:.0%} to the command: {verdict}")
    return "\n".join(lines)


def format_losses(rows: Sequence[LossRow]) -> str:
    lines = ["seed  sensors  lost  legs too low  least clearance (m)"]
    for r in rows:
        lines.append(
            f"{r.seed:4d}  {r.sensors:7d}  {r.lost:4d}  {r.too_low:4d} of {r.legs:4d}"
            f"  {r.least_clearance_m:19.1f}"
        )
    lost = sum(r.lost for r in rows)
    total = sum(r.sensors for r in rows)
    low = sum(r.too_low for r in rows)
    legs = sum(r.legs for r in rows)
    lines.append(f"flat plans judged on the ground: {lost} of {total} sensors lost, {low} of "
                 f"{legs} legs too low")  # fmt: skip
    return "\n".join(lines)
