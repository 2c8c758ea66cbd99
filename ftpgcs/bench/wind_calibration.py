"""Fly ArduCopter SITL in simulated wind and measure ground speed, leg time, lean and hover hold.

``python3 -m ftpgcs.bench.wind_calibration --out DIR`` starts one ArduCopter SITL per wind
direction (``--from-deg``; instances 20 and up, TCP 5960 + 10k, so the CI's low instances stay
free; at most MAX_PARALLEL at a time), its wind direction from a second defaults file
(``SIM_WIND_DIR``, ``SIM_WIND_SPD 0``, ``SIM_WIND_TURB 0``). It takes off to ALT_M in GUIDED;
then for each case (wind speed, commanded speed) it sets ``SIM_WIND_SPD`` and ``WPNAV_SPEED``
by PARAM_SET and flies in AUTO a mission (DO_CHANGE_SPEED first) of out-and-back legs of LEG_M
along eight headings, a HOVER_S hover, a climb to CLIMB_TO_M and a descent back.

Positions come from SIM_STATE (the simulator's true position, not the EKF's). Per item it
writes one CSV row (``wind_legs.csv``): heading, SIM_WIND_SPD along / across the leg (not
scaled to the altitude: see ``wind_at_alt_m_s``), the leg's time between MISSION_ITEM_REACHED
events, the mean ground speed and lean over the steady middle of the leg, and the largest
offset from the line or the point. An item not reached within STALL_S is measured, marked
``stalled`` and skipped. ``summary.txt`` gives the airspeeds of the legs that lean and drag
limited, the stalls and the hovers; ``--summarise CSV`` writes it again from a kept CSV.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

from ftpgcs.errors import InputError, LinkError

HOME = (-35.363262, 149.165237, 584.0)
ALT_M = 30.0
CLIMB_TO_M = 60.0
LEG_M = 300.0
HOVER_S = 30
STEADY = (0.3, 0.7)
"""The fraction of a leg's length whose samples count as steady flight (no accelerations)."""
FIRST_INSTANCE = 20
SPEEDUP = 8.0
HEADINGS_DEG = (0.0, 90.0, 45.0, 135.0)
"""Each flown out and back: eight headings."""
WIND_FROM_DEG = (0.0, 250.0)
WIND_SPEEDS_M_S = (0.0, 5.0, 10.0, 13.0, 15.0)
COMMANDED_M_S = (8.0, 12.0)
EARTH_R_M = 6378137.0
STALL_S = 150.0
"""Simulated seconds one mission item may take before it is measured as stalled and skipped."""
STALL_WINDOW_S = 60.0
WIND_T_ALT_M = 60.0
"""SIM_WIND_T_ALT's default: below it SITL scales the wind down (SIM_WIND_T 0: square law)."""
LIMITED_MARGIN_M_S = 0.3
"""A leg this much slower than commanded counts as limited by lean and drag."""
MAX_PARALLEL = 2
CSV_NAME = "wind_legs.csv"
SUMMARY_NAME = "summary.txt"


@dataclass(frozen=True)
class LegRow:
    """One flown mission item: a horizontal leg, the hover, the climb or the descent."""

    wind_from_deg: float
    wind_m_s: float
    commanded_m_s: float
    seq: int
    kind: str
    heading_deg: float
    wind_along_m_s: float
    wind_across_m_s: float
    distance_m: float
    time_s: float
    steady_ground_m_s: float
    steady_lean_deg: float
    max_lean_deg: float
    max_offset_m: float


def wind_components(
    wind_from_deg: float, wind_m_s: float, heading_deg: float
) -> tuple[float, float]:
    """(along, across) of the wind for a leg of ``heading_deg``: along > 0 is a tailwind."""
    towards = math.radians(wind_from_deg + 180.0)
    w_n, w_e = wind_m_s * math.cos(towards), wind_m_s * math.sin(towards)
    h = math.radians(heading_deg)
    along = w_n * math.cos(h) + w_e * math.sin(h)
    across = -w_n * math.sin(h) + w_e * math.cos(h)
    return along, across


def _ne_m(lat: float, lon: float) -> tuple[float, float]:
    """Local metres north / east of HOME."""
    north = math.radians(lat - HOME[0]) * EARTH_R_M
    east = math.radians(lon - HOME[1]) * EARTH_R_M * math.cos(math.radians(HOME[0]))
    return north, east


