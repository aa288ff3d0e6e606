"""Odometry as the supervisor sees it: a pose on the node clock's time axis, and whether it is at rest."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bomp_core.geometry.polygons import wrap_angle
from bomp_core.model.problem import Pose

# Odometry twist below these, stamped after the stop command, counts as at rest.
REST_SPEED_MPS = 0.005
REST_YAW_RATE_RADPS = 0.02


@dataclass(frozen=True)
class Odometry:
    """A robot pose in the planning frame; stamp_s places it in time, received_s dates its arrival."""

    pose: Pose
    stamp_s: float
    received_s: float
    v_mps: float = 0.0  # reported twist, to tell when the robot has come to rest
    omega_radps: float = 0.0

    def at_rest_after(self, stop_s: float) -> bool:
        """Stamped after stop_s (when the stop command went out) and reporting no motion."""
        return (self.stamp_s > stop_s and abs(self.v_mps) <= REST_SPEED_MPS
                and abs(self.omega_radps) <= REST_YAW_RATE_RADPS)


def odometry_sample(pose: Pose, stamp_s: float, received_s: float, timeout_s: float,
                    twist: tuple[float, float] = (0.0, 0.0)) -> Odometry:
    # The stamp puts the pose on the plan's time axis. An unset stamp, or one further from the
    # arrival time than the staleness limit (unsynchronised clocks), would misplace it, so the
    # arrival time stands in for it.
    if stamp_s <= 0.0 or abs(received_s - stamp_s) > timeout_s:
        stamp_s = received_s
    return Odometry(pose, stamp_s, received_s, *twist)


def odometry_problem(now_s: float, odom: Odometry | None, timeout_s: float) -> str:
    """Why odometry cannot be driven on now ("" when it can): none yet, or stale."""
    if odom is None:
        return "no odometry received yet"
    age = now_s - odom.received_s
    if age > timeout_s:
        return f"odometry stale: last message {age:.2f} s ago (odom_timeout_s {timeout_s})"
    return ""


def pose_error(planned: np.ndarray, actual: Pose) -> tuple[float, float]:
    """Position (m) and absolute heading (rad) error between a planned (x, y, θ) and a pose."""
    return (float(math.hypot(actual.x - planned[0], actual.y - planned[1])),
            float(abs(wrap_angle(actual.theta - planned[2]))))
