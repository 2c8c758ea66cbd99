"""`ftpgcs bench web`: the web map at scale, in headless Chromium: render time and server cost.

A synthetic field of N sensors and M vehicles (each with a planned route) is served; the page
is loaded in Debian's chromium through Playwright and timed from navigation to the first
state drawn. Then the M vehicles stream for a while (a position and a record each, at the
monitor's telemetry rate) and the process's CPU time is taken over the wall time: the feed
and the server together, which is what a flight costs the ground station.
"""

from __future__ import annotations

import math
import resource
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ftpgcs.errors import InputError
from ftpgcs.formats.tracks import vehicle_colour
from ftpgcs.geodesy import LocalFrame
from ftpgcs.web.live import LiveMap
from ftpgcs.web.scene import grid, lat_lon
from ftpgcs.web.server import MapServer

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    # Without these chromium calls out to the network at start.
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
)
RENDER_TARGET_S = 3.0
CPU_TARGET = 0.10
RENDERS = 3
FIX_HZ = 4.0
"""Each vehicle's position rate (the monitor asks for GLOBAL_POSITION_INT at 4 Hz)."""


@dataclass(frozen=True)
class WebBench:
    sensors: int
    vehicles: int
    render_s: float
    """From navigation start to the first state drawn and painted, on the page's clock (the
    median of RENDERS loads)."""
    stream_s: float
    updates: int
    """Deltas the page applied while the fleet streamed."""
    cpu_fraction: float
    """Process CPU seconds (feed + server) over wall seconds while streaming."""

    def lines(self) -> list[str]:
        render_ok = "ok" if self.render_s < RENDER_TARGET_S else "OVER"
        cpu_ok = "ok" if self.cpu_fraction < CPU_TARGET else "OVER"
        return [
            f"web map: {self.sensors} sensors, {self.vehicles} vehicles in headless chromium",
            f"  render from load: {self.render_s:.2f} s (target < {RENDER_TARGET_S:g} s: "
            f"{render_ok})",
            f"  streaming {self.vehicles} vehicles at {FIX_HZ:g} Hz for {self.stream_s:.0f} s: "
            f"{self.updates} updates on the page, server {100 * self.cpu_fraction:.1f} % of a "
            f"core (target < {100 * CPU_TARGET:g} %: {cpu_ok})",
        ]


def synthetic_scene(sensors: int, vehicles: int, seed: int = 0) -> tuple[dict[str, Any], Any]:
    """A square field (side growing with the count) and routes through it, as scene.py's."""
    rng = np.random.default_rng(seed)
    side_m = 200.0 * math.sqrt(sensors)
    frame = LocalFrame(-35.363262, 149.165237, 584.0)
    xy = rng.uniform(-side_m / 2, side_m / 2, size=(sensors, 2))
    points = lat_lon(frame, [(float(e), float(n)) for e, n in xy])
    doc = {
        "title": f"bench: {sensors} sensors, {vehicles} vehicles",
        "base": [frame.lat_deg, frame.lon_deg],
        "radius_m": 40.0,
        "robust_radius_m": 37.5,
        "sensors": [[f"s{i + 1}", p[0], p[1], 10.0] for i, p in enumerate(points)],
        "vehicles": [
            {
                "vehicle": k,
                "sysid": k,
                "colour": vehicle_colour(k, vehicles),
                "route": lat_lon(
                    frame,
                    [(0.0, 0.0)]
                    + [(float(e), float(n)) for e, n in xy[rng.choice(sensors, 12)]]
                    + [(0.0, 0.0)],
                ),
                "items_total": 40,
                "expected_s": 1800.0,
                "planned_s": 1700.0,
                "sensors": [],
            }
            for k in range(1, vehicles + 1)
        ],
        "grid": grid(frame, [(0.0, 0.0), *[(float(e), float(n)) for e, n in xy]]),
    }
    return doc, frame


