"""The SITL fleet launcher (ftpgcs.sim.sitl), `demo --autopilot`, and `bench sitl`'s table.

The environment checks run everywhere; one real ArduCopter SITL vehicle is started where the
binaries are named (or unpacked from ../shared/sitl, as sitl_tests do), on a shifted instance
so that it does not meet the fleets of sitl_tests.
"""

from __future__ import annotations

import csv
import json
import math
import os
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from ftpgcs.bench import sitl as bench_sitl
from ftpgcs.cli import main as cli_main
from ftpgcs.errors import InputError
from ftpgcs.link.connection import Connection, LinkUrl
from ftpgcs.link.fleet import fleet_targets, wait_heartbeat
from ftpgcs.sim.sitl import SitlFleet

DATA = Path(__file__).parent / "data"
HOME = (-35.363262, 149.165237, 584.0)
SITL_VARIABLES = ("ARDUPILOT_SITL", "ARDUPILOT_DEFAULTS", "PX4_SITL", "PX4_SITL_ETC")
SHIFTED_INSTANCE = 5  # TCP 5810, sysid 5: clear of sitl_tests' instances 1 and 2


@pytest.fixture
def no_sitl(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in SITL_VARIABLES:
        monkeypatch.delenv(name, raising=False)


@pytest.mark.usefixtures("no_sitl")
@pytest.mark.parametrize(
    ("firmware", "names"),
    [
        ("ardupilot", ["ARDUPILOT_SITL", "ARDUPILOT_DEFAULTS"]),
        ("px4", ["PX4_SITL", "PX4_SITL_ETC"]),
    ],
)
def test_missing_variables_are_named(firmware: str, names: list[str]) -> None:
    with pytest.raises(InputError) as caught:
        SitlFleet(firmware, 2, HOME)
    message = str(caught.value)
    assert "\n" not in message
    assert message.split(":")[0] == ("ArduPilot SITL" if firmware == "ardupilot" else "PX4 SITL")
    for name in names:
        assert name in message


def test_only_the_missing_variable_is_said_missing(
    no_sitl: None, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setenv("ARDUPILOT_SITL", str(tmp_path))
    with pytest.raises(InputError, match=r"^ArduPilot SITL: ARDUPILOT_DEFAULTS not set: "):
        SitlFleet("ardupilot", 1, HOME)


def test_a_named_binary_that_is_not_there_is_refused(
    no_sitl: None, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setenv("PX4_SITL", str(tmp_path / "px4"))
    monkeypatch.setenv("PX4_SITL_ETC", str(tmp_path))
    with pytest.raises(InputError, match=r"PX4_SITL=.*px4: no such file"):
        SitlFleet("px4", 1, HOME)


def test_where_the_vehicles_are(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    for name in SITL_VARIABLES:
        monkeypatch.setenv(name, str(tmp_path))
    ardupilot = SitlFleet("ardupilot", 2, HOME)
    assert ardupilot.urls == ["tcp:127.0.0.1:5770", "tcp:127.0.0.1:5780"]
    assert ardupilot.sysids == [1, 2] and ardupilot.speedup == 5.0
    px4 = SitlFleet("px4", 2, HOME, speedup=3)
    assert px4.urls == ["udpin:127.0.0.1:14540", "udpin:127.0.0.1:14541"]
    assert px4.sysids == [1, 2] and px4.speedup == 3.0
    shifted = SitlFleet("px4", 2, HOME, first_instance=4)
    assert shifted.urls == ["udpin:127.0.0.1:14544", "udpin:127.0.0.1:14545"]
    assert shifted.sysids == [5, 6]
    targets = fleet_targets(shifted.urls, 2, shifted.sysids)
    assert [(t.vehicle, t.sysid, t.url.port) for t in targets] == [(1, 5, 14544), (2, 6, 14545)]
    with pytest.raises(InputError, match="at least 1 vehicle"):
        SitlFleet("ardupilot", 0, HOME)
    # PX4's px4-rc.mavlink sends the stream of every instance above 9 to the same UDP 14549.
    assert SitlFleet("px4", 1, HOME, first_instance=30).urls == ["udpin:127.0.0.1:14549"]
    assert SitlFleet("px4", 2, HOME, first_instance=8).urls == [
        "udpin:127.0.0.1:14548",
        "udpin:127.0.0.1:14549",
    ]
    with pytest.raises(InputError, match="at most one of 2 vehicles"):
        SitlFleet("px4", 2, HOME, first_instance=9)


@pytest.mark.usefixtures("no_sitl")
def test_demo_on_px4_without_the_binaries_exits_2_and_writes_nothing(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "demo"
    args = ["demo", str(DATA / "small.toml"), "--out", str(out), "--autopilot", "px4"]
    assert cli_main(args) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("ftpgcs: error: PX4 SITL: ") and "\n" not in err
    assert "PX4_SITL" in err
    assert not out.exists()


def test_demo_refuses_a_firmware_other_than_its_autopilot(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    args = ["demo", str(DATA / "small.toml"), "--out", str(tmp_path / "d")]
    assert cli_main([*args, "--autopilot", "px4", "--firmware", "ardupilot"]) == 2
    assert "--autopilot px4" in capsys.readouterr().err


@pytest.mark.usefixtures("no_sitl")
def test_bench_sitl_without_the_binaries_exits_2_before_flying(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "bench"
    assert cli_main(["bench", "sitl", "--firmware", "ardupilot", "--out", str(out)]) == 2
    assert "ARDUPILOT_SITL" in capsys.readouterr().err
    assert not out.exists()


# --- bench sitl's table, from the files a run leaves -------------------------------------------


def _run_files(tmp_path: Path, flown: list[float | None], collected: bool = True) -> Path:
    run = tmp_path / "run"
    (run / "plan").mkdir(parents=True)
    (run / "flight").mkdir()
    expected = [100.0, 200.0]
    plan = {"vehicles": [{"expected_flight_time_s": e} for e in expected]}
    report = {
        "vehicles": [{"vehicle": k, "flown_s": f} for k, f in enumerate(flown, start=1)],
        "all_collected": collected,
    }
    (run / "plan" / "plan.json").write_text(json.dumps(plan))
    (run / "flight" / "report.json").write_text(json.dumps(report))
    return run


def test_bench_rows_pass_within_3_percent(tmp_path: Path) -> None:
    run = _run_files(tmp_path, [102.0, 198.0])
    rows = bench_sitl.read_rows("ardupilot", "e2e", run / "plan", run / "flight", 0)
    assert [r.vehicle for r in rows] == [1, 2]
    assert [round(100 * r.ratio, 6) for r in rows if r.ratio is not None] == [2.0, -1.0]
    assert bench_sitl.failures(rows) == []
    table = bench_sitl.format_table(rows)
    assert "+2.0%" in table and "-1.0%" in table
    assert "ardupilot: |flown / expected - 1| median 1.5 %, worst 2.0 %" in table
    path = bench_sitl.write_csv(rows, tmp_path / "out" / "sitl.csv")
    with path.open() as f:
        written = list(csv.DictReader(f))
    assert list(written[0]) == list(bench_sitl.COLUMNS)
    assert written[1]["ratio_pct"] == "-1.00" and written[1]["all_collected"] == "yes"


def test_bench_rows_fail_and_say_why(tmp_path: Path) -> None:
    run = _run_files(tmp_path, [110.0, None], collected=False)
    rows = bench_sitl.read_rows("px4", "transit", run / "plan", run / "flight", 3)
    why = bench_sitl.failures(rows)
    assert "px4 transit vehicle 1: ftpgcs plan exited 3" in why
    assert "px4 transit vehicle 1: not every sensor's data collected" in why
    assert any("vehicle 1: flew 110.0 s against 100.0 s expected (+10.0%" in w for w in why)
    missing = bench_sitl.read_rows("px4", "transit", tmp_path / "nowhere", run / "flight", 2)
    assert [(r.vehicle, r.note) for r in missing] == [(0, "no plan.json")]


def test_bench_default_scenarios_are_the_sitl_fields() -> None:
    assert [p.name for p in bench_sitl.default_scenarios()] == ["e2e.toml", "transit.toml"]


# --- one real ArduCopter SITL vehicle ----------------------------------------------------------


@pytest.fixture
def ardupilot_sitl() -> Iterator[None]:
    try:
        from sitl_tests.conftest import _unpack_shared_sitl
    except ImportError:
        pass
    else:
        _unpack_shared_sitl()
    missing = [v for v in ("ARDUPILOT_SITL", "ARDUPILOT_DEFAULTS") if not os.environ.get(v)]
    if missing:
        pytest.skip(f"ArduPilot SITL: set {' and '.join(missing)}")
    yield


@pytest.mark.slow
@pytest.mark.usefixtures("ardupilot_sitl")
def test_one_ardupilot_vehicle_answers_and_is_gone_afterwards() -> None:
    fleet = SitlFleet("ardupilot", 1, HOME, first_instance=SHIFTED_INSTANCE)
    assert fleet.urls == [f"tcp:127.0.0.1:{5760 + 10 * SHIFTED_INSTANCE}"]
    assert fleet.sysids == [SHIFTED_INSTANCE]
    with fleet:
        pids = fleet.pids
        workdir = fleet.workdir
        assert len(pids) == 1 and workdir is not None
        assert (workdir / "vehicle-1").is_dir()
        with Connection(LinkUrl.parse(fleet.urls[0])) as connection:
            heartbeat = wait_heartbeat(connection.vehicle(SHIFTED_INSTANCE), 60.0)
        assert heartbeat.get_srcSystem() == SHIFTED_INSTANCE  # type: ignore[attr-defined]
    assert fleet.pids == []
    assert not workdir.exists()
    deadline = time.monotonic() + 5.0
    while Path(f"/proc/{pids[0]}").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    with pytest.raises(ProcessLookupError):
        os.kill(pids[0], 0)


def _recording_binary(tmp_path: Path) -> Path:
    """A stand-in for arducopter: records its arguments and its extra defaults file, then waits
    to be stopped (the fleet removes the vehicles' directories, so it copies them out)."""
    script = tmp_path / "arducopter"
    script.write_text(
        "#!/bin/sh\n"
        f'echo "$@" > {tmp_path}/args-$$.txt\n'
        f"cat extra.parm > {tmp_path}/extra-$$.parm 2>/dev/null\n"
        "exec sleep 30\n"
    )
    script.chmod(0o755)
    return script


def test_params_reach_ardupilot_as_a_second_defaults_file(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setenv("ARDUPILOT_SITL", str(_recording_binary(tmp_path)))
    monkeypatch.setenv("ARDUPILOT_DEFAULTS", str(tmp_path / "copter.parm"))
    (tmp_path / "copter.parm").write_text("SIM_WIND_SPD 0\n")
    wind = {"SIM_WIND_SPD": 10, "SIM_WIND_DIR": 250.0, "SIM_WIND_T": 1}
    with SitlFleet("ardupilot", 2, HOME, first_instance=20, params=wind, settle_s=0.5) as fleet:
        workdir = fleet.workdir
        assert workdir is not None
        seen = {(workdir / f"vehicle-{k}" / "extra.parm").read_text() for k in (1, 2)}
    assert seen == {"SIM_WIND_SPD 10.0\nSIM_WIND_DIR 250.0\nSIM_WIND_T 1.0\n"}
    args = sorted(p.read_text().split() for p in tmp_path.glob("args-*.txt"))
    assert len(args) == 2
    for instance, argv in zip((20, 21), args, strict=True):
        defaults = argv[argv.index("--defaults") + 1]
        assert (
            defaults == f"{tmp_path / 'copter.parm'},{workdir}/vehicle-{instance - 19}/extra.parm"
        )
        assert argv[argv.index("-I") + 1] == str(instance)
    assert sorted(p.read_text() for p in tmp_path.glob("extra-*.parm")) == [seen.pop()] * 2


def test_no_params_no_second_defaults_file(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("ARDUPILOT_SITL", str(_recording_binary(tmp_path)))
    monkeypatch.setenv("ARDUPILOT_DEFAULTS", str(tmp_path / "copter.parm"))
    (tmp_path / "copter.parm").write_text("")
    with SitlFleet("ardupilot", 1, HOME, first_instance=20, settle_s=0.5) as fleet:
        assert fleet.workdir is not None
        assert not (fleet.workdir / "vehicle-1" / "extra.parm").exists()
    (argv,) = [p.read_text().split() for p in tmp_path.glob("args-*.txt")]
    assert argv[argv.index("--defaults") + 1] == str(tmp_path / "copter.parm")


def test_px4_refuses_params_naming_sih_without_wind(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    for name in SITL_VARIABLES:
        monkeypatch.setenv(name, str(tmp_path))
    with pytest.raises(InputError, match=r"^PX4 SITL: cannot set SIM_WIND_SPD: .*no wind model"):
        SitlFleet("px4", 1, HOME, params={"SIM_WIND_SPD": 5.0})
    for bad, match in (({"SIM WIND": 1.0}, "not a parameter name"), ({"X": math.nan}, "number")):
        with pytest.raises(InputError, match=match):
            SitlFleet("ardupilot", 1, HOME, params=bad)
