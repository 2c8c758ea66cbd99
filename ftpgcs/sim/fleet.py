"""A fleet of simulated copters in one process, on loopback, and the ``ftpgcs sim`` command.

Vehicle K (1-based) is system id K. By default it listens on ``udpin:127.0.0.1:14560+K``,
and a ground station reaches it with ``udpout:127.0.0.1:14560+K`` (the vehicle learns the
station's address from its first packet; our Connection sends a HEARTBEAT at once). Given one
``udpout:HOST:PORT`` link for the whole fleet, every vehicle sends to that one ground-station
port instead (the station listens with ``udpin:HOST:PORT`` and tells vehicles apart by sysid).
"""

from __future__ import annotations

import argparse
import math
import signal
import socket
import threading
from collections.abc import Sequence
from types import FrameType
from typing import Any

from ftpgcs.errors import FtpgcsError, InputError, ScenarioError
from ftpgcs.link.signing import SigningKey, signing_key_option
from ftpgcs.planning.wind import Wind
from ftpgcs.sim.kinematics import Flavour, FlightParams
from ftpgcs.sim.mavsdk_link import mavsdk_url
from ftpgcs.sim.vehicle import SimVehicle

DEFAULT_BASE_PORT = 14560
"""Vehicle K listens on DEFAULT_BASE_PORT + K."""


