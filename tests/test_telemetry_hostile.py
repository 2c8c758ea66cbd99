"""The monitor on hostile ground: killed mid-flight, a log directory it cannot use, a disk that
fills in flight, a link that goes silent and comes back (or never does).

Flights are our simulated copters (``ftpgcs sim``, or SimFleet in this process) at 20x, or the
synthetic streams of test_telemetry on a fake clock; every process started here is stopped.
"""

from __future__ import annotations

import csv
import io
import json
import os
import re
import shutil
import signal
import socket
import struct
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from ftpgcs.cli import main as cli_main
from ftpgcs.formats.waypoints import read_waypoints
from ftpgcs.link.fleet import FleetLinks, fleet_targets, upload_fleet
from ftpgcs.link.transport import Message, mavlink
from ftpgcs.mission import Firmware
from ftpgcs.sim.fleet import SimFleet, free_udp_port
from ftpgcs.telemetry.events import clock_text
from ftpgcs.telemetry.logs import CSV_COLUMNS, FLUSH_EVERY_S
from ftpgcs.telemetry.monitor import Monitor
from ftpgcs.telemetry.plan_dir import load_plan
from ftpgcs.telemetry.planned import PlannedFleet
from ftpgcs.telemetry.session import watch
from ftpgcs.telemetry.state import VehicleState
from ftpgcs.telemetry.view import render
from tests.test_telemetry import URL, FakeClock, _merged, _targets, flight

ROOT = Path(__file__).resolve().parents[1]
SMALL = ROOT / "tests" / "data" / "small.toml"
HOME = "-35.363262,149.165237,584"
SPEEDUP = 20.0
WALL0 = 1_752_000_000.0
"""The wall clock of the fake-clock monitors at their t = 0."""


def ftpgcs(*args: str) -> list[str]:
    return [sys.executable, "-m", "ftpgcs", *args]


@pytest.fixture(scope="module")
def plan_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("plan")
    assert cli_main(["plan", str(SMALL), "--out", str(out), "--algorithm", "ftpm"]) == 0
    return out


@pytest.fixture(scope="module")
def plan(plan_dir: Path) -> PlannedFleet:
    return load_plan(plan_dir)


# --- SIGKILL mid-flight ------------------------------------------------------------------------


@pytest.fixture
def sim_urls(tmp_path: Path) -> Iterator[list[str]]:
    """`ftpgcs sim` with two copters, as a user starts it; where the ground station reaches them."""
    ports = [free_udp_port() for _ in range(2)]
    listen = [part for p in ports for part in ("--listen", f"udpin:127.0.0.1:{p}")]
    args = ftpgcs("sim", "--vehicles", "2", f"--home={HOME}", "--speedup", str(SPEEDUP), *listen)
    with (tmp_path / "sim.txt").open("w") as out:
        sim = subprocess.Popen(args, cwd=ROOT, stdout=out, stderr=subprocess.STDOUT)
        try:
            deadline = time.monotonic() + 30.0
            while "Ctrl-C to stop" not in (tmp_path / "sim.txt").read_text():
                assert sim.poll() is None and time.monotonic() < deadline, (
                    "ftpgcs sim did not start"
                )
                time.sleep(0.1)
            yield [f"udpout:127.0.0.1:{p}" for p in ports]
        finally:
            sim.terminate()
            try:
                sim.wait(timeout=10.0)
            except subprocess.TimeoutExpired:
                sim.kill()
                sim.wait()


def _complete_lines(path: Path) -> tuple[list[str], bytes]:
    """The newline-ended lines of a log, and what follows the last one (a torn line, or b"")."""
    data = path.read_bytes()
    whole, _, torn = data.rpartition(b"\n")
    return whole.decode("utf-8").split("\n") if whole else [], torn


def _airborne_rows(log_dir: Path) -> int:
    """Rows of the fewest in the air among the vehicles' CSV logs, while they are written."""
    counts = []
    for k in (1, 2):
        path = log_dir / f"vehicle-{k}.csv"
        lines = _complete_lines(path)[0] if path.exists() else []
        counts.append(sum(1 for row in csv.reader(lines[1:]) if len(row) > 12 and row[12] == "1"))
    return min(counts)


