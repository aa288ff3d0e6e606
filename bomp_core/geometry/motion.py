"""How an obstacle moves: its polygon at given times, as a rigid motion of the polygon at t = 0.

Every prediction model is a rigid transform (R(φ(t)), d(t)) of the polygon it was given, so that
the polygon at time t is R(φ(t)) V + d(t) for its vertices V at t = 0 (the plan's start). One
protocol serves every consumer: validation moves the footprint into the obstacle's own frame
(`to_obstacle_frame`), the OCP linearises the vertices in time (`vertex_rates`), the warm start
asks where the polygon will be (`polygons_at`). A new model (a prediction whose polygon grows
with its uncertainty, say) implements the same protocol.

- `Static`: the zero motion.
- `ConstantVelocity`: the polygon translates at (vx, vy).
- `PoseTrack`: the polygon follows time-stamped poses (t, x, y, θ) rigidly, linear between poses
  and held before the first and after the last; the polygon given is the one at the first pose.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class ObstacleMotion(Protocol):
    """A rigid motion of a polygon over time (t = 0: the plan's start)."""

    @property
    def is_static(self) -> bool: ...

    def transforms(self, times_s: np.ndarray) -> np.ndarray:
        """(m, 3) rows (dx, dy, φ): the polygon at t is R(φ) V + (dx, dy)."""
        ...

    def rates(self, times_s: np.ndarray) -> np.ndarray:
        """(m, 3) time derivatives of `transforms` (right-sided at breaks)."""
        ...

    def translated(self, dx: float, dy: float) -> ObstacleMotion:
        """The same motion of the polygon shifted by (dx, dy)."""
        ...

    def advanced(self, dt_s: float) -> ObstacleMotion:
        """The motion of the polygon at dt_s, on a clock started then (see `advanced`)."""
        ...

    def rests_from_s(self) -> float | None:
        """The time from which the polygon stays where it is for good (None: it never stops)."""
        ...


def _zeros(times_s: np.ndarray) -> np.ndarray:
    return np.zeros((len(np.atleast_1d(times_s)), 3))


@dataclass(frozen=True)
class Static:
    """The zero motion."""

    @property
    def is_static(self) -> bool:
        return True

    def transforms(self, times_s: np.ndarray) -> np.ndarray:
        return _zeros(times_s)

    def rates(self, times_s: np.ndarray) -> np.ndarray:
        return _zeros(times_s)

    def translated(self, dx: float, dy: float) -> Static:
        return self

    def advanced(self, dt_s: float) -> Static:
        return self

    def rests_from_s(self) -> float | None:
        return 0.0


STATIC = Static()


@dataclass(frozen=True)
class ConstantVelocity:
    """Translation at velocity_mps (vx, vy)."""

    velocity_mps: tuple[float, float]

    def __post_init__(self) -> None:
        vx, vy = (float(c) for c in self.velocity_mps)
        if not (math.isfinite(vx) and math.isfinite(vy)):
            raise ValueError(f"velocity_mps must be finite, got {self.velocity_mps}")
        object.__setattr__(self, "velocity_mps", (vx, vy))

    @property
    def is_static(self) -> bool:
        return self.velocity_mps == (0.0, 0.0)

    def transforms(self, times_s: np.ndarray) -> np.ndarray:
        t = np.atleast_1d(np.asarray(times_s, dtype=float))
        out = np.zeros((len(t), 3))
        out[:, 0], out[:, 1] = self.velocity_mps[0] * t, self.velocity_mps[1] * t
        return out

    def rates(self, times_s: np.ndarray) -> np.ndarray:
        out = _zeros(times_s)
        out[:, 0], out[:, 1] = self.velocity_mps
        return out

    def translated(self, dx: float, dy: float) -> ConstantVelocity:
        return self

    def advanced(self, dt_s: float) -> ConstantVelocity:
        return self

    def rests_from_s(self) -> float | None:
        return 0.0 if self.is_static else None


@dataclass(frozen=True)
class PoseTrack:
    """Rigid motion along poses (k, 4) rows (t, x, y, θ), times strictly increasing; the polygon
    given is the one at the first pose. θ is unwrapped, so a turn goes the way the poses say."""

    poses: np.ndarray = field(compare=False)

    def __post_init__(self) -> None:
        p = np.array(self.poses, dtype=float, copy=True)
        if p.ndim != 2 or p.shape[1] != 4 or len(p) < 1:
            raise ValueError(f"poses must be rows [t, x, y, theta], got shape {p.shape}")
        if not np.all(np.isfinite(p)):
            raise ValueError("poses must be finite")
        if np.any(np.diff(p[:, 0]) <= 0.0):
            raise ValueError("pose times must increase strictly")
        p[:, 3] = np.unwrap(p[:, 3])
        p.setflags(write=False)
        object.__setattr__(self, "poses", p)

    def __eq__(self, other: object) -> bool:
        return isinstance(other, PoseTrack) and np.array_equal(self.poses, other.poses)

    def __hash__(self) -> int:
        return hash(self.poses.tobytes())

    @property
    def is_static(self) -> bool:
        return bool(np.all(self.poses[:, 1:] == self.poses[0, 1:]))

    def _interp(self, times_s: np.ndarray) -> np.ndarray:
        t = np.atleast_1d(np.asarray(times_s, dtype=float))
        p = self.poses
        return np.stack([np.interp(t, p[:, 0], p[:, j]) for j in (1, 2, 3)], axis=1)

    def transforms(self, times_s: np.ndarray) -> np.ndarray:
        at = self._interp(times_s)
        x0, y0, th0 = self.poses[0, 1:]
        phi = at[:, 2] - th0
        c, s = np.cos(phi), np.sin(phi)
        # world = R(φ)(V − p0) + p(t) = R(φ) V + (p(t) − R(φ) p0)
        return np.stack([at[:, 0] - (c * x0 - s * y0), at[:, 1] - (s * x0 + c * y0), phi], axis=1)

    def rates(self, times_s: np.ndarray) -> np.ndarray:
        t = np.atleast_1d(np.asarray(times_s, dtype=float))
        p = self.poses
        out = np.zeros((len(t), 3))
        if len(p) < 2:
            return out
        k = np.searchsorted(p[:, 0], t, side="right") - 1
        inside = (k >= 0) & (k < len(p) - 1)
        kk = k[inside]
        slope = (p[kk + 1, 1:] - p[kk, 1:]) / (p[kk + 1, 0] - p[kk, 0])[:, None]  # (ẋ, ẏ, θ̇)
        x0, y0, th0 = p[0, 1:]
        phi = self._interp(t[inside])[:, 2] - th0
        c, s = np.cos(phi), np.sin(phi)
        w = slope[:, 2]
        out[inside, 0] = slope[:, 0] + w * (s * x0 + c * y0)
        out[inside, 1] = slope[:, 1] - w * (c * x0 - s * y0)
        out[inside, 2] = w
        return out

    def translated(self, dx: float, dy: float) -> PoseTrack:
        p = self.poses.copy()
        p[:, 1] += dx
        p[:, 2] += dy
        return PoseTrack(p)

    def advanced(self, dt_s: float) -> PoseTrack:
        """The track on a clock started dt_s later; its first pose is where it then is."""
        now = np.concatenate([[0.0], self._interp(np.array([dt_s]))[0]])
        later = self.poses[self.poses[:, 0] > dt_s].copy()
        later[:, 0] -= dt_s
        return PoseTrack(np.vstack([now, later]))

    def rests_from_s(self) -> float | None:
        return max(float(self.poses[-1, 0]), 0.0)


def advanced(vertices: np.ndarray, motion: ObstacleMotion, dt_s: float) -> tuple[np.ndarray, ObstacleMotion]:
    """The polygon at dt_s and its motion on a clock started then; with dt_s = 0 this also
    rebases a track whose first pose lies before t = 0, so that the polygon is the one at t = 0."""
    return polygons_at(vertices, motion, np.array([dt_s]))[0], motion.advanced(dt_s)


def polygons_at(vertices: np.ndarray, motion: ObstacleMotion, times_s: np.ndarray) -> np.ndarray:
    """(m, n, 2): the polygon (n, 2) at t = 0 moved to each of the times."""
    tr = motion.transforms(times_s)
    c, s = np.cos(tr[:, 2])[:, None], np.sin(tr[:, 2])[:, None]
    vx, vy = vertices[None, :, 0], vertices[None, :, 1]
    return np.stack([c * vx - s * vy + tr[:, 0, None], s * vx + c * vy + tr[:, 1, None]], axis=2)


def vertex_rates(vertices: np.ndarray, motion: ObstacleMotion, times_s: np.ndarray) -> np.ndarray:
    """(m, n, 2): the velocity of every vertex at each of the times."""
    tr, rt = motion.transforms(times_s), motion.rates(times_s)
    c, s = np.cos(tr[:, 2])[:, None], np.sin(tr[:, 2])[:, None]
    w = rt[:, 2, None]
    vx, vy = vertices[None, :, 0], vertices[None, :, 1]
    return np.stack([w * (-s * vx - c * vy) + rt[:, 0, None], w * (c * vx - s * vy) + rt[:, 1, None]], axis=2)


def to_obstacle_frame(poses: np.ndarray, motion: ObstacleMotion, times_s: np.ndarray) -> np.ndarray:
    """(m, 3) footprint poses at times → the same poses relative to the moving obstacle, in the
    frame where it stays at its t = 0 polygon (a relative motion against a static polygon)."""
    tr = motion.transforms(times_s)
    c, s = np.cos(tr[:, 2]), np.sin(tr[:, 2])
    rx, ry = poses[:, 0] - tr[:, 0], poses[:, 1] - tr[:, 1]
    return np.stack([c * rx + s * ry, -s * rx + c * ry, poses[:, 2] - tr[:, 2]], axis=1)


def speed_bound_mps(motion: ObstacleMotion, reach_m: float, horizon_s: float) -> float:
    """An upper bound over [0, horizon_s] on the speed of any point within reach_m of the
    polygon's frame origin moved by the motion (for sampling relative motion)."""
    if motion.is_static:
        return 0.0
    times = np.linspace(0.0, max(horizon_s, 1e-9), 200)
    rt = motion.rates(times)
    return float(np.max(np.hypot(rt[:, 0], rt[:, 1]) + np.abs(rt[:, 2]) * reach_m))
