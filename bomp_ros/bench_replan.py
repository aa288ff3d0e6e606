"""Replanning latency of the planner node on the TurtleBot3 scene: drift detected → new plan published.

    AMENT_PREFIX_PATH=.venv .venv/bin/python -m bomp_ros.bench_replan --replans 20

Runs the real `bomp_planner` node in-process over DDS (localhost only, its own ROS domain) with a
robot whose wheels are slow by `--speed-error` (odometry reports the truth, so it drifts from the
open-loop plan and the node replans whenever the error passes its tolerance). Goals are repeated
from the scene's start until enough replans were seen. The latency is the node's own measurement
(`last_replan_latency_s` of bomp/status: from the control tick that saw the drift to the publication
of the new plan, node clock), split into the planner call (`last_plan_time_s`) and the rest (waiting
for the robot to report rest, queueing). Not a test: it prints a table and exits 0.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time
from dataclasses import dataclass

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point32, PolygonInstanceStamped, PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from bomp_core.model.scenario import SCENARIO_DIR, load_scenario
from bomp_ros.conversions import quaternion_from_yaw, status_values
from bomp_ros.planner_node import PlannerNode


@dataclass(frozen=True)
class Replan:
    cause: str
    latency_s: float
    planner_s: float


class DriftingRobot(Node):
    """A unicycle whose true speed is (1 − speed_error) × the command; odometry = truth."""

    def __init__(self, context: Context, start: tuple[float, float, float], speed_error: float) -> None:
        super().__init__("bench_robot", context=context)
        self.pose = np.array(start, dtype=float)
        self._scale = 1.0 - speed_error
        self._cmd = (0.0, 0.0)
        self._t = self._now()
        self.status: dict[str, str] = {}
        self.replans: list[Replan] = []
        self._last_stamp = ""
        self.create_subscription(TwistStamped, "cmd_vel", self._on_cmd, 10)
        self.create_subscription(DiagnosticArray, "bomp/status", self._on_status, 50)
        self.odom_pub = self.create_publisher(Odometry, "odom", 10)
        self.goal_pub = self.create_publisher(PoseStamped, "goal_pose", 10)
        self.obstacle_pub = self.create_publisher(PolygonInstanceStamped, "obstacles", 100)
        self.create_timer(0.02, self._publish_odom)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _advance(self) -> None:
        now = self._now()
        v, w = self._cmd[0] * self._scale, self._cmd[1]
        dt = now - self._t
        x, y, th = self.pose
        if abs(w) < 1e-9:
            self.pose = np.array([x + v * math.cos(th) * dt, y + v * math.sin(th) * dt, th])
        else:
            th2 = th + w * dt
            self.pose = np.array([x + v / w * (math.sin(th2) - math.sin(th)),
                                  y - v / w * (math.cos(th2) - math.cos(th)), th2])
        self._t = now

    def _on_cmd(self, msg: TwistStamped) -> None:
        self._advance()
        self._cmd = (msg.twist.linear.x, msg.twist.angular.z)

    def _on_status(self, msg: DiagnosticArray) -> None:
        self.status = status_values(msg)
        stamp = self.status.get("last_plan_stamp_s", "")
        if stamp and stamp != self._last_stamp:
            self._last_stamp = stamp
            if self.status["last_plan_cause"] in ("drift", "obstacle"):
                self.replans.append(Replan(self.status["last_plan_cause"], float(self.status["last_replan_latency_s"]),
                                           float(self.status["last_plan_time_s"])))

    def _publish_odom(self) -> None:
        self._advance()
        msg = Odometry()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = "odom"
        msg.child_frame_id = "base_footprint"
        msg.pose.pose.position.x, msg.pose.pose.position.y = float(self.pose[0]), float(self.pose[1])
        msg.pose.pose.orientation = quaternion_from_yaw(float(self.pose[2]))
        msg.twist.twist.linear.x, msg.twist.twist.angular.z = self._cmd[0] * self._scale, self._cmd[1]
        self.odom_pub.publish(msg)

    def send_goal(self, x: float, y: float, theta: float) -> None:
        msg = PoseStamped()
        msg.header.frame_id = "odom"
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.pose.position.x, msg.pose.position.y = x, y
        msg.pose.orientation = quaternion_from_yaw(theta)
        self.goal_pub.publish(msg)

    def send_obstacle(self, obstacle_id: int, points: np.ndarray) -> None:
        msg = PolygonInstanceStamped()
        msg.header.frame_id = "odom"
        msg.polygon.id = obstacle_id
        msg.polygon.polygon.points = [Point32(x=float(x), y=float(y)) for x, y in points]
        self.obstacle_pub.publish(msg)


def spin_until(executor: SingleThreadedExecutor, predicate, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.005)
    return True


def run(replans: int, speed_error: float, domain_id: int, max_goals: int) -> tuple[list[Replan], list[str]]:
    scene = load_scenario(SCENARIO_DIR / "tb3_experiment.yaml")
    start, goal = scene.start.pose, scene.goal.pose
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    planner = PlannerNode(context=context)
    robot = DriftingRobot(context, (start.x, start.y, start.theta), speed_error)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(planner)
    executor.add_node(robot)
    outcomes: list[str] = []
    try:
        spin_until(executor, lambda: robot.goal_pub.get_subscription_count() > 0 and robot.status, 10.0)
        for i, obstacle in enumerate(scene.obstacles):
            robot.send_obstacle(i + 1, obstacle)
        spin_until(executor, lambda: robot.status.get("obstacle_count") == str(len(scene.obstacles)), 5.0)
        while len(robot.replans) < replans and len(outcomes) < max_goals:
            robot.pose = np.array([start.x, start.y, start.theta])  # back to the start, at rest
            spin_until(executor, lambda: False, 0.3)
            robot.send_goal(goal.x, goal.y, goal.theta)
            count = str(len(outcomes) + 1)
            spin_until(executor, lambda: robot.status.get("goal_count") == count
                       and robot.status.get("state") in ("succeeded", "failed"), 90.0)
            outcomes.append(f"{robot.status.get('state')}: {robot.status.get('reason')}")
    finally:
        planner.stop()
        executor.shutdown()
        planner.destroy_node()
        robot.destroy_node()
        rclpy.shutdown(context=context)
    return robot.replans, outcomes


def table(replans: list[Replan]) -> str:
    rows = [("replan latency (drift seen → plan published)", [r.latency_s for r in replans]),
            ("  of which planner call", [r.planner_s for r in replans]),
            ("  of which waiting for rest + queueing", [r.latency_s - r.planner_s for r in replans])]
    lines = [f"{'quantity (ms)':<46} {'n':>4} {'median':>8} {'p90':>8} {'max':>8}"]
    for name, values in rows:
        ms = np.array(values) * 1e3
        lines.append(f"{name:<46} {len(ms):>4} {statistics.median(ms):>8.0f} {np.percentile(ms, 90):>8.0f} "
                     f"{ms.max():>8.0f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replans", type=int, default=20, help="replans to collect (at least)")
    parser.add_argument("--speed-error", type=float, default=0.15, help="wheel speed shortfall (fraction)")
    parser.add_argument("--domain-id", type=int, default=78, help="ROS domain for this run (localhost only)")
    parser.add_argument("--max-goals", type=int, default=30, help="give up after this many goals")
    args = parser.parse_args(argv)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # read by rmw at init: keep the bench private
    replans, outcomes = run(args.replans, args.speed_error, args.domain_id, args.max_goals)
    print(f"\nTurtleBot3 scene (tb3_experiment, burger), wheel speed error {args.speed_error:.0%}, "
          f"{len(outcomes)} goals:")
    for i, outcome in enumerate(outcomes, 1):
        print(f"  goal {i}: {outcome}")
    if not replans:
        print("no replans observed")
        return 1
    print(table(replans))
    target = statistics.median(r.latency_s for r in replans) <= 0.2
    print(f"target median ≤ 200 ms: {'met' if target else 'NOT met'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
