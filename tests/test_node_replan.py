"""Replanning: odometry drift beyond tolerance, and an obstacle dropped across the path."""

from __future__ import annotations

import math

import numpy as np
import shapely

from bomp_core.geometry.polygons import footprints_at
from bomp_core.model.vehicles import BURGER, footprint_array

START = (0.0, 0.0, 0.0)


def test_drift_beyond_tolerance_replans_in_motion_from_the_drifted_pose(harness):
    robot = harness.start(START, prebuild_nlps=True)  # a replan in motion must not wait for NLP builds
    robot.send_goal(0.9, 0.2, 0.0)
    # Quick start: the robot sets off on the search's path, and its optimum takes over at the
    # path's first rest; the drift comes on the optimum.
    harness.wait_optimum_driving(10.0)
    n_plans = len(robot.plans)
    robot.inject(0.0, 0.06, 0.0)  # 6 cm sideways: three times the replan tolerance
    drifted_at = len(robot.commands)
    harness.spin_until(lambda: robot.status().get("state") == "replanning", 2.0, "the drift to be noticed")
    harness.spin_until(lambda: len(robot.plans) > n_plans, 10.0, "a new plan")
    taken_over_at = robot.pose.copy()
    harness.spin_until(lambda: robot.status().get("state") == "executing", 2.0, "the status of the new plan")

    status = robot.status()
    assert status["last_plan_cause"] == "drift" and int(status["replan_count"]) >= 1
    # The robot drives on while the new plan is computed: no stop between the drift and the takeover ...
    assert all(abs(c[1]) > 0.0 for c in robot.commands[drifted_at:])
    # ... and the new plan starts where the robot is when it takes over, off the old path.
    new_start = harness.path_poses(robot.plans[-1])[0]
    assert np.linalg.norm(new_start[:2] - taken_over_at[:2]) < 0.02
    assert new_start[1] > 0.04
    harness.wait_state("succeeded", 20.0)
    assert math.hypot(robot.pose[0] - 0.9, robot.pose[1] - 0.2) <= 0.05


def test_obstacle_across_the_path_replans_around_it(harness):
    robot = harness.start(START, prebuild_nlps=True)  # a replan in motion must not wait for NLP builds
    robot.send_goal(1.2, 0.0, 0.0)
    harness.driving_for(0.8)
    # A post right on the straight path. (A wider wall centred on the path defeats bomp_core's
    # straight-line initial guess from most start points.)
    wall = [(0.62, -0.05), (0.68, -0.05), (0.68, 0.05), (0.62, 0.05)]
    n_plans = len(robot.plans)
    robot.send_obstacle(42, wall)
    harness.spin_until(lambda: len(robot.plans) > n_plans, 15.0, "a plan around the obstacle")
    taken_over_at = robot.pose.copy()
    harness.spin_until(lambda: robot.status().get("state") == "executing", 2.0, "the status of the new plan")
    assert robot.status().get("last_plan_cause") == "obstacle"
    new_plan = harness.path_poses(robot.plans[-1])
    feet = shapely.polygons(footprints_at(footprint_array(BURGER), new_plan))
    assert not np.any(shapely.intersects(feet, shapely.Polygon(wall)))
    assert np.allclose(new_plan[0], taken_over_at, atol=0.02)
    harness.wait_state("succeeded", 30.0)
    assert math.hypot(robot.pose[0] - 1.2, robot.pose[1]) <= 0.05


def test_a_new_goal_preempts_the_current_one(harness):
    # Warm: a first plan's NLP builds, on a loaded machine, would set a handover lead longer than
    # the rest of the first plan, and the node would then rightly plan the new goal from rest.
    robot = harness.start(START, prebuild_nlps=True)
    robot.send_goal(0.9, 0.0, 0.0)
    harness.driving_for(0.6)
    n_plans, preempted_at = len(robot.plans), len(robot.commands)
    robot.send_goal(0.4, 0.2, 0.0)
    harness.spin_until(lambda: robot.status().get("goal_count") == "2" and len(robot.plans) > n_plans
                       and robot.status().get("state") == "executing", 15.0, "the second goal's plan")
    assert robot.status()["last_plan_cause"] == "goal" and robot.status()["replan_count"] == "0"
    # Handed over in motion: no stop between the new goal and the new plan.
    assert all(abs(c[1]) > 0.0 for c in robot.commands[preempted_at:])
    assert np.allclose(harness.path_poses(robot.plans[-1])[0], robot.pose, atol=0.02)
    harness.wait_state("succeeded", 20.0)
    assert math.hypot(robot.pose[0] - 0.4, robot.pose[1] - 0.2) <= 0.05


def test_a_robot_that_drives_slow_is_replanned_in_motion_without_a_stop(harness):
    robot = harness.start(START, speed_error=0.08, prebuild_nlps=True)
    robot.send_goal(0.9, 0.2, 0.0)
    harness.wait_state("succeeded", 60.0)
    assert int(robot.status()["replan_count"]) >= 1
    # Statuses after the first replanned plan took over (its stamp is set at the takeover).
    first_stamp = next(st["last_plan_stamp_s"] for st in robot.statuses if st.get("last_plan_stamp_s"))
    over = [t for t, st in zip(robot.status_times, robot.statuses)
            if st.get("last_plan_stamp_s") not in ("", None, first_stamp)]
    assert over, [st.get("reason") for st in robot.statuses]
    moving = [c[0] for c in robot.commands if c[1] != 0.0 or c[2] != 0.0]
    # From the first moving command to arrival (the last one), cmd_vel never drops to zero.
    stops = [c for c in robot.commands if moving[0] <= c[0] <= moving[-1] and c[1] == 0.0 and c[2] == 0.0]
    assert not stops, [(st.get("state"), st.get("reason")) for st in robot.statuses]
    assert math.hypot(robot.pose[0] - 0.9, robot.pose[1] - 0.2) <= 0.05