def _tlog_records(path: Path) -> tuple[list[tuple[float, Message]], int]:
    """Every complete record of a .tlog (8-byte big-endian microseconds, then one MAVLink
    packet), decoded; and the bytes of a torn last record (0 if none). Decoding raises on a
    corrupt record."""
    data = path.read_bytes()
    mav = mavlink.MAVLink(None)
    records, at = [], 0
    while at < len(data):
        head = data[at + 8 : at + 11]
        if len(head) < 3:
            break
        if head[0] == 0xFD:  # MAVLink 2: 10 header bytes, payload, CRC, 13 if signed
            size = 12 + head[1] + (13 if head[2] & 1 else 0)
        else:
            assert head[0] == 0xFE, f"no MAVLink packet at byte {at + 8}"
            size = 8 + head[1]
        if at + 8 + size > len(data):
            break
        (stamp_us,) = struct.unpack(">Q", data[at : at + 8])
        records.append((stamp_us / 1e6, mav.decode(bytearray(data[at + 8 : at + 8 + size]))))
        at += 8 + size
    return records, len(data) - at


def test_sigkill_mid_flight_leaves_every_log_readable_up_to_about_a_second_before(
    sim_urls: list[str], tmp_path: Path
) -> None:
    log = tmp_path / "log"
    uploads = [part for url in sim_urls for part in ("--upload", url)]
    args = ftpgcs("plan", str(SMALL), "--out", str(tmp_path / "plan"), "--algorithm", "ftpm")
    args += [*uploads, "--start", "--watch", "--log", str(log)]
    with (tmp_path / "watch.txt").open("w") as out:
        watch = subprocess.Popen(args, cwd=ROOT, stdout=out, stderr=subprocess.STDOUT)
        try:
            deadline = time.monotonic() + 90.0
            while _airborne_rows(log) < 100:  # both in the air for a while (25 s simulated)
                assert watch.poll() is None, (tmp_path / "watch.txt").read_text()[-2000:]
                assert time.monotonic() < deadline, "the fleet did not take off"
                time.sleep(0.2)
            time.sleep(1.3)  # between two flushes
            killed_at = time.time()
            watch.send_signal(signal.SIGKILL)
            watch.wait(timeout=10.0)
        finally:
            if watch.poll() is None:
                watch.kill()
                watch.wait()
    assert watch.returncode == -signal.SIGKILL
    # What was heard up to a flush before the kill (plus a monitor tick, and some slack for a
    # loaded machine) is on disk.
    recent = killed_at - (FLUSH_EVERY_S + 1.0)

    for k in (1, 2):
        lines, torn = _complete_lines(log / f"vehicle-{k}.csv")
        rows = list(csv.reader(lines))
        assert tuple(rows[0]) == CSV_COLUMNS
        for row in rows[1:]:
            assert len(row) == len(CSV_COLUMNS), row
            floats = [float(row[i]) for i in (0, 1, 2, 3, 4, 5)]
            assert all(map(lambda x: x == x, floats))
        last = dict(zip(CSV_COLUMNS, rows[-1], strict=True))
        assert recent <= float(last["wall_s"]) <= killed_at
        assert (last["armed"], last["in_air"]) == ("1", "1")
        assert b"\n" not in torn

        lines, torn = _complete_lines(log / f"vehicle-{k}.jsonl")
        messages = [json.loads(line) for line in lines]
        assert {m["sysid"] for m in messages} == {k}
        assert "GLOBAL_POSITION_INT" in {m["type"] for m in messages}
        assert recent <= messages[-1]["wall_s"] <= killed_at

    records, torn_bytes = _tlog_records(log / "telemetry.tlog")
    stamps = [t for t, _ in records]
    assert stamps == sorted(stamps) and recent <= stamps[-1] <= killed_at
    assert {m.get_srcSystem() for _, m in records} >= {1, 2}
    assert torn_bytes < 300  # at most one record cut short
    assert not (log / "summary.json").exists()

    report = subprocess.run(
        ftpgcs("report", str(log)), cwd=ROOT, capture_output=True, text=True, timeout=120
    )
    assert report.returncode in (0, 1), report.stderr  # read as a log, not refused as bad input
    assert "the log ends mid-flight (vehicle 1, 2 in the air" in report.stdout
    assert "the monitor did not end it (no summary.json: killed" in report.stdout
    assert (log / "report.png").is_file()


