"""QGC WPL 110 (`.waypoints`): the strict form every reader takes, and a reader that says why not.

Strict form: the header line, then one line per item with exactly 12 TAB-separated fields
(seq current frame command p1 p2 p3 p4 lat lon alt autocontinue), LF line ends, no comments
or blank lines (QGroundControl rejects a whole file for either; MAVSDK rejects CRLF). Line 0
is the planned home in frame 0 with its altitude above mean sea level, for either firmware:
QGroundControl reads line 0 of any WPL file as home. lat/lon are written from the integer
degrees * 1e7 with exactly 7 decimals, so the file holds precisely what is uploaded
(pymavlink's own writer uses %f, 6 decimals, about 0.1 m).
"""

from __future__ import annotations

import math
from pathlib import Path

from ftpgcs.errors import InputError
from ftpgcs.formats.atomic import write_text
from ftpgcs.mission import Firmware, Mission, MissionItem, deg_e7, mission_from_items

HEADER = "QGC WPL 110"


def e7_text(value: int) -> str:
    """Degrees * 1e7 as decimal degrees with exactly 7 decimals, without float rounding.

    >>> e7_text(-353632620), e7_text(5), e7_text(-5)
    ('-35.3632620', '0.0000005', '-0.0000005')
    """
    sign = "-" if value < 0 else ""
    whole, frac = divmod(abs(value), 10**7)
    return f"{sign}{whole}.{frac:07d}"


def _number(value: float) -> str:
    if math.isnan(value):
        return "nan"
    return repr(float(value)) if value != int(value) else f"{value:.1f}"


def _line(seq: int, item: MissionItem) -> str:
    fields = [
        str(seq),
        str(item.current),
        str(int(item.frame)),
        str(int(item.command)),
        _number(item.param1),
        _number(item.param2),
        _number(item.param3),
        _number(item.param4),
        e7_text(item.x),
        e7_text(item.y),
        _number(item.z),
        str(item.autocontinue),
    ]
    return "\t".join(fields)


def waypoints_text(mission: Mission) -> str:
    lines = [HEADER, _line(0, mission.home_item)]
    lines += [_line(k, item) for k, item in enumerate(mission.flight_items, start=1)]
    return "\n".join(lines) + "\n"


def write_waypoints(path: Path, mission: Mission) -> None:
    write_text(path, waypoints_text(mission))


def read_waypoints(path: Path, firmware: Firmware, vehicle: int = 1) -> Mission:
    """Read a QGC WPL 110 file; line 0 is home. One clear InputError for anything off."""
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as error:
        raise InputError(f"{path}: cannot read: {error}") from None
    lines = text.split("\n")
    if lines and lines[-1] == "":
        lines.pop()
    if not lines or lines[0].rstrip("\r") != HEADER:
        raise InputError(f"{path}: line 1: not a QGC WPL 110 file (first line must be {HEADER!r})")
    items: list[MissionItem] = []
    for number, raw in enumerate(lines[1:], start=2):
        line = raw.rstrip("\r")
        fields = line.split("\t")
        if len(fields) != 12:
            raise InputError(
                f"{path}: line {number}: expected 12 tab-separated fields, got {len(fields)}"
            )
        try:
            seq, current, frame, command = (int(f) for f in fields[:4])
            p1, p2, p3, p4 = (float(f) for f in fields[4:8])
            lat, lon, alt = (float(f) for f in fields[8:11])
            autocontinue = int(fields[11])
        except ValueError as error:
            raise InputError(f"{path}: line {number}: {error}") from None
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise InputError(f"{path}: line {number}: lat/lon out of range ({lat}, {lon})")
        if seq != number - 2:
            raise InputError(f"{path}: line {number}: seq {seq}, expected {number - 2}")
        items.append(
            MissionItem(
                seq,
                frame,
                command,
                current,
                autocontinue,
                p1,
                p2,
                p3,
                p4,
                deg_e7(lat),
                deg_e7(lon),
                alt,
            )
        )
    if not items:
        raise InputError(f"{path}: no home line (line 2)")
    return mission_from_items(vehicle, firmware, items[0], items[1:])
