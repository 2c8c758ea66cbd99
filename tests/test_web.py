"""The web map's server without a browser: who may see it, what it serves, the live state's
snapshot and deltas, and the feed from a monitor's events."""

from __future__ import annotations

import http.client
import io
import json
import socket
import threading
import urllib.request
from pathlib import Path

import pytest
from pymavlink import mavutil

from ftpgcs.cli import main as cli_main
from ftpgcs.errors import InputError
from ftpgcs.telemetry.monitor import Monitor
from ftpgcs.telemetry.planned import PlannedFleet
from ftpgcs.telemetry.session import watch
from ftpgcs.web.live import TRACK_MAX_POINTS, LiveMap
from ftpgcs.web.scene import scene
from ftpgcs.web.server import MapServer, parse_bind, read_token
from tests.test_telemetry import (
    ARDU,
    DATA,
    _merged,
    _targets,
    ardu,  # noqa: F401  (a fixture)
    ardu_dir,  # noqa: F401  (a fixture)
    flight,
    heartbeat,
)
from tests.test_telemetry_events import _free_udp_port, _looping


def _get(
    server: MapServer, path: str, headers: dict[str, str] | None = None
) -> tuple[int, dict[str, str], bytes]:
    conn = http.client.HTTPConnection(server.host, server.port, timeout=5)
    try:
        conn.request("GET", path, headers=headers or {})
        response = conn.getresponse()
        return response.status, dict(response.getheaders()), response.read()
    finally:
        conn.close()


def _loopback_alias() -> str | None:
    """127.0.0.2 where this machine lets a server bind it (Linux does), else None."""
    try:
        with socket.socket() as s:
            s.bind(("127.0.0.2", 0))
        return "127.0.0.2"
    except OSError:
        return None


def test_parse_bind_and_bad_input() -> None:
    assert parse_bind("127.0.0.1:8123") == ("127.0.0.1", 8123)
    assert parse_bind("[::1]:80") == ("::1", 80)
    for bad in ("x", "host:99999", "1.2.3.4:-1"):
        with pytest.raises(InputError, match="--web"):
            parse_bind(bad)


def test_a_token_file_is_read_and_a_short_one_refused(tmp_path: Path) -> None:
    good = tmp_path / "token"
    good.write_text("s3cret-token-of-24-chars\n")
    assert read_token(good) == "s3cret-token-of-24-chars"
    (tmp_path / "short").write_text("abc\n")
    with pytest.raises(InputError, match=">= 16 characters"):
        read_token(tmp_path / "short")
    with pytest.raises(InputError, match="--web-token"):
        read_token(tmp_path / "missing")


def test_loopback_serves_the_page_under_a_self_only_policy_and_refuses_writes() -> None:
    with MapServer(LiveMap()) as server:
        assert server.url == f"http://127.0.0.1:{server.port}/"
        status, headers, body = _get(server, "/")
        assert status == 200 and b'<script src="static/app.js">' in body
        csp = headers["Content-Security-Policy"]
        assert "default-src 'self'" in csp and "script-src 'self'" in csp
        assert "http" not in csp  # no other origin, without --tiles
        status, headers, body = _get(server, "/static/leaflet/leaflet.js")
        assert status == 200 and headers["Content-Type"].startswith("text/javascript")
        assert b"Leaflet" in body[:400]
        assert _get(server, "/static/leaflet/LICENSE.txt")[2].startswith(b"BSD 2-Clause")
        assert _get(server, "/static/../server.py")[0] == 404
        assert _get(server, "/static/nothing.js")[0] == 404
        conn = http.client.HTTPConnection(server.host, server.port, timeout=5)
        conn.request("POST", "/events", body=b"{}")
        response = conn.getresponse()
        assert response.status == 405 and response.getheader("Allow") == "GET, HEAD"
        conn.close()


