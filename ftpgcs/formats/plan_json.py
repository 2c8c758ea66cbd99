"""plan.json: a fleet's flight plan in local metres, with its times, bounds and data per sensor."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ftpgcs.errors import InputError
from ftpgcs.formats.json_text import dumps_indented
from ftpgcs.mission import FleetMissions
from ftpgcs.planning.flight_time import WindSweep
from ftpgcs.planning.plan import FlightPlan, Leg, LegKind, VehiclePlan
from ftpgcs.planning.problem import Problem
from ftpgcs.planning.sorties import Campaign

FORMAT = "ftpgcs-plan"
VERSION = 1


def _leg_json(leg: Leg, problem: Problem) -> dict[str, Any]:
    return {
        "kind": str(leg.kind),
        # Full precision: hovers are fitted to the data, and rounding would leave it short.
        "start_m": [float(c) for c in leg.start],
        "end_m": [float(c) for c in leg.end],
        "duration_s": leg.duration_s(problem.fleet),
        "hover_s": float(leg.hover_s),
        "sensor": None if leg.sensor is None else problem.sensors[leg.sensor].id,
    }


def _wind_json(sweep: WindSweep) -> dict[str, Any]:
    """The wind planned for, and the longest expected mission in it, in still air and from
    each direction at the same speed (null where it cannot be flown, with the reason)."""
    wind = sweep.wind
    return {
        "speed_m_s": wind.speed_m_s,
        "from_deg": wind.from_deg,
        "gust_m_s": wind.gust_m_s,
        "longest_expected_flight_time_s": sweep.planned_s,
        "still_air_longest_expected_flight_time_s": sweep.still_air_s,
        "worst_from_deg": sweep.worst.from_deg,
        "worst_longest_expected_flight_time_s": sweep.worst.longest_s,
        "by_direction": [
            {"from_deg": d.from_deg, "longest_expected_flight_time_s": d.longest_s}
            | ({} if d.refusal is None else {"cannot_be_flown": d.refusal})
            for d in sweep.directions
        ],
    }


def plan_to_json(
    plan: FlightPlan,
    problem: Problem,
    scenario_name: str = "",
    missions: FleetMissions | None = None,
    campaign: Campaign | None = None,
) -> dict[str, Any]:
    """The document; with ``missions``, each vehicle also says its mission's time as written.
    With a ``campaign`` of several sorties (``plan`` its sorties), each entry of "vehicles"
    is one sortie (its copter, number, take-off and landing times) and "campaign" holds the
    timeline: who flies what when, and the battery swaps between."""
    total = [0.0] * problem.n
    for v in plan.vehicles:
        for i, amount in v.collected.items():
            total[i] += amount
    doc: dict[str, Any] = {
        "format": FORMAT,
        "version": VERSION,
        "scenario": scenario_name,
        "algorithm": plan.algorithm,
        "frame": "metres east/north of the base station, up from the ground at the base",
        "max_time_s": round(plan.max_time_s, 6),
        "min_time_s": round(plan.min_time_s, 6),
        "lower_bound_s": round(plan.lower_bound_s, 6),
        "paper_lower_bound_s": round(plan.paper_lower_bound_s, 6),
        "position_error_m": plan.position_error_m,
        "notes": list(plan.notes),
        "vehicles": [
            {
                "vehicle": k + 1,
                "predicted_time_s": float(v.predicted_time_s),
                "legs": [_leg_json(leg, problem) for leg in v.legs],
                "collected": {
                    problem.sensors[i].id: round(amount, 9)
                    for i, amount in sorted(v.collected.items())
                },
            }
            for k, v in enumerate(plan.vehicles)
        ],
        "sensors": [
            {
                "id": s.id,
                "east_m": s.east_m,
                "north_m": s.north_m,
                "data": s.data,
                "collected": round(total[i], 9),
            }
            for i, s in enumerate(problem.sensors)
        ],
    }
    if problem.draped:
        # Over terrain the legs above are the planner's, each altitude up from the ground
        # under the copter; the missions fly them draped (planning/terrain.py).
        doc["frame"] = (
            "metres east/north of the base station, up from the ground under the copter "
            "(draped over the terrain in the missions)"
        )
        for entry, s in zip(doc["sensors"], problem.sensors, strict=True):
            entry["ground_m"] = s.ground_m
    if campaign is not None and not campaign.one_sortie:
        doc["campaign"] = _campaign_json(campaign)
        for entry, sortie in zip(doc["vehicles"], campaign.sorties, strict=True):
            entry["vehicle"] = sortie.vehicle
            entry["sortie"] = sortie.number
            entry["takeoff_s"] = sortie.start_s
            entry["landed_s"] = sortie.end_s
    if missions is not None:
        doc["firmware"] = str(missions.missions[0].firmware) if missions.missions else None
        for entry, mission, time_s, expected_s in zip(
            doc["vehicles"],
            missions.missions,
            missions.mission_time_s,
            missions.expected_time_s,
            strict=True,
        ):
            # The mission as the autopilot stores it: whole-second hovers on ArduCopter,
            # hovers refitted to the rounded coordinates, unneeded ones left out ...
            entry["mission_time_s"] = float(time_s)
            # ... and as it flies it: corners, stops, its own take-off and landing.
            entry["expected_flight_time_s"] = float(expected_s)
            entry["mission_items"] = len(mission.items)
        params = missions.params
        robust = missions.robust
        doc["robustness"] = {
            "model": (
                "every sensor's data is collected with every data-collection disk shrunk by "
                "position_error_m and every waypoint passed without stopping cut by a chord "
                "from acceptance_radius_m before it to acceptance_radius_m after it"
            ),
            "position_error_m": params.position_error_m,
            "acceptance_radius_m": params.acceptance_radius_m,
            "all_collected": robust.all_collected,
            "least_collected_fraction": round(float(robust.fraction.min()), 6),
        }
        doc["times"] = {
            "predicted_time_s": "the plan in the paper's model (constant speeds), in the "
            "plan's wind",
            "mission_time_s": "the mission as written and stored, in the paper's model",
            "expected_flight_time_s": "the mission as the firmware flies it (compare flights "
            "with this)",
        }
        if missions.wind_sweep is not None:
            doc["wind"] = _wind_json(missions.wind_sweep)
        if missions.terrain is not None:
            low = missions.terrain
            doc["terrain"] = {
                "dem": low.source,
                "least_clearance_m": round(low.least_m, 3),
                "required_m": low.required_m,
                "clearance_m": low.clearance_m,
                "dem_error_m": low.dem_error_m,
                "least_at": {
                    "vehicle": low.vehicle,
                    "leg": low.leg,
                    "lat_deg": round(low.lat_deg, 7),
                    "lon_deg": round(low.lon_deg, 7),
                },
                "note": "the missions' least height above the DEM's ground, take-off and "
                "landing aside; required_m is clearance_m + dem_error_m",
            }
    return doc


def _campaign_json(campaign: Campaign) -> dict[str, Any]:
    """The timeline: each copter's sorties and the swaps between, in seconds from the start."""
    timeline = []
    for vehicle in sorted({s.vehicle for s in campaign.sorties}):
        events: list[dict[str, Any]] = []
        flown = [s for s in campaign.sorties_of(vehicle) if s.time_s > 0]
        for k, sortie in enumerate(flown):
            if k > 0:
                swap = {"event": "battery_swap", "start_s": flown[k - 1].end_s}
                events.append(swap | {"end_s": sortie.start_s})
            events.append(
                {
                    "event": "sortie",
                    "sortie": sortie.number,
                    "start_s": sortie.start_s,
                    "end_s": sortie.end_s,
                    "expected_flight_time_s": sortie.time_s,
                }
            )
        timeline.append({"vehicle": vehicle, "sorties": len(flown), "events": events})
    return {
        "end_s": campaign.end_s,
        "sorties": len(campaign.flown),
        "battery_swap_s": campaign.battery_swap_s,
        "max_flight_time_s": campaign.endurance_s,
        "method": campaign.method,
        "timeline": timeline,
    }


