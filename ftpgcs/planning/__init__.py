"""The pure planning core: local metres in, flight plans out; no files, network or geodesy."""

from ftpgcs.planning.evaluate import Evaluation, evaluate
from ftpgcs.planning.plan import FlightPlan, Leg, LegKind, VehiclePlan
from ftpgcs.planning.problem import Fleet, Problem, Radio, Sensor
from ftpgcs.planning.solve import ALGORITHMS, plan

__all__ = [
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
]
