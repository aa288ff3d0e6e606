"""Bad input and lost odometry: the right status, a log line, zero velocity, and no crash."""

from __future__ import annotations

import math

import numpy as np
import shapely

from bomp_core.geometry.polygons import footprints_at
from bomp_core.model.vehicles import BURGER, footprint_array

START = (0.0, 0.0, 0.0)


def all_zero(commands) -> bool:
    return all(v == 0.0 and w == 0.0 for _, v, w in commands)


def test_goal_inside_an_obstacle_fails_with_zero_velocity(harness):
    robot = harness.start(START)
    robot.send_obstacle(5, [(0.5, -0.15), (0.8, -0.15), (0.8, 0.15), (0.5, 0.15)])
    harness.spin_until(lambda: robot.status().get("obstacle_count") == "1", 5.0, "the obstacle")
    robot.send_goal(0.65, 0.0, 0.0)
    status = harness.wait_state("failed", 5.0)
    assert "goal footprint overlaps obstacle id 5" in status["reason"]
    harness.spin_for(0.3)
    assert robot.commands and all_zero(robot.commands)
    assert not any(p.poses for p in robot.plans)


def test_malformed_polygons_are_dropped_and_the_node_keeps_working(harness):
    robot = harness.start(START)
    robot.send_obstacle(1, [(0.5, 0.5), (math.nan, 0.6), (0.6, 0.7)])
    robot.send_obstacle(2, [(0.5, 0.5), (0.6, 0.6)])
    robot.send_obstacle(3, [(0.5, 0.5), (0.7, 0.7), (0.7, 0.5), (0.5, 0.7)])  # a bow-tie
    robot.send_obstacle(4, [(0.5, 0.5), (math.inf, 0.5), (0.5, 0.7)])
    harness.spin_until(lambda: robot.status().get("rejected_obstacles") == "4", 5.0, "four rejections")
    status = robot.status()
    assert status["obstacle_count"] == "0" and status["state"] == "idle"
    assert all_zero(robot.commands)
    # A simple but non-convex polygon is kept as its convex hull.
    robot.send_obstacle(6, [(1.0, 1.0), (1.3, 1.0), (1.3, 1.3), (1.2, 1.3), (1.2, 1.1), (1.0, 1.1)])
    harness.spin_until(lambda: robot.status().get("obstacle_count") == "1", 5.0, "the L-shaped obstacle")
    robot.send_obstacle(6, [(1.0, math.nan), (1.3, 1.0), (1.3, 1.3)])  # a bad update keeps the old polygon
    harness.spin_until(lambda: robot.status().get("rejected_obstacles") == "5", 5.0, "the bad update")
    assert robot.status()["obstacle_count"] == "1"
    robot.send_goal(0.3, 0.0, 0.0)
    harness.wait_state("succeeded", 20.0)


def test_stale_odometry_stops_the_robot_and_fails(harness):
    robot = harness.start(START, odom_timeout_s=0.3)
    robot.send_goal(0.9, 0.0, 0.0)
    harness.spin_until(lambda: robot.status().get("state") in ("executing", "replanning")
                       and float(robot.status().get("plan_elapsed_s") or 0.0) > 0.5, 20.0, "motion")
    assert not all_zero(robot.commands)
    robot.odom_enabled = False
    status = harness.wait_state("failed", 2.0)
    assert status["reason"].startswith("stopped: odometry stale")
    failed_at = len(robot.commands)
    harness.spin_for(0.5)
    assert robot.commands[failed_at - 1][1:] == (0.0, 0.0)
    assert all_zero(robot.commands[failed_at:])
    pose = robot.pose.copy()
    harness.spin_for(0.3)
    assert (robot.pose == pose).all()


def test_unusable_goals_fail_with_a_reason(harness):
    robot = harness.start(START, max_goal_distance_m=5.0, odom_timeout_s=0.5)
    robot.odom_enabled = False
    harness.spin_for(0.7)
    robot.send_goal(0.5, 0.0, 0.0)
    assert "odometry stale" in harness.wait_state("failed", 5.0)["reason"]

    robot.odom_enabled = True
    harness.spin_until(lambda: float(robot.status().get("odom_age_s") or "inf") < 0.2, 5.0, "odometry again")
    robot.send_goal(0.5, 0.0, 0.0, frame_id="map")
    harness.spin_until(lambda: robot.status().get("goal_count") == "2", 5.0, "the second goal")
    reason = robot.status()["reason"]
    assert robot.status()["state"] == "failed" and "'map'" in reason and "'odom'" in reason

    robot.send_goal(7.0, 0.0, 0.0)
    harness.spin_until(lambda: robot.status().get("goal_count") == "3", 5.0, "the third goal")
    assert "max_goal_distance_m" in robot.status()["reason"]

    robot.frame_id = "map"  # odometry in the wrong frame is not used
    harness.spin_for(0.7)
    robot.send_goal(0.5, 0.0, 0.0)
    harness.spin_until(lambda: robot.status().get("goal_count") == "4", 5.0, "the fourth goal")
    assert "odometry stale" in robot.status()["reason"]
    assert all_zero(robot.commands)


