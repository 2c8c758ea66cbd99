"""`plan --upload` and `upload --to` as a user runs them, against MAVSDK's autopilot-side plugin."""

from __future__ import annotations

import socket
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest
from mavsdk import ComponentType, Configuration, Mavsdk, log_subscribe
from mavsdk.plugins.mission_raw_server import MissionRawServer

from ftpgcs.cli import main
from ftpgcs.formats.waypoints import read_waypoints
from ftpgcs.mission import Firmware

DATA = Path(__file__).parent / "data"


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Autopilots:
    """MAVSDK autopilot components (sysid K on its own udpin port) that keep what they get."""

    def __init__(self, count: int) -> None:
        log_subscribe(lambda *args: True)
        self.ports = [_free_port() for _ in range(count)]
        self.received: dict[int, list] = {}  # type: ignore[type-arg]
        self._done = threading.Condition()
        self._instances = []
        for k, port in enumerate(self.ports, start=1):
            config = Configuration.create_with_component_type(ComponentType.AUTOPILOT)
            config.system_id = k
            m = Mavsdk(config)
            m.add_any_connection(f"udpin://127.0.0.1:{port}")
            server = MissionRawServer(m.server_component())
            server.subscribe_incoming_mission(lambda result, plan, ud, k=k: self._got(k, plan))
            self._instances.append((m, server))

    def _got(self, k: int, plan: object) -> None:
        with self._done:
            self.received[k] = list(plan.mission_items)  # type: ignore[attr-defined]
            self._done.notify_all()

    def urls(self) -> list[str]:
        return [f"udpout:127.0.0.1:{p}" for p in self.ports]

    def close(self) -> None:
        for m, _ in self._instances:
            m.destroy()


@pytest.fixture
def autopilots() -> Iterator[Autopilots]:
    fleet = Autopilots(2)
    try:
        yield fleet
    finally:
        fleet.close()


def _upload_args(urls: list[str], flag: str = "--upload") -> list[str]:
    return [part for url in urls for part in (flag, url)]


def test_plan_uploads_every_vehicle_and_the_autopilots_hold_the_files(
    autopilots: Autopilots, tmp_path: Path, capsys
) -> None:
    out = tmp_path / "out"
    code = main(
        ["plan", str(DATA / "small.toml"), "--out", str(out), *_upload_args(autopilots.urls())]
    )
    printed = capsys.readouterr().out
    assert code == 0
    assert printed.count("uploaded and verified") == 2
    for k in (1, 2):
        ours = read_waypoints(out / f"vehicle-{k}.waypoints", Firmware.ARDUPILOT, k).items
        got = autopilots.received[k]
        assert [(i.seq, i.command, i.x, i.y) for i in got] == [
            (i.seq, i.command, i.x, i.y) for i in ours
        ]
        assert [i.z for i in got] == pytest.approx([i.z for i in ours], abs=1e-4)


def test_one_dead_vehicle_fails_alone_with_its_reason(
    autopilots: Autopilots, tmp_path: Path, capsys
) -> None:
    # The scenario has 2 vehicles; vehicle 2's URL points where nobody listens.
    urls = [autopilots.urls()[0], f"udpout:127.0.0.1:{_free_port()}"]
    code = main(
        [
            "plan",
            str(DATA / "small.toml"),
            "--out",
            str(tmp_path),
            *_upload_args(urls),
            "--connect-timeout",
            "2",
        ]
    )
    captured = capsys.readouterr()
    assert code == 3
    assert "vehicle 1 (sysid 1): " in captured.out and "uploaded and verified" in captured.out
    assert "vehicle 2 (sysid 2): FAILED: vehicle 2: no HEARTBEAT" in captured.err
    assert 1 in autopilots.received and 2 not in autopilots.received


def test_upload_files_with_the_mavsdk_backend(
    autopilots: Autopilots, tmp_path: Path, capsys
) -> None:
    main(["plan", str(DATA / "small.toml"), "--out", str(tmp_path)])
    files = [str(tmp_path / "vehicle-1.plan"), str(tmp_path / "vehicle-2.waypoints")]
    code = main(["upload", *files, *_upload_args(autopilots.urls(), "--to"), "--backend", "mavsdk"])
    assert code == 0
    assert capsys.readouterr().out.count("uploaded and verified") == 2
    assert sorted(autopilots.received) == [1, 2]