# --- A log directory it cannot use: refused before anything is sent ------------------------------


@pytest.fixture
def vehicle_port() -> Iterator[socket.socket]:
    """Where the vehicles would be: a UDP port that records whether anything was sent to it."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        sock.settimeout(0.5)
        yield sock


def _heard_nothing(sock: socket.socket) -> bool:
    try:
        sock.recv(4096)
    except TimeoutError:
        return True
    return False


def _unwritable(tmp_path: Path) -> Path:
    if os.geteuid() == 0:
        return Path("/sys/ftpgcs-log")  # root writes anywhere but in sysfs
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    return locked / "log"


def test_an_unwritable_log_dir_is_refused_before_any_upload(
    plan_dir: Path, vehicle_port: socket.socket, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = _unwritable(tmp_path)
    url = f"udpout:127.0.0.1:{vehicle_port.getsockname()[1]}"
    args = ["plan", str(SMALL), "--out", str(tmp_path / "out"), "--upload", url, "--start"]
    assert cli_main([*args, "--watch", "--log", str(log)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"ftpgcs: error: --log {log}: cannot write in ")
    assert _heard_nothing(vehicle_port)

    assert cli_main(["monitor", "--plan", str(plan_dir), url, "--log", str(log)]) == 2
    assert f"--log {log}: cannot write in " in capsys.readouterr().err
    assert _heard_nothing(vehicle_port)
    assert not log.exists()


def test_a_nearly_full_disk_is_refused_saying_how_much_the_flight_needs(
    vehicle_port: socket.socket,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    usage = shutil.disk_usage(tmp_path)
    monkeypatch.setattr(shutil, "disk_usage", lambda _: usage._replace(free=2_000_000))
    log = tmp_path / "log"
    url = f"udpout:127.0.0.1:{vehicle_port.getsockname()[1]}"
    args = ["plan", str(SMALL), "--out", str(tmp_path / "out"), "--upload", url, "--start"]
    assert cli_main([*args, "--watch", "--log", str(log)]) == 2
    err = capsys.readouterr().err
    # 2 vehicles, the longest expected mission about 410 s: 5 MB + 10 kB/s x 2 x 410 s.
    need = re.search(
        rf"--log {log}: 2\.0 MB free on its disk, the flight's logs need about "
        r"([\d.]+) MB",
        err,
    )
    assert need is not None, err
    assert 12.0 < float(need.group(1)) < 15.0
    assert _heard_nothing(vehicle_port) and not log.exists()


# --- A full disk in flight ---------------------------------------------------------------------


def _looping(
    plan: PlannedFleet,
    plan_dir: Path,
    log_dir: Path,
    stream: list[tuple[float, Message]],
    at: dict[float, object] | None = None,
) -> tuple[Monitor, FakeClock, io.StringIO]:
    """A monitor whose sleep advances a fake clock, first calls what ``at`` holds for that
    time, then hands over what the vehicles sent meanwhile."""
    clock, out, pending = FakeClock(), io.StringIO(), list(stream)
    hooks = dict(at or {})
    monitors: list[Monitor] = []

    def sleep(seconds: float) -> None:
        clock.t += seconds
        for when in [w for w in hooks if w <= clock.t]:
            hooks.pop(when)()  # type: ignore[operator]
        while pending and pending[0][0] <= clock.t:
            monitors[0].handle(pending.pop(0)[1], URL)

    monitor = watch(
        plan,
        _targets(plan),
        log_dir,
        plan_dir=plan_dir,
        clock=clock,
        wall_clock=lambda: WALL0 + clock.t,
        sleep=sleep,
        out=out,
    )
    monitors.append(monitor)
    return monitor, clock, out


def test_a_disk_that_fills_in_flight_stops_the_logs_and_the_monitor_follows_to_the_ground(
    plan: PlannedFleet, plan_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "log"
    tlog = log / "telemetry.tlog"

    def disk_full() -> None:  # on Linux every write to /dev/full fails with ENOSPC
        tlog.unlink()
        tlog.symlink_to("/dev/full")

    stream = _merged(flight(plan, 1), flight(plan, 2))
    monitor, clock, out = _looping(plan, plan_dir, log, stream, at={100.0: disk_full})
    summary = monitor.run(timeout_s=10_000, view=True)
    text = out.getvalue()

    assert summary.all_landed and summary.exit_code == 0  # the flight went well
    failure = summary.log_failure
    assert failure is not None and failure.disk_full and failure.file == "telemetry.tlog"
    assert 100.0 <= failure.at_s <= 100.0 + FLUSH_EVERY_S + 0.5
    at = clock_text(failure.at_wall_s)
    assert text.count("warning: logging stopped") == 1
    assert f"warning: logging stopped: disk full at {at} (telemetry.tlog: No space left on" in text
    unlogged = clock.t - failure.at_s
    assert f"log incomplete: disk full at {at}, {unlogged:.0f} s not logged" in text
    assert unlogged > 200
    # Followed on screen after the logs stopped, down to the ground.
    after = text.split("warning: logging stopped")[1]
    assert "vehicle 1: AUTO disarmed" in after and "every vehicle has landed" in after

    for k in (1, 2):  # every log ends at the failure, not before
        rows = list(csv.DictReader((log / f"vehicle-{k}.csv").open()))
        assert failure.at_s - FLUSH_EVERY_S - 0.5 <= float(rows[-1]["mono_s"]) <= failure.at_s
    saved = json.loads((log / "summary.json").read_text())
    assert saved["log_failure"]["disk_full"] is True and saved["all_landed"] is True

    assert cli_main(["report", str(log)]) in (0, 1)
    report = capsys.readouterr().out
    assert "the log ends mid-flight (vehicle 1, 2 in the air" in report
    assert f"logging stopped early: disk full at {at} (No space left on device)" in report


# --- A link that goes silent ------------------------------------------------------------------


def test_a_vehicle_silent_for_30_s_is_shown_lost_then_picked_up_and_the_gap_is_reported(
    plan: PlannedFleet, plan_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "log"
    quiet = [e for e in flight(plan, 2) if not 100.0 <= e[0] < 130.0]
    tables: list[str] = []
    monitors: list[Monitor] = []

    def table() -> None:
        tables.append(render(monitors[0].snapshots(), plan, now_s=112.0))

    stream = _merged(flight(plan, 1), quiet)
    monitor, _, out = _looping(plan, plan_dir, log, stream, at={112.0: table})
    monitors.append(monitor)
    summary = monitor.run(timeout_s=10_000, view=True)
    text = out.getvalue()

    # On screen: lost, with how long, while silent; then heard again and shown as before.
    row = next(line for line in tables[0].splitlines() if line.startswith("2 "))
    assert "lost 12 s (transit)" in row
    lost = [int(s) for s in re.findall(r"vehicle 2 lost (\d+) s, last heard: AUTO armed", text)]
    assert lost and 5 <= lost[0] <= 6 and max(lost) >= 20  # from the first tick past 5 s
    assert "vehicle 2 heard again after 30 s lost" in text
    back = text.split("vehicle 2 heard again after 30 s lost")[1]
    assert "vehicle 2: AUTO armed" in back and "vehicle 2 lost" not in back
    assert not any("vehicle 1 lost" in line for line in text.splitlines())

    # It landed: the flight ended well, and the summary names the gap.
    assert summary.all_landed and summary.exit_code == 0 and summary.silent == ()
    gap = summary.vehicles[1].gaps
    assert len(gap) == 1 and gap[0].seconds == pytest.approx(30.0, abs=0.5)
    assert summary.vehicles[0].gaps == ()
    assert f"link lost and found again: 30 s from {clock_text(gap[0].from_wall_s)}" in text

    # The logs kept going for the vehicle still heard, and show the gap of the silent one.
    def mono(k: int) -> list[float]:
        return [float(r["mono_s"]) for r in csv.DictReader((log / f"vehicle-{k}.csv").open())]

    assert sum(1 for t in mono(1) if 100.0 < t < 130.0) > 100
    assert not any(100.5 < t < 129.5 for t in mono(2))
    assert cli_main(["report", str(log)]) in (0, 1)
    report = capsys.readouterr().out
    assert f"vehicle 2: no telemetry for 30 s from {clock_text(gap[0].from_wall_s)}" in report
    assert "vehicle 1: no telemetry" not in report
    doc = json.loads((log / "report.json").read_text())
    assert [len(v["gaps"]) for v in doc["vehicles"]] == [0, 1]
    assert doc["log_ended"] == "cleanly" and not any(v["ends_mid_flight"] for v in doc["vehicles"])


def test_a_lost_vehicle_is_shown_lost_with_how_long_in_the_table(plan: PlannedFleet) -> None:
    state = VehicleState(plan.vehicles[0], plan.problem, plan.frame, 1)
    for t, message in flight(plan, 1):
        if t > 60.0:
            break
        state.handle(message, t)
    assert "lost" not in render([state.snapshot(62.0)], plan, now_s=62.0)
    row = render([state.snapshot(72.0)], plan, now_s=72.0).splitlines()[1]
    assert re.search(r"lost 12 s \(\w+", row), row


def test_on_simulated_copters_one_comes_back_and_one_never_does_which_ends_with_exit_3(
    plan: PlannedFleet, plan_dir: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    fleet = SimFleet(2, (-35.363262, 149.165237, 584.0), speedup=SPEEDUP, free_ports=True)
    back, gone = fleet.vehicles
    back.mute_after_s, back.mute_for_s = 100.0, 30.0  # simulated seconds, mid-flight
    gone.mute_after_s = 150.0
    missions = [
        read_waypoints(plan_dir / f"vehicle-{k}.waypoints", Firmware.ARDUPILOT, k) for k in (1, 2)
    ]
    targets = fleet_targets(fleet.gcs_urls, 2)
    out = io.StringIO()
    with fleet, FleetLinks(targets) as links:
        # Lost after 10 simulated seconds of silence, given up on after 40 once the other
        # has landed: the real thresholds (5 s, 60 s) at a time scale the test can wait for.
        monitor = watch(
            plan,
            targets,
            tmp_path / "log",
            plan_dir=plan_dir,
            out=out,
            silent_after_s=10.0 / SPEEDUP,
            give_up_silent_s=40.0 / SPEEDUP,
        )
        monitor.attach(links)
        outcomes = upload_fleet(
            targets, missions, Firmware.ARDUPILOT, links=links, start=True, takeoff_alt_m=60.0
        )
        assert all(o.ok for o in outcomes), [o.error for o in outcomes]
        summary = monitor.run(timeout_s=120.0, view=True)
    text = out.getvalue()

    assert summary.exit_code == 3 and summary.gave_up and summary.silent == (2,)
    one, two = summary.vehicles
    assert one.landed and len(one.gaps) == 1 and not one.lost
    assert 25.0 / SPEEDUP < one.gaps[0].seconds < 40.0 / SPEEDUP
    assert two.lost and not two.landed
    assert "vehicle 1 lost" in text and "vehicle 1 heard again after" in text
    assert "vehicle 2 lost" in text and "vehicle 2 heard again" not in text
    assert "vehicle 1: AUTO disarmed" in text.split("vehicle 1 heard again")[1]
    assert "gave up waiting for silent vehicles" in text
    assert re.search(
        r"vehicle 2 \(sysid 2\): not landed \(\w+, AUTO\), silent for \d+ s: lost", text
    )

    assert cli_main(["report", str(tmp_path / "log")]) in (0, 1)
    report = capsys.readouterr().out
    assert re.search(r"vehicle 1: no telemetry for 3[01] s from", report), report
    assert "the log ends mid-flight (vehicle 2 in the air" in report
    assert "the monitor gave up waiting for silent vehicles" in report


def test_sim_mute_for_needs_mute_after(capsys: pytest.CaptureFixture[str]) -> None:
    assert cli_main(["sim", f"--home={HOME}", "--mute-for", "30"]) == 2
    assert "--mute-for 30: needs --mute-after" in capsys.readouterr().err
