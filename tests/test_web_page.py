"""The web map in a real browser (Playwright driving Debian's chromium): what the page shows of
a plan and a flight fed by a monitor, waited on through the page's update counter.

Outside CI the tests skip, naming what is missing, where Playwright or /usr/bin/chromium is
not installed; with CI=true they run (and fail without them). Each saves a screenshot under
``$FTPGCS_ARTIFACTS`` (default: pytest's temporary directory, artifacts/).
"""

from __future__ import annotations

import io
import json
import os
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace
from typing import Any
from urllib.parse import urlsplit

import pytest

from ftpgcs.link.transport import Message
from ftpgcs.telemetry.events import FleetSnapshot, ReplanEvent
from ftpgcs.telemetry.monitor import Monitor
from ftpgcs.telemetry.planned import PlannedFleet
from ftpgcs.telemetry.session import watch
from ftpgcs.web.bench import CHROMIUM, CHROMIUM_ARGS, measure, synthetic_scene
from ftpgcs.web.live import LiveMap
from ftpgcs.web.server import MapServer
from tests.test_telemetry import (
    FakeClock,
    _merged,
    _targets,
    ardu,  # noqa: F401  (a fixture)
    ardu_dir,  # noqa: F401  (a fixture)
    flight,
)


def _missing() -> str | None:
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "playwright is not installed (pip install playwright)"
    if not CHROMIUM.is_file():
        return f"{CHROMIUM} is missing (apt-get install chromium)"
    return None


@pytest.fixture(scope="module")
def browser(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Any]:
    missing = _missing()
    if missing is not None:
        if os.environ.get("CI") == "true":
            pytest.fail(f"CI must run the browser tests: {missing}")
        pytest.skip(missing)
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        # A fresh profile each run: launch() makes a temporary user-data-dir of its own.
        chromium = p.chromium.launch(executable_path=str(CHROMIUM), args=list(CHROMIUM_ARGS))
        yield chromium
        chromium.close()


@pytest.fixture
def artifacts(tmp_path_factory: pytest.TempPathFactory) -> Path:
    given = os.environ.get("FTPGCS_ARTIFACTS")
    path = Path(given) if given else tmp_path_factory.getbasetemp() / "artifacts"
    path.mkdir(parents=True, exist_ok=True)
    return path


@dataclass
class Watched:
    """A page open on a map server, with what it asked for and what went wrong in it.

    Waits are functions, not expressions: Playwright polls an expression with eval, which the
    page's Content-Security-Policy (rightly) forbids.
    """

    page: Any
    origin: str
    requests: list[str] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)

    def updates(self) -> int:
        return int(self.page.evaluate("window.ftpgcsUpdates"))

    def wait_past(self, count: int) -> None:
        """Until the page has applied more than ``count`` updates from the server."""
        self.page.wait_for_function(f"() => window.ftpgcsUpdates > {count}", timeout=15_000)

    def wait_clock(self, t_s: float) -> None:
        """Until the page shows the monitor's round at ``t_s`` (whole seconds, < 1 h)."""
        whole = round(t_s)
        shown = f"T+{whole // 60:02d}:{whole % 60:02d}"
        self.page.wait_for_function(
            f"() => document.getElementById('clock').textContent === '{shown}'", timeout=15_000
        )

    def close(self, artifacts: Path, name: str) -> None:
        """Screenshot and close it: before its server goes (else the page's stream, trying
        again, logs a refused connection)."""
        self.page.screenshot(path=str(artifacts / f"{name}.png"))
        self.page.close()

    def text(self, selector: str) -> str:
        return str(self.page.locator(selector).inner_text())