def plan_json_text(
    plan: FlightPlan,
    problem: Problem,
    scenario_name: str = "",
    missions: FleetMissions | None = None,
    campaign: Campaign | None = None,
) -> str:
    doc = plan_to_json(plan, problem, scenario_name, missions, campaign)
    return dumps_indented(doc, 1) + "\n"


def read_plan(path: Path, problem: Problem) -> FlightPlan:
    """Read a plan.json back against the problem it was made for (sensor ids must match)."""
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as error:
        raise InputError(f"{path}: cannot read plan: {error}") from None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        raise InputError(f"{path}: not an ftpgcs plan.json (no format {FORMAT!r})")
    index = {s.id: i for i, s in enumerate(problem.sensors)}
    try:
        vehicles = []
        for v in doc["vehicles"]:
            legs = []
            for leg in v["legs"]:
                sensor = leg["sensor"]
                legs.append(
                    Leg(
                        LegKind(leg["kind"]),
                        tuple(float(c) for c in leg["start_m"]),  # type: ignore[arg-type]
                        tuple(float(c) for c in leg["end_m"]),  # type: ignore[arg-type]
                        float(leg["hover_s"]),
                        None if sensor is None else index[sensor],
                    )
                )
            collected = {index[s]: float(a) for s, a in v["collected"].items()}
            vehicles.append(VehiclePlan(tuple(legs), float(v["predicted_time_s"]), collected))
        return FlightPlan(
            str(doc["algorithm"]),
            tuple(vehicles),
            float(doc["lower_bound_s"]),
            float(doc["paper_lower_bound_s"]),
            tuple(str(n) for n in doc.get("notes", [])),
            float(doc.get("position_error_m", 0.0)),
        )
    except (KeyError, TypeError, ValueError) as error:
        raise InputError(f"{path}: malformed plan.json: {error!r}") from None
