"""Real autopilot simulators (ArduCopter SITL, PX4 SITL with SIH) for a fleet, on loopback.

``SitlFleet(firmware, vehicles, home)`` starts one autopilot process per vehicle, each in its
own fresh temporary working directory (ArduCopter keeps ``eeprom.bin`` there, PX4 its
parameters and its mission store, ``dataman``: two instances in one directory overwrite each
other's missions), and stops them all and removes the directories when its ``with`` block ends.

- ArduCopter instance I: ``arducopter --wipe --model quad --speedup S --sysid I --defaults
  $ARDUPILOT_DEFAULTS -I I --home LAT,LON,ALT,0``, reached at ``tcp:127.0.0.1:5760+10I``,
  sysid I. By default vehicle K is instance K.
- PX4 instance N: ``px4 -i N -d $PX4_SITL_ETC`` with ``PX4_SIM_MODEL=sihsim_quadx``,
  ``PX4_SIMULATOR=sihsim``, ``PX4_SIM_SPEED_FACTOR``, ``PX4_HOME_LAT/LON/ALT``, reached at
  ``udpin:127.0.0.1:14540+N`` (14549 for every N > 9), sysid N+1. By default vehicle K is
  instance K-1.

``params`` (name -> value) are set on every vehicle from its start. ArduCopter reads them as a
second defaults file, ``--defaults $ARDUPILOT_DEFAULTS,extra.parm`` (written in each vehicle's
directory), after copter.parm, so they win: the way to give SITL its simulated wind
(``SIM_WIND_SPD``, ``SIM_WIND_DIR``, ``SIM_WIND_TURB``, ``SIM_WIND_T``) or GNSS noise. PX4 is
refused any: its SIH has no wind model (no ``SIH_WIND_*``), and a parameter set after boot
would not be in force from the start as ArduCopter's are.

So by default vehicle K is sysid K on both firmwares. ``first_instance`` shifts the instances
(and with them the ports and the sysids): pass ``sysids`` on to
``ftpgcs.link.fleet.fleet_targets(urls, m, sysids)`` (or ``--sysids``).

The fleet does not wait for the vehicles to be ready: the upload waits for their HEARTBEATs
(give it a generous connect timeout, e.g. 60 s), and arming retries while pre-arm checks fail.
``start`` only watches the processes for a moment (``settle_s``: 1.5 s for ArduCopter, PX4's
8 s boot for PX4), so that one that exits at once is a LinkError naming it.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from ftpgcs.errors import InputError, LinkError
from ftpgcs.items import Firmware

STOP_WAIT_S = 10.0
"""How long the processes get to end after SIGTERM before they are killed."""
SETTLE_S = {"ardupilot": 1.5, "px4": 8.0}
"""How long ``start`` watches the new processes (one that exits meanwhile exited at once).

PX4 gets the boot time that the sitl_tests fixture gives it (ready 5-8 s after start): here,
once in three demo runs, a mission uploaded to PX4 during its first seconds (at a 5x speed-up,
beside other simulators) was answered MISSION_ACK ERROR.
"""
LOG_NAME = "sitl.log"
EXTRA_PARAMS_NAME = "extra.parm"
"""ArduCopter's second defaults file, in each vehicle's directory: ``params``, one a line."""

_ARDUPILOT_BASE_PORT = 5760  # instance I serves MAVLink (SERIAL0) on TCP 5760 + 10 I
_PX4_BASE_PORT = 14540  # instance N sends its onboard stream to UDP 14540 + N ...
_PX4_LAST_OWN_PORT = 9  # ... up to N = 9, and every later instance to 14549 too


def _hint() -> str:
    """How to set the variables, where the workplace's SITL builds lie beside the checkout."""
    here = Path(__file__).resolve().parents
    install = here[3] / "shared" / "sitl" / "install" if len(here) > 3 else None
    if install is not None and install.is_file():
        return f'; eval "$({install})" does it here'
    return ""


@dataclass(frozen=True)
class _Process:
    vehicle: int
    instance: int
    cwd: Path
    popen: subprocess.Popen[bytes]
    log: IO[bytes]


