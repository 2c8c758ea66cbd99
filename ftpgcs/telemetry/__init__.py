"""Watching a fleet fly its missions: per-vehicle state, logs, a live view, and a flight report."""

from ftpgcs.autopilots import mode_name
from ftpgcs.telemetry.planned import (
    LANDED_AWAY_M,
    MAX_GAP_S,
    DataTally,
    PlannedFleet,
    PlannedVehicle,
    collected_sensors,
    data_kept,
    fleet_collected,
)
from ftpgcs.telemetry.state import (
    LOST_AFTER_S,
    LinkGap,
    Phase,
    Position,
    StatusText,
    VehicleSnapshot,
    VehicleState,
    fleet_data,
)

__all__ = [
    "LANDED_AWAY_M",
    "LOST_AFTER_S",
    "MAX_GAP_S",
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
    "data_kept",
    "fleet_collected",
    "fleet_data",
    "mode_name",
]
