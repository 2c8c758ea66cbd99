"""Fleets for the end-to-end tests: our simulated copters always; ArduPilot and PX4 SITL when
the environment names their binaries (ARDUPILOT_SITL + ARDUPILOT_DEFAULTS, PX4_SITL).

Each fixture starts one autopilot per vehicle on loopback, yields where the ground station
reaches them, and stops every process it started.
"""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "sitl_tests" / "data" / "e2e.toml"
TRANSIT = ROOT / "sitl_tests" / "data" / "transit.toml"  # the same fleet, no real hovers
HOME = "-35.363262,149.165237,584.0"


@dataclass
class Fleet:
    name: str
    firmware: str
    urls: list[str]
    speedup: float
    processes: list[subprocess.Popen[bytes]] = field(default_factory=list)


def run_ftpgcs(*args: str, timeout_s: float) -> subprocess.CompletedProcess[str]:
    """`python -m ftpgcs ARGS` as a user runs it, from the checkout, its output captured."""
    return subprocess.run(
        [sys.executable, "-m", "ftpgcs", *args],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        cwd=ROOT,
    )


def plan_and_fly(
    scenario: Path,
    out: Path,
    log: Path,
    firmware: str,
    urls: list[str],
    sysids: list[int] | None = None,
    timeout_s: int = 900,
) -> subprocess.CompletedProcess[str]:
    """`ftpgcs plan SCENARIO --upload URL... --start --watch --log LOG`: the whole flight, the
    watch given ``timeout_s`` (and the run 300 s more)."""
    uploads = [part for url in urls for part in ("--upload", url)]
    ids = ["--sysids", ",".join(map(str, sysids))] if sysids else []
    return run_ftpgcs(
        "plan",
        str(scenario),
        "--out",
        str(out),
        "--firmware",
        firmware,
        *uploads,
        *ids,
        "--start",
        "--watch",
        "--log",
        str(log),
        "--timeout",
        str(timeout_s),
        "--connect-timeout",
        "60",
        timeout_s=timeout_s + 300,
    )


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _stop(processes: list[subprocess.Popen[bytes]]) -> None:
    for p in processes:
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + 10
    for p in processes:
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


_SHARED_SITL = ROOT.parent / "shared" / "sitl" / "install"


def _unpack_shared_sitl() -> None:
    """Where the workplace's SITL builds lie beside the checkout and the environment names no
    binaries, unpack them (cached by the script) and take the variables it prints."""
    wanted = ("ARDUPILOT_SITL", "ARDUPILOT_DEFAULTS", "PX4_SITL", "PX4_SITL_ETC")
    if all(os.environ.get(v) for v in wanted) or not _SHARED_SITL.is_file():
        return
    cache = Path(tempfile.gettempdir()) / "ftpgcs-sitl"
    done = subprocess.run(
        ["sh", str(_SHARED_SITL), str(cache)], capture_output=True, text=True, timeout=300
    )
    if done.returncode != 0:
        return  # the tests then skip, naming the variables
    for line in done.stdout.splitlines():
        name, sep, value = line.removeprefix("export ").partition("=")
        if sep and name in wanted and not os.environ.get(name):
            os.environ[name] = value.strip("'")


_unpack_shared_sitl()


def _vehicles() -> int:
    import tomllib

    return int(tomllib.loads(SCENARIO.read_text())["fleet"]["vehicles"])


@pytest.fixture(params=["ardupilot", "px4"])
def simulated_fleet(request: pytest.FixtureRequest) -> Iterator[Fleet]:
    """`ftpgcs sim`, run as a user would, one copter per vehicle of the scenario, flying like
    ArduCopter or like PX4 (its take-off, landing and vertical speeds, no home item)."""
    firmware = str(request.param)
    m = _vehicles()
    ports = [free_udp_port() for _ in range(m)]
    speedup = 20.0
    # --home=... : a negative latitude would read as an option otherwise.
    args = [
        sys.executable,
        "-m",
        "ftpgcs",
        "sim",
        "--vehicles",
        str(m),
        f"--home={HOME}",
        "--speedup",
        str(speedup),
        "--firmware",
        firmware,
    ]
    for port in ports:
        args += ["--listen", f"udpin:127.0.0.1:{port}"]
    process = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    fleet = Fleet("sim", firmware, [f"udpout:127.0.0.1:{p}" for p in ports], speedup, [process])
    try:
        time.sleep(1.0)
        if process.poll() is not None:
            out = process.stdout.read().decode() if process.stdout else ""
            pytest.fail(f"ftpgcs sim exited at once: {out}")
        yield fleet
    finally:
        _stop(fleet.processes)


