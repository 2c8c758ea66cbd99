"""A scenario's [limits] as a geofence: its items, the .plan's geoFence (read by MAVSDK too),
its validation and verification, and its upload next to the mission."""

from __future__ import annotations

import json
import struct
from dataclasses import replace
from pathlib import Path

import pytest

from ftpgcs.autopilots import autopilot
from ftpgcs.cli import main
from ftpgcs.errors import CommandError, InputError
from ftpgcs.fence import Fence, FenceCircle, FencePolygon, fence_from_limits
from ftpgcs.formats.qgcplan import read_qgc_plan
from ftpgcs.items import FenceCmd, Firmware, MissionType
from ftpgcs.link.commands import read_param
from ftpgcs.link.connection import LinkUrl
from ftpgcs.link.fleet import VehicleTarget, put_fence, upload_fleet
from ftpgcs.mission import Mission
from ftpgcs.scenario import load_scenario
from ftpgcs.sim.fleet import SimFleet
from tests.fakes import FakeAutopilot, FakeClock, FakeLink, dialect
from tests.peers import offline_mission_raw

DATA = Path(__file__).parent / "data"
BOX = [[-35.345, 149.15], [-35.345, 149.18], [-35.38, 149.18], [-35.38, 149.15]]


def _fenced(tmp_path: Path, limits: str | None = None) -> Path:
    text = (DATA / "small.toml").read_text()
    at = text.index("[[sensors]]")
    box = ", ".join(f"[{lat}, {lon}]" for lat, lon in BOX)
    limits = limits or f"max_distance_m = 2000.0\nfence_polygon = [{box}]"
    path = tmp_path / "fenced.toml"
    path.write_text(text[:at] + "[limits]\n" + limits + "\n\n" + text[at:])
    return path


def test_limits_become_an_inclusion_polygon_and_a_circle_around_the_base() -> None:
    fence = fence_from_limits(tuple((a, b) for a, b in BOX), 2000.0, -35.363262, 149.165237)
    items = fence.items()
    assert [i.seq for i in items] == [0, 1, 2, 3, 4]
    assert {i.mission_type for i in items} == {MissionType.FENCE}
    assert [i.command for i in items] == [FenceCmd.POLYGON_VERTEX_INCLUSION] * 4 + [
        FenceCmd.CIRCLE_INCLUSION
    ]
    assert [i.param1 for i in items] == [4.0, 4.0, 4.0, 4.0, 2000.0]
    assert (items[1].x, items[1].y) == (-353450000, 1491800000)
    assert (items[4].x, items[4].y) == (-353632620, 1491652370)
    assert not fence_from_limits((), None, -35.0, 149.0)


def test_plan_writes_the_fence_into_every_vehicles_plan_and_mavsdk_reads_the_same_items(
    tmp_path: Path,
) -> None:
    out = tmp_path / "out"
    assert main(["plan", str(_fenced(tmp_path)), "--out", str(out)]) == 0
    doc = json.loads((out / "vehicle-1.plan").read_text())
    polygon = doc["geoFence"]["polygons"][0]
    assert polygon["inclusion"] is True and polygon["polygon"] == BOX
    circle = doc["geoFence"]["circles"][0]["circle"]
    assert circle["radius"] == 2000.0 and circle["center"] == [-35.363262, 149.165237]
    ours = read_qgc_plan(out / "vehicle-2.plan").fence.items()
    with offline_mission_raw() as mission_raw:
        peer = mission_raw.import_qgroundcontrol_mission(str(out / "vehicle-2.plan"))
    theirs = [(int(i.command), int(i.x), int(i.y), float(i.param1)) for i in peer.geofence_items]
    assert theirs == [(int(i.command), i.x, i.y, i.param1) for i in ours]
    assert {int(i.mission_type) for i in peer.geofence_items} == {int(MissionType.FENCE)}


