"""Odometry as the supervisor sees it: a pose on the node clock's time axis, and whether it is at rest;
and recent odometry poses by time, for the pose at any time between two of them (`PoseHistory`)."""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from bomp_core.geometry.polygons import wrap_angle
from bomp_core.model.problem import Pose

# Odometry twist below these, stamped after the stop command, counts as at rest.
REST_SPEED_MPS = 0.005
REST_YAW_RATE_RADPS = 0.02


class OdometryError(ValueError):
    """An odometry sample that cannot be used, or a time odometry does not cover; the text says which."""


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


def goal_distance_problem(goal: Pose, odom: Odometry, limit_m: float) -> str:
    """Why a goal is too far from the robot to plan for ("" when it is not)."""
    distance = math.hypot(goal.x - odom.pose.x, goal.y - odom.pose.y)
    return f"{distance:.2f} m away, beyond max_goal_distance_m {limit_m}" if distance > limit_m else ""


def pose_error(planned: np.ndarray, actual: Pose) -> tuple[float, float]:
    """Position (m) and absolute heading (rad) error between a planned (x, y, θ) and a pose."""
    return (float(math.hypot(actual.x - planned[0], actual.y - planned[1])),
            float(abs(wrap_angle(actual.theta - planned[2]))))


class PoseHistory:
    """Recent odometry poses (x, y, θ) by time, for the pose at any time between two of them."""

    def __init__(self, keep_s: float = 2.0) -> None:
        self.keep_s = keep_s
        self._samples: deque[tuple[float, float, float, float]] = deque()

    def add(self, t_s: float, x_m: float, y_m: float, theta_rad: float) -> None:
        values = (t_s, x_m, y_m, theta_rad)
        if not all(math.isfinite(v) for v in values):
            raise OdometryError(f"odometry sample is not finite: {values}")
        if self._samples and t_s <= self._samples[-1][0]:
            if t_s == self._samples[-1][0]:
                return  # a repeated stamp: the first sample stays
            self._samples.clear()  # time went back (a restarted bag or sim): start again
        self._samples.append(values)
        while self._samples and self._samples[0][0] < t_s - self.keep_s:
            self._samples.popleft()

    @property
    def span_s(self) -> tuple[float, float]:
        """(oldest, newest) sample time; (inf, -inf) when empty."""
        if not self._samples:
            return math.inf, -math.inf
        return self._samples[0][0], self._samples[-1][0]

    def covers(self, start_s: float, end_s: float) -> bool:
        first, last = self.span_s
        return first <= start_s and end_s <= last

    def at(self, times_s: np.ndarray) -> np.ndarray:
        """Poses (n, 3) at times within the span, linearly interpolated (headings unwrapped)."""
        data = np.array(self._samples)
        if not len(data) or not self.covers(float(np.min(times_s)), float(np.max(times_s))):
            raise OdometryError(f"no odometry around t = {np.min(times_s):.3f}..{np.max(times_s):.3f} s "
                            f"(held: {self.span_s[0]:.3f}..{self.span_s[1]:.3f} s)")
        t = data[:, 0]
        heading = np.unwrap(data[:, 3])
        return np.column_stack([np.interp(times_s, t, data[:, 1]), np.interp(times_s, t, data[:, 2]),
                                np.interp(times_s, t, heading)])