def test_without_the_token_every_request_gets_401() -> None:
    host = _loopback_alias() or "127.0.0.1"
    # 127.0.0.2 is not 127.0.0.1: a token is required there without being asked for.
    require = None if host != "127.0.0.1" else True
    with MapServer(LiveMap(), host, require_token=require) as server:
        assert server.token and f"?token={server.token}" in server.url
        for path in ("/", "/static/app.js", "/events", "/snapshot.json"):
            status, _, body = _get(server, path)
            assert status == 401, path
            assert b"access token" in body
        assert _get(server, "/?token=wrong")[0] == 401
        status, headers, _ = _get(server, f"/?token={server.token}")
        assert status == 200
        cookie = headers["Set-Cookie"].split(";")[0]
        assert "HttpOnly" in headers["Set-Cookie"]
        # The page's own requests carry the cookie it was given.
        assert _get(server, "/static/app.js", {"Cookie": cookie})[0] == 200
        assert _get(server, "/snapshot.json", {"Cookie": "ftpgcs_token=nope"})[0] == 401


def test_a_non_loopback_address_without_a_token_is_refused() -> None:
    with pytest.raises(InputError, match="needs an access token"):
        MapServer(LiveMap(), "0.0.0.0", require_token=False)


def test_the_stream_sends_a_snapshot_then_merged_deltas() -> None:
    live = LiveMap({"sensors": [["s1", 0, 0, 5.0]], "vehicles": [], "grid": {"lines": []}})
    with MapServer(live) as server:
        conn = http.client.HTTPConnection(server.host, server.port, timeout=5)
        conn.request("GET", "/events")
        response = conn.getresponse()
        assert response.getheader("Content-Type") == "text/event-stream"

        def next_event() -> tuple[str, dict[str, object]]:
            name = data = ""
            while True:
                line = response.fp.readline().decode().rstrip("\n")
                if line.startswith("event: "):
                    name = line[7:]
                elif line.startswith("data: "):
                    data = line[6:]
                elif line == "" and name:
                    return name, json.loads(data)

        name, snap = next_event()
        assert name == "snapshot" and snap["scene"]["sensors"] == [["s1", 0, 0, 5.0]]
        for mode in ("GUIDED", "AUTO", "RTL"):  # three records at once: the newest arrives
            live.set_vehicle(1, {"mode": mode})
        live.set_fractions([0.5])
        live.add_event("takeoff", "vehicle 1 took off", 3.0)
        name, delta = next_event()
        while delta["vehicles"].get("1", {}).get("mode") != "RTL":  # type: ignore[union-attr]
            name, delta = next_event()
        assert name == "delta" and "scene" not in delta
        conn.close()
    # A reader's delta names each vehicle once, with its latest record.
    assert live.delta(0)["vehicles"] == {"1": {"mode": "RTL"}}
    assert live.delta(0)["fractions"] == {"0": 0.5}


def test_tracks_are_thinned_and_sent_whole_once_halved() -> None:
    live = LiveMap({"sensors": [], "vehicles": [], "grid": {"lines": []}})
    for k in range(10):
        live.add_track_point(1, 0.0, 1e-6 * k, 0.5 * k, 0.0)  # 0.5 m apart: one in four kept
    assert len(live.delta(0)["tracks"]["1"]["points"]) == 3
    since = live.version
    live.add_track_point(1, 0.0, 1e-5, 10.0, 0.0)
    assert live.delta(since)["tracks"]["1"] == {"reset": False, "points": [[0.0, 1e-05]]}
    for k in range(TRACK_MAX_POINTS + 10):
        live.add_track_point(1, 0.0, 0.0, 20.0 + 3.0 * k, 0.0)
    whole = live.delta(since)["tracks"]["1"]
    assert whole["reset"] and len(whole["points"]) < TRACK_MAX_POINTS * 0.6


