"""The map's live state: what the page shows now, versioned, as a snapshot or a delta since.

Writers (the telemetry feed, a replay) set whole vehicle records, add track points and log
lines; every change takes the next version number. A reader that last saw version ``v`` asks
for ``delta(v)`` and gets each vehicle's latest record once (so updates merge per vehicle),
the track points, sensors, log lines and routes newer than ``v``. Thread-safe; ``wait`` lets a
streaming reader sleep until something changes.
"""

from __future__ import annotations

import bisect
import math
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

TRACK_MIN_STEP_M = 2.0
"""A flown point closer than this to the last one kept is dropped: the page draws lines, and
a copter hovering sends its position four times a second for nothing."""
TRACK_MAX_POINTS = 3000
"""Past this many points a track keeps every other one (and is sent again whole): a long
flight stays light on the page."""


@dataclass
class _Track:
    points: list[list[float]] = field(default_factory=list)
    versions: list[int] = field(default_factory=list)
    last_m: tuple[float, float] | None = None
    reset_version: int = 0
    """When the track was last thinned: a reader older than this gets it whole."""


class LiveMap:
    """The fixed scene (scene.py) and the live state over it, for any number of readers.

    The scene may come later than the server (``set_scene``): a page that connects first
    shows that it waits, then draws it when it comes.
    """

    def __init__(
        self,
        scene: dict[str, Any] | None = None,
        *,
        tiles: str | None = None,
        tiles_attribution: str = "",
    ) -> None:
        self.tiles = tiles
        """A tile URL ({z}/{x}/{y}) drawn under the map, None for none (the grid alone)."""
        self.tiles_attribution = tiles_attribution
        self._cond = threading.Condition()
        self._version = 0
        self._scene: tuple[int, dict[str, Any] | None] = (0, None)
        self._vehicles: dict[int, tuple[int, dict[str, Any]]] = {}
        self._tracks: dict[int, _Track] = {}
        self._fractions: list[float] = []
        self._fraction_versions: list[int] = []
        self._events: list[tuple[int, dict[str, Any]]] = []
        self._routes: list[tuple[int, dict[str, Any]]] = []
        self._clock: tuple[int, dict[str, Any]] = (0, {})
        self.closed = False
        self._replay: dict[str, Any] | None = None
        if scene is not None:
            self.set_scene(scene)

    # -- writing --------------------------------------------------------------------------

    def _bump(self) -> int:
        self._version += 1
        self._cond.notify_all()
        return self._version

    def set_scene(self, scene: dict[str, Any]) -> None:
        """The fixed part (scene.py's ``scene``): sensors, routes, grid."""
        with self._cond:
            n = len(scene["sensors"])
            self._fractions = [0.0] * n
            self._fraction_versions = [0] * n
            self._scene = (self._bump(), scene)

    def set_vehicle(self, vehicle: int, record: dict[str, Any]) -> None:
        """``vehicle``'s whole record now (mode, position, ...), when it differs from the last."""
        with self._cond:
            old = self._vehicles.get(vehicle)
            if old is not None and old[1] == record:
                return
            self._vehicles[vehicle] = (self._bump(), dict(record))

    def add_track_point(
        self, vehicle: int, lat_deg: float, lon_deg: float, east_m: float, north_m: float
    ) -> None:
        """A flown point: kept when ``TRACK_MIN_STEP_M`` from the last kept one."""
        with self._cond:
            track = self._tracks.setdefault(vehicle, _Track())
            if track.last_m is not None:
                step = math.hypot(east_m - track.last_m[0], north_m - track.last_m[1])
                if step < TRACK_MIN_STEP_M:
                    return
            track.last_m = (east_m, north_m)
            version = self._bump()
            track.points.append([round(lat_deg, 7), round(lon_deg, 7)])
            track.versions.append(version)
            if len(track.points) > TRACK_MAX_POINTS:
                # Every other point but the newest; readers get the track again, whole.
                keep = [*range(0, len(track.points) - 1, 2), len(track.points) - 1]
                track.points = [track.points[i] for i in keep]
                track.versions = [version] * len(track.points)
                track.reset_version = version

    def set_fractions(self, fractions: Sequence[float]) -> None:
        """Each sensor's collected fraction (0..1); only the changed ones are sent on."""
        with self._cond:
            changed = [
                i
                for i, f in enumerate(fractions[: len(self._fractions)])
                if abs(float(f) - self._fractions[i]) >= 5e-4 or (f >= 1.0 > self._fractions[i])
            ]
            if not changed:
                return
            version = self._bump()
            for i in changed:
                self._fractions[i] = float(fractions[i])
                self._fraction_versions[i] = version

    def add_event(self, kind: str, text: str, at_s: float | None = None) -> None:
        """A line of the event log (``kind``: takeoff, lost, back, replan, landed, note, end)."""
        with self._cond:
            self._events.append((self._bump(), {"kind": kind, "text": text, "at_s": at_s}))

    def add_routes(self, routes: dict[int, list[list[float]]], why: str) -> None:
        """New planned routes (a re-plan): drawn over the old ones, which fade."""
        with self._cond:
            doc = {"why": why, "routes": {str(k): v for k, v in routes.items()}}
            self._routes.append((self._bump(), doc))

    def set_clock(self, record: dict[str, Any]) -> None:
        """The flight's time as the page says it (``t_s``; in a replay ``end_s`` too)."""
        with self._cond:
            if record != self._clock[1]:
                self._clock = (self._bump(), dict(record))

    def set_replay(self, frames: list[list[Any]]) -> None:
        """A whole flight, for the page to play: [t_s, delta] frames (replay.py)."""
        with self._cond:
            end_s = frames[-1][0] if frames else 0.0
            self._replay = {"frames": frames, "end_s": end_s}
            self._bump()

    def close(self) -> None:
        """No more changes: readers are woken to finish."""
        with self._cond:
            self.closed = True
            self._cond.notify_all()

    # -- reading --------------------------------------------------------------------------

    @property
    def version(self) -> int:
        with self._cond:
            return self._version

    def wait(self, since: int, timeout_s: float) -> int:
        """Block until the version passes ``since`` (or ``timeout_s``, or close); the version."""
        with self._cond:
            self._cond.wait_for(lambda: self._version > since or self.closed, timeout_s)
            return self._version

    def delta(self, since: int) -> dict[str, Any]:
        """What changed after version ``since`` (0: everything), and the version it brings."""
        with self._cond:
            tracks: dict[str, Any] = {}
            for vehicle, track in self._tracks.items():
                if track.reset_version > since:
                    tracks[str(vehicle)] = {"reset": True, "points": list(track.points)}
                    continue
                start = bisect.bisect_right(track.versions, since)
                if start < len(track.points):
                    tracks[str(vehicle)] = {"reset": since == 0, "points": track.points[start:]}
            doc: dict[str, Any] = {
                "version": self._version,
                "vehicles": {str(k): r for k, (v, r) in self._vehicles.items() if v > since},
                "tracks": tracks,
                "fractions": {
                    str(i): round(self._fractions[i], 4)
                    for i, v in enumerate(self._fraction_versions)
                    if v > since
                },
                "events": [e for v, e in self._events if v > since],
                "routes": [r for v, r in self._routes if v > since],
            }
            if self._clock[0] > since:
                doc["clock"] = self._clock[1]
            if self._scene[0] > since:
                doc["scene"] = self._scene[1]
            return doc

    def snapshot(self) -> dict[str, Any]:
        """The scene (None until it is set) and everything live: what a page gets first."""
        doc = self.delta(0)
        doc.setdefault("scene", None)
        doc["tiles"] = {"url": self.tiles, "attribution": self.tiles_attribution}
        with self._cond:
            if self._replay is not None:
                doc["replay"] = self._replay
        return doc


__all__ = ["TRACK_MAX_POINTS", "TRACK_MIN_STEP_M", "LiveMap"]
