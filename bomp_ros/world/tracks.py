"""What an obstacle id's stamped polygons say about its motion: a velocity, or that it stands still.

Each id's polygons are taken as a rigid translation of one shape: their pose is the centroid.
The velocity is the constant-velocity filter's (`bomp_ros.world.cv_filter`, gated against an
outlier) run over the centroids stamped within the estimation window, so that a motion older
than the window is forgotten. An id counts as moving when its speed is above STILL_SPEED_MPS and
above the estimate's own uncertainty (two standard deviations): noise on a still box does not
set it moving. A speed above the largest believable one is a jump, not a motion (a tracker that
gave an old id to a new object): the track starts again from the latest polygon.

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


@dataclass(frozen=True)
class TrackingConfig:
    window_s: float = 1.0  # velocity estimation window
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


def centroid(pieces: tuple[np.ndarray, ...]) -> np.ndarray:
    """The pose of an obstacle's polygon: the centroid of its convex pieces' union."""
    union = shapely.union_all([shapely.Polygon(p) for p in pieces])
    c = union.centroid
    return np.array([c.x, c.y])


def _estimate(samples: tuple[tuple[float, float, float], ...], cv: ConstantVelocityFilter) -> CvEstimate:
    estimate = cv.start(samples[0][0], samples[0][1:])
    for t_s, x, y in samples[1:]:
        estimate = cv.update(estimate, t_s, (x, y)).estimate  # an outlier leaves the prediction
    return estimate


def tracked(track: Track | None, t_s: float, position: np.ndarray, config: TrackingConfig,
            cv: ConstantVelocityFilter) -> Track:
    """The track with one more polygon's centroid at t_s (a stale stamp changes nothing)."""
    sample = (float(t_s), float(position[0]), float(position[1]))
    if track is None:
        return Track((sample,))
    if t_s <= track.stamp_s:
        return track
    samples = tuple(s for s in track.samples if t_s - s[0] <= config.window_s) + (sample,)
    if len(samples) < MIN_SAMPLES:
        return Track(samples)
    estimate = _estimate(samples, cv)
    speed = float(np.hypot(*estimate.velocity))
    if speed > config.max_speed_mps:
        return Track((sample,))
    if estimate.updates < MIN_SAMPLES or speed <= max(STILL_SPEED_MPS, MOVING_SIGMAS * estimate.velocity_std_mps):
        return Track(samples)
    return Track(samples, (float(estimate.velocity[0]), float(estimate.velocity[1])))
