"""The footprint test at the same instant: obstacles that move, checked where they are when the
footprint gets there.

`TimedObstacles` holds the static obstacles in one `ObstacleSet` and every moving one in a set
of its own. A footprint pose at time t is tested against a moving obstacle by moving the pose
into that obstacle's frame (`geometry.motion.to_obstacle_frame`), where the obstacle is its
polygon at t = 0: one exact test of a relative motion, with the same separating axes, GEOS
distances and sweep proof as for static obstacles. With no moving obstacle every call is the
static set's own, so static scenes pay nothing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from bomp_core.geometry.footprint import Contacts, ObstacleSet, Sweep
from bomp_core.geometry.motion import ObstacleMotion, speed_bound_mps, to_obstacle_frame
from bomp_core.geometry.polygons import footprints_at

# A footprint at rest at the goal must stay clear of moving obstacles this long after arrival.
REST_HORIZON_S = 5.0


class TimedObstacles:
    """Convex obstacles (their polygons at t = 0) with their motions, for one footprint."""

    def __init__(self, footprint: np.ndarray, obstacles: Sequence[np.ndarray],
                 motions: Sequence[ObstacleMotion]) -> None:
        self.footprint = np.asarray(footprint, dtype=float)
        self.obstacles = tuple(obstacles)
        moving = [j for j, m in enumerate(motions) if not m.is_static] if motions else []
        self.moving_idx = np.array(moving, dtype=int)
        self.static_idx = np.setdiff1d(np.arange(len(self.obstacles)), self.moving_idx)
        self.static = ObstacleSet(self.footprint, [self.obstacles[j] for j in self.static_idx])
        self.motions = tuple(motions[j] for j in moving)
        self.moving = tuple(ObstacleSet(self.footprint, [self.obstacles[j]]) for j in moving)

    @property
    def n_obstacles(self) -> int:
        return len(self.obstacles)

    @property
    def has_moving(self) -> bool:
        return bool(len(self.moving_idx))

    def relative(self, k: int, poses: np.ndarray, times_s: np.ndarray) -> np.ndarray:
        """Poses at times in the frame of the k-th moving obstacle."""
        return to_obstacle_frame(poses, self.motions[k], np.broadcast_to(times_s, (len(poses),)))

    # ------------------------------------------------------------------ point tests
    def overlap_pairs(self, poses: np.ndarray, times_s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """(pose indices, obstacle indices) of every overlapping pair, by pose, then obstacle."""
        pi, oj = self.static.overlap_pairs(poses)
        if not self.has_moving:
            return pi, oj
        parts_i, parts_j = [pi], [self.static_idx[oj]]
        for k, one in enumerate(self.moving):
            mi, _ = one.overlap_pairs(self.relative(k, poses, times_s))
            parts_i.append(mi)
            parts_j.append(np.full(len(mi), self.moving_idx[k]))
        pi, oj = np.concatenate(parts_i), np.concatenate(parts_j)
        order = np.lexsort((oj, pi))
        return pi[order], oj[order]

    def first_overlap(self, poses: np.ndarray, times_s: np.ndarray | float) -> tuple[int, int] | None:
        pi, oj = self.overlap_pairs(poses, times_s)
        return (int(pi[0]), int(oj[0])) if len(pi) else None

    def overlaps(self, poses: np.ndarray, times_s: np.ndarray | float) -> np.ndarray:
        hit = np.zeros(len(poses), dtype=bool)
        hit[self.overlap_pairs(poses, times_s)[0]] = True
        return hit

    def distances(self, poses: np.ndarray, times_s: np.ndarray | float, within_m: float = math.inf) -> np.ndarray:
        """(m, k) footprint–obstacle distances at the same instants (0 on overlap)."""
        if not self.has_moving:
            return self.static.distances(poses, within_m)
        out = np.empty((len(poses), self.n_obstacles))
        if len(self.static_idx):
            out[:, self.static_idx] = self.static.distances(poses, within_m)
        for k, one in enumerate(self.moving):
            out[:, self.moving_idx[k]] = one.distances(self.relative(k, poses, times_s), within_m)[:, 0]
        return out

    def point_distances(self, points: np.ndarray, times_s: np.ndarray | float) -> np.ndarray:
        """(m, k) distances from points (placed in the world) at times to every obstacle."""
        if not self.has_moving:
            return self.static.point_distances(points)
        out = np.empty((len(points), self.n_obstacles))
        if len(self.static_idx):
            out[:, self.static_idx] = self.static.point_distances(points)
        for k, one in enumerate(self.moving):
            out[:, self.moving_idx[k]] = one.point_distances(self._relative_points(k, points, times_s))[:, 0]
        return out

    def inside(self, points: np.ndarray, times_s: np.ndarray | float) -> np.ndarray:
        """(m,) bool: each of points (placed in the world) at its time lies in some obstacle."""
        hit = self.static.inside(points)
        for k, one in enumerate(self.moving):
            hit |= one.inside(self._relative_points(k, points, times_s))
        return hit

    def _relative_points(self, k: int, points: np.ndarray, times_s: np.ndarray | float) -> np.ndarray:
        """World points at their times in the k-th moving obstacle's frame."""
        return self.relative(k, np.column_stack([points, np.zeros(len(points))]), times_s)[:, :2]

    # ------------------------------------------------------------------ sweeps
    def relative_sweep(self, k: int, path: Sweep) -> Sweep:
        """The sweep as the k-th moving obstacle sees it (it stays at its t = 0 polygon)."""
        poses = self.relative(k, path.poses, path.times_s)
        return Sweep(path.times_s, poses, footprints_at(self.footprint, poses))

    def relative_step_m(self, path: Sweep) -> float:
        """The largest vertex travel between samples in any moving obstacle's frame."""
        return max((self.relative_sweep(k, path).max_vertex_step_m for k in range(len(self.moving))), default=0.0)

    def sweep_contacts(self, path: Sweep) -> tuple[Contacts, Contacts]:
        """Contacts of the static obstacles (their set's own indices: departures from a start in
        contact are judged on them) and of the moving ones (problem indices)."""
        static = self.static.sweep_contacts(path)
        parts = [self._moving_contacts(k, path) for k in range(len(self.moving))]
        if not parts:
            empty = np.zeros(0, dtype=int)
            return static, Contacts(empty, empty, np.zeros(0, dtype=bool))
        a = np.concatenate([p.samples for p in parts])
        b = np.concatenate([p.obstacles for p in parts])
        o = np.concatenate([p.overlap for p in parts])
        order = np.lexsort((b, a))
        return static, Contacts(a[order], b[order], o[order])

    def _moving_contacts(self, k: int, path: Sweep) -> Contacts:
        a, _, o = self.moving[k].sweep_contacts(self.relative_sweep(k, path))
        return Contacts(a, np.full(len(a), self.moving_idx[k]), o)

    def min_clearance(self, path: Sweep) -> tuple[float, float]:
        """(to static obstacles, to moving obstacles) over the sweep's samples."""
        static = self.static.min_clearance(path) if self.static.n_obstacles else math.inf
        moving = min((one.min_clearance(self.relative_sweep(k, path)) for k, one in enumerate(self.moving)),
                     default=math.inf)
        return static, moving

    def rest_sweep(self, pose: np.ndarray, t_from_s: float, max_step_m: float,
                   horizon_s: float = REST_HORIZON_S) -> Sweep:
        """The footprint at rest at pose from t_from_s for horizon_s, sampled so that no moving
        obstacle's vertex travels more than max_step_m between samples."""
        reach = float(np.max(np.linalg.norm(self.footprint, axis=1))) + float(np.hypot(*pose[:2]))
        reach += max((float(np.max(np.linalg.norm(self.obstacles[j], axis=1))) for j in self.moving_idx), default=0.0)
        speed = max((speed_bound_mps(m, reach, t_from_s + horizon_s) for m in self.motions), default=0.0)
        n = max(2, int(math.ceil(speed * horizon_s / max_step_m)) + 1)
        times = t_from_s + np.linspace(0.0, horizon_s, n)
        poses = np.repeat(np.asarray(pose, dtype=float)[None, :3], n, axis=0)
        return Sweep(times, poses, footprints_at(self.footprint, poses))
