"""The node among moving obstacles (the kinematic robot, boxes whose true stamped polygons come at
10 Hz): it reaches a goal a box crosses after the box has passed, replans in motion when a
box's prediction changes, and stops or swerves for a still box appearing 0.2 m ahead at full speed;
never in contact, judged at the same instants."""

from __future__ import annotations

import numpy as np

from bomp_core.geometry.motion import ConstantVelocity
from bomp_core.model.vehicles import BURGER, footprint_array
from sim.moving_obstacles import MovingObstacle, clearance

START = (0.0, 0.0, 0.0)
BOX = np.array([[-0.15, -0.15], [0.15, -0.15], [0.15, 0.15], [-0.15, 0.15]])
FOOT = footprint_array(BURGER)


def box(obstacle_id: int, centre, velocity, start_s: float) -> MovingObstacle:
    return MovingObstacle(obstacle_id, BOX + np.asarray(centre, dtype=float), ConstantVelocity(velocity), start_s)


def phases(robot, since_s: float = 0.0) -> list[str]:
    return [s.get("phase", "") for s, t in zip(robot.statuses, robot.status_times) if t >= since_s]


def test_a_goal_a_box_crosses_is_reached_after_it_has_passed(harness):
    robot = harness.start(START, moving=())
    t0 = harness.moving.now_s()
    crossing = box(3, (0.6, -1.0), (0.0, 0.2), t0)  # over the goal from about 5 s, gone by 6.5 s
    harness.moving.obstacles = [crossing]
    harness.spin_until(lambda: robot.status().get("obstacle_count") == "1", 5.0, "the box")
    harness.spin_for(1.0)  # its velocity is known
    robot.send_goal(0.6, 0.0, 0.0)
    status = harness.wait_state("succeeded", 40.0)
    assert status["state"] == "succeeded"
    judged = clearance(np.array(robot.truth), FOOT, [crossing], every=2)
    assert judged.contacts == 0 and judged.min_m > 0.0
    arrival_s = next(t for t, x, y, _ in robot.truth if np.hypot(x - 0.6, y) < 0.05)
    assert crossing.at(arrival_s).mean(axis=0)[1] > 0.0, "it waited for the box to cross the goal"


def test_a_changed_prediction_is_replanned_in_motion(harness):
    # Without quick start no optimum is in flight when the box turns: the replan is the box's.
    robot = harness.start(START, moving=(), quick_start=False)
    t0 = harness.moving.now_s()
    walker = box(4, (2.0, 1.6), (0.0, 0.0), t0)
    harness.moving.obstacles = [walker]
    harness.spin_until(lambda: robot.status().get("obstacle_count") == "1", 5.0, "the box")
    robot.send_goal(2.5, 0.0, 0.0)
    harness.driving_for(0.5, timeout_s=120.0)  # from rest, the optimum: NLP builds on a loaded machine
    turned_s = harness.moving.now_s()
    # It walks towards the path far ahead of the robot (on it in about 4 s): the plan made around
    # it standing no longer holds, and there is time to hand over to another.
    turned = box(4, walker.at(turned_s).mean(axis=0), (0.0, -0.3), turned_s)
    harness.moving.obstacles = [turned]
    harness.wait_state("succeeded", 60.0)
    # In motion: whether the new plan is ready before its handover depends on the machine's load
    # (a late one is asked for again with a longer lead), so the test asks for the request.
    reasons = [s.get("reason", "") for s, t in zip(robot.statuses, robot.status_times) if t >= turned_s]
    assert any(r.startswith(("replanning (prediction) while moving", "replanning (obstacle) while moving"))
               for r in reasons), reasons
    assert "replanning in motion" in phases(robot, turned_s)
    truth = np.array([row for row in robot.truth if row[0] >= turned_s])
    assert clearance(truth, FOOT, [turned], every=2).contacts == 0


def test_a_still_box_appearing_just_ahead_at_full_speed_is_not_hit(harness):
    robot = harness.start(START)
    robot.send_goal(2.5, 0.0, 0.0)
    harness.spin_until(lambda: robot.commands and robot.commands[-1][1] >= 0.95 * BURGER.v_max_mps
                       and robot.truth[-1][1] > 0.4, 30.0, "full speed")
    t_seen, x, y, theta = robot.truth[-1]
    front_m = float(FOOT[:, 0].max())
    ahead = np.array([[0.2, -0.3], [0.5, -0.3], [0.5, 0.3], [0.2, 0.3]]) + (x + front_m, y)
    robot.send_obstacle(9, ahead.tolist())
    harness.spin_for(6.0)  # stopped, or round it
    truth = np.array([row for row in robot.truth if row[0] >= t_seen])
    still = MovingObstacle(9, ahead)
    judged = clearance(truth, FOOT, [still], every=2)
    assert judged.contacts == 0 and judged.min_m > 0.0