@pytest.fixture
def ardupilot_fleet() -> Iterator[Fleet]:
    """ArduCopter SITL: instance K on TCP 5760 + 10 K, sysid K, at a speed-up."""
    binary = os.environ.get("ARDUPILOT_SITL")
    defaults = os.environ.get("ARDUPILOT_DEFAULTS")
    if not binary or not defaults:
        pytest.skip("ArduPilot SITL: set ARDUPILOT_SITL (arducopter) and ARDUPILOT_DEFAULTS")
    m = _vehicles()
    speedup = 5.0
    work = Path(tempfile.mkdtemp(prefix="ftpgcs-ardupilot-"))
    fleet = Fleet("ardupilot", "ardupilot", [], speedup)
    try:
        for k in range(1, m + 1):
            home = HOME + ",0"
            # Its own directory: SITL keeps eeprom.bin (parameters, the mission) in the cwd.
            cwd = work / f"vehicle-{k}"
            cwd.mkdir()
            cmd = [
                binary,
                "--model",
                "quad",
                "--speedup",
                str(speedup),
                "--sysid",
                str(k),
                "--defaults",
                defaults,
                "-I",
                str(k),
                "--home",
                home,
                "--wipe",
            ]
            fleet.processes.append(
                subprocess.Popen(
                    cmd,
                    cwd=cwd,
                    stdin=subprocess.DEVNULL,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
            )
            fleet.urls.append(f"tcp:127.0.0.1:{5760 + 10 * k}")
        time.sleep(2.0)
        yield fleet
    finally:
        _stop(fleet.processes)
        shutil.rmtree(work, ignore_errors=True)


@pytest.fixture
def px4_fleet() -> Iterator[Fleet]:
    """PX4 SITL with SIH: instance N (sysid N+1) sends its onboard stream to UDP 14540 + N."""
    binary = os.environ.get("PX4_SITL")
    if not binary:
        pytest.skip("PX4 SITL: set PX4_SITL to the px4 binary of a SIH build")
    m = _vehicles()
    speedup = 5.0
    etc = Path(os.environ.get("PX4_SITL_ETC") or Path(binary).resolve().parent.parent / "etc")
    lat, lon, alt = HOME.split(",")
    fleet = Fleet("px4", "px4", [], speedup)
    work = Path(tempfile.mkdtemp(prefix="ftpgcs-px4-"))
    try:
        for n in range(m):
            # Its own directory: PX4 keeps its parameters and its mission store (dataman)
            # in the cwd, and two instances in one directory overwrite each other's missions.
            cwd = work / f"vehicle-{n + 1}"
            cwd.mkdir()
            env = dict(
                os.environ,
                PX4_SIM_MODEL="sihsim_quadx",
                PX4_SIMULATOR="sihsim",
                PX4_SIM_SPEED_FACTOR=str(speedup),
                PX4_HOME_LAT=lat,
                PX4_HOME_LON=lon,
                PX4_HOME_ALT=alt,
            )
            fleet.processes.append(
                subprocess.Popen(
                    [binary, "-i", str(n), "-d", str(etc)],
                    cwd=cwd,
                    env=env,
                    stdin=subprocess.DEVNULL,
                    stdout=subprocess.DEVNULL,
                    stderr=subprocess.DEVNULL,
                )
            )
            fleet.urls.append(f"udpin:127.0.0.1:{14540 + n}")
        time.sleep(8.0)  # ready for take-off 5-8 s after start (field notes)
        yield fleet
    finally:
        _stop(fleet.processes)
        shutil.rmtree(work, ignore_errors=True)
