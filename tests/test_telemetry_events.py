"""The watcher as a publisher: what a subscriber hears, a broken subscriber cut off, and what
signing made the links ignore, as the monitor's summary says it."""

from __future__ import annotations

import io
import json
import logging
import secrets
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from ftpgcs.cli import main as cli_main
from ftpgcs.link.connection import LinkUrl
from ftpgcs.link.fleet import FleetLinks
from ftpgcs.link.signing import load_signing_key
from ftpgcs.link.transport import Message
from ftpgcs.telemetry.events import (
    Event,
    FleetEnding,
    FleetSnapshot,
    Landed,
    LinkBack,
    LinkLost,
    MessageHeard,
    MonitorEnded,
    MonitorStarted,
    Notice,
    PositionFix,
    Publisher,
    Tick,
)
from ftpgcs.telemetry.monitor import Monitor
from ftpgcs.telemetry.planned import PlannedFleet
from ftpgcs.telemetry.session import watch
from tests.peers import TcpVehicle
from tests.test_telemetry import (
    ARDU,
    URL,
    FakeClock,
    _merged,
    _targets,
    ardu,  # noqa: F401  (a fixture)
    ardu_dir,  # noqa: F401  (a fixture)
    flight,
    heard,
    heartbeat,
)


class Recorder:
    """A subscriber object that keeps every event."""

    def __init__(self) -> None:
        self.events: list[Event] = []

    def on_event(self, event: Event) -> None:
        self.events.append(event)

    def of(self, kind: type) -> list:  # type: ignore[type-arg]
        return [e for e in self.events if isinstance(e, kind)]


def _looping(
    plan: PlannedFleet, stream: list[tuple[float, Message]], monitor_of: object
) -> FakeClock:
    """A fake clock; its sleep hands ``monitor_of()`` what was sent meanwhile."""
    clock = FakeClock()
    pending = list(stream)

    def sleep(seconds: float) -> None:
        clock.t += seconds
        while pending and pending[0][0] <= clock.t:
            monitor_of().handle(pending.pop(0)[1], URL)  # type: ignore[operator]

    clock.sleep = sleep  # type: ignore[attr-defined]
    return clock


def test_the_publisher_cuts_off_a_subscriber_that_raises_and_the_others_hear_on(
    caplog: pytest.LogCaptureFixture,
) -> None:
    publisher = Publisher()
    heard_by_function: list[Event] = []
    recorder = Recorder()
    calls = 0

    def broken(event: Event) -> None:
        nonlocal calls
        calls += 1
        raise ValueError("a bug in a subscriber")

    publisher.subscribe(broken)
    publisher.subscribe(heard_by_function.append)
    publisher.subscribe(recorder)
    with caplog.at_level(logging.ERROR, logger="ftpgcs.telemetry.events"):
        for k in range(3):
            publisher.publish(Notice(f"line {k}"))
    assert calls == 1  # cut off after its first failure
    assert [e.text for e in heard_by_function] == ["line 0", "line 1", "line 2"]  # type: ignore[union-attr]
    assert recorder.events == heard_by_function
    assert "raised on Notice: cut off" in caplog.text and "a bug in a subscriber" in caplog.text


def test_a_bare_monitor_writes_nothing_and_publishes_the_flight(
    ardu: PlannedFleet,  # noqa: F811
    tmp_path: Path,
) -> None:
    """Without subscribers the monitor follows the fleet and writes no file: the logs, the
    view and the summary are all subscribers. One that subscribes hears the whole flight."""
    stream = _merged(flight(ardu, 1), flight(ardu, 2))
    monitors: list[Monitor] = []
    clock = _looping(ardu, stream, lambda: monitors[0])
    monitor = Monitor(
        ardu,
        _targets(ardu),
        clock=clock,
        sleep=clock.sleep,  # type: ignore[attr-defined]
        wall_clock=lambda: 1.7e9 + clock.t,
    )
    monitors.append(monitor)
    recorder = Recorder()
    monitor.publisher.subscribe(recorder)
    summary = monitor.run(timeout_s=10_000, view=False)

    assert summary.exit_code == 0 and summary.collected and not summary.missing
    assert list(tmp_path.iterdir()) == []
    assert summary.log_dir == "" and not summary.signing
    assert isinstance(recorder.events[0], MonitorStarted) and not recorder.events[0].live_view
    assert isinstance(recorder.events[-1], MonitorEnded) and recorder.events[-1].in_run
    assert recorder.events[-1].summary == summary
    assert len(recorder.of(FleetEnding)) == 1
    assert len(recorder.of(MessageHeard)) == len(stream)
    for k in (1, 2):
        positions = [m for _, m in stream if m.get_srcSystem() == k]
        positions = [m for m in positions if m.get_type() == "GLOBAL_POSITION_INT"]
        fixes = [e for e in recorder.of(PositionFix) if e.vehicle == k]
        assert len(fixes) == len(positions)
        assert fixes[-1].position.lat_e7 == positions[-1].lat
        assert (fixes[-1].armed, fixes[-1].in_air) == (False, False)
    ticks, snaps = recorder.of(Tick), recorder.of(FleetSnapshot)
    assert len(ticks) == len(snaps) >= stream[-1][0] / 0.5
    assert [s.vehicle for s in snaps[-1].vehicles] == [1, 2]
    assert sorted(e.vehicle for e in recorder.of(Landed)) == [1, 2]
    assert all(e.at_base for e in recorder.of(Landed))
    assert recorder.of(LinkLost) == [] and recorder.of(Notice) == []


