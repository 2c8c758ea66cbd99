"""The MAVSDK backend: the same upload-and-verify through MAVSDK's mission_raw client plugin.

For users who prefer MAVSDK's protocol implementation to ours. It uploads with
``MissionRaw.upload_mission``, reads back with ``download_mission`` and compares with the
same rules as the pymavlink client.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

from ftpgcs.errors import Failure, InputError, LinkError, MissionTransferError
from ftpgcs.link.connection import LinkUrl
from ftpgcs.link.fleet import VehicleTarget
from ftpgcs.link.mission_protocol import TransferResult, differences
from ftpgcs.mission import Firmware, Mission, MissionItem

SYSTEM_WAIT_S = 10.0


def mavsdk_url(url: LinkUrl) -> str:
    """Our URL in MAVSDK's spelling.

    >>> mavsdk_url(LinkUrl.parse("udpout:127.0.0.1:14550"))
    'udpout://127.0.0.1:14550'
    >>> mavsdk_url(LinkUrl.parse("tcp:127.0.0.1:5760"))
    'tcpout://127.0.0.1:5760'
    """
    match url.scheme:
        case "udpin" | "udpout":
            return f"{url.scheme}://{url.host}:{url.port}"
        case "tcp":
            return f"tcpout://{url.host}:{url.port}"
        case "serial":
            return f"serial://{url.path}:{url.baud}"
    raise InputError(f"{url}: MAVSDK cannot open this link")


class MavsdkBackend:
    """One MAVSDK ground-station instance per distinct URL; ``put`` is an upload-and-verify."""

    def __init__(self, targets: Sequence[VehicleTarget], firmware: Firmware) -> None:
        from mavsdk import ComponentType, Configuration, ConnectionResult, Mavsdk, log_subscribe

        log_subscribe(lambda *args: True)  # its console log would garble our progress bars
        self.firmware = firmware
        self._instances: dict[LinkUrl, Any] = {}
        try:
            for target in targets:
                if target.url in self._instances:
                    continue
                config = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
                instance = Mavsdk(config)
                self._instances[target.url] = instance
                result = instance.add_any_connection(mavsdk_url(target.url))
                if result != ConnectionResult.SUCCESS:
                    raise LinkError(f"{target.url}: MAVSDK cannot connect: {result.name}")
        except BaseException:
            self.close()
            raise

    def _system(self, target: VehicleTarget) -> Any:
        instance = self._instances[target.url]
        deadline = time.monotonic() + SYSTEM_WAIT_S
        while time.monotonic() < deadline:
            for system in instance.get_systems():
                if system.get_system_id() == target.sysid and system.has_autopilot():
                    return system
            time.sleep(0.05)
        raise LinkError(
            f"vehicle {target.sysid}: MAVSDK heard no autopilot within {SYSTEM_WAIT_S:g} s"
        )

    def put(self, target: VehicleTarget, mission: Mission) -> TransferResult:
        from mavsdk.plugins.mission_raw import MissionItem as RawItem
        from mavsdk.plugins.mission_raw import MissionRaw, MissionRawError

        start = time.monotonic()
        plugin = MissionRaw(self._system(target))
        raw = [RawItem(*i.wire()) for i in mission.items]
        try:
            plugin.upload_mission(raw)
        except MissionRawError as error:
            raise MissionTransferError(
                target.sysid, "upload", f"MAVSDK: {error.result.name}", ack=error.result.name
            ) from None
        try:
            read = [MissionItem.from_wire(r) for r in plugin.download_mission()]
        except MissionRawError as error:
            raise MissionTransferError(
                target.sysid, "download", f"MAVSDK: {error.result.name}"
            ) from None
        problems = differences(mission.items, read, self.firmware)
        if problems:
            raise MissionTransferError(
                target.sysid, "verify", "; ".join(problems[:3]), kind=Failure.MISMATCH
            )
        return TransferResult(
            target.sysid, len(mission.items), True, len(mission.items), time.monotonic() - start
        )

    def close(self) -> None:
        for instance in self._instances.values():
            instance.destroy()
        self._instances.clear()