def _latlon(north_m: float, east_m: float) -> tuple[float, float]:
    lat = HOME[0] + math.degrees(north_m / EARTH_R_M)
    lon = HOME[1] + math.degrees(east_m / (EARTH_R_M * math.cos(math.radians(HOME[0]))))
    return lat, lon


@dataclass(frozen=True)
class _Item:
    kind: str
    north_m: float
    east_m: float
    alt_m: float
    hold_s: int = 0


def _items() -> list[_Item]:
    """The mission after the speed item: legs out and back, hover, climb, descent."""
    items: list[_Item] = [_Item("start", 0.0, 0.0, ALT_M)]
    for h in HEADINGS_DEG:
        r = math.radians(h)
        items.append(_Item("leg", LEG_M * math.cos(r), LEG_M * math.sin(r), ALT_M))
        items.append(_Item("leg", 0.0, 0.0, ALT_M))
    items.append(_Item("hover", 0.0, 0.0, ALT_M, HOVER_S))
    items.append(_Item("climb", 0.0, 0.0, CLIMB_TO_M))
    items.append(_Item("descent", 0.0, 0.0, ALT_M))
    return items


@dataclass
class _Sample:
    t_s: float
    north_m: float
    east_m: float
    alt_m: float
    lean_deg: float


class _Vehicle:
    """One SITL process and its MAVLink link."""

    def __init__(self, instance: int, wind_from_deg: float, speedup: float) -> None:
        binary = os.environ.get("ARDUPILOT_SITL")
        defaults = os.environ.get("ARDUPILOT_DEFAULTS")
        if not binary or not defaults:
            raise InputError(
                'ARDUPILOT_SITL / ARDUPILOT_DEFAULTS unset: eval "$(../shared/sitl/install)"'
            )
        self.instance = instance
        self.sysid = instance
        self.workdir = Path(tempfile.mkdtemp(prefix=f"ftpgcs-wind-{instance}-"))
        extra = self.workdir / "wind.parm"
        extra.write_text(f"SIM_WIND_DIR {wind_from_deg:g}\nSIM_WIND_SPD 0\nSIM_WIND_TURB 0\n")
        cmd = [
            binary,
            "--wipe",
            "--model",
            "+",
            "--speedup",
            f"{speedup:g}",
            "--sysid",
            str(self.sysid),
            "--defaults",
            f"{defaults},{extra}",
            "-I",
            str(instance),
            "--home",
            f"{HOME[0]},{HOME[1]},{HOME[2]},0",
        ]
        self._log = (self.workdir / "sitl.log").open("wb")
        self.proc = subprocess.Popen(
            cmd,
            cwd=self.workdir,
            stdin=subprocess.DEVNULL,
            stdout=self._log,
            stderr=self._log,
        )
        from pymavlink import mavutil

        self.mavutil: Any = mavutil
        port = 5760 + 10 * instance
        deadline = time.monotonic() + 30.0
        while True:
            try:
                self.mav: Any = mavutil.mavlink_connection(
                    f"tcp:127.0.0.1:{port}", source_system=255, autoreconnect=False
                )
                break
            except OSError:
                if time.monotonic() > deadline or self.proc.poll() is not None:
                    self.stop()
                    raise LinkError(f"SITL instance {instance}: no TCP {port}") from None
                time.sleep(0.5)
        self.samples: list[_Sample] = []
        self.reached: list[tuple[int, float]] = []
        self._lean_deg = 0.0
        self.t_s = 0.0
        self._last_hb = 0.0

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()
        shutil.rmtree(self.workdir, ignore_errors=True)

    def pump(self, wait_s: float = 0.2) -> Any:
        """Read messages for up to ``wait_s`` wall seconds, recording samples; the last one."""
        now = time.monotonic()
        if now - self._last_hb > 1.0:
            self._last_hb = now
            self.mav.mav.heartbeat_send(6, 8, 0, 0, 0)
        msg = self.mav.recv_match(blocking=True, timeout=wait_s)
        if msg is None:
            return None
        if msg.get_srcSystem() != self.sysid:
            return msg
        kind = msg.get_type()
        if kind == "SYSTEM_TIME":
            self.t_s = msg.time_boot_ms / 1000.0
        elif kind == "ATTITUDE":
            self.t_s = msg.time_boot_ms / 1000.0
            self._lean_deg = math.degrees(
                math.acos(max(-1.0, min(1.0, math.cos(msg.roll) * math.cos(msg.pitch))))
            )
        elif kind == "SIM_STATE":
            n, e = _ne_m(msg.lat_int * 1e-7, msg.lon_int * 1e-7)
            self.samples.append(_Sample(self.t_s, n, e, msg.alt - HOME[2], self._lean_deg))
        elif kind == "MISSION_ITEM_REACHED":
            self.reached.append((msg.seq, self.t_s))
        elif kind == "STATUSTEXT":
            print(f"  [{self.instance}] {msg.text}", file=sys.stderr)
        return msg

    def command(self, cmd: int, *params: float) -> None:
        p = list(params) + [0.0] * (7 - len(params))
        self.mav.mav.command_long_send(self.sysid, 1, cmd, 0, *p)

    def set_param(self, name: str, value: float) -> None:
        for _ in range(10):
            self.mav.mav.param_set_send(self.sysid, 1, name.encode(), value, 9)
            end = time.monotonic() + 2.0
            while time.monotonic() < end:
                msg = self.pump()
                if (
                    msg is not None
                    and msg.get_type() == "PARAM_VALUE"
                    and msg.param_id == name
                    and abs(msg.param_value - value) < 1e-3
                ):
                    return
        raise LinkError(f"instance {self.instance}: {name} = {value} not acknowledged")

    def set_mode(self, mode: int) -> None:
        for _ in range(20):
            self.command(176, 1, mode)
            end = time.monotonic() + 1.0
            while time.monotonic() < end:
                msg = self.pump()
                if (
                    msg is not None
                    and msg.get_type() == "HEARTBEAT"
                    and msg.custom_mode == mode
                    and msg.get_srcSystem() == self.sysid
                ):
                    return
        raise LinkError(f"instance {self.instance}: mode {mode} refused")

    def setup(self) -> None:
        """Wait for the vehicle, stream SIM_STATE and ATTITUDE, arm and climb to ALT_M."""
        self.mav.wait_heartbeat(timeout=60)
        for msg_id, hz in ((108, 10.0), (30, 10.0), (2, 2.0), (46, 0.0)):
            if hz > 0:
                self.command(511, msg_id, 1e6 / hz)
        end = time.monotonic() + 240.0
        while True:
            if time.monotonic() > end:
                raise LinkError(f"instance {self.instance}: no take-off within 240 s")
            if self._take_off():
                break
        end = time.monotonic() + 120.0
        while not self.samples or self.samples[-1].alt_m < ALT_M - 0.5:
            if time.monotonic() > end:
                raise LinkError(f"instance {self.instance}: take-off did not reach {ALT_M} m")
            self.pump()

    def _take_off(self) -> bool:
        """GUIDED, arm, NAV_TAKEOFF; True once the take-off is accepted (pre-arm checks fail
        for the first tens of seconds, and an armed copter left idle disarms itself)."""
        self.set_mode(4)
        self.command(400, 1)
        t = time.monotonic() + 2.0
        armed = False
        while time.monotonic() < t and not armed:
            msg = self.pump()
            armed = (
                msg is not None
                and msg.get_type() == "HEARTBEAT"
                and msg.get_srcSystem() == self.sysid
                and bool(msg.base_mode & 128)
            )
        if not armed:
            return False
        self.command(22, 0, 0, 0, 0, 0, 0, ALT_M)
        t = time.monotonic() + 3.0
        while time.monotonic() < t:
            msg = self.pump()
            if msg is not None and msg.get_type() == "COMMAND_ACK" and msg.command == 22:
                return bool(msg.result == 0)
        return False

    def upload(self, commanded_m_s: float) -> list[_Item]:
        items = _items()
        home_lat, home_lon = HOME[0], HOME[1]
        wire: list[tuple[int, int, float, float, float, float, float]] = [
            (16, 0, 0, 0, home_lat, home_lon, 0.0),
            (178, 3, 1, commanded_m_s, 0, 0, 0),
        ]
        for it in items:
            lat, lon = _latlon(it.north_m, it.east_m)
            cmd = 19 if it.hold_s else 16
            wire.append((cmd, 3, float(it.hold_s), 0, lat, lon, it.alt_m))
        for _ in range(5):
            self.mav.mav.mission_count_send(self.sysid, 1, len(wire), 0)
            end = time.monotonic() + 10.0
            while time.monotonic() < end:
                msg = self.pump()
                if msg is None:
                    continue
                kind = msg.get_type()
                if kind in ("MISSION_REQUEST", "MISSION_REQUEST_INT"):
                    cmd, frame, p1, p2, lat, lon, alt = wire[msg.seq]
                    is_pos = cmd != 178
                    self.mav.mav.mission_item_int_send(
                        self.sysid,
                        1,
                        msg.seq,
                        frame,
                        cmd,
                        0,
                        1,
                        p1,
                        p2,
                        0,
                        0,
                        round(lat * 1e7) if is_pos else 0,
                        round(lon * 1e7) if is_pos else 0,
                        alt,
                        0,
                    )
                elif kind == "MISSION_ACK":
                    if msg.type == 0:
                        return items
                    break
            time.sleep(1.0)
        raise LinkError(f"instance {self.instance}: mission upload failed")

    def fly_case(self, wind_from_deg: float, wind_m_s: float, commanded_m_s: float) -> list[LegRow]:
        self.set_param("SIM_WIND_SPD", wind_m_s)
        self.set_param("WPNAV_SPEED", commanded_m_s * 100.0)
        items = self.upload(commanded_m_s)
        self.set_mode(5)
        self.samples.clear()
        self.reached.clear()
        self.set_mode(3)
        last_seq = len(items) + 1
        stalls: list[tuple[int, float, float]] = []
        last_t = self.t_s
        done: set[int] = set()
        while last_seq not in done:
            self.pump()
            if self.reached and self.reached[-1][0] not in done:
                done.add(self.reached[-1][0])
                last_t = self.reached[-1][1]
            if self.t_s - last_t > STALL_S:
                # Against a wind near or above its limit the copter makes (almost) no ground:
                # measure what it makes, then skip to the next item.
                seq = max(done, default=1) + 1
                stalls.append((seq, last_t, self.t_s))
                done.add(seq)
                last_t = self.t_s
                self.reached.append((seq, self.t_s))
                if seq < last_seq:
                    self.mav.mav.mission_set_current_send(self.sysid, 1, seq + 1)
            if self.proc.poll() is not None:
                raise LinkError(f"instance {self.instance}: SITL exited")
        rows = _rows(items, self.reached, self.samples, wind_from_deg, wind_m_s, commanded_m_s)
        stalled = {seq for seq, _, _ in stalls}
        return [
            _stall_row(r, self.samples, stalls) if r.seq in stalled else r
            for r in rows
            if r.seq - 1 not in stalled
        ]


