"""A goal in the TurtleBot3 experiment scene yields a validated plan and a cmd_vel stream whose
integral (the unicycle driven by exactly the published commands) reaches the goal."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from geometry_msgs.msg import Twist, TwistStamped

from bomp_core.geometry.polygons import footprints_at, wrap_angle
from bomp_core.model.scenario import SCENARIO_DIR, load_scenario
from bomp_core.model.vehicles import BURGER, footprint_array
from bomp_ros.ros.conversions import to_ns

SCENE = load_scenario(SCENARIO_DIR / "tb3_experiment.yaml")
GOAL_TOL_M = 0.02  # the scenario's; the node's default is 0.05
GOAL_TOL_RAD = 0.1


def assert_path_clear(poses: np.ndarray, obstacles) -> None:
    feet = shapely.polygons(footprints_at(footprint_array(BURGER), poses))
    for j, obstacle in enumerate(obstacles):
        hits = np.nonzero(shapely.intersects(feet, shapely.Polygon(obstacle)))[0]
        assert len(hits) == 0, f"plan footprint overlaps obstacle {j} at path poses {hits[:5]}"


@pytest.mark.parametrize("stamped, quick_start", [(True, True), (False, False)],
                         ids=["TwistStamped-quick_start", "Twist-optimum_first"])
def test_goal_is_reached_open_loop(harness, stamped, quick_start):
    """With quick_start (the default: the NLPs prebuilt, as the node does by default) the robot
    drives the search's path until its optimum takes over in motion; without, the optimum alone."""
    start, goal = SCENE.start.pose, SCENE.goal.pose
    robot = harness.start((start.x, start.y, start.theta), stamped=stamped, quick_start=quick_start,
                          prebuild_nlps=quick_start, goal_position_tolerance_m=GOAL_TOL_M,
                          goal_heading_tolerance_rad=GOAL_TOL_RAD)
    for i, obstacle in enumerate(SCENE.obstacles):
        robot.send_obstacle(i + 1, obstacle)
    harness.spin_until(lambda: robot.status().get("obstacle_count") == str(len(SCENE.obstacles)), 5.0, "obstacles")
    robot.send_goal(goal.x, goal.y, goal.theta)
    harness.spin_until(lambda: any(p.poses for p in robot.plans), 20.0, "a plan")
    status = harness.wait_state("succeeded", 30.0)
    harness.spin_for(0.2)  # the stop commands after success

    plans = [p for p in robot.plans if p.poses]
    first = harness.path_poses(plans[0])
    assert np.allclose(first[0], [start.x, start.y, start.theta], atol=1e-6)
    if stamped:
        # The plan is stamped with its own clock: its first pose is due when its first command is
        # sent (published on arrival, it was early by up to a control period).
        moving = [m for m in robot.cmd_msgs if m.twist.linear.x or m.twist.angular.z]
        assert abs(to_ns(moving[0].header.stamp) * 1e-9 - harness.path_times(plans[0])[0]) < 0.005
    for plan in plans:
        poses = harness.path_poses(plan)
        assert plan.header.frame_id == "odom"
        assert np.all(np.diff(harness.path_times(plan)) > 0)
        assert_path_clear(poses, SCENE.obstacles)
        assert math.hypot(poses[-1, 0] - goal.x, poses[-1, 1] - goal.y) <= GOAL_TOL_M + 1e-6

    # The integral of the published commands, held from arrival to the next one, ends in the goal region.
    final = harness.integrate_commands(robot.start, robot.commands, robot.commands[-1][0] + 0.1)
    assert math.hypot(final[0] - goal.x, final[1] - goal.y) <= GOAL_TOL_M
    assert abs(wrap_angle(final[2] - goal.theta)) <= GOAL_TOL_RAD
    assert robot.commands[-1][1:] == (0.0, 0.0)
    v = np.array([c[1] for c in robot.commands])
    w = np.array([c[2] for c in robot.commands])
    assert np.all(np.abs(v) <= BURGER.v_max_mps + 1e-9) and np.all(np.abs(w) <= BURGER.omega_max_radps + 1e-9)
    # An ideal robot (it drives exactly what cmd_vel says) gets no replan: the plan's own
    # commands drive it along the plan, within the drift tolerance, into the goal region.
    assert int(status["replan_count"]) == 0, [st.get("reason") for st in robot.statuses if "replan" in st.get("reason", "")]

    expected = TwistStamped if stamped else Twist
    assert all(type(m) is expected for m in robot.cmd_msgs)
    if stamped:
        assert all(m.header.frame_id == "base_footprint" for m in robot.cmd_msgs)
        assert all(m.header.stamp.sec > 0 for m in robot.cmd_msgs)


def test_runs_on_sim_time(harness):
    """With use_sim_time the node times everything by /clock (here 1000 s ahead of nothing)."""
    robot = harness.start((0.0, 0.0, 0.0), sim_time_offset_s=1000.0)
    robot.send_goal(0.3, 0.1, 0.0)
    status = harness.wait_state("succeeded", 20.0)
    plan = next(p for p in robot.plans if p.poses)
    assert 1000 <= plan.header.stamp.sec < 1100
    assert 1000.0 <= float(status["last_plan_stamp_s"]) < 1100.0
    assert all(1000 <= m.header.stamp.sec < 1100 for m in robot.cmd_msgs)
    assert math.hypot(robot.pose[0] - 0.3, robot.pose[1] - 0.1) <= 0.05


def test_with_quick_start_the_robot_moves_on_the_search_path_and_the_optimum_takes_over(harness):
    robot = harness.start((0.0, 0.0, 0.0), quick_start=True, prebuild_nlps=True)
    robot.send_goal(1.0, 0.3, 0.0)
    status, plans = harness.wait_goal_end(40.0)  # plans: (cause, status) of the plans driven
    assert status["state"] == "succeeded", status
    # First the search's path (validated, not optimised), then its optimum (which replan_count
    # does not count: tests/test_node_logic.py), or on a loaded machine a drift replan in motion
    # that came first (itself an optimum).
    assert ("goal", "partial") in plans and plans & {("optimise", "success"), ("drift", "success")}, plans
    # The optimum took over in motion: no stop between the first motion and arrival.
    moving = [t for t, v, w in robot.commands if v != 0.0 or w != 0.0]
    assert not [c for c in robot.commands if moving[0] <= c[0] <= moving[-1] and c[1] == 0.0 and c[2] == 0.0]
    assert math.hypot(robot.pose[0] - 1.0, robot.pose[1] - 0.3) <= 0.05
