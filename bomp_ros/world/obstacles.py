"""The obstacle store behind the `obstacles` topic: polygons keyed by id, validated, with timeouts.

One message carries one polygon with an id (like Nav2's collision monitor). An empty polygon
removes its id. Malformed polygons (NaN, fewer than 3 points, self-intersecting) are rejected and
the previous polygon of that id is kept: forgetting a known obstacle because of one bad message
would be the unsafe choice. The planner needs convex obstacles; a simple non-convex polygon is
split into convex pieces (bomp_core.geometry.decompose), which all carry the message's id.

Each polygon is dated by its message's header stamp (`obstacle_stamp_s`), so that its timeout
counts from when it was seen, not from when it arrived, and each id's stamped polygons give its
velocity (`bomp_ros.world.tracks`): `predicted` is every obstacle where it will be at a given time,
with its velocity. ROS-free: times are plain seconds of the node clock.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import Sequence

import numpy as np
import shapely

from bomp_core.geometry.decompose import decompose
from bomp_core.geometry.polygons import PolygonError, simple_polygon
from bomp_ros.world.cv_filter import ConstantVelocityFilter, CvFilterConfig
from bomp_ros.world.tracks import Track, TrackingConfig, seen, tracked


# A tracker's polygons: centroids within a few centimetres, objects that keep their pace (a person,
# a cart). With the scan tracker's looser model a 0.1 m/s walker's velocity stays within twice its
# uncertainty over a second, and it would count as still.
TRACK_FILTER = CvFilterConfig(position_std_m=0.02, accel_std_mps2=0.1)


class UpdateKind(Enum):
    ADDED = "added"
    UPDATED = "updated"
    REFRESHED = "refreshed"  # same geometry again: only its timeout restarts
    REMOVED = "removed"
    REJECTED = "rejected"
    UNKNOWN_REMOVAL = "unknown_removal"  # empty polygon for an id we do not hold


@dataclass(frozen=True)
class ObstacleUpdate:
    kind: UpdateKind
    obstacle_id: int
    warning: str = ""  # non-empty when the caller should log a warning

    @property
    def changed(self) -> bool:
        return self.kind in (UpdateKind.ADDED, UpdateKind.UPDATED, UpdateKind.REMOVED)


@dataclass(frozen=True)
class _Entry:
    pieces: tuple[np.ndarray, ...]  # convex, CCW, as the planner takes them
    stamp_s: float
    track: Track


@dataclass(frozen=True, eq=False)
class Predicted:
    """One convex piece of an obstacle where it will be at some time, and its velocity ((0, 0):
    counted as still)."""

    obstacle_id: int
    polygon: np.ndarray
    velocity_mps: tuple[float, float]


def obstacle_stamp_s(header_stamp_s: float, received_s: float) -> tuple[float, bool]:
    """(the time an obstacle message dates its polygon to, whether that is the arrival time): its
    header stamp; a zero stamp (a publisher that leaves it unset) says nothing, and the arrival
    time stands in for it."""
    if header_stamp_s <= 0.0:
        return received_s, True
    return header_stamp_s, False


def to_pieces(points: Sequence[Sequence[float]], what: str) -> tuple[tuple[np.ndarray, ...], str]:
    """Validate a simple polygon; return its convex CCW pieces and a note ('' if it was convex).

    Raises PolygonError for NaN, fewer than 3 distinct points or self-intersection.
    """
    simple = simple_polygon(points, what)
    pieces = tuple(decompose(simple, what))
    note = f"{what} is not convex; planning around {len(pieces)} convex pieces" if len(pieces) > 1 else ""
    return pieces, note


def _same(a: tuple[np.ndarray, ...], b: tuple[np.ndarray, ...], tol_m2: float = 1e-12) -> bool:
    """Same geometry whatever vertex it starts from (publishers republish in any order)."""
    union_a = shapely.union_all([shapely.Polygon(p) for p in a])
    union_b = shapely.union_all([shapely.Polygon(p) for p in b])
    return union_a.symmetric_difference(union_b).area <= tol_m2


class ObstacleStore:
    """Current obstacles by id. `version` increases whenever the geometry set changes."""

    def __init__(self, tracking: TrackingConfig = TrackingConfig()) -> None:
        self._entries: dict[int, _Entry] = {}
        self.version = 0
        self.rejected_count = 0
        self.tracking = tracking
        self._cv = ConstantVelocityFilter(TRACK_FILTER)

    def __len__(self) -> int:
        return len(self._entries)

    def update(self, obstacle_id: int, points: Sequence[Sequence[float]], stamp_s: float) -> ObstacleUpdate:
        """One message's polygon for obstacle_id, seen at stamp_s (`obstacle_stamp_s`)."""
        if len(points) == 0:
            return self._remove(obstacle_id)
        what = f"obstacle id {obstacle_id}"
        try:
            pieces, warning = to_pieces(points, what)
        except PolygonError as exc:
            self.rejected_count += 1
            kept = " (its previous polygon is kept)" if obstacle_id in self._entries else ""
            return ObstacleUpdate(UpdateKind.REJECTED, obstacle_id, f"dropped {exc}{kept}")
        old = self._entries.get(obstacle_id)
        track = tracked(old.track if old is not None else None, stamp_s, seen(pieces), self.tracking, self._cv)
        self._entries[obstacle_id] = _Entry(pieces, stamp_s, track)
        if old is not None and _same(old.pieces, pieces):
            return ObstacleUpdate(UpdateKind.REFRESHED, obstacle_id)
        self.version += 1
        kind = UpdateKind.ADDED if old is None else UpdateKind.UPDATED
        return ObstacleUpdate(kind, obstacle_id, warning)

    def _remove(self, obstacle_id: int) -> ObstacleUpdate:
        if self._entries.pop(obstacle_id, None) is None:
            return ObstacleUpdate(UpdateKind.UNKNOWN_REMOVAL, obstacle_id)
        self.version += 1
        return ObstacleUpdate(UpdateKind.REMOVED, obstacle_id)

    def expire(self, now_s: float, timeout_s: float) -> list[int]:
        """Drop obstacles whose latest polygon is stamped more than timeout_s before now_s (0
        disables); returns the dropped ids."""
        if timeout_s <= 0:
            return []
        stale = [i for i, e in self._entries.items() if now_s - e.stamp_s > timeout_s]
        for i in stale:
            del self._entries[i]
        if stale:
            self.version += 1
        return stale

    def track(self, obstacle_id: int) -> Track | None:
        entry = self._entries.get(obstacle_id)
        return entry.track if entry is not None else None

    def pieces(self, obstacle_id: int) -> tuple[np.ndarray, ...]:
        entry = self._entries.get(obstacle_id)
        return entry.pieces if entry is not None else ()

    def predicted(self, t_s: float) -> tuple[Predicted, ...]:
        """Every piece where it will be at t_s (a moving id's latest polygon translated at its
        velocity from its stamp), sorted by id like `items`."""
        out = []
        for i in sorted(self._entries):
            entry = self._entries[i]
            v = entry.track.velocity_mps
            shift = np.array(v) * (t_s - entry.stamp_s)
            out += [Predicted(i, piece + shift if entry.track.moving else piece, v) for piece in entry.pieces]
        return tuple(out)

    def items(self) -> tuple[tuple[int, np.ndarray], ...]:
        """(id, convex piece) pairs sorted by id, so problems are built in a stable order; a
        non-convex obstacle contributes one pair per piece."""
        return tuple((i, piece) for i in sorted(self._entries) for piece in self._entries[i].pieces)
