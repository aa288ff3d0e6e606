"""Exact unicycle motion under held commands: what a perfect robot drives (ROS-free), its wheels
spinning up to each command as the robot model says."""

from __future__ import annotations

import math

import numpy as np

from bomp_core.model.vehicles import BURGER, UnicycleModel
from bomp_ros.execution import spinup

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


SPIN_UP_STEP_S = 0.002  # sub-steps while the wheels spin up (their speeds change linearly within one)


def spin_up_step(pose: np.ndarray, rims: np.ndarray, target: np.ndarray, dt: float, wheels: UnicycleModel,
                 speed_scale: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(pose, rim speeds, ∫(v, ω) dt) after dt seconds in which each wheel's rim speed moves toward
    target at the model's spin-up limit (r·α_max; `bomp_ros.execution.spinup`); rims are (v + ω·L/2,
    v − ω·L/2), and the speed is speed_scale × what the rims make (a robot whose wheels run slow)."""
    half, accel = 0.5 * wheels.wheel_separation_m, wheels.wheel_radius_m * wheels.wheel_accel_max_radps2
    driven, left = np.zeros(2), dt
    while left > 0.0:
        # Sub-steps while the wheels spin up, in which their speeds change linearly; then one arc.
        h = min(SPIN_UP_STEP_S, left) if np.any(rims != target) else left
        new = rims + np.clip(target - rims, -accel * h, accel * h)
        mean = 0.5 * (rims + new)
        v, omega = spinup.unicycle(mean, half) * (speed_scale, 1.0)
        pose = unicycle_step(pose, v, omega, h)
        driven += np.array([v, omega]) * h
        rims, left = new, left - h
    return pose, rims, driven


def integrate_commands(start: np.ndarray, commands: list[tuple[float, float, float]], t_end: float,
                       wheels: UnicycleModel = BURGER) -> np.ndarray:
    """Pose after holding each (t, v, ω) command from its arrival until the next one (or t_end),
    the wheels spinning up to each (`spin_up_step`)."""
    pose, rims, half = np.array(start, dtype=float), np.zeros(2), 0.5 * wheels.wheel_separation_m
    for (t, v, w), nxt in zip(commands, [c[0] for c in commands[1:]] + [t_end]):
        pose, rims, _ = spin_up_step(pose, rims, spinup.rims(np.array([v, w]), half), max(nxt - t, 0.0), wheels)
    return pose
