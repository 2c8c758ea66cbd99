"""MAVLink 2 signing: key files, signed links against our simulated copter, the key kept secret."""

from __future__ import annotations

import os
import secrets
import struct
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

from ftpgcs.cli import build_parser, main
from ftpgcs.errors import InputError
from ftpgcs.link.connection import Connection, wait_for_vehicle
from ftpgcs.link.mission_protocol import download
from ftpgcs.link.signing import (
    SigningCounts,
    install_key,
    load_signing_key,
    next_link_id,
    signing_hint,
)
from ftpgcs.link.transport import encoder
from ftpgcs.sim.fleet import run_sim
from ftpgcs.sim.relay import free_udp_port
from ftpgcs.sim.vehicle import SimVehicle

DATA = Path(__file__).parent / "data"
HOME = (-35.363262, 149.165237, 584.0)
SETUP_SIGNING_ID = 256


def _key_file(path: Path, text: str | None = None, mode: int = 0o600) -> Path:
    path.write_text((secrets.token_hex(32) if text is None else text) + "\n")
    path.chmod(mode)
    return path


@pytest.fixture
def key_file(tmp_path: Path) -> Path:
    return _key_file(tmp_path / "key.hex")


@pytest.fixture
def other_key_file(tmp_path: Path) -> Path:
    return _key_file(tmp_path / "other.hex")


@pytest.fixture
def signing_copter(key_file: Path) -> Iterator[SimVehicle]:
    """A simulated ArduCopter that requires the key in ``key_file``."""
    port = free_udp_port()
    vehicle = SimVehicle(
        1, f"udpin:127.0.0.1:{port}", HOME, speedup=5.0, signing_key=load_signing_key(key_file)
    )
    with vehicle:
        yield vehicle


@pytest.fixture(scope="module")
def mission_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("plan")
    assert main(["plan", str(DATA / "small.toml"), "--out", str(out)]) == 0
    return out / "vehicle-1.waypoints"


# --- the key file ------------------------------------------------------------------------------


def test_a_private_key_file_loads_and_its_repr_hides_the_secret(key_file: Path) -> None:
    key = load_signing_key(key_file)
    assert key.secret == bytes.fromhex(key_file.read_text().strip())
    assert key.secret.hex() not in repr(key) and str(key.secret) not in repr(key)
    assert len(key.fingerprint) == 8 and key.fingerprint not in key.secret.hex()
    assert load_signing_key(key_file).fingerprint == key.fingerprint


@pytest.mark.parametrize(
    ("text", "mode", "said"),
    [
        (None, 0o644, "chmod 600"),
        (None, 0o640, "group or others may access it (mode 0640)"),
        ("ab" * 31, 0o600, "expected exactly 64 hex digits"),
        ("zz" * 32, 0o600, "not all hex"),
        ("00" * 32, 0o600, "all zeros"),
    ],
)
def test_a_bad_key_file_is_refused_with_what_to_do(
    tmp_path: Path, text: str | None, mode: int, said: str
) -> None:
    path = _key_file(tmp_path / "key.hex", text, mode)
    with pytest.raises(InputError) as caught:
        load_signing_key(path)
    assert said in str(caught.value)
    assert path.read_text().strip() not in str(caught.value)  # never quoted


