"""Fixtures for the planner-node tests: a private ROS domain per test and an in-process harness.

Each test that touches DDS gets its own ROS_DOMAIN_ID from 60–79 (other developers use other
ranges on this machine at the same time) with discovery restricted to localhost, its own rclpy
Context and executor, the real `bomp_planner` node and a `FakeRobot` node: a perfect unicycle that
integrates the planner's cmd_vel and publishes the result as odometry, so the loop is closed
exactly as on a robot, only without drift unless a test injects it.
"""

from __future__ import annotations

import math
import time
from typing import Callable, Iterator

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point32, PolygonInstanceStamped, PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from bomp_ros.conversions import quaternion_from_yaw, status_values, to_ns, yaw_and_tilt
from bomp_ros.planner_node import PlannerNode

DOMAIN_IDS = range(60, 80)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


@pytest.fixture(scope="session")
def _domain_pool() -> Iterator[int]:
    return iter(DOMAIN_IDS)


@pytest.fixture
def claim_domain(monkeypatch: pytest.MonkeyPatch) -> Callable[[Iterator[int], range], int]:
    """claim(pool, ids): the next ROS domain of a module's pool, with this test's DDS pointed at
    it and kept on this machine. Each module that starts DDS has its own range of ids, so that
    modules (and a concurrent `make demo`) never share a domain."""

    def claim(pool: Iterator[int], ids: range) -> int:
        domain = next(pool, None)
        if domain is None:
            pytest.fail(f"more DDS tests than ROS domains {ids.start}-{ids.stop - 1}")
        monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
        monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        return domain

    return claim


@pytest.fixture
def ros_domain(_domain_pool: Iterator[int], claim_domain: Callable[[Iterator[int], range], int]) -> int:
    return claim_domain(_domain_pool, DOMAIN_IDS)


def unicycle_step(pose: np.ndarray, v: float, omega: float, dt: float) -> np.ndarray:
    """Exact unicycle motion under constant (v, ω) for dt seconds."""
    x, y, th = pose
    if abs(omega) < 1e-9:
        return np.array([x + v * math.cos(th) * dt, y + v * math.sin(th) * dt, th])
    th2 = th + omega * dt
    return np.array([x + v / omega * (math.sin(th2) - math.sin(th)), y - v / omega * (math.cos(th2) - math.cos(th)),
                     th2])


def integrate_commands(start: np.ndarray, commands: list[tuple[float, float, float]], t_end: float) -> np.ndarray:
    """Pose after holding each (t, v, ω) command from its arrival until the next one (or t_end)."""
    pose = np.array(start, dtype=float)
    for (t, v, w), nxt in zip(commands, [c[0] for c in commands[1:]] + [t_end]):
        pose = unicycle_step(pose, v, w, max(nxt - t, 0.0))
    return pose


