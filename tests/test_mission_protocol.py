"""The mission protocol's retry rules, on a fake link and a fake clock: fast and deterministic."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from ftpgcs.errors import MissionTransferError
from ftpgcs.link.mission_protocol import (
    BUSY_RETRIES,
    BUSY_RETRY_S,
    FIRST_REPLY_S,
    RETRIES,
    TRANSFER_ATTEMPTS,
    differences,
    download,
    put_mission,
    upload,
)
from ftpgcs.link.transport import mavlink
from ftpgcs.mission import Firmware, MissionItem, build_missions
from ftpgcs.scenario import load_scenario
from tests.conftest import robust_plan
from tests.fakes import AfterDone, FakeClock, FakeLink, FakeVehicle, corrupt

DATA = Path(__file__).parent / "data"


def small_missions(firmware: Firmware) -> list[tuple[MissionItem, ...]]:
    """tests/data/small.toml with 200 times the data, so that the missions dive and hover."""
    scenario = load_scenario(DATA / "small.toml")
    problem = scenario.problem
    problem = replace(
        problem, sensors=tuple(replace(s, data=s.data * 200) for s in problem.sensors)
    )
    built = build_missions(robust_plan(problem), problem, scenario.frame, firmware)
    return [m.items for m in built.missions]


@pytest.fixture(scope="module")
def ardupilot_items() -> tuple[MissionItem, ...]:
    items = small_missions(Firmware.ARDUPILOT)[0]
    commands = {i.command for i in items}
    assert {19, 22, 21, 178} <= commands and len(items) > 10  # loiters, dives, speeds
    return items


@pytest.fixture(scope="module")
def px4_items() -> tuple[MissionItem, ...]:
    return small_missions(Firmware.PX4)[0]


def simple(n: int = 6) -> list[MissionItem]:
    return [
        MissionItem(k, 3, 16, param1=0.5 * k, x=-353632620 + k, y=1491652370 + k, z=10.0 + k)
        for k in range(n)
    ]


def rig(**vehicle: Any) -> tuple[FakeClock, FakeVehicle, FakeLink]:
    clock = FakeClock()
    fake = FakeVehicle(clock, **vehicle)
    return clock, fake, FakeLink(fake)


def seqs(link: FakeLink, kind: str) -> list[int]:
    return [int(m.seq) for _, m in link.sent_of(kind)]


def acks(vehicle: FakeVehicle) -> list[int]:
    return [e.code for e in vehicle.events("out", "MISSION_ACK") if e.code is not None]


# -- the normal path ------------------------------------------------------------------------


@pytest.mark.parametrize("personality", ["spec", "ardupilot", "px4", "mavsdk"])
def test_upload_download_and_verify(
    personality: str, ardupilot_items: tuple[MissionItem, ...], px4_items: tuple[MissionItem, ...]
) -> None:
    clock = FakeClock()
    items, firmware = ardupilot_items, Firmware.ARDUPILOT
    if personality == "spec":
        vehicle = FakeVehicle(clock)
    elif personality == "ardupilot":
        home = replace(items[0], x=items[0].x + 5, y=items[0].y - 7, z=583.2)
        vehicle = FakeVehicle.ardupilot(clock, home)
    elif personality == "px4":
        items, firmware = px4_items, Firmware.PX4
        vehicle = FakeVehicle.px4(clock)
    else:
        vehicle = FakeVehicle.mavsdk(clock)
    link = FakeLink(vehicle)
    progress: list[tuple[int, int]] = []

    result = put_mission(link, items, firmware, clock, lambda k, n: progress.append((k, n)))

    n = len(items)
    assert (result.sysid, result.items, result.acknowledged, result.item_sends) == (1, n, True, n)
    assert vehicle.mission == list(items)  # stored exactly, through the float32 wire format
    assert progress[-1] == (n, n) and len(progress) == n
    assert seqs(link, "MISSION_ITEM_INT") == list(range(n))
    assert seqs(link, "MISSION_REQUEST_INT") == list(range(n))  # the download
    assert len(link.sent_of("MISSION_ACK")) == 1  # the download's closing ACK
    assert result.seconds == 0.0  # nothing was lost: no fake time passed


def test_download_reads_back_what_is_stored() -> None:
    clock, vehicle, link = rig(mission=simple(5))
    assert download(link, clock) == simple(5)
    assert vehicle.events("in", "MISSION_ACK")


def test_legacy_mission_request_is_answered_with_mission_item_int() -> None:
    _, vehicle, link = rig(legacy_requests=True)
    result = upload(link, simple(), vehicle.clock)
    assert result.acknowledged
    assert len(vehicle.events("out", "MISSION_REQUEST")) == 6
    assert not vehicle.events("out", "MISSION_REQUEST_INT")
    assert seqs(link, "MISSION_ITEM_INT") == list(range(6))
    assert not link.sent_of("MISSION_ITEM")  # never the float item, that loses 1.7 m
    assert vehicle.mission == simple()


def test_repeated_request_is_answered_again() -> None:
    clock, vehicle, link = rig(repeat_out={"MISSION_REQUEST_INT:2": 1})
    result = upload(link, simple(), clock)
    assert result.acknowledged and result.item_sends == 7
    assert seqs(link, "MISSION_ITEM_INT") == [0, 1, 2, 2, 3, 4, 5]
    assert vehicle.mission == simple()


def test_vehicle_rerequests_an_item_lost_again_and_again() -> None:
    # Item 2 is lost four times: we wait, the vehicle asks again every 1 s (as ArduPilot
    # does), and the fifth answer gets through. We never send an item it did not ask for.
    clock, vehicle, link = rig(lose_in={"MISSION_ITEM_INT:2": 4})
    start = clock.now()
    result = upload(link, simple(), clock)
    assert result.acknowledged and result.item_sends == 6 + 4
    asked = [e.t - start for e in vehicle.events("out", "MISSION_REQUEST_INT", seq=2)]
    assert asked == pytest.approx([0.0, 1.0, 2.0, 3.0, 4.0])
    assert vehicle.mission == simple()


def test_lost_count_is_sent_again_after_first_reply_timeout() -> None:
    clock, vehicle, link = rig(lose_in={"MISSION_COUNT": 1})
    start = clock.now()
    result = upload(link, simple(), clock)
    assert result.acknowledged
    counts = [t - start for t, _ in link.sent_of("MISSION_COUNT")]
    assert counts == pytest.approx([0.0, FIRST_REPLY_S]) and FIRST_REPLY_S == 1.5
    assert vehicle.mission == simple()


def test_dead_vehicle_fails_after_five_retries_of_the_count() -> None:
    clock, _, link = rig(dead=True)
    start = clock.now()
    with pytest.raises(MissionTransferError) as caught:
        upload(link, simple(), clock)
    error = caught.value
    assert (error.sysid, error.step, error.ack) == (1, "upload", None)
    assert "no answer to MISSION_COUNT" in str(error)
    counts = [t - start for t, _ in link.sent_of("MISSION_COUNT")]
    assert len(counts) == 1 + RETRIES == 6
    assert counts == pytest.approx([1.5 * k for k in range(6)])
    assert clock.now() - start == pytest.approx(6 * 1.5)
    assert not link.sent_of("MISSION_ITEM_INT")


@pytest.mark.parametrize(
    ("where", "code", "name"),
    [
        ("count", mavlink.MAV_MISSION_DENIED, "DENIED"),
        ("final", mavlink.MAV_MISSION_ERROR, "ERROR"),  # at the count: see busy
        ("count", mavlink.MAV_MISSION_UNSUPPORTED, "UNSUPPORTED"),
        ("final", mavlink.MAV_MISSION_UNSUPPORTED_FRAME, "UNSUPPORTED_FRAME"),
        ("final", mavlink.MAV_MISSION_INVALID_PARAM1, "INVALID_PARAM1"),
        ("final", mavlink.MAV_MISSION_INVALID_SEQUENCE, "INVALID_SEQUENCE"),
        ("final", mavlink.MAV_MISSION_DENIED, "DENIED"),
    ],
)
def test_nak_is_reported_by_name(where: str, code: int, name: str) -> None:
    old = simple(2)
    if where == "count":
        clock, vehicle, link = rig(count_acks=[code], mission=old)
    else:
        clock, vehicle, link = rig(final_ack=code, mission=old)
    with pytest.raises(MissionTransferError) as caught:
        put_mission(link, simple(), Firmware.PX4, clock)
    assert caught.value.ack == name
    assert caught.value.step == "upload"
    assert str(caught.value).startswith(f"vehicle 1: upload: vehicle answered MISSION_ACK {name}")
    assert vehicle.mission == old
    assert len(link.sent_of("MISSION_COUNT")) == 1  # no retry of a refusal


def test_invalid_sequence_mid_transfer_is_tolerated() -> None:
    # Item 2 arrives twice (the link duplicates it): ArduPilot answers the copy with
    # INVALID_SEQUENCE and keeps going; so do we.
    clock, vehicle, link = rig(repeat_in={"MISSION_ITEM_INT:2": 1})
    result = put_mission(link, simple(), Firmware.PX4, clock)
    assert result.acknowledged
    assert mavlink.MAV_MISSION_INVALID_SEQUENCE in acks(vehicle)
    assert vehicle.mission == simple()


@pytest.mark.parametrize(
    "busy",
    [mavlink.MAV_MISSION_NO_SPACE, mavlink.MAV_MISSION_ERROR],
    ids=["ardupilot NO_SPACE", "px4 ERROR"],
)
def test_a_just_booted_autopilots_refusal_of_the_count_is_retried(busy: int) -> None:
    clock, vehicle, link = rig(count_acks=[busy, busy])
    start = clock.now()
    result = put_mission(link, simple(), Firmware.PX4, clock)
    assert result.acknowledged
    counts = [t - start for t, _ in link.sent_of("MISSION_COUNT")]
    assert counts == pytest.approx([0.0, BUSY_RETRY_S, 2 * BUSY_RETRY_S])
    assert vehicle.mission == simple()


def test_a_count_refused_past_the_retries_fails_with_its_code() -> None:
    no_space = mavlink.MAV_MISSION_NO_SPACE
    clock, _, link = rig(count_acks=[no_space] * (BUSY_RETRIES + 1))
    with pytest.raises(MissionTransferError) as caught:
        upload(link, simple(), clock)
    assert caught.value.ack == "NO_SPACE"
    assert len(link.sent_of("MISSION_COUNT")) == BUSY_RETRIES + 1


def test_a_denied_count_is_not_retried() -> None:
    clock, _, link = rig(count_acks=[mavlink.MAV_MISSION_DENIED])
    with pytest.raises(MissionTransferError) as caught:
        upload(link, simple(), clock)
    assert caught.value.ack == "DENIED"
    assert len(link.sent_of("MISSION_COUNT")) == 1


def test_lost_final_ack_ends_unacknowledged_and_the_download_decides() -> None:
    clock, vehicle, link = rig(lose_out={"MISSION_ACK": 1})  # stray items ignored, as MAVSDK
    start = clock.now()
    sent = upload(link, simple(), clock)
    assert not sent.acknowledged
    assert seqs(link, "MISSION_ITEM_INT") == [0, 1, 2, 3, 4, 5]  # nothing sent unasked
    assert clock.now() - start == pytest.approx((1 + RETRIES) * FIRST_REPLY_S)

    clock, vehicle, link = rig(lose_out={"MISSION_ACK": 1})
    result = put_mission(link, simple(), Firmware.PX4, clock)
    assert not result.acknowledged
    assert vehicle.mission == simple()


def test_lost_final_ack_on_px4_is_settled_by_the_download() -> None:
    clock = FakeClock()
    vehicle = FakeVehicle.px4(clock, lose_out={"MISSION_ACK": 1}, read_back=None)
    result = put_mission(FakeLink(vehicle), simple(), Firmware.PX4, clock)
    assert not result.acknowledged  # no unasked resend: the read-back proves the upload
    assert result.item_sends == 6
    assert vehicle.mission == simple()


def test_lost_final_ack_with_ardupilot_still_verifies() -> None:
    clock = FakeClock()
    home = simple(1)[0]
    vehicle = FakeVehicle.ardupilot(clock, home, lose_out={"MISSION_ACK": 1})
    result = put_mission(FakeLink(vehicle), simple(), Firmware.ARDUPILOT, clock)
    assert vehicle.mission == simple()
    assert not result.acknowledged


def test_duplicated_item_near_the_end_is_tolerated() -> None:
    clock, vehicle, link = rig(repeat_in={"MISSION_ITEM_INT:4": 1})
    result = put_mission(link, simple(), Firmware.PX4, clock)
    assert vehicle.mission == simple()
    assert result.acknowledged


def test_lost_request_with_a_mavsdk_vehicle() -> None:
    clock = FakeClock()
    vehicle = FakeVehicle.mavsdk(clock, lose_out={"MISSION_REQUEST_INT:3": 1})
    result = put_mission(FakeLink(vehicle), simple(), Firmware.PX4, clock)
    assert result.acknowledged


def test_lost_request_with_a_mavsdk_vehicle_is_asked_again() -> None:
    # MAVSDK re-requests after 0.5 s of silence; with nothing sent unasked, it does.
    clock = FakeClock()
    vehicle = FakeVehicle.mavsdk(clock, lose_out={"MISSION_REQUEST_INT:3": 1})
    assert upload(FakeLink(vehicle), simple(), clock).acknowledged
    assert len(vehicle.events("out", "MISSION_REQUEST_INT", seq=3, lost=True)) == 1
    asked_again = vehicle.events("out", "MISSION_REQUEST_INT", seq=3)
    assert len(asked_again) == 1 and asked_again[0].t - 1000.0 == pytest.approx(0.5)


# -- download -------------------------------------------------------------------------------


def test_download_retries_lost_replies() -> None:
    clock, _, link = rig(
        mission=simple(6),
        lose_out={"MISSION_COUNT": 1, "MISSION_ITEM_INT:2": 1},
        lose_in={"MISSION_REQUEST_INT:4": 2},
    )
    start = clock.now()
    assert download(link, clock) == simple(6)
    lists = [t - start for t, _ in link.sent_of("MISSION_REQUEST_LIST")]
    assert lists == pytest.approx([0.0, FIRST_REPLY_S])
    assert seqs(link, "MISSION_REQUEST_INT") == [0, 1, 2, 2, 3, 4, 4, 4, 5]
    assert clock.now() - start == pytest.approx(1.5 + 3 * 0.25)


def test_download_from_a_dead_vehicle_names_the_step() -> None:
    clock, _, link = rig(dead=True)
    with pytest.raises(MissionTransferError) as caught:
        download(link, clock)
    assert caught.value.step == "download"
    assert "no MISSION_COUNT" in str(caught.value)
    assert len(link.sent_of("MISSION_REQUEST_LIST")) == 1 + RETRIES


def test_download_gives_up_on_an_item() -> None:
    clock, _, link = rig(mission=simple(4), lose_out={"MISSION_ITEM_INT:3": 99})
    with pytest.raises(MissionTransferError, match="no answer for item 3 of 4"):
        download(link, clock)


# -- verify ---------------------------------------------------------------------------------


def test_differences_allows_the_firmwares_rewrites() -> None:
    sent = [
        MissionItem(0, 0, 16, x=10, y=20, z=584.0),
        MissionItem(1, 2, 178, param1=1, param2=10.0, param3=-1),
        MissionItem(2, 3, 22, x=11, y=21, z=60.0),
        MissionItem(3, 3, 19, param1=7.3, x=12, y=22, z=13.3),
    ]
    read = [
        MissionItem(0, 0, 16, x=99, y=98, z=580.5),  # ArduPilot's real home
        MissionItem(1, 0, 178, param1=1, param2=10.0, param3=-1),  # a DO item in any frame
        MissionItem(2, 6, 22, x=11, y=21, z=60.0),  # 3 read back as 6
        MissionItem(3, 6, 19, param1=7.300000190734863, x=12, y=22, z=13.300000190734863),
    ]
    assert differences(sent, read, Firmware.ARDUPILOT) == []
    assert differences(sent[1:], read[1:], Firmware.PX4) == []
    absolute = MissionItem(1, 0, 16, x=5, y=6, z=600.0)
    assert differences([absolute], [replace(absolute, frame=5)], Firmware.PX4) == []  # 0 == 5
    # PX4 has no home item: seq 0 is a real item and is compared.
    assert differences(sent, read, Firmware.PX4) == [
        "item 0: position 10,20 read back as 99,98",
        "item 0: altitude 584.0 read back as 580.5",
    ]


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        ({"param1": 8.0}, "item 3: param1 7.0 read back as 8.0"),
        ({"param4": 90.0}, "item 3: param4 0.0 read back as 90.0"),
        ({"x": 13}, "item 3: position 12,22 read back as 13,22"),
        ({"y": 21}, "item 3: position 12,22 read back as 12,21"),
        ({"z": 14.0}, "item 3: altitude 13.5 read back as 14.0"),
        ({"command": 16}, "item 3: command 19 read back as 16"),
        ({"autocontinue": 0}, "item 3: autocontinue 1 read back as 0"),
    ],
)
def test_differences_names_the_item_and_field(change: dict[str, Any], expected: str) -> None:
    # PX4 keeps every one of these fields of a loiter (ArduPilot drops param4's value and
    # autocontinue: see test_autopilots).
    sent = [*simple(3), MissionItem(3, 3, 19, param1=7.0, x=12, y=22, z=13.5)]
    read = [*sent[:3], replace(sent[3], **change)]
    assert differences(sent, read, Firmware.PX4) == [expected]


def test_differences_counts() -> None:
    assert differences(simple(3), simple(2), Firmware.PX4) == ["3 items sent, 2 read back"]


def test_differences_frame_group() -> None:
    sent = simple(2)
    read = [sent[0], replace(sent[1], frame=0)]  # relative altitude read back as absolute
    problems = differences(sent, read, Firmware.PX4)
    assert problems and all(p == "item 1: frame 3 read back as 0" for p in problems)


def test_differences_reports_a_frame_change_once() -> None:
    sent = simple(2)
    read = [sent[0], replace(sent[1], frame=0)]
    assert differences(sent, read, Firmware.PX4) == ["item 1: frame 3 read back as 0"]


def test_put_mission_fails_verify_when_the_read_back_differs() -> None:
    clock, _, link = rig(read_back=corrupt(4, param1=99.0))
    with pytest.raises(MissionTransferError) as caught:
        put_mission(link, simple(), Firmware.PX4, clock)
    assert caught.value.step == "verify"
    # A vehicle that keeps storing it wrong is tried TRANSFER_ATTEMPTS times, then named.
    assert str(caught.value) == (
        "vehicle 1: verify: read back differs: item 4: param1 2.0 read back as 99.0 "
        f"(after {TRANSFER_ATTEMPTS} attempts)"
    )
    assert len(link.sent_of("MISSION_COUNT")) == TRANSFER_ATTEMPTS


def test_put_mission_lists_at_most_three_differences() -> None:
    clock, _, link = rig(read_back=lambda items: [replace(i, z=i.z + 1) for i in items])
    with pytest.raises(
        MissionTransferError, match=r"item 2: altitude.*; and 3 more \(after \d attempts\)$"
    ):
        put_mission(link, simple(), Firmware.PX4, clock)


def test_put_mission_verifies_ardupilot_with_its_own_home(
    ardupilot_items: tuple[MissionItem, ...],
) -> None:
    clock = FakeClock()
    home = replace(ardupilot_items[0], x=ardupilot_items[0].x + 1000, z=600.0)
    vehicle = FakeVehicle.ardupilot(clock, home)
    put_mission(FakeLink(vehicle), ardupilot_items, Firmware.ARDUPILOT, clock)
    # The same read-back would not pass for PX4, which has no home item to ignore.
    clock = FakeClock()
    vehicle = FakeVehicle.ardupilot(clock, home)
    with pytest.raises(MissionTransferError, match="item 0: position"):
        put_mission(FakeLink(vehicle), ardupilot_items, Firmware.PX4, clock)


# -- random loss ----------------------------------------------------------------------------


PERSONALITIES = ["spec", "ardupilot", "px4", "mavsdk", "legacy"]


def lossy_vehicle(clock: FakeClock, personality: str, loss: float, seed: int) -> FakeVehicle:
    common: dict[str, Any] = {"loss": loss, "seed": seed, "read_back": None}
    if personality == "ardupilot":
        return FakeVehicle.ardupilot(clock, simple(1)[0], **common)
    if personality == "px4":
        return FakeVehicle.px4(clock, **common)
    if personality == "mavsdk":
        return FakeVehicle.mavsdk(clock, **common)
    legacy = personality == "legacy"
    return FakeVehicle(clock, legacy_requests=legacy, after_done=AfterDone.IGNORE, **common)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    n=st.integers(min_value=0, max_value=25),
    loss=st.floats(min_value=0.0, max_value=0.3),
    seed=st.integers(min_value=0, max_value=2**32 - 1),
    personality=st.sampled_from(PERSONALITIES),
)
def test_random_loss_ends_verified_or_with_a_transfer_error(
    n: int, loss: float, seed: int, personality: str
) -> None:
    clock = FakeClock()
    old = simple(3)
    vehicle = lossy_vehicle(clock, personality, loss, seed)
    vehicle.mission = list(old)
    link = FakeLink(vehicle)
    items = simple(n)
    start = clock.now()
    try:
        result = put_mission(link, items, Firmware.PX4, clock)
    except MissionTransferError as error:
        assert error.step in ("upload", "download", "verify")
        # The old mission or the whole new one; MAVSDK keeps a timed-out upload's first items.
        stored = vehicle.mission
        partial = personality == "mavsdk" and stored == items[: len(stored)]
        assert stored in (old, items) or partial
    else:
        assert vehicle.mission == items  # verified means really there
        assert result.items == n
    # Bounded: each step gives up after its retries (8 s is the vehicle's own cancel).
    assert clock.now() - start < 30 + 12 * n
