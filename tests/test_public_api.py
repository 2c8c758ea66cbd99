"""The public surface is what ftpgcs.__all__ says, and changes to it are deliberate."""

import ftpgcs

EXPECTED = {
    "ALGORITHMS",
    "Base",
    "Evaluation",
    "FlightPlan",
    "Fleet",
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
}


def test_all_lists_exactly_the_public_names_and_each_exists() -> None:
    assert set(ftpgcs.__all__) == EXPECTED
    for name in ftpgcs.__all__:
        assert hasattr(ftpgcs, name), name


def test_a_scenario_plans_through_the_public_api_alone() -> None:
    from pathlib import Path

    scenario = ftpgcs.load_scenario(Path(__file__).parent / "data" / "small.toml")
    result = ftpgcs.plan(scenario.problem)
    assert ftpgcs.evaluate(scenario.problem, result).all_collected
