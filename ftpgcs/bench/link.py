"""`ftpgcs bench link`: upload a real plan's missions through lossy links and count the outcomes.

A scenario (default: the bundled Fig. 7 field, flown by 3 copters) is planned once; its
missions are uploaded with ``upload_fleet``, as ``ftpgcs plan --upload`` does, to our
simulated copters (MAVSDK's mission server) through one ``UdpRelay`` per vehicle that loses
each datagram with probability p both ways, duplicates it with p/3 and reorders it with p/3.
Each loss rate is run ``repeats`` times with other seeds.

Every upload is then judged independently of what ``upload_fleet`` said: the relay is made
clean and the mission downloaded again. An upload is *verified* when it was reported ok and
the vehicle holds it; a *clear error* when it failed with an error naming its vehicle;
*unverified* (which must never happen) when it was reported ok but the vehicle holds
something else, or failed without saying which vehicle.
"""

from __future__ import annotations

import contextlib
import csv
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

from ftpgcs.errors import FtpgcsError, InputError
from ftpgcs.items import Firmware
from ftpgcs.link.fleet import FleetLinks, VehicleTarget, fleet_targets, upload_fleet
from ftpgcs.link.mission_protocol import differences, download
from ftpgcs.mission import Mission

DEFAULT_RATES = (0.0, 0.1, 0.2, 0.3, 0.4)
DEFAULT_REPEATS = 3
DEFAULT_VEHICLES = 3
FIRMWARE = Firmware.ARDUPILOT
VERIFIED_UP_TO = 0.3
"""Issue 10's target: every upload at this loss rate or less ends verified."""
HEARTBEAT_WAIT_S = 20.0
CSV_NAME = "link.csv"
COLUMNS = (
    "loss_pct",
    "repeat",
    "seed",
    "vehicle",
    "items",
    "outcome",
    "seconds",
    "attempts",
    "acknowledged",
    "item_sends",
    "error",
)

VERIFIED = "verified"
CLEAR_ERROR = "clear error"
UNVERIFIED = "unverified"


@dataclass(frozen=True)
class Upload:
    """One vehicle's upload at one loss rate and seed."""

    loss: float
    repeat: int
    seed: int
    vehicle: int
    items: int
    outcome: str
    seconds: float
    """Until verified (the protocol's own time), or until the fleet's upload call ended."""
    attempts: int | None
    acknowledged: bool | None
    item_sends: int | None
    error: str | None

    def csv_row(self) -> list[str]:
        return [
            f"{100 * self.loss:g}",
            str(self.repeat),
            str(self.seed),
            str(self.vehicle),
            str(self.items),
            self.outcome,
            f"{self.seconds:.3f}",
            "" if self.attempts is None else str(self.attempts),
            "" if self.acknowledged is None else ("yes" if self.acknowledged else "no"),
            "" if self.item_sends is None else str(self.item_sends),
            self.error or "",
        ]


@dataclass(frozen=True)
class RateSummary:
    loss: float
    uploads: int
    verified: int
    clear_errors: int
    unverified: int
    median_s: float
    worst_s: float
    vs_clean: float | None
    """Median time over the clean link's median time (None without a clean run)."""


def parse_rates(text: str) -> list[float]:
    """``--rates 0,10,20`` (per cent) as probabilities.

    >>> parse_rates("0,10,40")
    [0.0, 0.1, 0.4]
    """
    try:
        rates = [float(part) / 100.0 for part in text.split(",") if part.strip()]
    except ValueError:
        raise InputError(f"--rates {text!r}: expected per cents separated by commas") from None
    if not rates or not all(0.0 <= r < 1.0 for r in rates):
        raise InputError(f"--rates {text!r}: every rate must be in 0..99 per cent")
    return rates


def default_scenario() -> Path:
    from ftpgcs.demo import bundled_example

    return bundled_example()


def plan_missions(scenario_path: Path, vehicles: int) -> tuple[list[Mission], tuple[float, ...]]:
    """The scenario's missions for ``vehicles`` copters (ArduPilot), and its base (lat, lon,
    alt): what the upload is measured on."""
    from ftpgcs.mission import planning_problem, scenario_missions
    from ftpgcs.planning.solve import plan
    from ftpgcs.scenario import load_scenario

    scenario = load_scenario(scenario_path)
    fleet = replace(scenario.problem.fleet, vehicles=vehicles)
    scenario = replace(scenario, problem=replace(scenario.problem, fleet=fleet))
    flight_plan = plan(planning_problem(scenario, FIRMWARE), "vrp")
    missions = scenario_missions(scenario, flight_plan, FIRMWARE).missions
    home = (scenario.base.lat_deg, scenario.base.lon_deg, scenario.base.alt_amsl_m)
    return list(missions), home


