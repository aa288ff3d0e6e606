"""A kinematic unicycle robot node for tests and benchmarks: no physics, exact motion on cmd_vel.

It integrates the planner's cmd_vel exactly, its wheels spinning up to each command at the robot
model's acceleration limit (`sim.kinematics.spin_up_step`), publishes the result
as odometry, and records what the planner sends (commands, plans, bomp/status), so the loop is
closed as on a robot, only without drift unless the caller injects it (`inject`), the wheels are
slow (`speed_error`: the true speed, reported by the odometry too, is (1 − speed_error) × the command),
or the odometry has errors (`odometry_errors`: it is then the TurtleBot3's wheel odometry,
`sim.odometry.WheelOdometry`, of the true wheel motion, and drifts from the truth as on the robot).
The pybullet TurtleBot3 (`sim.turtlebot`) is the robot with physics.
"""

from __future__ import annotations

import sys
import threading
from typing import Sequence

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point32, PolygonInstanceStamped, PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry, Path
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from bomp_core.model.problem import Pose
from bomp_core.model.vehicles import BURGER, UnicycleModel
from bomp_ros.execution import spinup
from bomp_ros.ros.conversions import quaternion_from_yaw, status_values
from sim.kinematics import spin_up_step
from sim.moving_obstacles import MovingObstacle
from sim.odometry import OdometryErrors, WheelOdometry

PUBLISH_RATE_HZ = 10.0  # a tracker's rate
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class KinematicRobot(Node):
    """Drives like a unicycle on cmd_vel; publishes odom; records what the planner sends."""

    def __init__(self, context: Context, start: tuple[float, float, float], stamped: bool = True,
                 odom_rate_hz: float = 50.0, frame_id: str = "odom", sim_time: bool = False,
                 speed_error: float = 0.0, name: str = "kinematic_robot",
                 odometry_errors: OdometryErrors | None = None, wheels: UnicycleModel = BURGER) -> None:
        super().__init__(name, context=context, parameter_overrides=[Parameter("use_sim_time", value=sim_time)])
        self._lock = threading.Lock()  # the robot may spin on its own thread (`RobotThread`)
        self.pose = np.array(start, dtype=float)
        self.start = self.pose.copy()
        self.frame_id = frame_id
        self.odom_enabled = True
        self.commands: list[tuple[float, float, float]] = []  # (arrival s, v, ω) as commanded
        self.cmd_msgs: list[Twist | TwistStamped] = []
        self.plans: list[Path] = []
        self.statuses: list[dict[str, str]] = []
        self.status_times: list[float] = []  # arrival s of each status
        self.truth: list[tuple[float, float, float, float]] = []  # (s, x, y, θ) the robot really was at
        self._speed_scale = 1.0 - speed_error
        self._cmd = (0.0, 0.0)
        self._rims = np.zeros(2)  # (v + ω·L/2, v − ω·L/2) as the wheels turn now
        self._wheels = wheels
        self._wheel_angles = np.zeros(2)  # (left, right) rad, as the encoders turn
        self._odometry = (WheelOdometry(wheels.wheel_radius_m, wheels.wheel_separation_m, Pose(*start), odometry_errors)
                          if odometry_errors is not None else None)
        if self._odometry is not None:
            self._odometry.update(0.0, 0.0, 0.0)  # the encoders' reference reading
        self._t = self._now()
        self.create_subscription(TwistStamped if stamped else Twist, "cmd_vel", self._on_cmd, 10)
        self.create_subscription(Path, "plan", self.plans.append, LATCHED)
        self.create_subscription(DiagnosticArray, "bomp/status", self._on_status, 50)
        self.odom_pub = self.create_publisher(Odometry, "odom", 10)
        self.goal_pub = self.create_publisher(PoseStamped, "goal_pose", 10)
        self.obstacle_pub = self.create_publisher(PolygonInstanceStamped, "obstacles", 1000)
        self.create_timer(1.0 / odom_rate_hz, self._publish_odom)

    def _on_status(self, msg: DiagnosticArray) -> None:
        self.statuses.append(status_values(msg))
        self.status_times.append(self._now())

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    @property
    def _twist(self) -> tuple[float, float]:
        """The true (v, ω): what the wheels turn now, with their speed error."""
        v, omega = spinup.unicycle(self._rims, 0.5 * self._wheels.wheel_separation_m)
        return float(v) * self._speed_scale, float(omega)

    def _advance(self) -> float:
        now = self._now()
        dt = now - self._t
        half = 0.5 * self._wheels.wheel_separation_m
        target = spinup.rims(np.array(self._cmd), half)
        if dt > 0.0:
            self.pose, self._rims, (dist, turn) = spin_up_step(self.pose, self._rims, target, dt, self._wheels,
                                                                self._speed_scale)
        self._t = now
        self.truth.append((now, *(float(q) for q in self.pose)))
        if self._odometry is not None and dt > 0.0:
            self._wheel_angles += np.array([dist - half * turn, dist + half * turn]) / self._wheels.wheel_radius_m
            self._odometry.update(float(self._wheel_angles[0]), float(self._wheel_angles[1]), dt)
        return now

    def _on_cmd(self, msg: Twist | TwistStamped) -> None:
        with self._lock:
            now = self._advance()
            twist = msg.twist if isinstance(msg, TwistStamped) else msg
            self._cmd = (twist.linear.x, twist.angular.z)
        self.cmd_msgs.append(msg)
        self.commands.append((now, *self._cmd))

    def _publish_odom(self) -> None:
        with self._lock:
            self._advance()
        if not self.odom_enabled:
            return
        msg = Odometry()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = self.frame_id
        msg.child_frame_id = "base_footprint"
        if self._odometry is None:
            (x, y, theta), twist = self.pose, self._twist
        else:
            state = self._odometry.state
            (x, y, theta), twist = state.pose.as_array(), (state.v_mps, state.omega_radps)
        msg.pose.pose.position.x, msg.pose.pose.position.y = float(x), float(y)
        msg.pose.pose.orientation = quaternion_from_yaw(float(theta))
        msg.twist.twist.linear.x, msg.twist.twist.angular.z = (float(t) for t in twist)
        self.odom_pub.publish(msg)

    def inject(self, dx: float, dy: float, dtheta: float) -> None:
        """Teleport the robot: odometry drift the planner did not command (wheel odometry, with
        `odometry_errors`, does not see it)."""
        with self._lock:
            self._advance()
            self.pose = self.pose + np.array([dx, dy, dtheta])

    def pose_at(self, t_s: float) -> np.ndarray:
        """The true pose at node time t_s (the last one recorded by then)."""
        times = np.array([row[0] for row in self.truth])
        k = max(int(np.searchsorted(times, t_s, side="right")) - 1, 0)
        return np.array(self.truth[k][1:])

    def place(self, pose: Sequence[float]) -> None:
        """Put the robot at `pose`, at rest (a bench's next episode)."""
        with self._lock:
            self._advance()
            self.pose = np.array(pose, dtype=float)
            self._cmd, self._rims = (0.0, 0.0), np.zeros(2)

    def send_goal(self, x: float, y: float, theta: float, frame_id: str = "odom") -> None:
        msg = PoseStamped()
        msg.header.frame_id = frame_id
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.pose.position.x, msg.pose.position.y = float(x), float(y)
        msg.pose.orientation = quaternion_from_yaw(theta)
        self.goal_pub.publish(msg)

    def send_obstacle(self, obstacle_id: int, points: Sequence[Sequence[float]], frame_id: str = "odom") -> None:
        msg = PolygonInstanceStamped()
        msg.header.frame_id = frame_id
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.polygon.id = int(obstacle_id)
        msg.polygon.polygon.points = [Point32(x=float(x), y=float(y), z=0.0) for x, y in points]
        self.obstacle_pub.publish(msg)

    def status(self) -> dict[str, str]:
        return self.statuses[-1] if self.statuses else {}