def test_a_robot_started_5mm_inside_an_obstacle_escapes_and_reaches_its_goal(harness):
    nose = float(footprint_array(BURGER)[:, 0].max())
    wall = shapely.Polygon([(nose - 0.005, -0.3), (nose + 0.3, -0.3), (nose + 0.3, 0.3), (nose - 0.005, 0.3)])
    robot = harness.start(START)
    robot.send_obstacle(5, list(wall.exterior.coords)[:4])
    harness.spin_until(lambda: robot.status().get("obstacle_count") == "1", 5.0, "the obstacle")
    robot.send_goal(-0.5, 0.4, math.pi / 2)
    depths, reasons = [], set()  # the true footprint's overlap with the wall while the robot moves

    def record() -> bool:
        depths.append(shapely.Polygon(footprints_at(footprint_array(BURGER), robot.pose[None])[0])
                      .intersection(wall).area)
        reasons.add(robot.status().get("reason", ""))
        return robot.status().get("state") in ("succeeded", "failed")

    harness.spin_until(record, 30.0, "the end of the goal")
    status = robot.status()
    assert status["state"] == "succeeded", status
    assert any("first escaping from obstacle id 5 (5.0 mm deep) by reversing" in r for r in reasons), reasons
    assert math.hypot(robot.pose[0] + 0.5, robot.pose[1] - 0.4) <= 0.05
    # It only ever moved out of the wall, and once out it stayed out.
    assert depths[0] > 0.0 and np.all(np.diff(depths) <= 1e-12) and depths[-1] == 0.0


def test_a_burst_of_200_obstacle_messages_is_checked_once_by_the_next_control_tick(harness, monkeypatch):
    """A scan's worth of polygons (200 messages at once, far off the plan) while the robot drives:
    the plan is checked against them by the control ticks, at most once per tick, never per
    message, and the tick right after the burst's last message checks all of them; the ticks
    go on meanwhile. Asserted on the order of the node's own calls, not on wall-clock times."""
    robot = harness.start(START)
    robot.send_goal(0.9, 0.0, 0.0)
    harness.driving_for(0.3)
    node, events = harness.planner, []
    supervisor, store = node._supervisor, node._store
    tick, check, update = supervisor.tick, supervisor.set_obstacles, store.update

    def on_tick(now_s, odom):
        events.append(("tick", now_s, 0))
        return tick(now_s, odom)

    def on_check(obstacles, version, now_s, odom, *prediction):
        events.append(("check", now_s, len({i for i, _ in obstacles})))
        return check(obstacles, version, now_s, odom, *prediction)

    def on_update(obstacle_id, points, stamp_s):
        events.append(("message", stamp_s, obstacle_id))
        return update(obstacle_id, points, stamp_s)

    monkeypatch.setattr(supervisor, "tick", on_tick)
    monkeypatch.setattr(supervisor, "set_obstacles", on_check)
    monkeypatch.setattr(store, "update", on_update)
    for k in range(200):  # 3 m and more beside the path
        x, y = 0.3 * (k % 20), 3.0 + 0.3 * (k // 20)
        robot.send_obstacle(1000 + k, [(x, y), (x + 0.1, y), (x + 0.1, y + 0.1), (x, y + 0.1)])
    harness.spin_until(lambda: any(e[0] == "check" and e[2] == 200 for e in events), 10.0, "the burst checked")
    harness.spin_until(lambda: events[-1][0] == "tick", 1.0, "the next tick")
    kinds = [e[0] for e in events]
    assert kinds.count("message") == 200
    checks = [i for i, kind in enumerate(kinds) if kind == "check"]
    assert all(kinds[i + 1] == "tick" for i in checks), kinds  # each made by a control tick, before its command
    ticks_with_news = sum(1 for a, b in zip(kinds, kinds[1:]) if a == "message" and b in ("tick", "check"))
    assert 1 <= len(checks) <= ticks_with_news < 200
    last = max(i for i, kind in enumerate(kinds) if kind == "message")
    assert kinds[last + 1] == "check" and events[last + 1][2] == 200  # the next tick saw the whole burst
    assert robot.status().get("state") in ("executing", "replanning", "succeeded")