def _stall_row(
    row: LegRow, samples: list[_Sample], stalls: list[tuple[int, float, float]]
) -> LegRow:
    """A leg given up after STALL_S: its ground speed over the last STALL_WINDOW_S, no time."""
    _, _, t_end = next(s for s in stalls if s[0] == row.seq)
    window = [s for s in samples if t_end - STALL_WINDOW_S <= s.t_s <= t_end]
    h = math.radians(row.heading_deg)
    ground = float("nan")
    if len(window) >= 2:
        a, b = window[0], window[-1]
        along = (b.north_m - a.north_m) * math.cos(h) + (b.east_m - a.east_m) * math.sin(h)
        ground = along / (b.t_s - a.t_s)
    lean = statistics.fmean(s.lean_deg for s in window) if window else float("nan")
    return replace(
        row,
        kind="stalled",
        time_s=float("nan"),
        steady_ground_m_s=round(ground, 3),
        steady_lean_deg=round(lean, 2),
    )


def _steady(a: _Item, b: _Item, part: list[_Sample]) -> tuple[float, float, float]:
    """(ground speed along a -> b, mean lean, largest cross-track offset) of a leg's samples;
    speed and lean over the STEADY fraction of its length, where it no longer accelerates."""
    dn, de = b.north_m - a.north_m, b.east_m - a.east_m
    dist = math.hypot(dn, de)
    u_n, u_e = dn / dist, de / dist
    prog = [((s.north_m - a.north_m) * u_n + (s.east_m - a.east_m) * u_e) / dist for s in part]
    offset = max(abs(-(s.north_m - a.north_m) * u_e + (s.east_m - a.east_m) * u_n) for s in part)
    mid = [(p, s) for p, s in zip(prog, part, strict=True) if STEADY[0] <= p <= STEADY[1]]
    if len(mid) < 2 or mid[-1][1].t_s <= mid[0][1].t_s:
        return float("nan"), float("nan"), offset
    (p0, s0), (p1, s1) = mid[0], mid[-1]
    ground = (p1 - p0) * dist / (s1.t_s - s0.t_s)
    return ground, statistics.fmean(s.lean_deg for _, s in mid), offset


