"""A constant-velocity Kalman filter for a stamped 2-D position, with outlier gating.

For anything that measures where an object is now and then: the scan tracker's clusters, or a
planner estimating each obstacle id's velocity from stamped polygons. State (x, y, vx, vy); the
motion model is constant velocity with white-noise acceleration (accel_std_mps2); measurements are
positions with independent noise (position_std_m).

Gating: a measurement whose Mahalanobis distance from the prediction exceeds gate_sigma is an
outlier. It changes nothing but the count of rejections in a row; after max_rejections in a row
the object is taken to have really moved (a new object under an old id) and the filter restarts on
the measurement, with the velocity unknown again.

Pure and immutable: every call returns a new `CvEstimate`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import Enum

import numpy as np

H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])


@dataclass(frozen=True)
class CvFilterConfig:
    position_std_m: float = 0.04
    accel_std_mps2: float = 0.3
    initial_speed_std_mps: float = 1.0
    gate_sigma: float = 4.0
    max_rejections: int = 3

    def __post_init__(self) -> None:
        for name in ("position_std_m", "accel_std_mps2", "initial_speed_std_mps", "gate_sigma"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"constant-velocity filter {name} must be positive, got {value}")
        if self.max_rejections < 1:
            raise ValueError(f"constant-velocity filter max_rejections must be >= 1, got {self.max_rejections}")


class CvOutcome(Enum):
    ACCEPTED = "accepted"
    REJECTED = "rejected"  # an outlier: the estimate is the prediction
    RESTARTED = "restarted"  # max_rejections outliers in a row: started again on this one
    STALE = "stale"  # older than the estimate: ignored


@dataclass(frozen=True, eq=False)
class CvEstimate:
    t_s: float
    mean: np.ndarray  # (4,): x, y, vx, vy
    covariance: np.ndarray  # (4, 4)
    rejections: int = 0  # outliers in a row
    updates: int = 1  # measurements taken, the first included

    @property
    def position(self) -> np.ndarray:
        return self.mean[:2]

    @property
    def velocity(self) -> np.ndarray:
        return self.mean[2:]

    @property
    def velocity_std_mps(self) -> float:
        """The larger standard deviation of the velocity's components."""
        return float(math.sqrt(max(self.covariance[2, 2], self.covariance[3, 3])))


@dataclass(frozen=True)
class CvUpdate:
    estimate: CvEstimate
    outcome: CvOutcome
    distance_sigma: float  # Mahalanobis distance of the measurement from the prediction


def _position(position: object) -> np.ndarray:
    z = np.asarray(position, dtype=float).reshape(-1)
    if z.shape != (2,) or not np.all(np.isfinite(z)):
        raise ValueError(f"position must be two finite numbers (x, y), got {position!r}")
    return z


class ConstantVelocityFilter:
    def __init__(self, config: CvFilterConfig = CvFilterConfig()) -> None:
        self.config = config
        self._r = np.eye(2) * config.position_std_m**2

    def start(self, t_s: float, position: object) -> CvEstimate:
        """An estimate at the first measurement: there, velocity zero but unknown."""
        z = _position(position)
        cov = np.diag([self.config.position_std_m**2] * 2 + [self.config.initial_speed_std_mps**2] * 2)
        return CvEstimate(float(t_s), np.concatenate([z, np.zeros(2)]), cov)

    def predict(self, estimate: CvEstimate, t_s: float) -> CvEstimate:
        """The estimate moved on to t_s (not before its own time)."""
        dt = max(0.0, t_s - estimate.t_s)
        f = np.eye(4)
        f[0, 2] = f[1, 3] = dt
        q1 = self.config.accel_std_mps2**2 * np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]])
        q = np.zeros((4, 4))
        q[np.ix_([0, 2], [0, 2])] = q1
        q[np.ix_([1, 3], [1, 3])] = q1
        return replace(estimate, t_s=max(t_s, estimate.t_s), mean=f @ estimate.mean,
                       covariance=f @ estimate.covariance @ f.T + q)

    def distance_sigma(self, estimate: CvEstimate, t_s: float, position: object) -> float:
        """Mahalanobis distance of a measurement at t_s from the estimate's prediction."""
        predicted = self.predict(estimate, t_s)
        innovation = _position(position) - predicted.position
        s = H @ predicted.covariance @ H.T + self._r
        return float(math.sqrt(innovation @ np.linalg.solve(s, innovation)))

    def update(self, estimate: CvEstimate, t_s: float, position: object) -> CvUpdate:
        z = _position(position)
        if t_s < estimate.t_s:
            return CvUpdate(estimate, CvOutcome.STALE, math.nan)
        predicted = self.predict(estimate, t_s)
        innovation = z - predicted.position
        s = H @ predicted.covariance @ H.T + self._r
        distance = float(math.sqrt(innovation @ np.linalg.solve(s, innovation)))
        if distance > self.config.gate_sigma:
            rejections = estimate.rejections + 1
            if rejections >= self.config.max_rejections:
                return CvUpdate(self.start(t_s, z), CvOutcome.RESTARTED, distance)
            return CvUpdate(replace(predicted, rejections=rejections), CvOutcome.REJECTED, distance)
        gain = predicted.covariance @ H.T @ np.linalg.inv(s)
        keep = np.eye(4) - gain @ H
        # Joseph form: the covariance stays symmetric and positive definite over many updates.
        cov = keep @ predicted.covariance @ keep.T + gain @ self._r @ gain.T
        mean = predicted.mean + gain @ innovation
        return CvUpdate(CvEstimate(predicted.t_s, mean, cov, 0, estimate.updates + 1), CvOutcome.ACCEPTED, distance)
