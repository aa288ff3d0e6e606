"""Replanning in motion: the running plan keeps driving while the planner works from the state
the robot is predicted to be in at a handover time, and the new plan takes over then.

The handover time is the expected planning latency ahead (`LatencyEstimate`, from the latencies
of recent replans, request to outcome on the node clock). The predicted state is odometry's pose
moved on by the running plan's own motion up to that time, with the plan's commands there, so
the new plan begins with exactly the commands in force when it takes over (`Start.v_mps`,
`Start.omega_radps`, the steering angle for a car).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from bomp_core.geometry.polygons import wrap_angle
from bomp_core.model.problem import Pose, Start
from bomp_core.model.vehicles import VehicleModel
from bomp_core.ocp.rollout import Motion
from bomp_ros.odometry import Odometry

# Before any replan has been timed: warm replans take 0.1–0.5 s (docs/benchmarks.md).
DEFAULT_LEAD_S = 1.0
LEAD_FACTOR = 2.0  # margin over the slowest recent latency (solve times vary by scene)
MIN_LEAD_S = 0.5
MAX_LEAD_S = 4.0
LATENCY_HISTORY = 5
# A plan that must stop before an obstacle keeps this much time between the handover and the
# first contact of its rest: enough to brake from full speed within the wheels' acceleration
# limit (a TurtleBot3: 0.26 m/s at 2.5 m/s² is 0.1 s) plus a few control periods.
STOP_MARGIN_S = 0.5


@dataclass(frozen=True)
class Handover:
    """When and from which state a replan takes over: `plan_time_s` into the running plan, at
    `at_s` on the node clock; asked for at `requested_s`. at_rest: at the running plan's end,
    where it comes to rest (too near the end for a handover in motion), so a plan that comes later
    still starts where the robot is."""

    plan_time_s: float
    at_s: float
    start: Start
    requested_s: float
    at_rest: bool = False


class LatencyEstimate:
    """The lead of a handover: LEAD_FACTOR × the slowest of the recent replan latencies."""

    def __init__(self) -> None:
        self._recent: deque[float] = deque(maxlen=LATENCY_HISTORY)

    def record(self, latency_s: float) -> None:
        if math.isfinite(latency_s) and latency_s >= 0.0:
            self._recent.append(latency_s)

    def lead_s(self) -> float:
        if not self._recent:
            return DEFAULT_LEAD_S
        return float(np.clip(LEAD_FACTOR * max(self._recent), MIN_LEAD_S, MAX_LEAD_S))


def predicted_start(plan: Motion, odom: Odometry, t_odom_s: float, t_handover_s: float,
                    vehicle: VehicleModel) -> Start:
    """The robot's state at plan time t_handover_s if it keeps executing plan from where odometry
    (stamped at plan time t_odom_s) puts it: odometry's pose composed with the plan's own motion
    from t_odom_s to t_handover_s (expressed in the planned body frame at t_odom_s), and the
    plan's commands at t_handover_s."""
    states, controls = plan.at(np.array([t_odom_s, t_handover_s]))
    then, later = states[:3, 0], states[:3, 1]
    c, s = math.cos(then[2]), math.sin(then[2])
    dx, dy = later[0] - then[0], later[1] - then[1]
    local = (c * dx + s * dy, -s * dx + c * dy)  # the plan's displacement in its body frame at t_odom_s
    theta = odom.pose.theta
    ct, st = math.cos(theta), math.sin(theta)
    pose = Pose(odom.pose.x + ct * local[0] - st * local[1], odom.pose.y + st * local[0] + ct * local[1],
                float(wrap_angle(theta + later[2] - then[2])))
    v = float(controls[0, 1])
    if vehicle.is_car:
        return Start(pose, float(states[3, 1]), v)
    return Start(pose, None, v, float(controls[1, 1]))
