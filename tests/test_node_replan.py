"""Replanning: odometry drift beyond tolerance, and an obstacle dropped across the path."""

from __future__ import annotations

import math

import numpy as np
import shapely

from bomp_core.geometry.polygons import footprints_at
from bomp_core.model.vehicles import BURGER, footprint_array

START = (0.0, 0.0, 0.0)


def executing_for(harness, robot, seconds: float) -> None:
    """Wait until the node has been executing its plan for `seconds` of plan time."""
    def ready():
        elapsed = robot.status().get("plan_elapsed_s", "")
        return robot.status().get("state") == "executing" and elapsed and float(elapsed) >= seconds
    harness.spin_until(ready, 20.0, f"{seconds} s into the plan")


def test_drift_beyond_tolerance_replans_from_the_drifted_pose(harness):
    robot = harness.start(START)
    robot.send_goal(0.9, 0.2, 0.0)
    executing_for(harness, robot, 1.0)
    n_plans = len(robot.plans)
    robot.inject(0.0, 0.06, 0.0)  # 6 cm sideways: twice the replan tolerance
    drifted_at = robot.pose.copy()
    harness.spin_until(lambda: robot.status().get("state") == "replanning", 2.0, "the drift to be noticed")
    stopped_at = len(robot.commands)
    harness.spin_until(lambda: len(robot.plans) > n_plans and robot.status().get("state") == "executing",
                       10.0, "a new plan")
    replanned_from = robot.pose.copy()

    status = robot.status()
    assert status["last_plan_cause"] == "drift" and int(status["replan_count"]) >= 1
    assert float(status["last_replan_latency_s"]) > 0.0
    # While replanning the robot is held at rest ...
    assert all(c[1:] == (0.0, 0.0) for c in robot.commands[stopped_at:])
    assert np.linalg.norm(replanned_from[:2] - drifted_at[:2]) < 0.02
    # ... and the new plan starts where the robot stands, not where the old plan said it was.
    new_start = harness.path_poses(robot.plans[-1])[0]
    assert np.allclose(new_start, replanned_from, atol=1e-3)
    harness.wait_state("succeeded", 20.0)
    assert math.hypot(robot.pose[0] - 0.9, robot.pose[1] - 0.2) <= 0.05


def test_obstacle_across_the_path_replans_around_it(harness):
    robot = harness.start(START)
    robot.send_goal(1.2, 0.0, 0.0)
    executing_for(harness, robot, 0.8)
    # A post right on the straight path. (A wider wall centred on the path defeats bomp_core's
    # straight-line initial guess from most start points today; that is bomp_core's issue 4.)
    wall = [(0.62, -0.05), (0.68, -0.05), (0.68, 0.05), (0.62, 0.05)]
    robot.send_obstacle(42, wall)
    harness.spin_until(lambda: robot.status().get("last_plan_cause") == "obstacle"
                       and robot.status().get("state") == "executing", 15.0, "a plan around the obstacle")
    new_plan = harness.path_poses(robot.plans[-1])
    feet = shapely.polygons(footprints_at(footprint_array(BURGER), new_plan))
    assert not np.any(shapely.intersects(feet, shapely.Polygon(wall)))
    assert np.allclose(new_plan[0], robot.pose, atol=0.01)
    harness.wait_state("succeeded", 30.0)
    assert math.hypot(robot.pose[0] - 1.2, robot.pose[1]) <= 0.05


def test_a_new_goal_preempts_the_current_one(harness):
    robot = harness.start(START)
    robot.send_goal(0.9, 0.0, 0.0)
    executing_for(harness, robot, 0.6)
    robot.send_goal(0.4, 0.2, 0.0)
    harness.spin_until(lambda: robot.status().get("goal_count") == "2"
                       and robot.status().get("state") == "executing", 15.0, "the second goal's plan")
    assert robot.status()["last_plan_cause"] == "goal" and robot.status()["replan_count"] == "0"
    assert np.allclose(harness.path_poses(robot.plans[-1])[0], robot.pose, atol=0.01)
    harness.wait_state("succeeded", 20.0)
    assert math.hypot(robot.pose[0] - 0.4, robot.pose[1] - 0.2) <= 0.05