def _rows(
    items: list[_Item],
    reached: list[tuple[int, float]],
    samples: list[_Sample],
    wind_from_deg: float,
    wind_m_s: float,
    commanded_m_s: float,
) -> list[LegRow]:
    """One LegRow per item after the start, from the reached times and the true positions."""
    times: dict[int, float] = {}
    for seq, t in reached:
        times.setdefault(seq, t)
    rows: list[LegRow] = []
    # Mission seq: 0 home, 1 speed, 2 the start item, items[k] is seq k + 2.
    for k in range(1, len(items)):
        a, b = items[k - 1], items[k]
        t_a, t_b = times.get(k + 1), times.get(k + 2)
        if t_a is None or t_b is None:
            continue
        part = [s for s in samples if t_a <= s.t_s <= t_b]
        dn, de = b.north_m - a.north_m, b.east_m - a.east_m
        dist = math.hypot(dn, de)
        heading = math.degrees(math.atan2(de, dn)) % 360.0 if dist > 1.0 else 0.0
        if b.kind == "climb" or b.kind == "descent":
            heading = 0.0
        along, across = wind_components(wind_from_deg, wind_m_s, heading)
        ground = float("nan")
        lean = float("nan")
        offset = 0.0
        if part:
            offset = max(math.hypot(s.north_m - b.north_m, s.east_m - b.east_m) for s in part)
        if dist > 1.0 and part:
            ground, lean, offset = _steady(a, b, part)
        elif b.kind in ("climb", "descent") and part:
            dz = b.alt_m - a.alt_m
            ground = abs(dz) / (t_b - t_a)
            dist = abs(dz)
        if b.kind == "hover" and part:
            # Only the hold: the arrival at the point is the previous leg's end.
            lean = statistics.fmean(s.lean_deg for s in part)
        rows.append(
            LegRow(
                wind_from_deg=wind_from_deg,
                wind_m_s=wind_m_s,
                commanded_m_s=commanded_m_s,
                seq=k + 2,
                kind=b.kind,
                heading_deg=round(heading, 1),
                wind_along_m_s=round(along, 2),
                wind_across_m_s=round(across, 2),
                distance_m=round(dist, 1),
                time_s=round(t_b - t_a, 2),
                steady_ground_m_s=round(ground, 3),
                steady_lean_deg=round(lean, 2),
                max_lean_deg=round(max((s.lean_deg for s in part), default=0.0), 2),
                max_offset_m=round(offset, 2),
            )
        )
    return rows