@pytest.fixture
def open_page(browser: Any, artifacts: Path, request: pytest.FixtureRequest) -> Iterator[Any]:
    """open_page(server) -> Watched; at the end: a screenshot, no outside request, no JS error."""
    opened: list[Watched] = []
    context = browser.new_context(viewport={"width": 1400, "height": 860})

    def open_(server: MapServer) -> Watched:
        page = context.new_page()
        origin = f"http://{server.host}:{server.port}/"
        watched = Watched(page, origin)
        page.on("request", lambda r: watched.requests.append(r.url))
        page.on("pageerror", lambda e: watched.errors.append(str(e)))
        page.on("console", lambda m: watched.errors.append(m.text) if m.type == "error" else None)
        page.goto(server.url)
        watched.wait_past(0)  # the snapshot is drawn
        opened.append(watched)
        return watched

    yield open_
    for k, watched in enumerate(opened):
        if not watched.page.is_closed():
            name = re.sub(r"\W+", "_", request.node.name)
            watched.page.screenshot(path=str(artifacts / f"{name}-{k}.png"))
    context.close()
    for watched in opened:
        outside = [u for u in watched.requests if not u.startswith(watched.origin)]
        assert outside == [], f"requests outside the server: {outside}"
        assert watched.errors == [], f"JavaScript errors: {watched.errors}"


class Flight:
    """A monitor of ``plan`` with the web map subscribed, fed a synthetic flight on a fake
    clock: ``to(t)`` hands it every message up to ``t`` and publishes the round's snapshot."""

    def __init__(
        self,
        plan: PlannedFleet,
        tmp: Path,
        stream: list[tuple[float, Message]],
        plan_dir: Path | None = None,
    ):
        self.live = LiveMap()
        self.clock = FakeClock()
        self.log_dir = tmp / "log"
        self.monitor: Monitor = watch(
            plan,
            _targets(plan),
            self.log_dir,
            plan_dir=plan_dir,
            clock=self.clock,
            wall_clock=lambda: 1.7e9 + self.clock.t,
            sleep=self._sleep,
            out=io.StringIO(),
            web=self.live,
        )
        self.pending = list(stream)

    def to(self, t: float) -> None:
        while self.pending and self.pending[0][0] <= t:
            at, message = self.pending.pop(0)
            self.clock.t = at
            self.monitor.handle(message)
        self.clock.t = t
        self.monitor.publisher.publish(FleetSnapshot(t, tuple(self.monitor.snapshots())))

    def _sleep(self, seconds: float) -> None:
        self.clock.t += seconds
        while self.pending and self.pending[0][0] <= self.clock.t:
            self.monitor.handle(self.pending.pop(0)[1])

    def run_out(self) -> None:
        """The rest of the flight through the monitor's own loop (landings, its end)."""
        assert self.monitor.run(timeout_s=10_000, view=False).exit_code == 0


def _both(plan: PlannedFleet) -> list[tuple[float, Message]]:
    return _merged(flight(plan, 1), flight(plan, 2))


def test_the_page_draws_the_plan_then_the_flight(
    ardu: PlannedFleet,  # noqa: F811
    tmp_path: Path,
    open_page: Any,
) -> None:
    fly = Flight(ardu, tmp_path, _both(ardu))
    with MapServer(fly.live) as server:
        page = open_page(server)
        n = ardu.problem.n
        assert page.page.locator("path.sensor-disk").count() == n
        assert page.page.locator("path.robust-disk").count() == n  # planned with 2.5 m
        assert page.page.locator("path.route-current").count() == 2
        assert page.page.locator("#vehicles tbody tr").count() == 2
        assert page.text("#sensors-total") == str(n) and page.text("#sensors-collected") == "0"
        first = ardu.problem.sensors[ardu.vehicles[0].sensors[0]].id
        disk = page.page.locator(f'path.sensor-disk[data-sensor="{first}"]')
        assert disk.get_attribute("data-fraction") == "0.000"
        disk.hover(force=True)
        page.page.wait_for_selector(".leaflet-tooltip")
        assert page.text(".leaflet-tooltip").startswith(f"{first}: 0.0 of ")

        seen = page.updates()
        fly.to(120.0)
        page.wait_clock(120.0)
        assert page.updates() > seen
        rec = fly.live.snapshot()["vehicles"]["1"]
        row = page.page.locator('#vehicles tr[data-vehicle="1"]')
        assert row.locator(".mode").inner_text() == rec["mode"] == "AUTO"
        assert row.locator(".armed").inner_text() == "armed"
        icon = page.page.locator('.vehicle-icon[data-vehicle="1"]')
        assert float(icon.get_attribute("data-lat")) == pytest.approx(rec["lat"], abs=1e-7)
        assert float(icon.get_attribute("data-lon")) == pytest.approx(rec["lon"], abs=1e-7)
        assert icon.get_attribute("data-mode") == "AUTO"
        assert page.page.locator("path.track").count() == 2
        assert page.page.locator("path.target").count() == 2
        assert "vehicle 1 took off" in page.text("#events")

        seen = page.updates()
        fly.run_out()
        page.page.wait_for_selector("#events li.end", timeout=15_000)  # the monitor's end
        assert page.updates() > seen
        assert page.text("#sensors-collected") == str(n)
        assert disk.get_attribute("data-fraction") == "1.000"
        assert page.text("#vehicles-landed") == "2"
        assert "vehicle 2 landed at the base" in page.text("#events")
        assert "watch ended: 4 of 4 sensors collected" in page.text("#events")