def free_udp_port(host: str = "127.0.0.1") -> int:
    """A UDP port that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind((host, 0))
        return int(sock.getsockname()[1])


def fleet_urls(vehicles: int, urls: Sequence[str] = (), free_ports: bool = False) -> list[str]:
    """Each vehicle's link (MAVSDK spelling), from the given URLs or the default ports.

    >>> fleet_urls(2)
    ['udpin://127.0.0.1:14561', 'udpin://127.0.0.1:14562']
    >>> fleet_urls(2, ["udpout:127.0.0.1:14550"])
    ['udpout://127.0.0.1:14550', 'udpout://127.0.0.1:14550']
    """
    if vehicles < 1:
        raise InputError(f"--vehicles must be at least 1, got {vehicles}")
    if not urls:
        if free_ports:
            return [f"udpin://127.0.0.1:{free_udp_port()}" for _ in range(vehicles)]
        if DEFAULT_BASE_PORT + vehicles > 65535:
            raise InputError(f"--vehicles {vehicles}: too many for the default ports")
        return [f"udpin://127.0.0.1:{DEFAULT_BASE_PORT + k}" for k in range(1, vehicles + 1)]
    parsed = [mavsdk_url(u) for u in urls]
    if len(parsed) == vehicles:
        listening = [u for u in parsed if u.startswith("udpin://")]
        if len(set(listening)) != len(listening):
            raise InputError("--listen: two vehicles cannot listen on the same port")
        return parsed
    if len(parsed) == 1 and parsed[0].startswith("udpout://"):
        return parsed * vehicles
    raise InputError(
        f"--listen given {len(parsed)} times for {vehicles} vehicles: give it once per vehicle, "
        "or once as udpout:HOST:PORT for one ground-station port that all vehicles send to"
    )


class SimFleet:
    """``vehicles`` simulated copters, sysids 1..M, all booted at ``home`` (lat, lon, alt).

    A context manager: every vehicle's thread and MAVSDK instance ends with it. The other
    keyword arguments go to each ``SimVehicle``.
    """

    def __init__(
        self,
        vehicles: int,
        home: tuple[float, float, float],
        *,
        firmware: Flavour | str = Flavour.ARDUPILOT,
        speedup: float = 1.0,
        urls: Sequence[str] = (),
        free_ports: bool = False,
        loss: float = 0.0,
        seed: int = 0,
        mute_after_s: float | None = None,
        mute_for_s: float | None = None,
        telemetry_hz: float = 4.0,
        ready_after_s: float = 0.0,
        params: FlightParams | None = None,
        signing_key: SigningKey | None = None,
        wind: Wind | None = None,
    ) -> None:
        links = fleet_urls(vehicles, urls, free_ports)
        self.vehicles = [
            SimVehicle(
                k,
                url,
                home,
                firmware=firmware,
                speedup=speedup,
                loss=loss,
                seed=seed,
                mute_after_s=mute_after_s,
                mute_for_s=mute_for_s,
                telemetry_hz=telemetry_hz,
                ready_after_s=ready_after_s,
                params=params,
                signing_key=signing_key,
                wind=wind,
            )
            for k, url in enumerate(links, start=1)
        ]

    @property
    def gcs_urls(self) -> list[str]:
        """Where a ground station reaches each vehicle, in our URL spelling."""
        return [v.gcs_url for v in self.vehicles]

    def vehicle(self, sysid: int) -> SimVehicle:
        for v in self.vehicles:
            if v.sysid == sysid:
                return v
        raise KeyError(sysid)

    def start(self) -> SimFleet:
        try:
            for v in self.vehicles:
                v.start()
        except BaseException:
            self.stop()
            raise
        return self

    def stop(self) -> None:
        for v in self.vehicles:
            v.stop()

    def __enter__(self) -> SimFleet:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()


def parse_home(text: str) -> tuple[float, float, float]:
    """``LAT,LON,ALT`` (degrees, degrees, metres AMSL).

    >>> parse_home("-35.363262,149.165237,584")
    (-35.363262, 149.165237, 584.0)
    """
    parts = text.split(",")
    try:
        lat, lon, alt = (float(p) for p in parts)
    except ValueError:
        raise InputError(
            f"--home {text!r}: expected LAT,LON,ALT, e.g. -35.3632,149.1652,584"
        ) from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180 and math.isfinite(alt)):
        raise InputError(f"--home {text!r}: latitude in [-90, 90], longitude in [-180, 180]")
    return lat, lon, alt


def parse_wind(text: str) -> Wind:
    """``SPEED,FROM_DEG``: m/s, and where it blows from (0 = north, 90 = east), as a
    forecast and a scenario's ``[wind]`` give it.

    >>> parse_wind("8,270")
    Wind(speed_m_s=8.0, from_deg=270.0, gust_m_s=None)
    """
    parts = text.split(",")
    try:
        speed, from_deg = (float(p) for p in parts)
    except ValueError:
        raise InputError(
            f"--wind {text!r}: expected SPEED,FROM_DEG (m/s, and where it blows from in "
            "degrees, 0 = north), e.g. 8,270"
        ) from None
    try:
        return Wind(speed, from_deg)
    except ScenarioError as error:
        raise InputError(f"--wind {text!r}: {error.problem}") from None


def run_sim(args: argparse.Namespace, stop: threading.Event | None = None) -> int:
    """``ftpgcs sim``: start the fleet, print one line per vehicle, run until Ctrl-C/SIGTERM.

    Options (``ftpgcs sim``'s, declared in ftpgcs/cli/demo.py):
      --vehicles M          copters, system ids 1..M (default 1)
      --home LAT,LON,ALT    where they boot; ALT in metres AMSL (required)
      --listen URL          repeatable: vehicle K's link, in order; default
                            udpin:127.0.0.1:14560+K. One udpout:HOST:PORT for all: every
                            vehicle sends to that ground-station port.
      --speedup K           simulated time runs K times faster than the wall clock (default 1)
      --firmware F          ardupilot (default) or px4: protocol and flight behaviour
      --loss P              drop each message, both ways, with probability P (default 0)
      --mute-after S        every vehicle goes silent after S simulated seconds
      --mute-for S          ... for S simulated seconds, then is heard again
      --seed N              seed of the --loss draws (default 0)
      --telemetry-hz HZ     GLOBAL_POSITION_INT per simulated second (default 4)
      --signing-key FILE    require MAVLink 2 signing with this key; sign what is sent
      --wind SPEED,FROM_DEG the copters fly in this wind (m/s, from degrees; default still
                            air) and send their estimate of it (WIND / WIND_COV, as asked)

    ``stop``: an event that ends the run (for tests); otherwise SIGINT or SIGTERM does.
    """
    home = parse_home(args.home)
    wind_text = getattr(args, "wind", None)
    wind = None if wind_text is None else parse_wind(wind_text)
    if not (math.isfinite(args.speedup) and args.speedup > 0):
        raise InputError(f"--speedup must be > 0, got {args.speedup}")
    if not 0.0 <= args.loss <= 1.0:
        raise InputError(f"--loss must be in [0, 1], got {args.loss}")
    mute_for = getattr(args, "mute_for", None)
    if mute_for is not None and (getattr(args, "mute_after", None) is None or not mute_for >= 0):
        raise InputError(f"--mute-for {mute_for:g}: needs --mute-after, and S >= 0")
    fleet = SimFleet(
        args.vehicles,
        home,
        firmware=args.firmware,
        speedup=args.speedup,
        urls=args.listen,
        loss=args.loss,
        seed=args.seed,
        mute_after_s=getattr(args, "mute_after", None),
        mute_for_s=mute_for,
        telemetry_hz=getattr(args, "telemetry_hz", 4.0),
        signing_key=signing_key_option(getattr(args, "signing_key", None)),
        wind=wind,
    )
    done = stop or threading.Event()
    previous: list[tuple[signal.Signals, Any]] = []

    def on_signal(signum: int, _frame: FrameType | None) -> None:
        done.set()

    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous.append((sig, signal.signal(sig, on_signal)))
    try:
        with fleet:
            for v in fleet.vehicles:
                print(
                    f"vehicle {v.sysid}: sysid {v.sysid} {v.firmware} on {v.url} "
                    f"(ground station: {v.gcs_url})",
                    flush=True,
                )
            if fleet.vehicles[0].signing_key is not None:
                key = fleet.vehicles[0].signing_key
                print(f"MAVLink 2 signing required (key {key.fingerprint})", flush=True)
            if wind is not None:
                print(f"flying in {wind.describe()}", flush=True)
            print(f"speed-up {args.speedup:g}; Ctrl-C to stop", flush=True)
            while not done.wait(0.5):
                for v in fleet.vehicles:
                    if v.failure is not None:
                        raise FtpgcsError(
                            f"vehicle {v.sysid}: the simulation stopped: {v.failure!r}"
                        )
    finally:
        for signum, handler in previous:
            signal.signal(signum, handler)
    return 0
