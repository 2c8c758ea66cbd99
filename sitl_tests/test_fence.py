"""``ftpgcs upload --enforce-fence`` against ArduCopter and PX4 SITL: a fenced mission uploaded
as a user would, the line it prints about a breach, and the fence parameters each firmware
needs read back from the vehicle (PARAM_VALUE) by a second ground station."""

from __future__ import annotations

from pathlib import Path

import pytest

from ftpgcs.autopilots import autopilot
from ftpgcs.cli import main
from ftpgcs.errors import InputError
from ftpgcs.formats.qgcplan import read_qgc_plan
from ftpgcs.link.commands import read_param
from ftpgcs.link.connection import Connection
from ftpgcs.mission import Firmware
from ftpgcs.sim.sitl import SitlFleet
from sitl_tests.conftest import SCENARIO

HOME = (-35.363262, 149.165237, 584.0)
# Per firmware: what it says of the fence with its defaults (stderr warning or stdout line),
# what it must read back after an enforced upload, and the line we then print.
EXPECTED = {
    "ardupilot": (
        "FENCE_ENABLE is 0: it keeps the fence but will not enforce it",
        {"FENCE_ENABLE": 1.0, "FENCE_ACTION": 1.0},
        "fence enforced: return to launch (land where it is if it cannot)",
    ),
    "px4": (
        "fence enforced: hold where it is (Hold mode)",  # GF_ACTION 2 by default
        {"GF_ACTION": 3.0},
        "fence enforced: return to launch (Return mode)",
    ),
}


@pytest.mark.parametrize("firmware", ["ardupilot", "px4"])
def test_enforce_fence_sets_reads_back_and_says_what_the_vehicle_does_on_a_breach(
    firmware: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "plan"
    assert main(["plan", str(SCENARIO), "--out", str(out), "--firmware", firmware]) == 0
    plan = out / "vehicle-1.plan"
    assert read_qgc_plan(plan, 1, Firmware(firmware)).fence, "the e2e scenario has a fence"
    capsys.readouterr()
    try:
        # An instance apart from the other SITL tests' (ArduPilot 1.., 7..; PX4 0..).
        fleet = SitlFleet(firmware, 1, HOME, speedup=2.0, first_instance=6)
    except InputError as error:
        pytest.skip(f"{firmware} SITL: {error}")
    defaults, wanted, enforced = EXPECTED[firmware]
    with fleet:
        [url], [sysid] = fleet.urls, fleet.sysids
        upload = ["upload", str(plan), "--firmware", firmware, "--to", url]
        upload += ["--sysids", str(sysid), "--connect-timeout", "60"]

        # Its defaults first: what a user is told without the option.
        assert main(upload) == 0
        said = capsys.readouterr()
        assert f"vehicle 1: {defaults}" in said.out + said.err
        assert "fence enforced: return to launch" not in said.out

        assert main([*upload, "--enforce-fence"]) == 0
        said = capsys.readouterr()
        assert f"vehicle 1: {enforced}" in said.out.splitlines(), said.out + said.err
        assert "warning" not in said.err, said.err

        # Read back anew, as a second ground station would (ArduCopter: on SERIAL1).
        host, port = url.rsplit(":", 1)
        with Connection(f"{host}:{int(port) + 2}" if firmware == "ardupilot" else url) as second:
            link = second.vehicle(sysid)
            bytewise = autopilot(firmware).params_bytewise
            for name, value in wanted.items():
                assert read_param(link, name, bytewise) == value, name
            if firmware == "ardupilot":  # the polygon bit, added to what was there
                kinds = read_param(link, "FENCE_TYPE", bytewise)
                assert kinds is not None and int(kinds) & 4, kinds