def test_a_silent_vehicle_is_greyed_with_when_it_was_last_heard(
    ardu: PlannedFleet,  # noqa: F811
    tmp_path: Path,
    open_page: Any,
) -> None:
    # Vehicle 2 says nothing after 60 s; vehicle 1 flies on.
    stream = [(t, m) for t, m in _both(ardu) if m.get_srcSystem() == 1 or t <= 60.0]
    fly = Flight(ardu, tmp_path, stream)
    with MapServer(fly.live) as server:
        page = open_page(server)
        fly.to(62.0)
        page.wait_clock(62.0)
        assert page.page.locator("#vehicles tr.silent").count() == 0
        fly.to(68.0)
        page.wait_clock(68.0)
        page.page.wait_for_selector('#vehicles tr.silent[data-vehicle="2"]', timeout=15_000)
        row2 = page.page.locator('#vehicles tr[data-vehicle="2"]')
        assert row2.locator(".status").inner_text() == "last heard 8 s ago"
        assert "silent" in (
            page.page.locator('.vehicle-icon[data-vehicle="2"]').get_attribute("class") or ""
        )
        row1 = page.page.locator('#vehicles tr[data-vehicle="1"]')
        assert "silent" not in (row1.get_attribute("class") or "")
        assert "silent" not in (
            page.page.locator('.vehicle-icon[data-vehicle="1"]').get_attribute("class") or ""
        )


def test_a_replan_is_logged_and_its_routes_drawn_over_the_faded_old_ones(
    ardu: PlannedFleet,  # noqa: F811
    tmp_path: Path,
    open_page: Any,
) -> None:
    fly = Flight(ardu, tmp_path, _both(ardu))
    lost_sensors = tuple(ardu.problem.sensors[i].id for i in ardu.vehicles[1].sensors)
    new_track = ((300.0, 0.0), (200.0, 400.0), (0.0, 0.0))
    with MapServer(fly.live) as server:
        page = open_page(server)
        fly.to(90.0)
        seen = page.updates()
        fly.monitor.publisher.publish(
            ReplanEvent(
                at_s=90.0,
                at_wall_s=1.7e9,
                lost=(2,),
                reasons=("silent",),
                lost_at_m=((100.0, 100.0),),
                seconds=1.5,
                moved=((1, lost_sensors),),
                routes=((1, lost_sensors),),
                expected_s=((1, 400.0),),
                tracks_m=((1, new_track),),
            )
        )
        page.page.wait_for_selector("#events li.replan", timeout=15_000)
        assert page.updates() > seen
        text = page.text("#events li.replan")
        assert "re-plan: vehicle 2 (silent) out of the mission" in text
        assert f"vehicle 1 takes over {', '.join(lost_sensors)}" in text
        assert text.startswith("T+01:30")
        old = page.page.locator('path.route-old[data-vehicle="1"]')
        new = page.page.locator('path.route-current[data-vehicle="1"]')
        assert old.count() == 1 and new.count() == 1
        assert page.page.locator('path.route-current[data-vehicle="2"]').count() == 1
        # The new route is drawn through the re-plan's points (three: a path of 3 vertices).
        assert new.get_attribute("d").count("L") == 2