def test_a_missing_key_file_is_exit_2_before_any_link_is_opened(
    tmp_path: Path, mission_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Nothing listens on this port: had a link been opened, the upload would wait for it.
    url = f"udpout:127.0.0.1:{free_udp_port()}"
    missing = tmp_path / "nope.hex"
    code = main(["upload", str(mission_file), "--to", url, "--signing-key", str(missing)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.strip().splitlines() == [f"ftpgcs: error: --signing-key {missing}: no such file"]


def test_every_signed_link_gets_its_own_nonzero_link_id() -> None:
    ids = [next_link_id() for _ in range(300)]
    assert 0 not in ids and all(1 <= i <= 255 for i in ids)
    assert len(set(ids[:255])) == 255


# --- why a vehicle ignored us ------------------------------------------------------------------


@pytest.mark.parametrize(
    ("counts", "keyed", "said"),
    [
        (SigningCounts(bad_signature=4), True, "signed with another key (4 ignored)"),
        (SigningCounts(unsigned=3), True, "unsigned (3 ignored)"),
        (SigningCounts(unchecked_signed=9, heartbeats=2), False, "it likely requires signing"),
        (SigningCounts(heartbeats=2), False, "its heartbeats arrive: it may require MAVLink 2"),
        (SigningCounts(heartbeats=2, answers=1), False, None),
        (SigningCounts(verified=5, answers=2), True, None),
        (SigningCounts(), False, None),
    ],
)
def test_the_signing_hint_follows_what_the_vehicle_sent(
    counts: SigningCounts, keyed: bool, said: str | None
) -> None:
    hint = signing_hint(counts, keyed)
    assert (hint is None) if said is None else (hint is not None and said in hint)


# --- against our simulated copter --------------------------------------------------------------


def _upload(mission: Path, vehicle: SimVehicle, *extra: str) -> int:
    return main(["upload", str(mission), "--to", vehicle.gcs_url, "--connect-timeout", "3", *extra])


def test_a_signed_upload_ends_verified_and_nothing_is_ignored(
    signing_copter: SimVehicle,
    key_file: Path,
    mission_file: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    code = _upload(mission_file, signing_copter, "--signing-key", str(key_file))
    out, err = capsys.readouterr()
    assert code == 0, err
    assert "uploaded and verified" in out
    assert "every message sent was signed; ignored 0 unsigned and 0 wrongly signed" in out
    assert signing_copter.state().mission_count == len(mission_file.read_text().splitlines()) - 1
    assert signing_copter.signing_ignored == 0
    assert key_file.read_text().strip() not in out + err


def test_an_unsigned_upload_fails_with_exit_3_naming_signing(
    signing_copter: SimVehicle, mission_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = _upload(mission_file, signing_copter)
    err = capsys.readouterr().err
    assert code == 3
    assert "the vehicle signs its messages (MAVLink 2 signing is on)" in err
    assert "--signing-key" in err
    assert signing_copter.state().mission_count == 0
    assert signing_copter.signing_ignored > 0  # our MISSION_COUNTs, each retry


def test_a_wrong_key_upload_fails_with_exit_3_and_counts_what_it_ignored(
    signing_copter: SimVehicle,
    other_key_file: Path,
    mission_file: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    code = _upload(mission_file, signing_copter, "--signing-key", str(other_key_file))
    err = capsys.readouterr().err
    assert code == 3
    assert "its messages are signed with another key" in err
    assert "ftpgcs: warning: signing on" in err and "wrongly signed messages (sysid 1:" in err
    assert signing_copter.state().mission_count == 0


def test_a_vehicle_without_a_key_is_ignored_by_a_signed_upload(
    key_file: Path, mission_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    with SimVehicle(1, f"udpin:127.0.0.1:{free_udp_port()}", HOME, speedup=5.0) as plain:
        code = _upload(mission_file, plain, "--signing-key", str(key_file))
    err = capsys.readouterr().err
    assert code == 3
    assert "its messages are unsigned" in err and "ftpgcs setup-signing" in err


def test_setup_signing_confirms_a_key_the_vehicle_uses(
    signing_copter: SimVehicle, key_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(["setup-signing", "--to", signing_copter.gcs_url, "--signing-key", str(key_file)])
    out, err = capsys.readouterr()
    assert code == 0, err
    key = load_signing_key(key_file)
    assert f"signing key {key.fingerprint} installed and in use" in out
    assert "now ignores unsigned messages" in out
    assert key.secret.hex() not in out + err


@pytest.mark.parametrize("vehicle_key", ["other", None])
def test_setup_signing_that_the_vehicle_does_not_take_is_exit_3(
    vehicle_key: str | None,
    key_file: Path,
    other_key_file: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    # A vehicle keyed otherwise ignores our SETUP_SIGNING (signed with the new key); one
    # without signing (MAVSDK alone) ignores it and keeps answering unsigned.
    has = load_signing_key(other_key_file) if vehicle_key else None
    with SimVehicle(1, f"udpin:127.0.0.1:{free_udp_port()}", HOME, signing_key=has) as v:
        code = main(["setup-signing", "--to", v.gcs_url, "--signing-key", str(key_file)])
    err = capsys.readouterr().err
    assert code == 3
    assert "SETUP_SIGNING" in err and "not confirmed" in err
    if vehicle_key:
        assert "signed with another key" in err
    else:
        assert "still sends unsigned messages" in err


def _tlog_frames(path: Path) -> list[bytes]:
    data = path.read_bytes()
    frames, at = [], 0
    while at < len(data):
        at += 8  # the microsecond stamp
        magic, length, flags = data[at], data[at + 1], data[at + 2]
        assert magic == 0xFD
        size = 10 + length + 2 + (13 if flags & 1 else 0)
        frames.append(data[at : at + size])
        at += size
    return frames


def test_the_key_never_reaches_the_tlog_and_what_is_sent_is_signed(
    signing_copter: SimVehicle, key_file: Path, tmp_path: Path
) -> None:
    key = load_signing_key(key_file)
    tlog = tmp_path / "link.tlog"
    with Connection(signing_copter.gcs_url, tlog=tlog, signing=key, accept_unsigned=True) as c:
        sysid = wait_for_vehicle(c, None, 5.0)
        install_key(c, sysid, key)  # sends SETUP_SIGNING: the key in clear
        download(c.vehicle(sysid))
    data = tlog.read_bytes()
    assert key.secret not in data and key.secret.hex().encode() not in data
    frames = _tlog_frames(tlog)
    ids = {f[7] | f[8] << 8 | f[9] << 16 for f in frames}
    assert SETUP_SIGNING_ID not in ids
    ours = [f for f in frames if f[5] == 255]
    theirs = [f for f in frames if f[5] == sysid]
    assert ours and theirs
    # Every message we sent carries a signature, but the unsigned probe of install_key
    # (MISSION_REQUEST_LIST, id 43, sent once per 1.5 s while unanswered).
    unsigned_ids = [f[7] for f in ours if not f[2] & 1]
    assert 1 <= len(unsigned_ids) <= 2 and set(unsigned_ids) == {43}
    assert all(f[2] & 1 for f in theirs)


def test_a_key_file_others_can_read_is_refused_by_the_simulator_too(tmp_path: Path) -> None:
    path = _key_file(tmp_path / "k.hex", mode=0o604)
    args = build_parser().parse_args(
        ["sim", "--home=-35.36,149.16,584", "--signing-key", str(path)]
    )
    stop = threading.Event()
    stop.set()  # were the key taken, the simulator would stop at once
    with pytest.raises(InputError, match="chmod 600"):
        run_sim(args, stop)
    assert os.stat(path).st_mode & 0o777 == 0o604  # we never change the user's file


def test_a_replayed_signed_message_is_ignored_by_the_simulator(
    signing_copter: SimVehicle, key_file: Path
) -> None:
    # The same signed frame twice: the second has no newer timestamp, as a replay.
    key = load_signing_key(key_file)
    with Connection(signing_copter.gcs_url, signing=key) as c:
        wait_for_vehicle(c, 1, 5.0)
        before = signing_copter.signing_ignored
        message = encoder.mission_request_list_encode(1, 1, 0)
        c.send(message)
        frame = bytes(message.get_msgbuf())
        assert frame[2] & 1 and struct.unpack("<B", frame[-13:-12])[0] != 0
        c._conn.write(frame)  # the bytes once more, as an attacker would replay them
        seen = signing_copter.wait_until(
            lambda _s: signing_copter.signing_ignored > before, timeout_s=3.0
        )
    assert seen is not None
