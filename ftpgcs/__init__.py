"""ftpgcs: plan a fleet of copters to collect a sensor network's data, as MAVLink missions.

The public names are loaded when first used: ``import ftpgcs`` (and so every ``ftpgcs``
command, which imports it first) does not pay for PROJ, SciPy and the planners until a name
that needs them is asked for.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from ftpgcs.errors import FtpgcsError, InputError, PlanningError, ScenarioError

if TYPE_CHECKING:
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

_HOME = {
    "LocalFrame": "ftpgcs.geodesy",
    **dict.fromkeys(
        (
            "ALGORITHMS",
            "Evaluation",
            "Fleet",
            "FlightPlan",
            "Leg",
            "LegKind",
            "Problem",
            "Radio",
            "Sensor",
            "VehiclePlan",
            "evaluate",
            "plan",
        ),
        "ftpgcs.planning",
    ),
    **dict.fromkeys(("Base", "Scenario", "load_scenario"), "ftpgcs.scenario"),
}
"""Where each lazily loaded public name lives."""


def __getattr__(name: str) -> Any:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module 'ftpgcs' has no attribute {name!r}")
    value = getattr(importlib.import_module(home), name)
    globals()[name] = value  # the next use is a plain attribute
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_HOME))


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