def test_the_feed_follows_a_flight(ardu: PlannedFleet, tmp_path: Path) -> None:  # noqa: F811
    """watch(web=...) subscribes the feed: the scene in WGS84, then each vehicle's record,
    its track, the sensors' fractions and the event log, from the monitor's events."""
    live = LiveMap()
    stream = _merged(flight(ardu, 1), flight(ardu, 2))
    monitors: list[Monitor] = []
    clock = _looping(ardu, stream, lambda: monitors[0])
    monitor = watch(
        ardu,
        _targets(ardu),
        tmp_path / "log",
        clock=clock,
        sleep=clock.sleep,  # type: ignore[attr-defined]
        out=io.StringIO(),
        web=live,
    )
    monitors.append(monitor)
    snap0 = live.snapshot()
    assert snap0["scene"] == scene(ardu, [1, 2])
    lat, lon = ardu.frame.on_field(*ardu.problem.xy_m[0])
    assert snap0["scene"]["sensors"][0][1:3] == [round(lat, 7), round(lon, 7)]
    assert monitor.run(timeout_s=10_000, view=False).exit_code == 0
    doc = live.snapshot()
    assert set(doc["vehicles"]) == {"1", "2"}
    for k in ("1", "2"):
        rec = doc["vehicles"][k]
        assert rec["landed"] and rec["at_base"] and not rec["armed"]
        assert rec["sensors_done"] == rec["sensors_planned"] > 0
        assert rec["flown_s"] > 100 and rec["item"] == rec["items_total"]
        assert len(doc["tracks"][k]["points"]) > 5
    assert doc["fractions"] == {str(i): 1.0 for i in range(ardu.problem.n)}
    kinds = [e["kind"] for e in doc["events"]]
    assert kinds.count("takeoff") == 2 and kinds.count("landed") == 2
    assert kinds[-1] == "end" and "4 of 4 sensors collected" in doc["events"][-1]["text"]


def test_bad_web_options_are_refused_before_anything_is_planned(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "short").write_text("abc\n")
    out = tmp_path / "out"
    cases = [
        (["demo", "--out", str(out), "--web", "localhost:70000"], "PORT in 0..65535"),
        (["demo", "--out", str(out), "--web", "--web-linger", "-5"], "must be >= 0 seconds"),
        (["demo", "--out", str(out), "--web", "--web-token", str(tmp_path / "short")], ">= 16"),
        (["view", str(tmp_path / "nothing")], "not a directory"),
    ]
    for argv, said in cases:
        with pytest.raises(SystemExit) as exit_:
            code = cli_main(argv)
            raise SystemExit(code)
        assert exit_.value.code == 2, argv
        assert said in capsys.readouterr().err, argv
    assert not out.exists()


def test_plan_web_needs_watch(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["plan", str(DATA / "small.toml"), "--out", str(tmp_path / "p"), "--web"]
    assert cli_main(argv) == 2
    assert "--web shows what --watch sees" in capsys.readouterr().err


def test_monitor_web_serves_what_the_monitor_hears(
    ardu_dir: Path,  # noqa: F811
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """``ftpgcs monitor --web HOST:PORT``: the URL said, the map fed while it listens (vehicle
    1's heartbeats, in GUIDED), and gone after it (--web-linger 0)."""
    udp = _free_udp_port()
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        web_port = s.getsockname()[1]
    sender = mavutil.mavlink_connection(
        f"udpout:127.0.0.1:{udp}", source_system=1, source_component=1, dialect="ardupilotmega"
    )
    stop = threading.Event()
    seen: list[dict[str, object]] = []

    def vehicle_and_browser() -> None:
        while not stop.wait(0.1):
            sender.mav.send(heartbeat(ARDU, 4, armed=False))
            try:
                with urllib.request.urlopen(
                    f"http://127.0.0.1:{web_port}/snapshot.json", timeout=1
                ) as r:
                    doc = json.load(r)
            except OSError:
                continue  # not serving yet, or no longer
            if "1" in doc["vehicles"]:
                seen.append(doc)

    helper = threading.Thread(target=vehicle_and_browser)
    helper.start()
    try:
        argv = ["monitor", "--plan", str(ardu_dir), f"udpin:127.0.0.1:{udp}", "--timeout", "3"]
        argv += ["--log", str(tmp_path / "log"), "--web", f"127.0.0.1:{web_port}"]
        code = cli_main([*argv, "--web-linger", "0"])
    finally:
        stop.set()
        helper.join()
        sender.close()
    assert code == 3  # timed out: nothing flew
    assert f"web map: http://127.0.0.1:{web_port}/ (read-only)" in capsys.readouterr().out
    assert seen, "the map never showed vehicle 1"
    record = seen[-1]["vehicles"]["1"]  # type: ignore[index]
    assert record["mode"] == "GUIDED" and record["heard"] and not record["armed"]
    assert seen[-1]["scene"]["title"] == "small"  # type: ignore[index]
    with pytest.raises(OSError):
        urllib.request.urlopen(f"http://127.0.0.1:{web_port}/", timeout=1)
