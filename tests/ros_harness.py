"""The in-process ROS harness of the planner-node tests: the real `bomp_planner` node and a
`sim.kinematic_robot.KinematicRobot` (a perfect unicycle on cmd_vel that publishes odometry, so
the loop is closed exactly as on a robot, only without drift unless a test injects it) on one
private rclpy Context; the planner on the test's executor, the robot (and a sim clock) on their
own thread (`sim.kinematic_robot.RobotThread`), as separate processes would be. conftest's
`harness` fixture hands one to each test, on the test's own ROS domain.
"""

from __future__ import annotations

import time
from typing import Callable

import numpy as np
import rclpy
from nav_msgs.msg import Path
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from bomp_ros.ros.conversions import to_ns, yaw_and_tilt
from bomp_ros.ros.planner_node import PlannerNode
from sim.kinematic_robot import KinematicRobot, RobotThread
from sim.kinematic_robot import MovingObstaclePublisher
from sim.moving_obstacles import MovingObstacle
from sim.kinematics import integrate_commands
from spinning import spin_until


class SimClock(Node):
    """Publishes /clock at 200 Hz: wall time since start plus `offset_s`, like a simulator."""

    def __init__(self, context: Context, offset_s: float) -> None:
        super().__init__("sim_clock", context=context)
        self._t0 = time.monotonic() - offset_s
        self._pub = self.create_publisher(Clock, "/clock", 10)
        self.create_timer(0.005, self._tick)

    def _tick(self) -> None:
        ns = int((time.monotonic() - self._t0) * 1e9)
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
        self._pub.publish(msg)


def path_poses(path: Path) -> np.ndarray:
    """(m, 3) array of (x, y, yaw) of a nav_msgs/Path."""
    return np.array([[p.pose.position.x, p.pose.position.y, yaw_and_tilt(p.pose.orientation)[0]]
                     for p in path.poses]).reshape(-1, 3)


def path_times(path: Path) -> np.ndarray:
    return np.array([to_ns(p.header.stamp) for p in path.poses]) * 1e-9


class Harness:
    def __init__(self, domain: int) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.planner: PlannerNode | None = None
        self.robot: KinematicRobot | None = None
        self.clock: SimClock | None = None
        self.moving: MovingObstaclePublisher | None = None
        self._robot_thread: RobotThread | None = None

    def start(self, start_pose: tuple[float, float, float], stamped: bool = True,
              sim_time_offset_s: float | None = None, speed_error: float = 0.0,
              moving: tuple[MovingObstacle, ...] | None = None, **params) -> KinematicRobot:
        """Planner and robot (driving speed_error slow); with sim_time_offset_s both run on a
        /clock that starts there; with moving, their true polygons published at 10 Hz beside the
        robot (`self.moving.obstacles` can change meanwhile)."""
        sim_time = sim_time_offset_s is not None
        if sim_time:
            self.clock = SimClock(self.context, sim_time_offset_s)
            params["use_sim_time"] = True
        # A loaded 2-core machine can stall a test's executor for half a second; the default 0.5 s
        # odometry timeout would then stop the robot. Tests about stale odometry set their own.
        # No NLP prebuild unless asked for (then start waits for it, as a user would before a goal):
        # most tests plan small scenes, and a build per test would only add CPU load.
        defaults = {"cmd_vel_stamped": stamped, "odom_timeout_s": 2.0, "prebuild_nlps": False}
        overrides = [Parameter(k, value=v) for k, v in (defaults | params).items()]
        self.planner = PlannerNode(context=self.context, parameter_overrides=overrides)
        self.robot = KinematicRobot(self.context, start_pose, stamped, sim_time=sim_time, speed_error=speed_error)
        self.executor.add_node(self.planner)
        if moving is not None:
            self.moving = MovingObstaclePublisher(self.context, moving, sim_time=sim_time)
        self._robot_thread = RobotThread(self.context, *(n for n in (self.robot, self.clock, self.moving)
                                                         if n is not None))
        self.spin_until(lambda: self.robot.goal_pub.get_subscription_count() > 0
                        and self.robot.obstacle_pub.get_subscription_count() > 0
                        and self.robot.statuses, 10.0, "discovery")
        if params.get("prebuild_nlps"):
            self.spin_until(lambda: self.robot.status().get("planner_nlps") == "built", 240.0, "the NLP builds")
        return self.robot

    def spin_until(self, predicate: Callable[[], object], timeout_s: float, what: str = "condition") -> None:
        spin_until(self.executor, predicate, timeout_s, what,
                   describe=lambda: f"; last status {self.robot.status() if self.robot else {}}")

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.005)

    def driving_for(self, seconds: float, timeout_s: float = 30.0) -> None:
        """Wait until the node has driven its current plan for `seconds` of plan time (executing
        it, or replanning in motion, e.g. while a quick plan's optimum is computed)."""
        def ready() -> bool:
            status = self.robot.status()
            elapsed = status.get("plan_elapsed_s", "")
            return status.get("state") in ("executing", "replanning") and bool(elapsed) and float(elapsed) >= seconds
        self.spin_until(ready, timeout_s, f"{seconds} s into the plan")

    def wait_state(self, state: str, timeout_s: float) -> dict[str, str]:
        self.spin_until(lambda: self.robot.status().get("state") == state, timeout_s, f"state {state}")
        return self.robot.status()

    def wait_optimum_driving(self, timeout_s: float) -> Path:
        """With quick start: spin until the search's path's optimum drives, or the drift replan
        that superseded it (a loaded machine can stall the command stream long enough for the
        odometry to drift first), and its Path has come (the status and the Path come on separate
        topics, in either order); that Path."""
        def driven() -> bool:
            status, plans = self.robot.status(), self.robot.plans
            if (status.get("state") != "executing" or status.get("last_plan_cause") not in ("optimise", "drift")
                    or status.get("last_plan_status") != "success" or not plans or not plans[-1].poses):
                return False
            times = path_times(plans[-1])
            return abs(times[-1] - times[0] - float(status["plan_duration_s"] or "nan")) < 2e-3
        self.spin_until(driven, timeout_s, "the optimum to drive")
        return self.robot.plans[-1]

    def wait_goal_end(self, timeout_s: float) -> tuple[dict[str, str], set[tuple[str | None, str | None]]]:
        """Spin until the goal succeeds or fails: the last status, and (cause, status) of every
        plan seen meanwhile (a later replan may fail while the running plan drives on)."""
        outcomes: set[tuple[str | None, str | None]] = set()

        def ended() -> bool:
            status = self.robot.status()
            outcomes.add((status.get("last_plan_cause"), status.get("last_plan_status")))
            return status.get("state") in ("succeeded", "failed")

        self.spin_until(ended, timeout_s, "the end of the goal")
        return self.robot.status(), outcomes

    # Helpers for the tests, on the fixture's object so that test modules need not import this one.
    integrate_commands = staticmethod(integrate_commands)
    path_poses = staticmethod(path_poses)
    path_times = staticmethod(path_times)

    def close(self) -> None:
        if self.planner is not None:
            self.planner.stop()
        if self._robot_thread is not None:
            self._robot_thread.close()
        self.executor.shutdown()
        for node in (self.planner, self.robot, self.clock, self.moving):
            if node is not None:
                node.destroy_node()
        rclpy.shutdown(context=self.context)