def test_a_link_lost_and_back_is_published_once_each(
    ardu: PlannedFleet,  # noqa: F811
) -> None:
    quiet = [e for e in flight(ardu, 2) if not 100.0 <= e[0] < 130.0]
    stream = _merged(flight(ardu, 1), quiet)
    monitors: list[Monitor] = []
    clock = _looping(ardu, stream, lambda: monitors[0])
    monitor = Monitor(ardu, _targets(ardu), clock=clock, sleep=clock.sleep)  # type: ignore[attr-defined]
    monitors.append(monitor)
    recorder = Recorder()
    monitor.publisher.subscribe(recorder)
    assert monitor.run(timeout_s=10_000, view=False).exit_code == 0

    (lost,) = recorder.of(LinkLost)
    (back,) = recorder.of(LinkBack)
    assert lost.vehicle == back.vehicle == 2
    assert 100.0 <= (lost.last_heard_s or 0.0) <= lost.at_s <= 106.0
    assert back.silent_s == pytest.approx(30.0, abs=0.5) and back.at_s >= 130.0


def test_a_broken_subscriber_never_stops_the_watch_or_its_logs(
    ardu: PlannedFleet,  # noqa: F811
    ardu_dir: Path,  # noqa: F811
    tmp_path: Path,
    caplog: pytest.LogCaptureFixture,
) -> None:
    """A new subscriber (a web map, say) with a bug: it is cut off at its first event, the
    flight is still logged and shown to its end, and the exit status is the flight's."""
    stream = _merged(flight(ardu, 1), flight(ardu, 2))
    monitors: list[Monitor] = []
    clock = _looping(ardu, stream, lambda: monitors[0])
    out = io.StringIO()
    monitor = watch(
        ardu,
        _targets(ardu),
        tmp_path / "log",
        plan_dir=ardu_dir,
        clock=clock,
        sleep=clock.sleep,  # type: ignore[attr-defined]
        out=out,
    )
    monitors.append(monitor)
    seen: list[Event] = []

    def web_map(event: Event) -> None:
        seen.append(event)
        raise RuntimeError("the map is broken")

    monitor.publisher.subscribe(web_map)
    with caplog.at_level(logging.ERROR):
        summary = monitor.run(timeout_s=10_000, view=False)

    assert len(seen) == 1 and "the map is broken" in caplog.text
    assert summary.exit_code == 0 and summary.errors == ()
    assert "every vehicle has landed" in out.getvalue()
    rows = (tmp_path / "log" / "vehicle-1.csv").read_text().splitlines()
    gpi = [m for _, m in stream if m.get_srcSystem() == 1 and m.get_type() == "GLOBAL_POSITION_INT"]
    assert len(rows) - 1 == len(gpi)
    assert json.loads((tmp_path / "log" / "summary.json").read_text())["all_landed"] is True


def test_a_message_from_outside_the_fleet_is_heard_but_not_routed(
    ardu: PlannedFleet,  # noqa: F811
) -> None:
    monitor = Monitor(ardu, _targets(ardu), clock=FakeClock())
    recorder = Recorder()
    monitor.publisher.subscribe(recorder)
    monitor.handle(heard(heartbeat(ARDU, 4, armed=True), 2))
    monitor.handle(heard(heartbeat(ARDU, 4, armed=True), 9))  # not in the fleet
    monitor.handle(heard(heartbeat(ARDU, 4, armed=True), 2, compid=191))  # not its autopilot
    assert [e.vehicle for e in recorder.of(MessageHeard)] == [2, None, None]
    monitor.close()
    monitor.handle(heard(heartbeat(ARDU, 4, armed=True), 2))  # closed: not published
    assert len(recorder.of(MessageHeard)) == 3 and len(recorder.of(FleetEnding)) == 1


# --- What signing ignored ----------------------------------------------------------------------


def _key_file(path: Path) -> Path:
    path.write_text(secrets.token_hex(32) + "\n")
    path.chmod(0o600)
    return path


