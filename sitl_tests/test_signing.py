"""MAVLink 2 signing against ArduCopter SITL: a key installed with ``ftpgcs setup-signing``,
then uploads on SERIAL1, which enforces signing once a key is set (SERIAL0 does not). And PX4
SITL's limits: the build here has no MAVLink signing, which ``setup-signing`` must say."""

from __future__ import annotations

import secrets
import socket
from collections.abc import Iterator
from pathlib import Path

import pytest

from ftpgcs.cli import main
from ftpgcs.errors import InputError
from ftpgcs.link.connection import Connection
from ftpgcs.link.mission_protocol import download
from ftpgcs.link.signing import load_signing_key
from ftpgcs.sim.sitl import SitlFleet

ROOT = Path(__file__).resolve().parents[1]
HOME = (-35.363262, 149.165237, 584.0)


def _port_free(port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        return s.connect_ex(("127.0.0.1", port)) != 0


@pytest.fixture(scope="module")
def copter() -> Iterator[tuple[str, str, int]]:
    """One ArduCopter SITL: (SERIAL0 URL, SERIAL1 URL, sysid)."""
    # An instance whose ports nobody else's SITL holds (other tests use instances 1..).
    instance = next(
        (i for i in range(7, 20) if all(_port_free(5760 + 10 * i + d) for d in (0, 2, 3))),
        None,
    )
    if instance is None:
        pytest.skip("no free ArduCopter SITL instance ports (5830..5953)")
    try:
        fleet = SitlFleet("ardupilot", 1, HOME, speedup=5.0, first_instance=instance)
    except InputError as error:
        pytest.skip(f"ArduPilot SITL: {error}")
    with fleet:
        base = 5760 + 10 * instance
        yield f"tcp:127.0.0.1:{base}", f"tcp:127.0.0.1:{base + 2}", fleet.sysids[0]


def _key(path: Path) -> Path:
    path.write_text(secrets.token_hex(32) + "\n")
    path.chmod(0o600)
    return path


@pytest.fixture(scope="module")
def keys(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("keys")
    return _key(folder / "right.hex"), _key(folder / "wrong.hex")


@pytest.fixture(scope="module")
def mission(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("plan")
    assert main(["plan", str(ROOT / "tests" / "data" / "small.toml"), "--out", str(out)]) == 0
    return out / "vehicle-1.waypoints"


def test_signing_on_arducopter_sitl(
    copter: tuple[str, str, int],
    keys: tuple[Path, Path],
    mission: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    serial0, serial1, sysid = copter
    right, wrong = keys
    secret = right.read_text().strip()

    def run(*argv: str) -> tuple[int, str, str]:
        code = main(list(argv))
        out, err = capsys.readouterr()
        assert secret not in out + err  # the key is never shown
        return code, out, err

    def upload(url: str, *extra: str) -> tuple[int, str, str]:
        return run("upload", str(mission), "--to", url, "--sysids", str(sysid), *extra)

    # The simulation waits for its first client on SERIAL0: the key goes in there (60 s: boot).
    code, out, err = run(
        "setup-signing", "--to", serial0, "--signing-key", str(right), "--connect-timeout", "60"
    )
    assert code == 0, err
    assert "installed and in use" in out
    assert "still accepts unsigned messages" in err  # SERIAL0, the USB-like port

    code, out, err = upload(serial1, "--connect-timeout", "20")
    assert code == 3, out + err
    assert "the vehicle signs its messages (MAVLink 2 signing is on)" in err
    assert "uploaded and verified" not in out

    code, out, err = upload(serial1, "--connect-timeout", "5", "--signing-key", str(wrong))
    assert code == 3, out + err
    assert "its messages are signed with another key" in err
    assert "wrongly signed messages (sysid" in err

    code, out, err = upload(serial1, "--connect-timeout", "20", "--signing-key", str(right))
    assert code == 0, err
    assert "uploaded and verified" in out
    assert "ignored 0 unsigned and 0 wrongly signed messages" in out

    # Confirmed again on SERIAL1, where the probe shows that unsigned requests are refused.
    code, out, err = run("setup-signing", "--to", serial1, "--signing-key", str(right))
    assert code == 0, err
    assert f"{serial1} now ignores unsigned messages" in out


def test_px4_sitl_takes_no_key_and_keeps_accepting_unsigned_messages(
    keys: tuple[Path, Path], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # PX4 gained MAVLink signing after the build here (main of 2025-07): it has no
    # MAV_SIGN_CFG and ignores SETUP_SIGNING. If a newer build takes the key, this test
    # fails and docs/signing.md's PX4 section is due a rewrite.
    right, _ = keys
    out = tmp_path / "plan"
    plan = ["plan", str(ROOT / "tests" / "data" / "small.toml"), "--out", str(out)]
    assert main([*plan, "--firmware", "px4"]) == 0
    try:
        # An instance apart from the other SITL tests' (PX4 0.., 6).
        fleet = SitlFleet("px4", 1, HOME, speedup=2.0, first_instance=8)
    except InputError as error:
        pytest.skip(f"PX4 SITL: {error}")
    capsys.readouterr()
    with fleet:
        [url], [sysid] = fleet.urls, fleet.sysids
        setup = ["setup-signing", "--to", url, "--sysid", str(sysid)]
        assert main([*setup, "--signing-key", str(right), "--connect-timeout", "30"]) == 3
        err = capsys.readouterr().err
        assert "not confirmed" in err and "it still sends unsigned messages" in err, err
        assert "it did not take the key" in err

        # It answers a signed request all the same (it does not check signatures)...
        key = load_signing_key(right)
        with Connection(url, signing=key, accept_unsigned=True) as signed:
            assert download(signed.vehicle(sysid)) == []  # nothing uploaded yet

        # ...and an unsigned upload is accepted: anyone on its link can change the mission.
        upload = ["upload", str(out / "vehicle-1.plan"), "--firmware", "px4", "--to", url]
        assert main([*upload, "--sysids", str(sysid), "--connect-timeout", "15"]) == 0
        assert "uploaded and verified" in capsys.readouterr().out