class FakeRobot(Node):
    """Drives like a perfect unicycle on cmd_vel; publishes odom; records what the planner sends."""

    def __init__(self, context: Context, start: tuple[float, float, float], stamped: bool,
                 odom_rate_hz: float = 50.0, frame_id: str = "odom", sim_time: bool = False) -> None:
        super().__init__("fake_robot", context=context,
                         parameter_overrides=[Parameter("use_sim_time", value=sim_time)])
        self.pose = np.array(start, dtype=float)
        self.start = self.pose.copy()
        self.frame_id = frame_id
        self.odom_enabled = True
        self.commands: list[tuple[float, float, float]] = []
        self.cmd_msgs: list[Twist | TwistStamped] = []
        self.plans: list[Path] = []
        self.statuses: list[dict[str, str]] = []
        self._cmd = (0.0, 0.0)
        self._t = self._now()
        self.create_subscription(TwistStamped if stamped else Twist, "cmd_vel", self._on_cmd, 10)
        self.create_subscription(Path, "plan", self.plans.append, LATCHED)
        self.create_subscription(DiagnosticArray, "bomp/status", lambda m: self.statuses.append(status_values(m)), 50)
        self.odom_pub = self.create_publisher(Odometry, "odom", 10)
        self.goal_pub = self.create_publisher(PoseStamped, "goal_pose", 10)
        self.obstacle_pub = self.create_publisher(PolygonInstanceStamped, "obstacles", 100)
        self.create_timer(1.0 / odom_rate_hz, self._publish_odom)

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _advance(self) -> float:
        now = self._now()
        self.pose = unicycle_step(self.pose, *self._cmd, now - self._t)
        self._t = now
        return now

    def _on_cmd(self, msg: Twist | TwistStamped) -> None:
        now = self._advance()
        self.cmd_msgs.append(msg)
        twist = msg.twist if isinstance(msg, TwistStamped) else msg
        self._cmd = (twist.linear.x, twist.angular.z)
        self.commands.append((now, *self._cmd))

    def _publish_odom(self) -> None:
        self._advance()
        if not self.odom_enabled:
            return
        msg = Odometry()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = self.frame_id
        msg.child_frame_id = "base_footprint"
        msg.pose.pose.position.x, msg.pose.pose.position.y = float(self.pose[0]), float(self.pose[1])
        msg.pose.pose.orientation = quaternion_from_yaw(float(self.pose[2]))
        msg.twist.twist.linear.x, msg.twist.twist.angular.z = self._cmd
        self.odom_pub.publish(msg)

    def inject(self, dx: float, dy: float, dtheta: float) -> None:
        """Teleport the robot: odometry drift the planner did not command."""
        self._advance()
        self.pose = self.pose + np.array([dx, dy, dtheta])

    def send_goal(self, x: float, y: float, theta: float, frame_id: str = "odom") -> None:
        msg = PoseStamped()
        msg.header.frame_id = frame_id
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.pose.position.x, msg.pose.position.y = float(x), float(y)
        msg.pose.orientation = quaternion_from_yaw(theta)
        self.goal_pub.publish(msg)

    def send_obstacle(self, obstacle_id: int, points, frame_id: str = "odom") -> None:
        msg = PolygonInstanceStamped()
        msg.header.frame_id = frame_id
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.polygon.id = int(obstacle_id)
        msg.polygon.polygon.points = [Point32(x=float(x), y=float(y), z=0.0) for x, y in points]
        self.obstacle_pub.publish(msg)

    def status(self) -> dict[str, str]:
        return self.statuses[-1] if self.statuses else {}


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
        self.robot: FakeRobot | None = None
        self.clock: SimClock | None = None

    def start(self, start_pose: tuple[float, float, float], stamped: bool = True,
              sim_time_offset_s: float | None = None, **params) -> FakeRobot:
        """Planner and robot; with sim_time_offset_s both run on a /clock that starts there."""
        sim_time = sim_time_offset_s is not None
        if sim_time:
            self.clock = SimClock(self.context, sim_time_offset_s)
            self.executor.add_node(self.clock)
            params["use_sim_time"] = True
        # A loaded 2-core machine can stall a test's executor for half a second; the default 0.5 s
        # odometry timeout would then stop the robot. Tests about stale odometry set their own.
        defaults = {"cmd_vel_stamped": stamped, "odom_timeout_s": 2.0}
        overrides = [Parameter(k, value=v) for k, v in (defaults | params).items()]
        self.planner = PlannerNode(context=self.context, parameter_overrides=overrides)
        self.robot = FakeRobot(self.context, start_pose, stamped, sim_time=sim_time)
        self.executor.add_node(self.planner)
        self.executor.add_node(self.robot)
        self.spin_until(lambda: self.robot.goal_pub.get_subscription_count() > 0
                        and self.robot.obstacle_pub.get_subscription_count() > 0
                        and self.robot.statuses, 10.0, "discovery")
        return self.robot

    def spin_until(self, predicate: Callable[[], object], timeout_s: float, what: str = "condition") -> None:
        deadline = time.monotonic() + timeout_s
        while not predicate():
            if time.monotonic() > deadline:
                status = self.robot.status() if self.robot else {}
                raise AssertionError(f"timed out after {timeout_s} s waiting for {what}; last status {status}")
            self.executor.spin_once(timeout_sec=0.005)

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.005)

    def wait_state(self, state: str, timeout_s: float) -> dict[str, str]:
        self.spin_until(lambda: self.robot.status().get("state") == state, timeout_s, f"state {state}")
        return self.robot.status()

    # Helpers for the tests, here because test modules should not import conftest.
    integrate_commands = staticmethod(integrate_commands)
    path_poses = staticmethod(path_poses)
    path_times = staticmethod(path_times)

    def close(self) -> None:
        if self.planner is not None:
            self.planner.stop()
        self.executor.shutdown()
        for node in (self.planner, self.robot, self.clock):
            if node is not None:
                node.destroy_node()
        rclpy.shutdown(context=self.context)


@pytest.fixture
def harness(ros_domain: int) -> Iterator[Harness]:
    h = Harness(ros_domain)
    try:
        yield h
    finally:
        h.close()
