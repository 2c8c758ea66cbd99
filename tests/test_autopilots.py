"""Each firmware's stored form, as its SITL read the items back (see the module docstrings).

The read-backs below were recorded from ArduCopter SITL and PX4 SITL (../shared/sitl) by
uploading these items and downloading them again; verification must accept exactly those,
and still catch every change to what the firmware keeps.
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from ftpgcs.autopilots import autopilot, mode_name
from ftpgcs.errors import ScenarioError
from ftpgcs.items import Firmware, MissionItem

NAN = math.nan
LAT, LON = -353632620, 1491652370


def item(seq: int, frame: int, command: int, params: tuple[float, ...], z: float) -> MissionItem:
    x, y = (LAT, LON) if command != 178 else (0, 0)
    return MissionItem(seq, frame, command, 0, 1, *params, x=x, y=y, z=z)


# (frame, command, params sent, z sent) -> (frame, params, z) read back, per firmware.
ARDUPILOT = [
    ((2, 178, (1, 8.0, -1, 0), 0.0), (0, (1, 8.0, -1, 0), 0.0)),
    ((2, 178, (3, 1.5, 0, 7), 0.0), (0, (3, 1.5, 0, 0), 0.0)),
    ((3, 22, (3.7, 2, 3, 4), 30.0), (3, (3, 0, 0, 0), 30.0)),
    ((3, 16, (0, 0, 0, 0), 17.234), (3, (0, 0, 0, 0), 17.229999542236328)),
    ((3, 16, (2.6, 2.0, 0.0, 0), 17.235), (3, (2, 0, 0, 0), 17.229999542236328)),
    ((3, 19, (7, 0, 0, 0), 12.34), (3, (7, 0, 1, 0), 12.34000015258789)),
    ((3, 19, (7.6, 1, -1, 1), 12.345678), (3, (7, 0, -1, 1), 12.34000015258789)),
    ((6, 19, (7.0, 0, 1, 0), 29.999), (3, (7, 0, 1, 0), 29.989999771118164)),
    ((3, 21, (0, 0, 0, 0), 0.0), (3, (0, 0, 0, 1), 0.0)),
    ((3, 21, (0, 0, 0, NAN), 0.0), (3, (0, 0, 0, 1), 0.0)),
    ((3, 21, (0, 0, 0, -1), 0.01), (3, (0, 0, 0, -1), 0.009999999776482582)),
]
PX4 = [
    ((2, 178, (1, 8.0, -1, 0), 0.0), (2, (1, 8.0, -1, 0), 0.0)),
    ((2, 178, (3, 1.5, 0, 7), 0.0), (2, (3, 1.5, 0, 7), 0.0)),
    ((3, 22, (3.7, 2, 3, 4), 30.0), (6, (0, 0, 0, 3.999999761581421), 30.0)),
    ((3, 16, (2.6, 2.0, 0.0, 0), 17.235), (6, (2.5999999046325684, 2, 0, 0), 17.235000610351562)),
    ((3, 19, (7.6, 1, -1, 1), 12.345678), (6, (7.599999904632568, 1, -1, 1), 12.345678329467773)),
    ((3, 21, (0, 0, 0, NAN), 0.0), (6, (0, 0, 0, NAN), 0.0)),
    ((3, 21, (0, 0, 0, -1), 0.01), (6, (0, 0, 0, 359.0), 0.009999999776482582)),
]


def _pairs(table: list, home: bool) -> tuple[list[MissionItem], list[MissionItem]]:
    sent, read = [], []
    if home:
        sent.append(MissionItem(0, 0, 16, 1, 1, x=LAT, y=LON, z=584.0))
        read.append(MissionItem(0, 0, 16, 0, 1))  # its own home, not ours
    for (frame, command, params, z), (back_frame, back_params, back_z) in table:
        seq = len(sent)
        sent.append(item(seq, frame, command, params, z))
        back = item(seq, back_frame, command, back_params, back_z)
        read.append(back if command != 178 else replace(back, x=-12, y=18))
    return sent, read


@pytest.mark.parametrize(("firmware", "table"), [("ardupilot", ARDUPILOT), ("px4", PX4)])
def test_what_the_sitl_read_back_is_no_difference(firmware: str, table: list) -> None:
    pilot = autopilot(firmware)
    sent, read = _pairs(table, pilot.home_at_seq0)
    assert pilot.differences(sent, read) == []
    # The stored form is what it reads back, field by field.
    for a, b in zip(sent, read, strict=True):
        if a.seq == 0 and pilot.home_at_seq0:
            continue
        stored = pilot.stored(a)
        assert stored.frame == b.frame
        for got, want in zip(stored.params, b.params, strict=True):
            assert (math.isnan(got) and math.isnan(want)) or got == pytest.approx(want, abs=1e-6)


@pytest.mark.parametrize(
    ("firmware", "index", "change", "expected"),  # index: the item's seq
    [
        ("ardupilot", 6, {"param1": 8.0}, "item 6: param1 7 read back as 8.0"),
        ("ardupilot", 5, {"z": 17.21}, "item 5: altitude 17.235 read back as 17.21"),
        ("ardupilot", 7, {"param3": 1.0}, "item 7: param3 -1 read back as 1.0"),
        ("ardupilot", 3, {"param1": 4.0}, "item 3: param1 3.7 read back as 4.0"),
        (
            "ardupilot",
            5,
            {"x": LAT + 1},
            f"item 5: position {LAT},{LON} read back as {LAT + 1},{LON}",
        ),
        ("px4", 3, {"param2": 0.5}, "item 3: param2 2.0 read back as 0.5"),
        ("px4", 1, {"param4": 0.0}, "item 1: param4 7 read back as 0.0"),
        ("px4", 4, {"z": 12.35}, "item 4: altitude 12.345678 read back as 12.35"),
        ("px4", 6, {"frame": 5}, "item 6: frame 3 read back as 5"),
    ],
)
def test_every_change_to_what_it_keeps_is_caught(
    firmware: str, index: int, change: dict, expected: str
) -> None:
    pilot = autopilot(firmware)
    table = ARDUPILOT if firmware == "ardupilot" else PX4
    sent, read = _pairs(table, pilot.home_at_seq0)
    read[index] = replace(read[index], **change)
    assert pilot.differences(sent, read) == [expected]


def test_ardupilot_hovers_are_whole_seconds_and_px4_tenths() -> None:
    assert autopilot(Firmware.ARDUPILOT).hover_s(7.01) == 8.0
    assert autopilot(Firmware.ARDUPILOT).hover_s(7.0) == 7.0
    assert autopilot(Firmware.PX4).hover_s(7.01) == pytest.approx(7.1)
    assert autopilot(Firmware.PX4).hover_s(7.01) >= 7.01
    assert autopilot(Firmware.PX4).hover_s(0.0) == 0.0


def test_start_sequences_and_modes() -> None:
    ardupilot = [s.label for s in autopilot("ardupilot").start_steps(30.0)]
    assert ardupilot == ["GUIDED", "arm", "take-off", "AUTO"]
    assert [s.label for s in autopilot("px4").start_steps(30.0)] == ["arm", "mission start"]
    assert mode_name(3, 4) == "GUIDED" and mode_name(12, (4 << 16) | (5 << 24)) == "AUTO.RTL"


def test_only_px4_gets_the_acceptance_radius_in_its_waypoints() -> None:
    assert autopilot("px4").waypoint_param2(2.0) == 2.0
    assert autopilot("ardupilot").waypoint_param2(2.0) == 0.0  # WPNAV_RADIUS decides


def test_each_firmware_has_an_airspeed_cap_a_scenario_may_set() -> None:
    # ArduCopter: what SITL flew, kept in tests/data/sitl_flights/wind/: in still air at 12 m/s
    # commanded, every leg is capped at the same airspeed it holds head-on into a wind; PX4:
    # MPC_TILTMAX_AIR 45 degrees against SIH's linear drag (SIH_KDV 1 N/(m/s), SIH_MASS 1 kg),
    # under MPC_XY_VEL_MAX 12 m/s (SIH has no wind to fly in).
    import csv
    import statistics
    from pathlib import Path

    kept = Path(__file__).parent / "data" / "sitl_flights" / "wind" / "wind_legs.csv"
    with kept.open(newline="") as file:
        capped = [
            float(row["steady_ground_m_s"])
            for row in csv.DictReader(file)
            if row["kind"] == "leg"
            and float(row["wind_m_s"]) == 0
            and float(row["commanded_m_s"]) == 12
        ]
    assert len(capped) >= 8
    flown = statistics.median(capped)
    assert autopilot("ardupilot").defaults.max_airspeed_m_s == pytest.approx(flown, abs=0.1)
    assert autopilot("px4").defaults.max_airspeed_m_s == pytest.approx(9.81, abs=0.01)
    assert autopilot("px4").params({"max_airspeed_m_s": 15.0}).max_airspeed_m_s == 15.0
    with pytest.raises(ScenarioError, match=r"autopilot\.max_airspeed_m_s: must be > 0"):
        autopilot("ardupilot").params({"max_airspeed_m_s": 0.0})
