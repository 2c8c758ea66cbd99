"""ftpgcs: plan a fleet of copters to collect a sensor network's data, as MAVLink missions."""

from ftpgcs.errors import FtpgcsError, InputError, PlanningError, ScenarioError
from ftpgcs.geodesy import LocalFrame
from ftpgcs.planning import (
    ALGORITHMS,
    Evaluation,
    Fleet,
    FlightPlan,
    Leg,
    LegKind,
    Problem,
    Radio,
    Sensor,
    VehiclePlan,
    evaluate,
    plan,
)
from ftpgcs.scenario import Base, Scenario, load_scenario

__version__ = "0.1.0"

__all__ = [
    "ALGORITHMS",
    "Base",
    "Evaluation",
    "Fleet",
    "FlightPlan",
    "FtpgcsError",
    "InputError",
    "Leg",
    "LegKind",
    "LocalFrame",
    "PlanningError",
    "Problem",
    "Radio",
    "Scenario",
    "ScenarioError",
    "Sensor",
    "VehiclePlan",
    "__version__",
    "evaluate",
    "load_scenario",
    "plan",
]