def _free_udp_port() -> int:
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def _monitor_cli(
    ardu_dir: Path,  # noqa: F811
    tmp_path: Path,
    key: Path | None,
    other_key: Path,
) -> tuple[int, dict[str, int]]:
    """``ftpgcs monitor`` for 3 s on a loopback port where vehicle 1 sends unsigned
    heartbeats and vehicle 2 heartbeats signed with another key: (exit status, sent)."""
    port = _free_udp_port()
    plain = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{port}", source_system=1, source_component=1, dialect="ardupilotmega"
    )
    wrong = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{port}", source_system=2, source_component=1, dialect="ardupilotmega"
    )
    wrong.setup_signing(load_signing_key(other_key).secret, sign_outgoing=True)
    stop = threading.Event()
    sent = {"unsigned": 0, "wrongly signed": 0}

    def vehicles() -> None:
        while not stop.wait(0.05):
            plain.mav.send(heartbeat(ARDU, 4, armed=False))
            sent["unsigned"] += 1
            wrong.mav.send(heartbeat(ARDU, 4, armed=False))
            sent["wrongly signed"] += 1

    sender = threading.Thread(target=vehicles)
    sender.start()
    try:
        args = ["monitor", "--plan", str(ardu_dir), f"udpin:127.0.0.1:{port}"]
        args += ["--log", str(tmp_path / "log"), "--timeout", "3"]
        if key is not None:
            args += ["--signing-key", str(key)]
        code = cli_main(args)
    finally:
        stop.set()
        sender.join()
        time.sleep(0.05)
        plain.close()
        wrong.close()
    return code, sent


def test_monitor_says_how_many_unsigned_and_wrongly_signed_messages_it_ignored(
    ardu_dir: Path,  # noqa: F811
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    key, other = _key_file(tmp_path / "key"), _key_file(tmp_path / "other")
    code, sent = _monitor_cli(ardu_dir, tmp_path, key, other)
    text = capsys.readouterr().out.split("monitor ended")[1]  # the summary

    assert code == 3  # timed out: nothing it could trust was heard
    assert "vehicle 1 (sysid 1): never heard" in text
    assert "vehicle 2 (sysid 2): never heard" in text
    line = next(x for x in text.splitlines() if x.startswith("signing: ignored"))
    words = line.split()
    unsigned, bad = int(words[2]), int(words[5])
    assert line == f"signing: ignored {unsigned} unsigned and {bad} wrongly signed messages"
    # Every heartbeat sent while it listened, less those before the link was open.
    assert sent["unsigned"] // 2 <= unsigned <= sent["unsigned"]
    assert sent["wrongly signed"] // 2 <= bad <= sent["wrongly signed"]
    saved = json.loads((tmp_path / "log" / "summary.json").read_text())
    assert saved["signing"] is True
    assert (saved["ignored_unsigned"], saved["ignored_bad_signature"]) == (unsigned, bad)


def test_monitor_without_signing_says_nothing_of_it(
    ardu_dir: Path,  # noqa: F811
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    code, _ = _monitor_cli(ardu_dir, tmp_path, None, _key_file(tmp_path / "other"))
    text = capsys.readouterr().out.split("monitor ended")[1]  # the summary
    assert code == 3 and "signing:" not in text
    # Without a key every message is taken: both are heard.
    assert "never heard" not in text and "vehicle 1 (sysid 1): not landed" in text


def test_while_a_monitor_watches_a_dropped_tcp_link_is_a_notice_in_its_view(
    ardu: PlannedFleet,  # noqa: F811
    capfd: pytest.CaptureFixture[str],
) -> None:
    # The monitor takes the link's words over, so that they appear in its live view (a
    # Notice every subscriber hears) instead of as a stray warning under the table.
    with TcpVehicle(sysid=1) as vehicle:
        url = LinkUrl.parse(f"tcp:127.0.0.1:{vehicle.port}")
        targets = _targets(ardu, url)
        with FleetLinks(targets) as links:
            monitor = Monitor(ardu, targets)
            notices: list[str] = []
            monitor.publisher.subscribe(
                lambda event: notices.append(event.text) if isinstance(event, Notice) else None
            )
            monitor.attach(links)
            deadline = time.monotonic() + 8.0
            while not links.link(targets[0]).recv(0.2) and time.monotonic() < deadline:
                pass
            vehicle.go_away()
            while not notices and time.monotonic() < deadline + 8.0:
                time.sleep(0.05)
            vehicle.come_back()
            while len(notices) < 2 and time.monotonic() < deadline + 16.0:
                time.sleep(0.05)
    who = f"vehicles 1, 2 ({url})"
    assert notices == [f"{who}: link lost, reconnecting", f"{who}: link back"]
    terminal = "".join(capfd.readouterr())
    assert "link lost" not in terminal and "Attempting reconnect" not in terminal