def fly_direction(
    wind_from_deg: float,
    instance: int,
    winds_m_s: Sequence[float],
    speeds_m_s: Sequence[float],
    speedup: float,
    out: Path,
) -> list[LegRow]:
    """Every (wind, speed) case in one SITL process with its wind from ``wind_from_deg``."""
    vehicle = _Vehicle(instance, wind_from_deg, speedup)
    rows: list[LegRow] = []
    try:
        vehicle.setup()
        for w in winds_m_s:
            for v in speeds_m_s:
                wall = time.monotonic()
                case = vehicle.fly_case(wind_from_deg, w, v)
                rows.extend(case)
                print(
                    f"wind {w:g} from {wind_from_deg:g}, {v:g} m/s: {len(case)} rows, "
                    f"{time.monotonic() - wall:.0f} s wall",
                    file=sys.stderr,
                )
                _write_csv(out / f"part-{instance}.csv", rows)
    finally:
        vehicle.stop()
    return rows


def _write_csv(path: Path, rows: Sequence[LegRow]) -> None:
    with path.open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow([fl.name for fl in fields(LegRow)])
        for row in rows:
            writer.writerow(list(asdict(row).values()))


def wind_at_alt_m_s(wind_m_s: float, alt_m: float = ALT_M) -> float:
    """SITL's wind at ``alt_m`` above home: SIM_WIND_SPD scaled by sqrt(alt / SIM_WIND_T_ALT)
    below SIM_WIND_T_ALT (SIM_WIND_T 0, the default square law; SITL_State_common.cpp)."""
    return wind_m_s * math.sqrt(min(max(alt_m, 0.0), WIND_T_ALT_M) / WIND_T_ALT_M)


def airspeed_m_s(row: LegRow) -> float:
    """|g u - w| on a leg, with the wind at the flight altitude: the airspeed it flew at."""
    scale = wind_at_alt_m_s(1.0)
    along = row.steady_ground_m_s - row.wind_along_m_s * scale
    return math.hypot(along, row.wind_across_m_s * scale)


