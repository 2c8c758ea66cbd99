"""``ftpgcs report LOGDIR``'s work: read a monitor's log, compare it with the plan, write the
report's files; and the report's public names, whichever module of it holds them.

The jobs are beside it: ``report_log`` reads the log directory, ``report_compare`` makes the
FlightReport (planned against flown) and its report.json, ``report_text`` the printed table
and timeline, ``report_png`` the picture.
"""

from __future__ import annotations

import json
from pathlib import Path

from ftpgcs.errors import InputError
from ftpgcs.formats.atomic import write_bytes, write_text
from ftpgcs.telemetry.report_compare import (
    FORMAT,
    VERSION,
    FlightReport,
    FlownVehicle,
    Gap,
    SensorOutcome,
    flight_report,
    report_json,
)
from ftpgcs.telemetry.report_log import FlightLog, Sample, read_log, read_samples
from ftpgcs.telemetry.report_png import render_report_png, report_figure
from ftpgcs.telemetry.report_text import format_report, timeline


def write_report(log_dir: Path) -> FlightReport:
    """Read a log directory, write its report.json and report.png, and return the report."""
    log = read_log(log_dir)
    report = flight_report(log)
    text = json.dumps(report_json(report), indent=1, allow_nan=False) + "\n"
    png = render_report_png(log, report)
    try:
        write_text(log_dir / "report.json", text)
        write_bytes(log_dir / "report.png", png)
    except OSError as error:
        raise InputError(f"{log_dir}: cannot write the report: {error}") from None
    return report


__all__ = [
    "FORMAT",
    "VERSION",
    "FlightLog",
    "FlightReport",
    "FlownVehicle",
    "Gap",
    "Sample",
    "SensorOutcome",
    "flight_report",
    "format_report",
    "read_log",
    "read_samples",
    "render_report_png",
    "report_figure",
    "report_json",
    "timeline",
    "write_report",
]
