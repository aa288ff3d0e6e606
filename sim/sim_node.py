"""ROS 2 node around `TurtleBotSim`: the topics of a real TurtleBot3, plus ground truth and /clock.
With a car preset as `robot_model` it drives `sim.car.CarSim` instead, on the same topics (no scan).

Subscribes
  cmd_vel              geometry_msgs/TwistStamped (Twist when cmd_vel_stamped is false)
  goal_pose            geometry_msgs/PoseStamped: only when the first arrives (moving obstacles start)
Publishes
  odom                 nav_msgs/Odometry, frame `odom`, child `base_footprint`, from the encoders
  ground_truth/odom    nav_msgs/Odometry, frame `ground_truth_frame_id` (map), child
                       `base_footprint`, from physics
  obstacles            geometry_msgs/PolygonInstanceStamped, frame `obstacles_frame_id` (odom), once per second of
                       sim time: one message per obstacle, all with the same stamp;
                       polygon.id = 1 + the obstacle's index in the scenario file (0 = unset);
                       a moving one (the scenario's velocity_mps or poses; kinematic bodies, which
                       `loop_tracks` repeats) at 10 Hz, its true polygon stamped when it was there,
                       as a tracker would publish it; their motions start (the scenario's t = 0)
                       when the first goal_pose arrives, so that the scene's meetings are timed
                       from the goal;
                       none with publish_obstacles false, so that the lidar is the only source
  scan                 sensor_msgs/LaserScan, frame `base_scan`, at the lidar's rate (5 Hz), sensor-data
                       QoS as the TurtleBot3 drivers publish it (`lidar`: LDS-01, LDS-02 or none;
                       sim.lidar says how it is cast)
  sim/contacts         std_msgs/UInt32, contacts so far (on every new contact and once a second;
                       transient local, so a late subscriber gets the current count)
  /clock               rosgraph_msgs/Clock

Frames: the odometry starts at the scenario's start pose, so `odom` coincides with the world
(`map`) until odometry drifts: map → odom is the identity at t = 0. The obstacles are stamped in
`odom` by default because the planner plans in odom (there is no localization or tf2 here to move
map-fixed obstacles into a drifting odom); the planner then sees the world as the robot believes
it is, as in the paper's open-loop experiment, and the ground truth shows the difference.

Time: each tick of a steady wall-clock timer advances physics_rate_hz / odom_rate_hz physics
steps, then publishes /clock and the odometry stamped with the new sim time. The timer period is
the tick's sim duration divided by real_time_factor (0 = as fast as the CPU allows), so the
sequence of stamps is fixed whatever the machine's load; only its wall-clock pace varies.
"""

from __future__ import annotations

import math

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point32, PolygonInstanceStamped, PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data
from rclpy.impl.implementation_singleton import rclpy_implementation
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import LaserScan
from std_msgs.msg import UInt32

from bomp_core.geometry.motion import PoseTrack
from bomp_core.model.problem import PlanningProblem, Pose
from bomp_core.model.scenario import SCENARIO_DIR, load_scenario
from bomp_core.model.vehicles import preset
from sim.lidar import LidarSpec, lidar_spec
from sim.moving_obstacles import MovingObstacle
from sim.odometry import OdometryErrors
from sim.car import CarSim
from sim.turtlebot import SimConfig, TurtleBotSim

OBSTACLES_PERIOD_S = 1.0
MOVING_PERIOD_S = 0.1


def _range(low: float, high: float) -> list[FloatingPointRange]:
    return [FloatingPointRange(from_value=low, to_value=high)]


