"""What an obstacle id's stamped polygons say about its motion: a velocity, or that it stands still.

Each id's polygons are taken as a rigid translation of one shape: their pose is the centroid.
The velocity is the constant-velocity filter's (`bomp_ros.world.cv_filter`, gated against an
outlier) run over the centroids stamped within the estimation window, so that a motion older
than the window is forgotten. An id counts as moving when its speed is above STILL_SPEED_MPS and
above the estimate's own uncertainty (two standard deviations): noise on a still box does not
set it moving. A speed above the largest believable one is a jump, not a motion (a tracker that
gave an old id to a new object): the track starts again from the latest polygon.

An elongated polygon (a wall piece, a long side seen edge-on) cannot show its motion along its
length: what a lidar sees of it slides with the viewpoint and the range limit, and its centroid
with it (the aperture problem). Only the motion across its long axis counts.

Pure and immutable; times are seconds of the node clock (header stamps).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely

from bomp_ros.world.cv_filter import ConstantVelocityFilter, CvEstimate

# Slower than this, an obstacle is planned around where it stands. A box overtaken at 5 cm/s moves
# several centimetres while the robot passes it: it must be predicted where it will be then.
STILL_SPEED_MPS = 0.02
# Polygons seen before a velocity is believed at all.
MIN_SAMPLES = 3
MOVING_SIGMAS = 2.0
# Longer than wide by this ratio, a polygon's motion along its length is not seen.
ELONGATION_RATIO = 3.0


@dataclass(frozen=True)
class TrackingConfig:
    # Velocity estimation window: over 1.5 s a box overtaken at 5 cm/s stands out of the
    # filter's uncertainty (over 1 s it stays within two of its standard deviations).
    window_s: float = 1.5
    max_speed_mps: float = 3.0  # largest believable obstacle speed

    def __post_init__(self) -> None:
        for name in ("window_s", "max_speed_mps"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"tracking {name} must be positive, got {value}")


@dataclass(frozen=True, eq=False)
class Track:
    """An id's stamped centroids within the window (oldest first) and the velocity they give."""

    samples: tuple[tuple[float, float, float], ...]  # (t_s, x, y)
    velocity_mps: tuple[float, float] = (0.0, 0.0)  # (0, 0) unless it counts as moving

    @property
    def moving(self) -> bool:
        return self.velocity_mps != (0.0, 0.0)

    @property
    def stamp_s(self) -> float:
        return self.samples[-1][0]

    @property
    def speed_mps(self) -> float:
        return math.hypot(*self.velocity_mps)


@dataclass(frozen=True, eq=False)
class Seen:
    """What one polygon says of an obstacle's pose: its centroid, and the unit direction along
    which its motion is not seen (None unless it is elongated)."""

    position: np.ndarray
    blind_axis: np.ndarray | None = None


def _union(pieces: tuple[np.ndarray, ...]) -> shapely.Geometry:
    return shapely.union_all([shapely.Polygon(p) for p in pieces])


def centroid(pieces: tuple[np.ndarray, ...]) -> np.ndarray:
    """The pose of an obstacle's polygon: the centroid of its convex pieces' union."""
    c = _union(pieces).centroid
    return np.array([c.x, c.y])


def seen(pieces: tuple[np.ndarray, ...]) -> Seen:
    """The centroid of the pieces' union, and its long axis when it is ELONGATION_RATIO times
    longer than wide (sides of its minimum rotated rectangle)."""
    union = _union(pieces)
    c = union.centroid
    box = np.asarray(shapely.minimum_rotated_rectangle(union).exterior.coords)[:3]
    sides = np.diff(box, axis=0)
    lengths = np.linalg.norm(sides, axis=1)
    k = int(np.argmax(lengths))
    elongated = lengths[k] > ELONGATION_RATIO * max(lengths[1 - k], 1e-9)
    return Seen(np.array([c.x, c.y]), sides[k] / lengths[k] if elongated else None)


def _estimate(samples: tuple[tuple[float, float, float], ...], cv: ConstantVelocityFilter) -> CvEstimate:
    estimate = cv.start(samples[0][0], samples[0][1:])
    for t_s, x, y in samples[1:]:
        estimate = cv.update(estimate, t_s, (x, y)).estimate  # an outlier leaves the prediction
    return estimate


def tracked(track: Track | None, t_s: float, observed: Seen, config: TrackingConfig,
            cv: ConstantVelocityFilter) -> Track:
    """The track with one more polygon's centroid at t_s (a stale stamp changes nothing); of an
    elongated polygon, only the velocity across its long axis."""
    sample = (float(t_s), float(observed.position[0]), float(observed.position[1]))
    if track is None:
        return Track((sample,))
    if t_s <= track.stamp_s:
        return track
    samples = tuple(s for s in track.samples if t_s - s[0] <= config.window_s) + (sample,)
    if len(samples) < MIN_SAMPLES:
        return Track(samples)
    estimate = _estimate(samples, cv)
    if float(np.hypot(*estimate.velocity)) > config.max_speed_mps:
        return Track((sample,))
    velocity = np.asarray(estimate.velocity, dtype=float)
    if observed.blind_axis is not None:
        velocity = velocity - float(velocity @ observed.blind_axis) * observed.blind_axis
    speed = float(np.hypot(*velocity))
    if estimate.updates < MIN_SAMPLES or speed <= max(STILL_SPEED_MPS, MOVING_SIGMAS * estimate.velocity_std_mps):
        return Track(samples)
    return Track(samples, (float(velocity[0]), float(velocity[1])))
