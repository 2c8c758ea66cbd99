"""Watching a fleet fly its missions: per-vehicle state, logs, a live view, and a flight report."""

from ftpgcs.autopilots import mode_name
from ftpgcs.telemetry.state import (
    DataTally,
    LinkGap,
    Phase,
    PlannedFleet,
    PlannedVehicle,
    Position,
    StatusText,
    VehicleSnapshot,
    VehicleState,
    collected_sensors,
    fleet_collected,
)

__all__ = [
    "DataTally",
    "LinkGap",
    "Phase",
    "PlannedFleet",
    "PlannedVehicle",
    "Position",
    "StatusText",
    "VehicleSnapshot",
    "VehicleState",
    "collected_sensors",
    "fleet_collected",
    "mode_name",
]