# name → (default, description, allowed range or None). Read at start-up only.
PARAMETERS: dict[str, tuple[object, str, list | None]] = {
    "scenario": (str(SCENARIO_DIR / "tb3_experiment.yaml"), "scenario YAML with start and obstacles", None),
    "robot_model": ("burger", "burger, waffle_pi, or a car preset (paper_car: a kinematic body, no lidar)", None),
    "physics_rate_hz": (200.0, "physics steps per second of sim time", _range(10.0, 10000.0)),
    "odom_rate_hz": (50.0, "odom, ground truth and /clock rate; must divide physics_rate_hz", _range(1.0, 1000.0)),
    "real_time_factor": (1.0, "sim seconds per wall second; 0 = as fast as possible", _range(0.0, 1000.0)),
    "cmd_vel_stamped": (True, "cmd_vel is TwistStamped (true) or Twist (false)", None),
    "cmd_vel_timeout_s": (0.5, "stop when no cmd_vel arrived for this long (sim time)", _range(0.01, 60.0)),
    "obstacles_frame_id": ("odom", "frame_id of the obstacles (the world, = odom at t = 0)", None),
    "ground_truth_frame_id": ("map", "frame_id of ground_truth/odom (the world)", None),
    "start_x": (math.nan, "start x override, m (NaN: the scenario's)", None),
    "start_y": (math.nan, "start y override, m (NaN: the scenario's)", None),
    "start_theta": (math.nan, "start heading override, rad (NaN: the scenario's)", None),
    "odom_wheel_radius_error_m": (0.0, "odometry's wheel radius minus the true one", _range(-0.01, 0.01)),
    "odom_wheel_separation_error_m": (0.0, "odometry's separation minus the true one", _range(-0.05, 0.05)),
    "odom_encoder_noise_std_rad": (0.0, "white noise on each wheel increment per odom update", _range(0.0, 1.0)),
    "odom_heading_random_walk_rad_per_sqrt_m": (0.0, "heading random walk per sqrt metre", _range(0.0, 1.0)),
    "odom_seed": (0, "seed of the odometry noise", None),
    "publish_obstacles": (True, "publish the scenario's polygons on obstacles (false: only the lidar sees them)", None),
    "lidar": ("LDS-01", "the lidar on scan: LDS-01 (0.12-3.5 m), LDS-02 (0.16-8 m) or none", None),
    "lidar_noise_std_m": (0.01, "Gaussian noise of each range reading, m", _range(0.0, 0.5)),
    "lidar_seed": (0, "seed of the lidar noise", None),
    "loop_tracks": (False, "obstacles on poses walk them over and over (a looping waypoint path)", None),
}
NO_LIDAR = "none"