def test_a_plan_without_limits_has_an_empty_fence(tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert main(["plan", str(DATA / "small.toml"), "--out", str(out)]) == 0
    doc = json.loads((out / "vehicle-1.plan").read_text())
    assert doc["geoFence"] == {"circles": [], "polygons": [], "version": 2}
    assert not read_qgc_plan(out / "vehicle-1.plan").fence


@pytest.mark.parametrize(
    ("change", "words"),
    [
        (lambda g: g["polygons"][0].update(polygon=BOX[:2]), "fence polygon 1: 2 vertices"),
        (lambda g: g["polygons"][0]["polygon"][2].__setitem__(0, 95.0), "vertex 3: (95.0"),
        (lambda g: g["circles"][0]["circle"].update(radius=-5), "fence circle 1: radius -5"),
        (lambda g: g["circles"][0]["circle"].update(center=[0, 0]), "lat = lon = 0"),
        (lambda g: g["circles"][0].pop("circle"), "no 'circle' where one is needed"),
    ],
)
def test_a_bad_fence_in_a_plan_file_is_one_clear_error_before_anything_is_sent(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], change: object, words: str
) -> None:
    out = tmp_path / "out"
    assert main(["plan", str(_fenced(tmp_path)), "--out", str(out)]) == 0
    path = out / "vehicle-1.plan"
    doc = json.loads(path.read_text())
    change(doc["geoFence"])  # type: ignore[operator]
    path.write_text(json.dumps(doc))
    capsys.readouterr()
    code = main(["upload", str(path), "--to", "udpout:127.0.0.1:9", "--connect-timeout", "1"])
    err = capsys.readouterr().err
    assert code == 2
    assert str(path) in err and words in err, err


@pytest.mark.parametrize("firmware", list(Firmware))
def test_a_fence_is_verified_on_what_the_firmware_keeps_of_it(firmware: Firmware) -> None:
    sent = Fence((FencePolygon(((-35.1, 149.1), (-35.1, 149.2), (-35.2, 149.2))),)).items()
    pilot = autopilot(firmware)
    # Both firmwares read fence items back in their own frame, with nothing but command,
    # position and param1 kept (ArduPilot: frame 0, autocontinue 0; PX4: frame 5).
    kept = [replace(i, frame=5, autocontinue=0, current=int(i.seq == 0)) for i in sent]
    assert pilot.differences(sent, kept) == []
    moved = [*kept[:2], replace(kept[2], x=kept[2].x + 1)]
    assert pilot.differences(sent, moved) == [
        f"fence item 2: position {sent[2].x},{sent[2].y} read back as {sent[2].x + 1},{sent[2].y}"
    ]
    wider = Fence(circles=(FenceCircle(-35.1, 149.1, 500.0),)).items()
    assert pilot.differences(wider, [replace(wider[0], param1=400.0)]) == [
        "fence item 0: param1 500.0 read back as 400.0"
    ]


