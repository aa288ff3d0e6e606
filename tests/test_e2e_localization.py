"""The planner in `map` beside a localiser, the robot driving on `odom`: a map-frame goal reached
while the localisation pose jumps by 5 cm (a correction), obstacles given in both frames."""

from __future__ import annotations

import math

import numpy as np
import shapely

from bomp_core.geometry.polygons import footprints_at
from bomp_core.model.problem import Pose
from bomp_core.model.vehicles import BURGER, footprint_array
from bomp_ros.world.localization import compose, inverse, transform_points
from sim.kinematic_robot import RobotThread
from sim.localization import FakeLocalizer

MAP_ODOM = Pose(0.7, -0.4, 0.3)  # odom's pose in map: where odometry started, as AMCL would find it
START, GOAL = Pose(0.3, 0.5, 0.0), Pose(1.8, 0.6, 0.0)  # in map
BOX_IN_MAP = [(0.9, 0.35), (1.2, 0.35), (1.2, 0.7), (0.9, 0.7)]
BOX_IN_ODOM = transform_points(inverse(MAP_ODOM), [(1.4, -0.2), (1.7, -0.2), (1.7, 0.1), (1.4, 0.1)])
JUMP = Pose(0.0, 0.05, 0.0)  # the localisation's error until it corrects itself
GOAL_TOL_M = 0.03


def test_a_map_frame_goal_is_reached_on_odom_while_the_localisation_jumps_5_cm(harness):
    start_in_odom = compose(inverse(MAP_ODOM), START)
    robot = harness.start((start_in_odom.x, start_in_odom.y, start_in_odom.theta), frame_id="map",
                          localization_pose_topic="amcl_pose", odom_frame_id="odom",
                          goal_position_tolerance_m=GOAL_TOL_M)
    localizer = FakeLocalizer(harness.context, MAP_ODOM)
    localizer.error = JUMP
    thread = RobotThread(harness.context, localizer)
    try:
        harness.spin_until(lambda: len(localizer.published) >= 2 and robot.status().get("state") == "idle", 20.0,
                           "localised")
        robot.send_obstacle(1, BOX_IN_MAP, frame_id="map")
        robot.send_obstacle(2, BOX_IN_ODOM, frame_id="odom")
        harness.spin_until(lambda: robot.status().get("obstacle_count") == "2", 10.0, "both obstacles")
        robot.send_goal(GOAL.x, GOAL.y, GOAL.theta, frame_id="map")
        harness.driving_for(1.0, timeout_s=120.0)
        replans_before = int(robot.status()["replan_count"])
        localizer.error = Pose(0.0, 0.0, 0.0)  # the correction: the robot's map pose jumps by 5 cm
        jumped_s = robot.get_clock().now().nanoseconds * 1e-9
        status = harness.wait_state("succeeded", 120.0)
    finally:
        thread.close()
    # The correction moved the robot off its plan by more than the tolerance: a drift replan.
    later = [s for s, t in zip(robot.statuses, robot.status_times) if t > jumped_s]
    assert any(s.get("last_plan_cause") == "drift" for s in later), [s.get("last_plan_cause") for s in later]
    assert int(status["replan_count"]) > replans_before
    # Where the robot really is (its odometry is exact here), in map: at the goal.
    truth_in_odom = np.array([row[1:] for row in robot.truth])
    final = compose(MAP_ODOM, Pose(*truth_in_odom[-1]))
    assert math.hypot(final.x - GOAL.x, final.y - GOAL.y) < GOAL_TOL_M + 0.01, final
    # From the replan on, the true path keeps clear of both boxes, the odom one where it is in map
    # (before, the plan was made from a pose 5 cm off the truth).
    after = np.array([row[1:] for row in robot.truth if row[0] > jumped_s + 2.0])
    path_in_map = np.array([compose(MAP_ODOM, Pose(*row)).as_array() for row in after[::5]])
    feet = shapely.polygons(footprints_at(footprint_array(BURGER), path_in_map))
    for box in (BOX_IN_MAP, transform_points(MAP_ODOM, BOX_IN_ODOM)):
        assert not shapely.intersects(feet, shapely.Polygon(box)).any()
    # The plans were published in map.
    assert robot.plans and all(p.header.frame_id == "map" for p in robot.plans)