def test_two_browsers_watch_at_once_and_a_late_one_gets_the_whole_state(
    ardu: PlannedFleet,  # noqa: F811
    tmp_path: Path,
    open_page: Any,
) -> None:
    fly = Flight(ardu, tmp_path, _both(ardu))
    with MapServer(fly.live) as server:
        early = open_page(server)
        seen = early.updates()
        fly.to(150.0)
        early.wait_clock(150.0)
        assert early.updates() > seen
        late = open_page(server)
        late.wait_clock(150.0)
        for page in (early, late):
            page.page.wait_for_function(
                "() => document.querySelectorAll('#events li.takeoff').length === 2", timeout=15_000
            )
            assert page.page.locator('#vehicles tr[data-vehicle="1"] .mode').inner_text() == "AUTO"
        # The same drawing: the late page got in its snapshot what the early one got in deltas.
        tracks = [
            [p.page.locator("path.track").nth(k).get_attribute("d") for k in (0, 1)]
            for p in (early, late)
        ]
        assert tracks[0] == tracks[1] and all(d and d.count("L") >= 2 for d in tracks[0])
        assert early.text("#vehicles") == late.text("#vehicles")


class Child:
    """An ftpgcs command in a child process: its web map's URL read from what it prints."""

    def __init__(self, out: Path, *argv: str) -> None:
        self.out = out
        self.process = subprocess.Popen(
            [sys.executable, "-m", "ftpgcs", *argv],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
        )
        self.lines: list[str] = []
        self.url: queue.Queue[str] = queue.Queue()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.process.stdout is not None
        for line in self.process.stdout:
            self.lines.append(line)
            found = re.match(r"web map: (http://\S+) \(read-only\)", line)
            if found:
                self.url.put(found.group(1))

    def server(self) -> Any:
        """Enough of a MapServer for ``open_page``: host, port and url."""
        url = self.url.get(timeout=120)
        parts = urlsplit(url)
        return SimpleNamespace(host=parts.hostname, port=parts.port, url=url)

    def said(self, text: str, timeout_s: float = 120.0) -> bool:
        """Whether it prints a line with ``text`` within ``timeout_s`` (polled every 0.2 s:
        a child's output has no event to wait on)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if any(text in line for line in self.lines):
                return True
            if self.process.poll() is not None:
                return any(text in line for line in self.lines)
            time.sleep(0.2)
        return False

    def stop(self) -> int:
        """Ctrl-C (it lingers with the final state until then); its exit status."""
        self.process.send_signal(signal.SIGINT)
        try:
            return self.process.wait(timeout=30)
        finally:
            if self.process.poll() is None:
                self.process.kill()
            self._reader.join(timeout=5)


@pytest.fixture
def demo(tmp_path: Path) -> Iterator[Any]:
    """demo(*options) -> Child: ``ftpgcs demo --web`` lingering 300 s (until ``stop``)."""
    started: list[Child] = []

    def start(*extra: str) -> Child:
        out = tmp_path / "demo"
        argv = ["demo", "--out", str(out), "--web", "--web-linger", "300", *extra]
        started.append(Child(out, *argv))
        return started[-1]

    yield start
    for d in started:
        if d.process.poll() is None:
            d.process.kill()
            d.process.wait()


FLIGHT_S = 240_000  # ms: the demo flies some 45 s at 20x on this machine; room for a slow one


@pytest.mark.slow
def test_demo_web_ends_with_every_sensor_collected_and_five_landed(
    demo: Any, open_page: Any, artifacts: Path
) -> None:
    run = demo()
    page = open_page(run.server())
    page.page.wait_for_selector("#events li.end", timeout=FLIGHT_S)
    summary = json.loads((run.out / "flight" / "summary.json").read_text())
    # The map says what the monitor's summary says; the demo's own check is that it is all.
    assert page.text("#sensors-collected") == str(len(summary["collected"]))
    assert summary["missing"] == [], "the demo itself left sensors uncollected"
    assert page.text("#sensors-total") == "30" and page.text("#sensors-collected") == "30"
    assert page.text("#vehicles-total") == "5" and page.text("#vehicles-landed") == "5"
    assert page.page.locator("path.sensor-disk").count() == 30
    assert page.page.locator('path.sensor-disk[data-fraction="1.000"]').count() == 30
    assert page.page.locator("#events li.takeoff").count() == 5
    assert page.page.locator("#events li.landed").count() == 5
    assert "30 of 30 sensors collected, 5 of 5 vehicles landed" in page.text("#events li.end")
    # After the report it lingers, saying so; Ctrl-C ends it, and the flight's status stays.
    assert run.said("stays up 300 s with the final state (--web-linger; Ctrl-C ends it)")
    page.close(artifacts, "demo-web-end")
    assert run.stop() == 0
    assert run.said("web map: stopped", timeout_s=5)

    # ftpgcs view of the demo's log directory replays it: the same end, and its beginning.
    replay = Child(run.out, "view", str(run.out / "flight"))
    try:
        again = open_page(replay.server())
        assert again.text("#sensors-collected") == "30" and again.text("#vehicles-landed") == "5"
        assert again.page.locator("#events li.landed").count() == 5
        seen = again.updates()
        again.page.locator("#slider").fill("0")
        again.wait_past(seen)
        assert again.text("#sensors-collected") == "0" and again.text("#vehicles-landed") == "0"
        again.close(artifacts, "demo-web-replay-start")
    finally:
        assert replay.stop() == 0


@pytest.mark.slow
def test_demo_web_shows_the_replan_when_a_vehicle_is_lost(
    demo: Any, open_page: Any, artifacts: Path
) -> None:
    run = demo("--lose-vehicle", "2", "--after", "120")
    page = open_page(run.server())
    page.page.wait_for_selector("#events li.end", timeout=FLIGHT_S)
    replan = page.text("#events li.replan")
    assert "re-plan: vehicle 2" in replan and "out of the mission" in replan
    assert "takes over" in replan
    assert page.page.locator("#events li.lost").count() == 1
    assert page.page.locator("path.route-old").count() >= 2  # the lost one's and a taker's
    assert page.page.locator("path.route-current").count() >= 5
    assert page.text("#vehicles-landed") == "4"
    assert page.page.locator('#vehicles tr.silent[data-vehicle="2"]').count() == 1
    assert run.said("stays up 300 s")
    page.close(artifacts, "demo-web-replan")
    run.stop()


def test_view_of_a_plan_directory_shows_the_plan_before_flight(
    ardu: PlannedFleet,  # noqa: F811
    ardu_dir: Path,  # noqa: F811
    open_page: Any,
    tmp_path: Path,
    artifacts: Path,
) -> None:
    run = Child(tmp_path, "view", str(ardu_dir))
    try:
        page = open_page(run.server())
        assert page.page.locator("path.sensor-disk").count() == ardu.problem.n
        assert page.page.locator("path.route-current").count() == 2
        assert page.page.locator(".vehicle-icon").count() == 0  # nothing flies yet
        assert page.page.locator('#vehicles tr[data-vehicle="2"] .status').inner_text() == (
            "not heard"
        )
        assert page.page.locator("#replay").is_hidden()
        page.close(artifacts, "view-plan")
    finally:
        assert run.stop() == 0
    assert any("the plan in" in line and "4 sensors, 2 vehicles" in line for line in run.lines)


def test_view_of_a_log_directory_replays_the_flight(
    ardu: PlannedFleet,  # noqa: F811
    ardu_dir: Path,  # noqa: F811
    open_page: Any,
    tmp_path: Path,
    artifacts: Path,
) -> None:
    fly = Flight(ardu, tmp_path, _both(ardu), plan_dir=ardu_dir)
    fly.run_out()
    run = Child(tmp_path, "view", str(fly.log_dir))
    try:
        page = open_page(run.server())
        # The outcome first: the flight's end.
        assert page.page.locator("#replay").is_visible()
        assert page.text("#sensors-collected") == "4" and page.text("#vehicles-landed") == "2"
        assert "watch ended: 4 of 4 sensors collected" in page.text("#events")
        end_s = float(page.page.locator("#slider").get_attribute("max"))
        assert end_s > 300
        seen = page.updates()
        page.page.locator("#slider").fill("100")
        page.wait_past(seen)
        assert page.text("#clock").startswith("T+01:40 of ")
        assert page.text("#vehicles-landed") == "0"
        assert page.page.locator('#vehicles tr[data-vehicle="1"] .armed').inner_text() == "armed"
        assert page.page.locator("#events li.landed").count() == 0
        early = int(page.text("#sensors-collected"))
        assert early < 4
        # Played at 50x from shortly before the end: both land again.
        page.page.locator("#slider").fill(str(end_s - 60))
        page.page.locator("#speed").select_option("50")
        page.page.locator("#play").click()
        page.page.wait_for_function(
            "() => document.getElementById('vehicles-landed').textContent === '2'", timeout=15_000
        )
        assert page.page.locator("#events li.landed").count() == 2
        page.close(artifacts, "view-replay")
    finally:
        assert run.stop() == 0


def test_a_large_field_is_drawn_on_canvases_with_one_tooltip(open_page: Any) -> None:
    """Past 1,500 sensors and 20 vehicles the disks and routes are canvas-drawn: no SVG path
    each, the counts and the hover still right, and no JavaScript error."""
    doc, _ = synthetic_scene(2000, 30)
    live = LiveMap(doc)
    with MapServer(live) as server:
        page = open_page(server)
        assert page.text("#sensors-total") == "2000" and page.text("#vehicles-total") == "30"
        assert page.page.locator("path.sensor-disk").count() == 0
        assert page.page.locator("path.route").count() == 0
        assert page.page.locator(".leaflet-overlay-pane canvas").count() == 2
        assert page.page.locator("#vehicles tbody tr").count() == 30
        seen = page.updates()
        live.set_fractions([1.0] * 1000 + [0.0] * 1000)
        page.wait_past(seen)
        assert page.text("#sensors-collected") == "1000"
        # Hover the first sensor's centre: the one tooltip names it.
        _, lat, lon, _ = doc["sensors"][0]
        x, y = page.page.evaluate(
            "([lat, lon]) => { const m = document.querySelector('#map').getBoundingClientRect();"
            " const p = window.ftpgcsMap.latLngToContainerPoint([lat, lon]);"
            " return [m.left + p.x, m.top + p.y]; }",
            [lat, lon],
        )
        page.page.mouse.move(x, y)
        page.page.wait_for_selector(".leaflet-tooltip", timeout=15_000)
        assert page.text(".leaflet-tooltip").startswith("s1: 10.0 of 10 collected (100 %)")


def test_bench_web_measures_render_time_and_server_cost(browser: Any) -> None:
    result = measure(browser, sensors=300, vehicles=5, stream_s=2.0)
    assert 0.05 < result.render_s < 30
    assert result.updates >= 4  # 8 rounds of 5 vehicles, merged into at most 10 a second
    assert 0.0 < result.cpu_fraction < 1.0
    lines = result.lines()
    assert lines[0] == "web map: 300 sensors, 5 vehicles in headless chromium"
    assert "target < 3 s" in lines[1] and "target < 10 %" in lines[2]