def test_bad_link_urls_exit_2(tmp_path: Path, capsys) -> None:
    for url in ("udpout:127.0.0.1", "http://x:1", "udpout:127.0.0.1:99999", "serial:/dev/x"):
        code = main(["plan", str(DATA / "small.toml"), "--out", str(tmp_path), "--upload", url])
        assert code == 2, url
        assert "link URL" in capsys.readouterr().err
    code = main(
        [
            "plan",
            str(DATA / "small.toml"),
            "--out",
            str(tmp_path),
            "--upload",
            "udpout:127.0.0.1:5",
            "--upload",
            "udpout:127.0.0.1:6",
            "--upload",
            "udpout:127.0.0.1:7",
        ]
    )
    assert code == 2
    assert "--upload given 3 times for 2 vehicles" in capsys.readouterr().err


def _fenced_scenario(tmp_path: Path) -> Path:
    """small.toml with a [limits] fence round the field."""
    text = (DATA / "small.toml").read_text()
    at = text.index("[[sensors]]")
    box = "[[-35.345, 149.15], [-35.345, 149.18], [-35.38, 149.18], [-35.38, 149.15]]"
    path = tmp_path / "fenced.toml"
    limits = f"[limits]\nmax_distance_m = 2000.0\nfence_polygon = {box}\n\n"
    path.write_text(text[:at] + limits + text[at:])
    return path


def test_enforce_fence_is_passed_on_and_each_vehicle_says_what_it_does_on_a_breach(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    from ftpgcs.link import fleet
    from ftpgcs.link.mission_protocol import TransferResult

    seen: dict[str, object] = {}

    def fake_upload_fleet(targets, missions, firmware, **kwargs):  # type: ignore[no-untyped-def]
        seen.update(kwargs)
        fence = [
            fleet.FenceOutcome(TransferResult(1, 7, True, 7, 0.1)),
            fleet.FenceOutcome(TransferResult(2, 7, True, 7, 0.1), on_breach="return to launch"),
        ]
        return [
            fleet.VehicleOutcome(
                t.vehicle, t.sysid, TransferResult(t.sysid, 9, True, 9, 0.2), False, None, fence[k]
            )
            for k, t in enumerate(targets)
        ]

    monkeypatch.setattr(fleet, "upload_fleet", fake_upload_fleet)
    url = f"udpout:127.0.0.1:{_free_port()}"  # nobody listens: the fake does the uploading
    scenario = _fenced_scenario(tmp_path)
    argv = ["plan", str(scenario), "--out", str(tmp_path / "out"), "--upload", url]
    assert main([*argv, "--enforce-fence"]) == 0
    out = capsys.readouterr().out
    assert seen["enforce_fence"] is True
    assert "vehicle 2: fence enforced: return to launch" in out
    assert "vehicle 1: fence enforced" not in out
    assert out.count("fence of 7 items verified") == 2
    assert main(argv) == 0
    assert seen["enforce_fence"] is False


@pytest.mark.parametrize(
    ("fenced", "extra", "words"),
    [
        (True, ["--backend", "mavsdk"], "--enforce-fence needs the pymavlink backend"),
        (False, [], "--enforce-fence: the missions carry no fence"),
    ],
)
def test_enforce_fence_is_refused_with_mavsdk_or_without_a_fence_before_any_link(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    fenced: bool,
    extra: list[str],
    words: str,
) -> None:
    scenario = _fenced_scenario(tmp_path) if fenced else DATA / "small.toml"
    url = f"udpout:127.0.0.1:{_free_port()}"
    argv = ["plan", str(scenario), "--out", str(tmp_path / "out"), "--upload", url, *extra]
    assert main([*argv, "--enforce-fence"]) == 2
    err = capsys.readouterr().err
    assert words in err and err.count("\n") == 1
    files = [str(tmp_path / "out" / "vehicle-1.plan"), str(tmp_path / "out" / "vehicle-2.plan")]
    assert main(["upload", *files, "--to", url, *extra, "--enforce-fence"]) == 2
    assert words in capsys.readouterr().err


def test_enforce_fence_without_upload_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    argv = ["plan", str(_fenced_scenario(tmp_path)), "--out", str(tmp_path), "--enforce-fence"]
    assert main(argv) == 2
    assert "--enforce-fence acts on the upload: give --upload too" in capsys.readouterr().err
