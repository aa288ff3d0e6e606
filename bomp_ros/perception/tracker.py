"""Detections matched to tracks across scans: stable ids, velocities, deletion after misses.

Each scan's detections (a cluster's centroid and covering polygon) are matched to the tracks by
the Hungarian algorithm (scipy's linear_sum_assignment) on the distance between a track's predicted
position and a detection's centroid; pairs farther apart than association_gate_m stay unmatched.
A matched track takes the detection's polygon and feeds its centroid to the track's
constant-velocity filter; an unmatched detection starts a track with the next id; a track unmatched
for more than max_misses scans in a row is deleted, which is published as an empty polygon.

Polygons are held. A track that stands still (its filter's speed within still_speed_mps, or
within twice its own uncertainty) keeps its previous polygon while that contains every lit point;
when a reading falls outside it, the detection's cover joined with the hull of every point the
lidar saw of it before (grown by the covers' margin) replaces it: what any view saw is kept, the
hidden side is the latest view's guess, and noise alone rarely changes the geometry (the planner
then sees it refreshed, not moved, and does not re-check its plan against it). A track that moves
keeps its previous polygon while that holds the lit points and lies within hold_tolerance_m
(Hausdorff) of the new one, else the hull of both while that is within hold_tolerance_m of the new
one, else the new one: its polygon follows the object.

ROS-free: times are seconds.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import Enum

import numpy as np
import shapely
from scipy.optimize import linear_sum_assignment
from shapely.geometry.polygon import orient

from bomp_ros.perception.cover import MITRE_LIMIT, float32_hull
from bomp_ros.perception.keep_out import KeepOut, clear_of
from bomp_ros.world.cv_filter import ConstantVelocityFilter, CvEstimate, CvFilterConfig

UNMATCHABLE = 1e9  # cost of a pair beyond the gate: the assignment never needs it
MAX_GROWN_VERTICES = 16  # a polygon grown by hulls keeps at most this many vertices
STILL_SIGMAS = 2.0  # a speed within this many standard deviations of 0 is no motion


@dataclass(frozen=True)
class TrackerConfig:
    association_gate_m: float = 0.5
    max_misses: int = 5
    hold_tolerance_m: float = 0.05
    first_id: int = 1000
    filter: CvFilterConfig = field(default_factory=CvFilterConfig)
    still_speed_mps: float = 0.05
    margin_m: float = 0.04  # the covers' margin round the lit points (noise_margin_m + simplify_m)


@dataclass(frozen=True, eq=False)
class Detection:
    centroid: np.ndarray  # (2,): the mean of the lit points
    polygon: np.ndarray  # (m, 2) convex CCW
    points: np.ndarray  # (k, 2) the lit points


@dataclass(frozen=True, eq=False)
class Track:
    obstacle_id: int
    estimate: CvEstimate
    polygon: np.ndarray
    points: np.ndarray  # the lit points last matched to it
    seen: np.ndarray  # the hull's vertices of every lit point matched to it while it stood still
    misses: int = 0
    hits: int = 1


class TrackEvent(Enum):
    NEW = "new"
    MOVED = "moved"  # a new polygon
    HELD = "held"  # the previous polygon again
    DELETED = "deleted"  # the polygon is empty


@dataclass(frozen=True, eq=False)
class TrackOutput:
    """What to publish for one id this scan."""

    obstacle_id: int
    event: TrackEvent
    polygon: np.ndarray  # (m, 2); (0, 2) when deleted
    velocity_mps: np.ndarray  # (2,)


def _kept(previous: np.ndarray, detection: Detection, tolerance_m: float) -> np.ndarray | None:
    """The polygon to publish instead of `new`, if any: the previous one while it holds every lit
    point, else the hull of both, as long as either lies within tolerance_m of the new one. So a
    still object's polygon rarely jitters towards the robot and back; a moving one's soon differs by
    more than the tolerance."""
    old, new = shapely.Polygon(previous), shapely.Polygon(detection.polygon)
    if old.hausdorff_distance(new) <= tolerance_m and np.all(
            shapely.contains_xy(old, detection.points[:, 0], detection.points[:, 1])):
        return previous
    both = shapely.MultiPoint(np.vstack([previous, detection.polygon])).convex_hull
    ring = np.asarray(orient(both, 1.0).exterior.coords)[:-1]
    if len(ring) <= MAX_GROWN_VERTICES and both.hausdorff_distance(new) <= tolerance_m:
        return ring
    return None


def _held(previous: np.ndarray, detection: Detection) -> np.ndarray | None:
    """A still object's previous polygon, while it holds every lit point."""
    inside = shapely.contains_xy(shapely.Polygon(previous), detection.points[:, 0], detection.points[:, 1])
    return previous if np.all(inside) else None


def hull_vertices(points: np.ndarray) -> np.ndarray:
    hull = shapely.MultiPoint(points).convex_hull
    if isinstance(hull, shapely.Polygon):
        return np.asarray(hull.exterior.coords)[:-1]
    return np.asarray(shapely.get_coordinates(hull))


def with_seen(detection: Detection, seen: np.ndarray, margin_m: float) -> Detection:
    """The detection's cover joined with what the lidar saw of the object before (the hull of its
    earlier lit points, grown by the covers' margin): a still object seen from a new side keeps the
    sides it showed, while its hidden side is the latest view's guess only (earlier guesses, from
    other sides, are not kept: joined, they would make it larger than any view)."""
    before = shapely.MultiPoint(seen).convex_hull.buffer(margin_m, join_style="mitre", mitre_limit=MITRE_LIMIT)
    joined = shapely.union_all([before, shapely.Polygon(detection.polygon)]).convex_hull
    return Detection(detection.centroid, float32_hull(np.asarray(joined.exterior.coords)[:-1]), detection.points)