def limited(rows: Sequence[LegRow]) -> list[LegRow]:
    """The legs flown measurably slower than commanded: there lean and drag set the speed."""
    return [
        r
        for r in rows
        if r.kind == "leg"
        and not math.isnan(r.steady_ground_m_s)
        and r.steady_ground_m_s < r.commanded_m_s - LIMITED_MARGIN_M_S
    ]


def summary(rows: Sequence[LegRow]) -> str:
    """Airspeeds of the limited legs (the v_air_max estimate), per commanded speed and by how
    much wind blew across the leg (SITL's drag is per body axis: a sideslip lowers it)."""
    lines = [f"rows: {len(rows)}, legs: {sum(r.kind == 'leg' for r in rows)}"]
    lines.append(f"wind at {ALT_M:g} m = {wind_at_alt_m_s(1.0):.4f} x SIM_WIND_SPD")
    for v in sorted({r.commanded_m_s for r in rows}):
        for name, lo, hi in (("cross wind < 1.6 m/s", 0.0, 1.6), ("cross wind >= 1.6", 1.6, 99.0)):
            speeds = [
                airspeed_m_s(r)
                for r in limited(rows)
                if r.commanded_m_s == v and lo <= abs(r.wind_across_m_s) * wind_at_alt_m_s(1.0) < hi
            ]
            if speeds:
                lines.append(
                    f"commanded {v:g} m/s, {name}: airspeed when limited "
                    f"{min(speeds):.2f} .. {max(speeds):.2f}, median "
                    f"{statistics.median(speeds):.2f} ({len(speeds)} legs)"
                )
    stalled = [r for r in rows if r.kind == "stalled"]
    for r in stalled:
        lines.append(
            f"stalled: wind {r.wind_m_s:g} from {r.wind_from_deg:g}, heading {r.heading_deg:g}, "
            f"ground {r.steady_ground_m_s:.2f} m/s"
        )
    hovers = [r for r in rows if r.kind == "hover"]
    if hovers:
        worst = max(hovers, key=lambda r: r.max_offset_m)
        lines.append(
            f"hover: largest offset {worst.max_offset_m:.2f} m (wind {worst.wind_m_s:g} m/s)"
        )
    return "\n".join(lines) + "\n"


def read_csv(path: Path) -> list[LegRow]:
    """The rows of a CSV written by this module."""
    rows: list[LegRow] = []
    with path.open(newline="") as f:
        for d in csv.DictReader(f):
            values: dict[str, Any] = {}
            for fl in fields(LegRow):
                kind = fl.type if isinstance(fl.type, str) else fl.type.__name__
                raw = d[fl.name]
                values[fl.name] = (
                    raw if kind == "str" else int(raw) if kind == "int" else float(raw)
                )
            rows.append(LegRow(**values))
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python3 -m ftpgcs.bench.wind_calibration",
        description="Fly ArduCopter SITL in simulated wind; write wind_legs.csv and summary.txt.",
    )
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--from-deg", type=float, nargs="+", default=list(WIND_FROM_DEG))
    parser.add_argument("--winds", type=float, nargs="+", default=list(WIND_SPEEDS_M_S))
    parser.add_argument("--speeds", type=float, nargs="+", default=list(COMMANDED_M_S))
    parser.add_argument("--speedup", type=float, default=SPEEDUP)
    parser.add_argument("--instance", type=int, default=FIRST_INSTANCE)
    parser.add_argument(
        "--summarise", type=Path, metavar="CSV", help="only summarise a CSV flown before"
    )
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    if args.summarise is not None:
        text = summary(read_csv(args.summarise))
        (args.out / SUMMARY_NAME).write_text(text)
        print(text, end="")
        return 0
    wall = time.monotonic()
    # One SITL per direction, at most MAX_PARALLEL at a time (two cores on the bench machine).
    with ThreadPoolExecutor(max_workers=MAX_PARALLEL) as pool:
        jobs = [
            pool.submit(
                fly_direction, d, args.instance + k, args.winds, args.speeds, args.speedup, args.out
            )
            for k, d in enumerate(args.from_deg)
        ]
        rows = [row for job in jobs for row in job.result()]
    _write_csv(args.out / CSV_NAME, rows)
    text = summary(rows) + f"wall time: {time.monotonic() - wall:.0f} s\n"
    (args.out / SUMMARY_NAME).write_text(text)
    print(text, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