class RobotThread:
    """Spins nodes (a robot, a clock) on their own executor and thread, so that a command reaches
    the robot when it is sent, as it would reach a robot's own process, and not after whatever
    else the sender's callback does on a shared executor (up to 15 ms here, the robot meanwhile
    holding the previous command). The interpreter's thread switch interval is shortened while it
    runs, as the robot otherwise waits up to 5 ms for the GIL; `close` restores it."""

    SWITCH_INTERVAL_S = 0.0005

    def __init__(self, context: Context, *nodes: Node) -> None:
        self._executor = SingleThreadedExecutor(context=context)
        for node in nodes:
            self._executor.add_node(node)
        self._interval = sys.getswitchinterval()
        sys.setswitchinterval(self.SWITCH_INTERVAL_S)
        self._running = True
        self._thread = threading.Thread(target=self._spin, name="robot", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self._running and self._executor.context.ok():
            self._executor.spin_once(timeout_sec=0.005)

    def close(self) -> None:
        self._running = False
        self._thread.join(timeout=5.0)
        self._executor.shutdown()
        sys.setswitchinterval(self._interval)


def polygon_message(obstacle_id: int, polygon: np.ndarray, stamp_ns: int, frame_id: str) -> PolygonInstanceStamped:
    msg = PolygonInstanceStamped()
    msg.header.frame_id = frame_id
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp_ns // 1_000_000_000, stamp_ns % 1_000_000_000
    msg.polygon.id = int(obstacle_id)
    msg.polygon.polygon.points = [Point32(x=float(x), y=float(y), z=0.0) for x, y in polygon]
    return msg


class MovingObstaclePublisher(Node):
    """Publishes each `sim.moving_obstacles.MovingObstacle`'s true polygon, stamped now, at
    PUBLISH_RATE_HZ."""

    def __init__(self, context: Context, obstacles: Sequence[MovingObstacle] = (), frame_id: str = "odom",
                 sim_time: bool = False, name: str = "moving_obstacles") -> None:
        super().__init__(name, context=context, parameter_overrides=[Parameter("use_sim_time", value=sim_time)])
        self.obstacles = list(obstacles)
        self.frame_id = frame_id
        self.publisher = self.create_publisher(PolygonInstanceStamped, "obstacles", 1000)
        self.create_timer(1.0 / PUBLISH_RATE_HZ, self._publish)

    def now_s(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _publish(self) -> None:
        stamp_ns = self.get_clock().now().nanoseconds
        for obstacle in list(self.obstacles):
            self.publisher.publish(polygon_message(obstacle.obstacle_id, obstacle.at(stamp_ns * 1e-9), stamp_ns,
                                                   self.frame_id))


