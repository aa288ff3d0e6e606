"""Wheel odometry as the TurtleBot3 computes it, with configurable errors (pure numpy, no physics).

The integration follows turtlebot3_node (turtlebot3_node/src/odometry.cpp, encoder-only mode):
Δs = r (Δφ_r + Δφ_l) / 2, Δθ = r (Δφ_r − Δφ_l) / L, and the pose advances along the mid-step
heading. Errors enter where they do on the robot: the odometry believes a wrong radius or
separation, reads quantised encoders, and the wheel increments carry noise; a seeded random walk
on the heading, growing with distance travelled, stands for slip and uneven floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bomp_core.model.problem import Pose


@dataclass(frozen=True)
class OdometryErrors:
    """All zero = odometry as exact as the encoders allow."""

    wheel_radius_error_m: float = 0.0
    wheel_separation_error_m: float = 0.0
    # Standard deviation of white noise added to each wheel's increment at every update.
    encoder_noise_std_rad: float = 0.0
    # Heading random walk: after s metres of wheel travel the heading error has std σ·√s.
    heading_random_walk_rad_per_sqrt_m: float = 0.0
    seed: int = 0



@dataclass(frozen=True)
class OdometryState:
    """Pose in the odom frame and body-frame twist (REP 105: twist in the child frame)."""

    pose: Pose
    v_mps: float
    omega_radps: float


# Dynamixel X-series encoders: 4096 ticks per revolution.
ENCODER_TICKS_PER_REV = 4096


class WheelOdometry:
    """Integrates wheel angles (rad) into a pose; feed it the true joint angles."""

    def __init__(
        self,
        wheel_radius_m: float,
        wheel_separation_m: float,
        start: Pose,
        errors: OdometryErrors = OdometryErrors(),
        ticks_per_rev: int = ENCODER_TICKS_PER_REV,
    ) -> None:
        self._radius_m = wheel_radius_m + errors.wheel_radius_error_m
        self._separation_m = wheel_separation_m + errors.wheel_separation_error_m
        if self._radius_m <= 0 or self._separation_m <= 0:
            raise ValueError("odometry errors leave a non-positive wheel radius or separation")
        self._errors = errors
        self._rad_per_tick = 2 * math.pi / ticks_per_rev
        self._rng = np.random.default_rng(errors.seed)
        self._pose = np.array([start.x, start.y, start.theta], dtype=float)
        self._last_ticks: np.ndarray | None = None
        self._twist = (0.0, 0.0)

    def update(self, left_rad: float, right_rad: float, dt_s: float) -> OdometryState:
        ticks = np.floor(np.array([left_rad, right_rad]) / self._rad_per_tick)
        if self._last_ticks is None:
            # The first reading only sets the reference, as turtlebot3_node does.
            self._last_ticks = ticks
            return self.state
        if dt_s <= 0:
            return self.state
        delta = (ticks - self._last_ticks) * self._rad_per_tick
        self._last_ticks = ticks
        if self._errors.encoder_noise_std_rad > 0:
            delta = delta + self._rng.normal(0.0, self._errors.encoder_noise_std_rad, 2)
        self._integrate(delta, dt_s)
        return self.state

    def _integrate(self, delta_rad: np.ndarray, dt_s: float) -> None:
        d_left, d_right = delta_rad * self._radius_m
        ds = (d_left + d_right) / 2
        dtheta = (d_right - d_left) / self._separation_m
        walk = self._errors.heading_random_walk_rad_per_sqrt_m
        if walk > 0:
            travel_m = (abs(d_left) + abs(d_right)) / 2
            dtheta += self._rng.normal(0.0, walk * math.sqrt(travel_m))
        heading = self._pose[2] + dtheta / 2
        self._pose += (ds * math.cos(heading), ds * math.sin(heading), dtheta)
        self._twist = (ds / dt_s, dtheta / dt_s)

    @property
    def state(self) -> OdometryState:
        x, y, theta = self._pose
        return OdometryState(Pose(float(x), float(y), float(theta)), *self._twist)
