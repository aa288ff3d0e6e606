"""An open-loop replay of a plan's samples, written apart from bomp_core.ocp.rollout: what a robot
that executes the sampled commands would drive (RK4, v and the yaw rate linear between samples,
as the public parking benchmarks replay their controls)."""

from __future__ import annotations

import math

import numpy as np


def replay(times: np.ndarray, v: np.ndarray, yaw_rate: np.ndarray, start: np.ndarray, substeps: int = 10) -> np.ndarray:
    """Poses (3, m) at the sample times."""
    out = np.zeros((3, len(times)))
    out[:, 0] = start
    pose = np.array(start, dtype=float)
    for k in range(len(times) - 1):
        h = (times[k + 1] - times[k]) / substeps

        def f(p, a):
            vv = v[k] + a * (v[k + 1] - v[k])
            ww = yaw_rate[k] + a * (yaw_rate[k + 1] - yaw_rate[k])
            return np.array([vv * math.cos(p[2]), vv * math.sin(p[2]), ww])

        for j in range(substeps):
            a0, a1, a2 = j / substeps, (j + 0.5) / substeps, (j + 1) / substeps
            k1 = f(pose, a0)
            k2 = f(pose + 0.5 * h * k1, a1)
            k3 = f(pose + 0.5 * h * k2, a1)
            k4 = f(pose + h * k3, a2)
            pose = pose + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[:, k + 1] = pose
    return out


def replay_drift_m(motion, vehicle) -> float:
    """Largest distance between the plan's sampled positions and the replay of its samples."""
    v = motion.controls[0]
    if vehicle.is_car:
        rate = v * np.tan(motion.states[3]) / vehicle.wheelbase_m
    else:
        rate = motion.controls[1]
    poses = replay(motion.times_s, v, rate, motion.states[:3, 0])
    return float(np.max(np.hypot(poses[0] - motion.states[0], poses[1] - motion.states[1])))