def test_our_simulated_copters_keep_no_fence_and_say_so_while_the_mission_goes_up(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scenario_path = _fenced(tmp_path)
    scenario = load_scenario(scenario_path)
    home = (scenario.frame.lat_deg, scenario.frame.lon_deg, scenario.frame.alt_amsl_m)
    with SimFleet(2, home, speedup=20.0, free_ports=True) as fleet:
        uploads = [part for url in fleet.gcs_urls for part in ("--upload", url)]
        code = main(["plan", str(scenario_path), "--out", str(tmp_path / "out"), *uploads])
        states = [v.state() for v in fleet.vehicles]
    printed = capsys.readouterr()
    assert code == 0, printed.err
    assert printed.out.count("uploaded and verified") == 2
    assert "fence of" not in printed.out
    for k in (1, 2):
        assert (
            f"warning: vehicle {k}: it keeps no fence (MISSION_ACK UNSUPPORTED); its mission "
            "was checked against the fence before upload" in printed.err
        )
    # The fence's MISSION_COUNT did not replace the mission the simulator flies.
    assert [s.mission_count > 0 for s in states] == [True, True]


def test_the_mavsdk_backend_refuses_a_fenced_plan_before_sending(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    code = main(
        [
            "plan",
            str(_fenced(tmp_path)),
            "--out",
            str(tmp_path / "out"),
            "--upload",
            "udpout:127.0.0.1:9",
            "--backend",
            "mavsdk",
        ]
    )
    assert code == 2
    assert "the missions carry a fence" in capsys.readouterr().err


class _ParamVehicle:
    """Answers PARAM_REQUEST_READ for one parameter, as PX4 (bytes) or ArduPilot (a cast)."""

    def __init__(self, value: bytes | float, param_type: int) -> None:
        from tests.fakes import dialect

        self.sysid = 1
        self._mav = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
        self._value = value
        self._type = param_type
        self._pending: list[object] = []

    def send(self, message: object) -> None:
        if message.get_type() == "PARAM_REQUEST_READ":  # type: ignore[attr-defined]
            import struct

            value = (
                struct.unpack("<f", self._value)[0]
                if isinstance(self._value, bytes)
                else self._value
            )
            self._pending.append(
                self._mav.param_value_encode(b"GF_ACTION", value, self._type, 1, 0)
            )

    def recv(self, timeout_s: float) -> object | None:
        return self._pending.pop(0) if self._pending else None


@pytest.mark.parametrize(
    ("value", "bytewise"), [(b"\x02\x00\x00\x00", True), (2.0, False)], ids=["px4", "ardupilot"]
)
def test_an_integer_parameter_reads_the_same_in_either_encoding(
    value: bytes | float, bytewise: bool
) -> None:
    from tests.fakes import dialect

    link = _ParamVehicle(value, dialect.MAV_PARAM_TYPE_INT32)
    assert read_param(link, "GF_ACTION", bytewise, FakeClock()) == 2.0


def test_a_parameter_that_never_answers_is_none() -> None:
    class Silent:
        sysid = 1

        def send(self, message: object) -> None:
            pass

        def recv(self, timeout_s: float) -> None:
            clock.advance(timeout_s)

    clock = FakeClock()
    assert read_param(Silent(), "FENCE_ENABLE", False, clock) is None


def test_validation_names_the_file_for_a_fence_from_limits(tmp_path: Path) -> None:
    # A [limits] fence the scenario reader accepted still passes the fence checks.
    scenario = load_scenario(_fenced(tmp_path))
    limits = scenario.limits
    fence = fence_from_limits(
        limits.fence_polygon, limits.max_distance_m, scenario.frame.lat_deg, scenario.frame.lon_deg
    )
    from ftpgcs.validation import validate_fence

    validate_fence(fence, "x")
    with pytest.raises(InputError, match="x: fence circle 1: radius nan m"):
        validate_fence(Fence(circles=(FenceCircle(-35.0, 149.0, float("nan")),)), "x")


# -- --enforce-fence on fakes: the parameters each firmware needs, read back -------------------

INT8, INT32 = dialect.MAV_PARAM_TYPE_INT8, dialect.MAV_PARAM_TYPE_INT32
_SQUARE = Fence((FencePolygon(((-35.36, 149.16), (-35.36, 149.17), (-35.37, 149.17))),))


def _fenced_mission(firmware: Firmware) -> Mission:
    return Mission(1, firmware, -35.36, 149.16, 584.0, (), fence=_SQUARE)


def _ardupilot(**settings: object) -> FakeAutopilot:
    params = {"FENCE_ENABLE": (0.0, INT8), "FENCE_TYPE": (3.0, INT8), "FENCE_ACTION": (0.0, INT8)}
    return FakeAutopilot(FakeClock(), "ardupilot", params=params, **settings)  # type: ignore[arg-type]


def test_without_enforce_an_ardupilot_with_fence_enable_0_is_only_warned_about() -> None:
    vehicle = _ardupilot()
    outcome = put_fence(FakeLink(vehicle), _fenced_mission(Firmware.ARDUPILOT), Firmware.ARDUPILOT)
    assert outcome.transfer is not None and outcome.on_breach is None
    assert outcome.warning == "FENCE_ENABLE is 0: it keeps the fence but will not enforce it"
    assert vehicle.params["FENCE_ENABLE"] == (0.0, INT8)  # nothing set


def test_enforce_sets_ardupilot_fence_enable_the_polygon_bit_and_rtl() -> None:
    vehicle = _ardupilot()
    link = FakeLink(vehicle)
    outcome = put_fence(link, _fenced_mission(Firmware.ARDUPILOT), Firmware.ARDUPILOT, enforce=True)
    assert outcome.warning is None
    assert outcome.on_breach == "return to launch (land where it is if it cannot)"
    # The polygon bit is added to what was there (max altitude and the home circle stay).
    assert {n: v for n, (v, _) in vehicle.params.items()} == {
        "FENCE_ENABLE": 1.0,
        "FENCE_TYPE": 7.0,
        "FENCE_ACTION": 1.0,
    }
    # ArduPilot takes an integer cast to a float.
    sets = {_name(m): float(m.param_value) for _, m in link.sent_of("PARAM_SET")}
    assert sets == {"FENCE_TYPE": 7.0, "FENCE_ACTION": 1.0, "FENCE_ENABLE": 1.0}


def test_enforce_sets_px4_gf_action_to_return_as_int32_bytes() -> None:
    vehicle = FakeAutopilot(FakeClock(), "px4", params={"GF_ACTION": (2.0, INT32)})
    link = FakeLink(vehicle)
    outcome = put_fence(link, _fenced_mission(Firmware.PX4), Firmware.PX4, enforce=True)
    assert outcome.warning is None
    assert outcome.on_breach == "return to launch (Return mode)"
    assert vehicle.params["GF_ACTION"] == (3.0, INT32)
    [(_, sent)] = link.sent_of("PARAM_SET")
    assert struct.pack("<f", sent.param_value) == b"\x03\x00\x00\x00"  # not 3.0
    assert int(sent.param_type) == INT32


def test_without_enforce_px4_says_what_its_gf_action_does() -> None:
    vehicle = FakeAutopilot(FakeClock(), "px4", params={"GF_ACTION": (2.0, INT32)})
    outcome = put_fence(FakeLink(vehicle), _fenced_mission(Firmware.PX4), Firmware.PX4)
    assert outcome.warning is None and outcome.on_breach == "hold where it is (Hold mode)"
    assert vehicle.params["GF_ACTION"] == (2.0, INT32)


def test_a_fence_parameter_that_does_not_take_is_an_error_naming_it() -> None:
    vehicle = _ardupilot(stuck=["FENCE_ACTION"])
    with pytest.raises(CommandError, match="PARAM_SET FENCE_ACTION: set to 1, but the vehicle"):
        put_fence(
            FakeLink(vehicle), _fenced_mission(Firmware.ARDUPILOT), Firmware.ARDUPILOT, enforce=True
        )


def test_a_fence_parameter_that_never_answers_is_an_error_naming_it() -> None:
    vehicle = FakeAutopilot(FakeClock(), "px4", params={})
    with pytest.raises(CommandError, match="GF_ACTION: no PARAM_VALUE"):
        put_fence(FakeLink(vehicle), _fenced_mission(Firmware.PX4), Firmware.PX4, enforce=True)


def test_upload_fleet_passes_enforce_fence_on_and_a_refusal_keeps_the_mission_on_the_ground() -> (
    None
):
    # The contract the CLI codes against: upload_fleet(..., enforce_fence=True) and
    # FenceOutcome.on_breach.
    vehicle = _ardupilot(stuck=["FENCE_ENABLE"])
    link = FakeLink(vehicle)

    class Links:
        def link(self, target: object) -> FakeLink:
            return link

        def heard(self, target: object) -> list[int]:
            return [1]

    mission = _fenced_mission(Firmware.ARDUPILOT)
    target = VehicleTarget(1, 1, LinkUrl.parse("udpin:127.0.0.1:14550"))
    [outcome] = upload_fleet(
        [target],
        [mission],
        Firmware.ARDUPILOT,
        links=Links(),
        enforce_fence=True,  # type: ignore[arg-type]
    )
    assert outcome.error is not None and "PARAM_SET FENCE_ENABLE" in outcome.error
    assert outcome.transfer is None  # the mission itself never went up


def _name(message: object) -> str:
    raw = message.param_id  # type: ignore[attr-defined]
    return (raw.decode() if isinstance(raw, bytes) else str(raw)).rstrip("\x00")
