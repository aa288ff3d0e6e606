"""Obstacles that move, for the simulators and the node tests: where each is at a time, and the
robot's clearance to them at the same instants (ROS-free; `sim.kinematic_robot` and `sim.sim_node`
publish them on `obstacles` as a tracker would: each true polygon, stamped when it was there).

A `MovingObstacle` is a polygon at a start time and a motion from then (`bomp_core.geometry.motion`:
`ConstantVelocity`, or a `PoseTrack`, which `looping` repeats for waypoint paths walked over and
over).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from bomp_core.geometry.motion import STATIC, ObstacleMotion, PoseTrack, polygons_at
from bomp_core.geometry.spacetime import TimedObstacles



@dataclass(frozen=True, eq=False)
class MovingObstacle:
    obstacle_id: int
    polygon: np.ndarray  # (n, 2) where it is at start_s
    motion: ObstacleMotion = STATIC
    start_s: float = 0.0  # sim time at which it is at polygon and its motion starts
    loop_s: float = math.inf  # a PoseTrack repeated with this period (a looping waypoint path)

    @property
    def moves(self) -> bool:
        return not self.motion.is_static

    def transform(self, t_s: float) -> tuple[float, float, float]:
        """(dx, dy, φ): its polygon at sim time t_s is R(φ) polygon + (dx, dy)."""
        dt = max(t_s - self.start_s, 0.0)
        if math.isfinite(self.loop_s):
            dt = math.fmod(dt, self.loop_s)
        dx, dy, phi = self.motion.transforms(np.array([dt]))[0]
        return float(dx), float(dy), float(phi)

    def at(self, t_s: float) -> np.ndarray:
        """Its polygon at sim time t_s (before start_s: where it starts)."""
        dt = max(t_s - self.start_s, 0.0)
        if math.isfinite(self.loop_s):
            dt = math.fmod(dt, self.loop_s)
        return polygons_at(np.asarray(self.polygon, dtype=float), self.motion, np.array([dt]))[0]


def looping(obstacle_id: int, polygon: np.ndarray, waypoints: Sequence[Sequence[float]], speed_mps: float,
            start_s: float = 0.0) -> MovingObstacle:
    """A polygon (centred on waypoints[0]) walking through the waypoints at speed_mps and back to
    the first, over and over, without turning."""
    points = np.vstack([np.asarray(waypoints, dtype=float), np.asarray(waypoints[0], dtype=float)[None, :]])
    legs = np.linalg.norm(np.diff(points, axis=0), axis=1)
    times = np.concatenate([[0.0], np.cumsum(legs / speed_mps)])
    poses = np.column_stack([times, points - points[0], np.zeros(len(points))])
    return MovingObstacle(obstacle_id, np.asarray(polygon, dtype=float), PoseTrack(poses), start_s, float(times[-1]))


@dataclass(frozen=True)
class Clearance:
    min_m: float  # the footprint's least distance to any of the obstacles at the same instant
    contacts: int  # samples at which it overlaps one


def clearance(truth: np.ndarray, footprint: np.ndarray, obstacles: Sequence[MovingObstacle],
              every: int = 1) -> Clearance:
    """The robot's true poses (rows t, x, y, θ) against the obstacles where each was then."""
    rows = np.asarray(truth, dtype=float)[::every]
    if not len(rows) or not obstacles:
        return Clearance(math.inf, 0)
    least = np.full(len(rows), math.inf)
    for obstacle in obstacles:
        if math.isinf(obstacle.loop_s):  # the footprint test at the same instant, on its own motion
            timed = TimedObstacles(footprint, [np.asarray(obstacle.polygon, dtype=float)], [obstacle.motion])
            d = timed.distances(rows[:, 1:4], np.maximum(rows[:, 0] - obstacle.start_s, 0.0))[:, 0]
        else:  # a loop: where it is at each instant, pose by pose
            d = np.array([TimedObstacles(footprint, [obstacle.at(row[0])], [STATIC]).distances(row[None, 1:4], 0.0)[0, 0]
                          for row in rows])
        least = np.minimum(least, d)
    return Clearance(float(least.min()), int(np.count_nonzero(least <= 0.0)))