class SimNode(Node):
    def __init__(self, **node_kwargs: object) -> None:
        super().__init__("sim", **node_kwargs)
        for name, (default, description, fp_range) in PARAMETERS.items():
            descriptor = ParameterDescriptor(description=description, read_only=True)
            if fp_range:
                descriptor.floating_point_range = fp_range
            self.declare_parameter(name, default, descriptor)
        self._steps_per_tick = self._steps_per_odom()
        problem = load_scenario(self._param("scenario"))
        still = [j for j in range(len(problem.obstacles)) if problem.motion(j).is_static]
        self._moving = tuple(_moving(problem, j, self._param("loop_tracks")) for j in range(len(problem.obstacles))
                             if j not in still)
        # Contact events number the sim's bodies: the still ones first, then the moving ones.
        self._body_ids = [j + 1 for j in still] + [m.obstacle_id for m in self._moving]
        self._obstacle_msgs = [self._polygon_msg(j, problem.obstacles[j]) for j in still]
        self.sim = self._build_sim(problem, [problem.obstacles[j] for j in still])
        self.sim.motion_start_s = math.inf  # they stand where the scenario puts them until the first goal
        self._next_moving_s = 0.0
        self._truth_frame = self._param("ground_truth_frame_id")
        self._next_obstacles_s = 0.0
        self._next_scan_s = self.sim.lidar.spec.scan_time_s if self.sim.lidar is not None else math.inf
        self._make_interfaces()
        rtf = self._param("real_time_factor")
        period_s = self._steps_per_tick * self.sim.config.time_step_s / rtf if rtf > 0 else 0.0
        # The steady clock keeps the stepping independent of /clock, even under use_sim_time.
        self._timer = self.create_timer(period_s, self._tick, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.get_logger().info(
            f"{self.sim.model.name} in {self._param('scenario')}: {len(self._obstacle_msgs)} obstacles, "
            f"start {self.sim.ground_truth().pose}, real_time_factor {rtf:g}"
        )

    def _param(self, name: str) -> object:
        return self.get_parameter(name).value

    def _build_sim(self, problem: PlanningProblem, still: list) -> TurtleBotSim | CarSim:
        model = preset(self._param("robot_model"))
        config = SimConfig(
            physics_rate_hz=self._param("physics_rate_hz"), cmd_timeout_s=self._param("cmd_vel_timeout_s")
        )
        start = self._start(problem.start.pose)
        if model.is_car:
            if self._param("lidar") != NO_LIDAR:
                self.get_logger().info(f"lidar {self._param('lidar')!r} ignored: the car in the sim has none")
            return CarSim(model, still, start, config, self._moving)
        return TurtleBotSim(model, still, start, config, self._odometry_errors(),
                            self._lidar_spec(), self._param("lidar_seed"), self._moving)

    def _lidar_spec(self) -> LidarSpec | None:
        name = self._param("lidar")
        if name == NO_LIDAR:
            return None
        return lidar_spec(name, self._param("robot_model"), self._param("lidar_noise_std_m"))

    def _start(self, scenario_start: Pose) -> Pose:
        def pick(name: str, fallback: float) -> float:
            value = self._param(name)
            return fallback if math.isnan(value) else value

        s = scenario_start
        return Pose(pick("start_x", s.x), pick("start_y", s.y), pick("start_theta", s.theta))

    def _odometry_errors(self) -> OdometryErrors:
        return OdometryErrors(
            wheel_radius_error_m=self._param("odom_wheel_radius_error_m"),
            wheel_separation_error_m=self._param("odom_wheel_separation_error_m"),
            encoder_noise_std_rad=self._param("odom_encoder_noise_std_rad"),
            heading_random_walk_rad_per_sqrt_m=self._param("odom_heading_random_walk_rad_per_sqrt_m"),
            seed=self._param("odom_seed"),
        )

    def _steps_per_odom(self) -> int:
        ratio = self._param("physics_rate_hz") / self._param("odom_rate_hz")
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(f"odom_rate_hz must divide physics_rate_hz (ratio {ratio:g})")
        return round(ratio)

    def _make_interfaces(self) -> None:
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._clock_pub = self.create_publisher(ClockMsg, "/clock", 10)
        self._odom_pub = self.create_publisher(Odometry, "odom", 10)
        self._truth_pub = self.create_publisher(Odometry, "ground_truth/odom", 10)
        depth = max(10, len(self._obstacle_msgs) + len(self._moving))  # a whole burst fits the history
        self._obstacles_pub = self.create_publisher(PolygonInstanceStamped, "obstacles", depth)
        self._contacts_pub = self.create_publisher(UInt32, "sim/contacts", latched)
        self._scan_pub = self.create_publisher(LaserScan, "scan", qos_profile_sensor_data)
        stamped = self._param("cmd_vel_stamped")
        self.create_subscription(TwistStamped if stamped else Twist, "cmd_vel", self._on_cmd_vel, 10)
        self._goal_seen = False
        self.create_subscription(PoseStamped, "goal_pose", self._on_goal, 10)

    def _on_goal(self, _msg: PoseStamped) -> None:
        if not self._goal_seen:
            self._goal_seen = True
            self.sim.motion_start_s = self.sim.time_s

    def _on_cmd_vel(self, msg: TwistStamped | Twist) -> None:
        twist = msg.twist if isinstance(msg, TwistStamped) else msg
        self.sim.command(twist.linear.x, twist.angular.z)

    def _tick(self) -> None:
        events = self.sim.step(self._steps_per_tick)
        stamp = sim_time_msg(self.sim.time_s)
        self._clock_pub.publish(ClockMsg(clock=stamp))
        odom = self.sim.read_odometry()
        truth = self.sim.ground_truth()
        self._odom_pub.publish(odometry_msg(stamp, "odom", odom.pose, odom.v_mps, odom.omega_radps))
        self._truth_pub.publish(odometry_msg(stamp, self._truth_frame, truth.pose, truth.v_mps, truth.omega_radps))
        for event in events:
            x, y = event.point_m
            self.get_logger().warn(
                f"contact with obstacle id {self._body_ids[event.obstacle_index]} at t={event.time_s:.3f} s, "
                f"({x:.3f}, {y:.3f}) m"
            )
        if events:
            self._contacts_pub.publish(UInt32(data=self.sim.contact_count))
        if self.sim.time_s >= self._next_scan_s - 1e-9:
            self._next_scan_s += self.sim.lidar.spec.scan_time_s
            self._scan_pub.publish(scan_msg(stamp, self.sim.lidar.spec, self.sim.scan()))
        if self.sim.time_s >= self._next_obstacles_s - 1e-9:
            self._next_obstacles_s += OBSTACLES_PERIOD_S
            self._publish_world(stamp)
        if self._moving and self.sim.time_s >= self._next_moving_s - 1e-9:
            self._next_moving_s += MOVING_PERIOD_S
            self._publish_moving(stamp)

    def _publish_moving(self, stamp: Time) -> None:
        if not self._param("publish_obstacles"):
            return
        for obstacle, polygon in zip(self._moving, self.sim.moving_polygons()):
            msg = self._polygon_msg(obstacle.obstacle_id - 1, polygon)
            msg.header.stamp = stamp
            self._obstacles_pub.publish(msg)

    def _publish_world(self, stamp: Time) -> None:
        for msg in self._obstacle_msgs if self._param("publish_obstacles") else ():
            msg.header.stamp = stamp
            self._obstacles_pub.publish(msg)
        self._contacts_pub.publish(UInt32(data=self.sim.contact_count))

    def _polygon_msg(self, index: int, polygon: object) -> PolygonInstanceStamped:
        msg = PolygonInstanceStamped()
        msg.header.frame_id = self._param("obstacles_frame_id")
        msg.polygon.id = index + 1
        msg.polygon.polygon.points = [Point32(x=float(x), y=float(y), z=0.0) for x, y in polygon]
        return msg

    def destroy_node(self) -> None:
        self.sim.close()
        super().destroy_node()


def _moving(problem: PlanningProblem, j: int, loop: bool) -> MovingObstacle:
    """Obstacle j of the scenario as a kinematic body: from its polygon at t = 0 (sim start)."""
    motion = problem.motion(j)
    loop_s = math.inf
    if loop and isinstance(motion, PoseTrack):
        loop_s = float(motion.poses[-1, 0])
    return MovingObstacle(j + 1, np.asarray(problem.obstacles[j], dtype=float), motion, 0.0, loop_s)


def sim_time_msg(time_s: float) -> Time:
    nanoseconds = round(time_s * 1e9)
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def odometry_msg(stamp: Time, frame_id: str, pose: Pose, v_mps: float, omega_radps: float) -> Odometry:
    """REP 103/105: pose in frame_id, twist in the child frame base_footprint."""
    msg = Odometry()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.child_frame_id = "base_footprint"
    msg.pose.pose.position.x = pose.x
    msg.pose.pose.position.y = pose.y
    msg.pose.pose.orientation.z = math.sin(pose.theta / 2)
    msg.pose.pose.orientation.w = math.cos(pose.theta / 2)
    msg.twist.twist.linear.x = float(v_mps)
    msg.twist.twist.angular.z = float(omega_radps)
    return msg


def scan_msg(stamp: Time, spec: LidarSpec, ranges: object) -> LaserScan:
    """Every beam at the same instant (time_increment 0), as Gazebo's lidar publishes them."""
    msg = LaserScan()
    msg.header.stamp = stamp
    msg.header.frame_id = spec.frame_id
    msg.angle_min = spec.angle_min_rad
    msg.angle_max = spec.angle_max_rad
    msg.angle_increment = spec.angle_increment_rad
    msg.time_increment = 0.0
    msg.scan_time = spec.scan_time_s
    msg.range_min = spec.range_min_m
    msg.range_max = spec.range_max_m
    msg.ranges = [float(r) for r in ranges]
    return msg


RCLError = rclpy_implementation.RCLError


def main(args: list[str] | None = None) -> None:
    rclpy.init(args=args)
    node = None
    try:
        node = SimNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass  # Ctrl-C or context shutdown is a normal stop; `finally` cleans up
    except RCLError:
        if rclpy.ok():
            raise
        # rclpy's SIGINT handler shut the context down under a timer that was publishing: a normal stop
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