def _record(k: int, lat: float, lon: float, t_s: float) -> dict[str, Any]:
    return {
        "vehicle": k,
        "sysid": k,
        "heard": True,
        "mode": "AUTO",
        "armed": True,
        "phase": "transit",
        "battery_pct": 90,
        "item": 5,
        "items_done": 4,
        "items_total": 40,
        "flown_s": round(t_s, 1),
        "expected_s": 1800.0,
        "sensors_done": 0,
        "sensors_planned": 0,
        "lat": lat,
        "lon": lon,
        "alt_m": 60.0,
        "heading_deg": 90.0,
        "silent_s": 0.2,
        "lost": False,
        "landed": False,
        "at_base": False,
        "out": None,
        "target": None,
    }


def _cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_SELF)
    return usage.ru_utime + usage.ru_stime


def run_web_bench(sensors: int = 10_000, vehicles: int = 100, stream_s: float = 20.0) -> WebBench:
    """Measure in a chromium of its own; InputError when Playwright or chromium is missing."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        raise InputError("bench web needs playwright: pip install playwright") from None
    if not CHROMIUM.is_file():
        raise InputError(f"bench web needs {CHROMIUM}: apt-get install chromium")
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=str(CHROMIUM), args=list(CHROMIUM_ARGS))
        try:
            return measure(browser, sensors, vehicles, stream_s)
        finally:
            browser.close()


def _render_s(browser: Any, url: str) -> float:
    """One load: from navigation start to two animation frames after the first state was
    drawn (what was drawn is on the screen then), on the page's own clock."""
    page = browser.new_page(viewport={"width": 1400, "height": 900})
    try:
        page.goto(url)
        page.wait_for_function("() => window.ftpgcsUpdates >= 1", timeout=60_000)
        painted_ms = page.evaluate(
            "() => new Promise(r => requestAnimationFrame(() => "
            "requestAnimationFrame(() => r(performance.now()))))"
        )
        return float(painted_ms) / 1000.0
    finally:
        page.close()


def measure(browser: Any, sensors: int, vehicles: int, stream_s: float) -> WebBench:
    """The benchmark in a running Playwright ``browser`` (a test's, or run_web_bench's)."""
    doc, frame = synthetic_scene(sensors, vehicles)
    live = LiveMap(doc)
    with MapServer(live) as server:
        # The median of a few loads: on a shared machine one load can meet another's burst.
        render_s = float(np.median([_render_s(browser, server.url) for _ in range(RENDERS)]))
        page = browser.new_page(viewport={"width": 1400, "height": 900})
        try:
            page.goto(server.url)
            page.wait_for_function("() => window.ftpgcsUpdates >= 1", timeout=60_000)
            # The fleet's positions, converted before the clock starts: a monitor is handed
            # WGS84 by the vehicles, it converts nothing for the map.
            ticks = int(stream_s * FIX_HZ)
            t = np.arange(ticks)[:, None] / FIX_HZ
            k = np.arange(1, vehicles + 1)[None, :]
            angle = 2 * math.pi * k / vehicles + 0.02 * t
            east, north = 30.0 * k * np.cos(angle), 30.0 * k * np.sin(angle)
            lat, lon = frame.on_field(east, north)
            before = int(page.evaluate("() => window.ftpgcsUpdates"))
            cpu0, wall0 = _cpu_s(), time.perf_counter()
            for tick in range(ticks):
                t_s = tick / FIX_HZ
                for j in range(vehicles):
                    la, lo = round(float(lat[tick, j]), 7), round(float(lon[tick, j]), 7)
                    live.add_track_point(j + 1, la, lo, float(east[tick, j]), float(north[tick, j]))
                    live.set_vehicle(j + 1, _record(j + 1, la, lo, t_s))
                pause = wall0 + (tick + 1) / FIX_HZ - time.perf_counter()
                if pause > 0:
                    time.sleep(pause)
            wall = time.perf_counter() - wall0
            cpu = _cpu_s() - cpu0
            page.evaluate(
                "() => new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))"
            )
            updates = int(page.evaluate("() => window.ftpgcsUpdates")) - before
        finally:
            page.close()
    return WebBench(sensors, vehicles, render_s, wall, updates, cpu / wall)


__all__ = ["WebBench", "measure", "run_web_bench", "synthetic_scene"]
