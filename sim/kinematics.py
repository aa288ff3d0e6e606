"""Exact unicycle motion under held commands: what a perfect robot drives (ROS-free)."""

from __future__ import annotations

import math

import numpy as np

# Below this yaw rate the motion is integrated as a straight line (the arc formula divides by it).
STRAIGHT_YAW_RATE_RADPS = 1e-9


def unicycle_step(pose: np.ndarray, v: float, omega: float, dt: float) -> np.ndarray:
    """Exact unicycle motion under constant (v, ω) for dt seconds."""
    x, y, th = pose
    if abs(omega) < STRAIGHT_YAW_RATE_RADPS:
        return np.array([x + v * math.cos(th) * dt, y + v * math.sin(th) * dt, th])
    th2 = th + omega * dt
    return np.array([x + v / omega * (math.sin(th2) - math.sin(th)), y - v / omega * (math.cos(th2) - math.cos(th)),
                     th2])


def integrate_commands(start: np.ndarray, commands: list[tuple[float, float, float]], t_end: float) -> np.ndarray:
    """Pose after holding each (t, v, ω) command from its arrival until the next one (or t_end)."""
    pose = np.array(start, dtype=float)
    for (t, v, w), nxt in zip(commands, [c[0] for c in commands[1:]] + [t_end]):
        pose = unicycle_step(pose, v, w, max(nxt - t, 0.0))
    return pose