def upload_once(
    missions: Sequence[Mission], home: tuple[float, ...], loss: float, seed: int, repeat: int
) -> list[Upload]:
    """One fleet upload through lossy relays, each vehicle judged by a clean download."""
    from ftpgcs.sim.mavsdk_link import quiet_mavsdk
    from ftpgcs.sim.relay import UdpRelay, free_udp_port
    from ftpgcs.sim.vehicle import SimVehicle

    m = len(missions)
    lat, lon, alt = home
    quiet_mavsdk()
    with contextlib.ExitStack() as stack:
        ports = [free_udp_port() for _ in range(m)]
        for k, port in enumerate(ports, start=1):
            vehicle = SimVehicle(
                k, f"udpin:127.0.0.1:{port}", (lat, lon, alt), firmware=FIRMWARE.value, quiet=False
            )
            stack.enter_context(vehicle)
        relays = []
        try:
            for k, port in enumerate(ports):
                relay = UdpRelay(
                    0,
                    port,
                    drop=loss,
                    duplicate=loss / 3,
                    reorder=loss / 3,
                    seed=seed * 100 + k,
                )
                relays.append(relay.start())
            targets = fleet_targets([f"udpout:127.0.0.1:{r.listen_port}" for r in relays], m)
            with FleetLinks(targets) as links:
                start = time.monotonic()
                outcomes = upload_fleet(
                    targets,
                    list(missions),
                    FIRMWARE,
                    links=links,
                    heartbeat_wait_s=HEARTBEAT_WAIT_S,
                )
                elapsed = time.monotonic() - start
                for relay in relays:
                    relay.set_faults()  # the judge reads over a clean link
                held = [_holds(links, t, missions[t.vehicle - 1]) for t in targets]
        finally:
            for relay in relays:
                relay.stop()
    rows = []
    for outcome, holds in zip(outcomes, held, strict=True):
        transfer = outcome.transfer
        if outcome.ok:
            verdict = VERIFIED if holds else UNVERIFIED
        else:
            named = outcome.error is not None and f"vehicle {outcome.sysid}" in outcome.error
            verdict = CLEAR_ERROR if named else UNVERIFIED
        rows.append(
            Upload(
                loss,
                repeat,
                seed,
                outcome.vehicle,
                len(missions[outcome.vehicle - 1].items),
                verdict,
                transfer.seconds if transfer is not None else elapsed,
                transfer.attempts if transfer is not None else None,
                transfer.acknowledged if transfer is not None else None,
                transfer.item_sends if transfer is not None else None,
                outcome.error,
            )
        )
    return rows


def _holds(links: FleetLinks, target: VehicleTarget, mission: Mission) -> bool:
    try:
        read = download(links.link(target))
    except FtpgcsError:
        return False
    return not differences(mission.items, read, FIRMWARE)


def run(
    scenario: Path | None,
    out_dir: Path,
    *,
    vehicles: int = DEFAULT_VEHICLES,
    rates: Sequence[float] = DEFAULT_RATES,
    repeats: int = DEFAULT_REPEATS,
    progress: Callable[[str], None] | None = None,
) -> tuple[list[Upload], Path]:
    """Every rate, ``repeats`` seeds each; the uploads and the CSV written."""
    if repeats < 1:
        raise InputError(f"--repeats must be at least 1, got {repeats}")
    if vehicles < 1:
        raise InputError(f"--vehicles must be at least 1, got {vehicles}")
    path = scenario or default_scenario()
    if not path.is_file():
        raise InputError(f"--scenario {path}: no such file")
    missions, home = plan_missions(path, vehicles)
    rows: list[Upload] = []
    for loss in rates:
        for repeat in range(1, repeats + 1):
            seed = round(loss * 1000) + repeat
            done = upload_once(missions, home, loss, seed, repeat)
            rows.extend(done)
            if progress is not None:
                verdicts = ", ".join(f"v{u.vehicle} {u.outcome} {u.seconds:.1f} s" for u in done)
                progress(f"loss {100 * loss:g} % seed {seed}: {verdicts}")
    out_dir.mkdir(parents=True, exist_ok=True)
    csv_path = out_dir / CSV_NAME
    with csv_path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(COLUMNS)
        writer.writerows(u.csv_row() for u in rows)
    return rows, csv_path


def summarise(rows: Sequence[Upload]) -> list[RateSummary]:
    rates = sorted({u.loss for u in rows})
    clean = [u.seconds for u in rows if u.loss == 0.0 and u.outcome == VERIFIED]
    clean_median = statistics.median(clean) if clean else None
    out = []
    for loss in rates:
        at = [u for u in rows if u.loss == loss]
        times = [u.seconds for u in at]
        median = statistics.median(times)
        out.append(
            RateSummary(
                loss,
                len(at),
                sum(u.outcome == VERIFIED for u in at),
                sum(u.outcome == CLEAR_ERROR for u in at),
                sum(u.outcome == UNVERIFIED for u in at),
                median,
                max(times),
                median / clean_median if clean_median else None,
            )
        )
    return out


def format_table(summaries: Sequence[RateSummary]) -> str:
    lines = [
        "| loss both ways (+ dup, reorder p/3) | uploads | verified | clear error "
        "| unverified | median s | worst s | median vs clean |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for s in summaries:
        ratio = "-" if s.vs_clean is None else f"{s.vs_clean:.0f}x"
        lines.append(
            f"| {100 * s.loss:g} % | {s.uploads} | {s.verified} | {s.clear_errors} "
            f"| {s.unverified} | {s.median_s:.2f} | {s.worst_s:.2f} | {ratio} |"
        )
    return "\n".join(lines)


def failures(rows: Sequence[Upload]) -> list[str]:
    """Where the targets are missed: an unverified upload anywhere, an error up to 30 %."""
    why = []
    for u in rows:
        where = f"loss {100 * u.loss:g} % seed {u.seed} vehicle {u.vehicle}"
        if u.outcome == UNVERIFIED:
            why.append(f"{where}: reported ok but not held, or failed unnamed: {u.error}")
        elif u.outcome == CLEAR_ERROR and u.loss <= VERIFIED_UP_TO + 1e-9:
            why.append(f"{where}: not verified: {u.error}")
    return why