class SitlFleet:
    """``vehicles`` SITL autopilots of one ``firmware``, booted at ``home`` (lat, lon, alt AMSL).

    A context manager (``start`` / ``stop`` too). The constructor checks the environment
    (InputError naming the missing variables) and starts nothing.
    """

    def __init__(
        self,
        firmware: Firmware | str,
        vehicles: int,
        home: tuple[float, float, float],
        *,
        speedup: float = 5.0,
        first_instance: int | None = None,
        settle_s: float | None = None,
        params: Mapping[str, float] | None = None,
    ) -> None:
        try:
            self.firmware = Firmware(firmware)
        except ValueError:
            raise InputError(
                f"SITL firmware {firmware!r}: expected one of "
                + ", ".join(f.value for f in Firmware)
            ) from None
        if vehicles < 1:
            raise InputError(f"a SITL fleet needs at least 1 vehicle, got {vehicles}")
        if not speedup > 0.0:
            raise InputError(f"SITL speed-up must be > 0, got {speedup}")
        self.params = _checked_params(self.firmware, params or {})
        self.vehicles = vehicles
        self.home = home
        self._speedup = float(speedup)
        self.settle_s = SETTLE_S[self.firmware.value] if settle_s is None else settle_s
        default_first = 1 if self.firmware is Firmware.ARDUPILOT else 0
        first = default_first if first_instance is None else first_instance
        self.instances = list(range(first, first + vehicles))
        if first < 0 or self._port(self.instances[-1]) > 65535 or self._sysid(first) < 1:
            raise InputError(f"SITL first instance {first}: out of range for {vehicles} vehicles")
        ports = [self._port(i) for i in self.instances]
        if len(set(ports)) < len(ports):
            raise InputError(
                f"SITL first instance {first}: PX4 instances {_PX4_LAST_OWN_PORT} and above all "
                f"send to UDP {_PX4_BASE_PORT + _PX4_LAST_OWN_PORT}, so at most one of "
                f"{vehicles} vehicles may be there"
            )
        if self.firmware is Firmware.ARDUPILOT:
            self._binary, self._defaults = self._ardupilot_env()
        else:
            self._binary, self._etc = self._px4_env()
        self._processes: list[_Process] = []
        self._workdir: Path | None = None

    # -- the environment ----------------------------------------------------------------------

    @staticmethod
    def _ardupilot_env() -> tuple[Path, Path]:
        binary = os.environ.get("ARDUPILOT_SITL")
        defaults = os.environ.get("ARDUPILOT_DEFAULTS")
        missing = [
            n for n, v in (("ARDUPILOT_SITL", binary), ("ARDUPILOT_DEFAULTS", defaults)) if not v
        ]
        if missing or binary is None or defaults is None:
            raise InputError(
                f"ArduPilot SITL: {' and '.join(missing)} not set: set ARDUPILOT_SITL (the "
                "arducopter binary) and ARDUPILOT_DEFAULTS (copter.parm)" + _hint()
            )
        return _existing("ARDUPILOT_SITL", binary), _existing("ARDUPILOT_DEFAULTS", defaults)

    @staticmethod
    def _px4_env() -> tuple[Path, Path]:
        binary = os.environ.get("PX4_SITL")
        etc = os.environ.get("PX4_SITL_ETC")
        missing = [n for n, v in (("PX4_SITL", binary), ("PX4_SITL_ETC", etc)) if not v]
        if missing or binary is None or etc is None:
            raise InputError(
                f"PX4 SITL: {' and '.join(missing)} not set: set PX4_SITL (the px4 binary of a "
                "SIH build) and PX4_SITL_ETC (its etc folder)" + _hint()
            )
        return _existing("PX4_SITL", binary), _existing("PX4_SITL_ETC", etc)

    # -- where the vehicles are ---------------------------------------------------------------

    def _port(self, instance: int) -> int:
        if self.firmware is Firmware.ARDUPILOT:
            return _ARDUPILOT_BASE_PORT + 10 * instance
        # PX4's px4-rc.mavlink gives instances 0..9 a port each and sends every later one to
        # 14549 as well, to stay clear of the ports above.
        return _PX4_BASE_PORT + min(instance, _PX4_LAST_OWN_PORT)

    def _sysid(self, instance: int) -> int:
        return instance if self.firmware is Firmware.ARDUPILOT else instance + 1

    @property
    def urls(self) -> list[str]:
        """Where a ground station reaches each vehicle, in vehicle order."""
        scheme = "tcp" if self.firmware is Firmware.ARDUPILOT else "udpin"
        return [f"{scheme}:127.0.0.1:{self._port(i)}" for i in self.instances]

    @property
    def sysids(self) -> list[int]:
        """Each vehicle's system id, in vehicle order."""
        return [self._sysid(i) for i in self.instances]

    @property
    def speedup(self) -> float:
        return self._speedup

    @property
    def label(self) -> str:
        """``ArduCopter SITL`` or ``PX4 SITL``, for messages."""
        return "ArduCopter SITL" if self.firmware is Firmware.ARDUPILOT else "PX4 SITL"

    @property
    def pids(self) -> list[int]:
        """The running processes' ids, in vehicle order (empty when stopped)."""
        return [p.popen.pid for p in self._processes]

    @property
    def workdir(self) -> Path | None:
        """The temporary directory holding each vehicle's working directory, while running."""
        return self._workdir

    # -- starting and stopping ----------------------------------------------------------------

    def _command(self, instance: int, cwd: Path) -> tuple[list[str], dict[str, str] | None]:
        lat, lon, alt = self.home
        if self.firmware is Firmware.ARDUPILOT:
            defaults = str(self._defaults)
            if self.params:
                # After copter.parm, so that these win over its values.
                extra = cwd / EXTRA_PARAMS_NAME
                extra.write_text("".join(f"{k} {v!r}\n" for k, v in self.params.items()))
                defaults += f",{extra}"
            cmd = [
                str(self._binary),
                "--wipe",
                "--model",
                "quad",
                "--speedup",
                f"{self._speedup:g}",
                "--sysid",
                str(self._sysid(instance)),
                "--defaults",
                defaults,
                "-I",
                str(instance),
                "--home",
                f"{lat!r},{lon!r},{alt!r},0",
            ]
            return cmd, None
        env = dict(
            os.environ,
            PX4_SIM_MODEL="sihsim_quadx",
            PX4_SIMULATOR="sihsim",
            PX4_SIM_SPEED_FACTOR=f"{self._speedup:g}",
            PX4_HOME_LAT=repr(lat),
            PX4_HOME_LON=repr(lon),
            PX4_HOME_ALT=repr(alt),
        )
        return [str(self._binary), "-i", str(instance), "-d", str(self._etc)], env

    def start(self) -> SitlFleet:
        if self._processes:
            raise RuntimeError("this SITL fleet is already running")
        try:
            self._workdir = Path(tempfile.mkdtemp(prefix=f"ftpgcs-sitl-{self.firmware}-"))
            for k, instance in enumerate(self.instances, start=1):
                cwd = self._workdir / f"vehicle-{k}"
                cwd.mkdir()
                cmd, env = self._command(instance, cwd)
                log = (cwd / LOG_NAME).open("wb")
                try:
                    popen = subprocess.Popen(
                        cmd, cwd=cwd, env=env, stdin=subprocess.DEVNULL, stdout=log, stderr=log
                    )
                except OSError as error:
                    log.close()
                    raise LinkError(
                        f"{self.label} vehicle {k} (instance {instance}): cannot start "
                        f"{cmd[0]}: {error}"
                    ) from None
                self._processes.append(_Process(k, instance, cwd, popen, log))
            self._check_alive()
        except BaseException:
            self.stop()
            raise
        return self

    def _check_alive(self) -> None:
        """A LinkError naming the first process that exits within ``settle_s`` of the start."""
        deadline = time.monotonic() + self.settle_s
        while True:
            for p in self._processes:
                code = p.popen.poll()
                if code is not None:
                    raise LinkError(
                        f"{self.label} vehicle {p.vehicle} (instance {p.instance}) exited at "
                        f"once with status {code}{_last_line(p)}"
                    )
            if time.monotonic() >= deadline:
                return
            time.sleep(0.1)

    def stop(self) -> None:
        """SIGTERM every process, wait up to STOP_WAIT_S, SIGKILL the rest; remove the dirs."""
        processes, self._processes = self._processes, []
        for p in processes:
            if p.popen.poll() is None:
                p.popen.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + STOP_WAIT_S
        for p in processes:
            try:
                p.popen.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.popen.kill()
                p.popen.wait()
            p.log.close()
        if self._workdir is not None:
            shutil.rmtree(self._workdir, ignore_errors=True)
            self._workdir = None

    def __enter__(self) -> SitlFleet:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _checked_params(firmware: Firmware, params: Mapping[str, float]) -> dict[str, float]:
    """``params`` as name -> float; InputError for PX4 (SIH has no wind model) or a bad one."""
    if not params:
        return {}
    if firmware is Firmware.PX4:
        raise InputError(
            f"PX4 SITL: cannot set {', '.join(params)}: its SIH simulator has no wind model "
            "(no SIH_WIND_* parameters), and ftpgcs sets no PX4 parameter at start"
        )
    out = {}
    for name, value in params.items():
        # A parameter file line is NAME VALUE: a name with a space or comma would break it.
        if not name or not all(c.isalnum() or c == "_" for c in name) or len(name) > 16:
            raise InputError(f"ArduCopter SITL parameter {name!r}: not a parameter name")
        if isinstance(value, bool) or not isinstance(value, int | float) or value != value:
            raise InputError(f"ArduCopter SITL parameter {name}: {value!r} is not a number")
        out[name] = float(value)
    return out


def _existing(name: str, value: str) -> Path:
    path = Path(value)
    if not path.exists():
        raise InputError(f"{name}={value}: no such file or directory")
    return path


def _last_line(p: _Process) -> str:
    """``: <its last line of output>``, if it wrote any."""
    p.log.flush()
    try:
        lines = (p.cwd / LOG_NAME).read_text(errors="replace").splitlines()
    except OSError:
        return ""
    last = next((line.strip() for line in reversed(lines) if line.strip()), "")
    return f": {last[:200]}" if last else ""