class Tracker:
    def __init__(self, config: TrackerConfig = TrackerConfig()) -> None:
        self.config = config
        self.filter = ConstantVelocityFilter(config.filter)
        self._tracks: dict[int, Track] = {}
        self._next_id = config.first_id

    @property
    def tracks(self) -> tuple[Track, ...]:
        return tuple(self._tracks[i] for i in sorted(self._tracks))

    def step(self, t_s: float, detections: list[Detection], keep_out: KeepOut | None = None) -> tuple[TrackOutput, ...]:
        """This scan's outputs; with `keep_out`, no polygon published or held reaches into it (a
        held polygon the robot has come to is cut back, seen this scan or not)."""
        tracks = self.tracks
        pairs = self._associate(t_s, tracks, detections)
        outputs = []
        matched_tracks = {ti for ti, _ in pairs}
        for ti, di in pairs:
            outputs.append(self._update(tracks[ti], t_s, detections[di], keep_out))
        for ti, track in enumerate(tracks):
            if ti not in matched_tracks:
                out = self._miss(track, keep_out)
                if out is not None:
                    outputs.append(out)
        matched_detections = {di for _, di in pairs}
        for di, detection in enumerate(detections):
            if di not in matched_detections:
                outputs.append(self._start(t_s, detection))
        return tuple(sorted(outputs, key=lambda o: o.obstacle_id))

    def _associate(self, t_s: float, tracks: tuple[Track, ...], detections: list[Detection]) -> list[tuple[int, int]]:
        if not tracks or not detections:
            return []
        predicted = np.array([self.filter.predict(t.estimate, t_s).position for t in tracks])
        centroids = np.array([d.centroid for d in detections])
        cost = np.linalg.norm(predicted[:, None, :] - centroids[None, :, :], axis=2)
        gated = np.where(cost <= self.config.association_gate_m, cost, UNMATCHABLE)
        rows, cols = linear_sum_assignment(gated)
        return [(int(r), int(c)) for r, c in zip(rows, cols) if gated[r, c] < UNMATCHABLE]

    def _update(self, track: Track, t_s: float, detection: Detection, keep_out: KeepOut | None) -> TrackOutput:
        estimate = self.filter.update(track.estimate, t_s, detection.centroid).estimate
        still = self._still(estimate) and shapely.Polygon(track.polygon).intersects(shapely.Polygon(detection.polygon))
        seen = hull_vertices(np.vstack([track.seen, detection.points])) if still else hull_vertices(detection.points)
        kept = _held(track.polygon, detection) if still else _kept(track.polygon, detection, self.config.hold_tolerance_m)
        if kept is not None and keep_out is not None:
            kept = clear_of(keep_out, kept, detection.points)
        if still and (kept is None or not len(kept)):  # joined with what was seen only when not held
            detection = with_seen(detection, seen, self.config.margin_m)
            if keep_out is not None:
                cut = clear_of(keep_out, detection.polygon, detection.points)
                detection = detection if not len(cut) else Detection(detection.centroid, cut, detection.points)
        polygon = detection.polygon if kept is None or not len(kept) else kept
        self._tracks[track.obstacle_id] = replace(track, estimate=estimate, polygon=polygon, points=detection.points,
                                                  seen=seen, misses=0, hits=track.hits + 1)
        event = TrackEvent.HELD if polygon is track.polygon else TrackEvent.MOVED
        return TrackOutput(track.obstacle_id, event, polygon, estimate.velocity.copy())

    def _still(self, estimate: CvEstimate) -> bool:
        """Slower than still_speed_mps, or than twice the estimate's own uncertainty."""
        speed = float(np.hypot(*estimate.velocity))
        return speed <= max(self.config.still_speed_mps, STILL_SIGMAS * estimate.velocity_std_mps)

    def _miss(self, track: Track, keep_out: KeepOut | None) -> TrackOutput | None:
        polygon = track.polygon if keep_out is None else clear_of(keep_out, track.polygon, track.points)
        if track.misses + 1 > self.config.max_misses or not len(polygon):
            del self._tracks[track.obstacle_id]
            return TrackOutput(track.obstacle_id, TrackEvent.DELETED, np.empty((0, 2)), np.zeros(2))
        self._tracks[track.obstacle_id] = replace(track, polygon=polygon, misses=track.misses + 1)
        if polygon is track.polygon:
            return None
        return TrackOutput(track.obstacle_id, TrackEvent.MOVED, polygon, track.estimate.velocity.copy())

    def _start(self, t_s: float, detection: Detection) -> TrackOutput:
        obstacle_id, self._next_id = self._next_id, self._next_id + 1
        estimate = self.filter.start(t_s, detection.centroid)
        self._tracks[obstacle_id] = Track(obstacle_id, estimate, detection.polygon, detection.points,
                                          hull_vertices(detection.points))
        return TrackOutput(obstacle_id, TrackEvent.NEW, detection.polygon, estimate.velocity.copy())

    def clear(self) -> tuple[TrackOutput, ...]:
        """Delete every track (e.g. when odometry restarted): their empty polygons."""
        outputs = tuple(TrackOutput(i, TrackEvent.DELETED, np.empty((0, 2)), np.zeros(2)) for i in sorted(self._tracks))
        self._tracks.clear()
        return outputs
