"""The `scan_obstacles` node: sensor_msgs/LaserScan in, tracked convex obstacles out for the planner.

Topics (all relative, so namespaces and remapping work)
  Subscribes
    scan                   sensor_msgs/LaserScan, sensor-data QoS (best effort matches every driver)
    odom                   nav_msgs/Odometry in `frame_id` (odom): the robot's pose at each beam's time
    map                    nav_msgs/OccupancyGrid in `frame_id` (in `map_frame_id` with a localisation
                           pose topic), transient local: its occupied cells'
                           points are dropped (optional)
    `localization_pose_topic` geometry_msgs/PoseWithCovarianceStamped in `map_frame_id` (e.g. amcl_pose),
                           reliable: places odom, and so the scan's points, in the map (optional)
  Publishes
    obstacles              geometry_msgs/PolygonInstanceStamped in `frame_id`, reliable, depth 100:
                           one message per tracked id each scan it is seen, stamped with the scan's
                           time; an empty polygon deletes an id (after max_misses scans unseen)
    scan_obstacles/markers visualization_msgs/MarkerArray (bomp_ros.perception.messages)

A scan is processed once odometry covers its time (the two topics arrive in any order); a scan
still waiting when the next one comes is skipped. Everything that decides is in
`bomp_ros.perception.pipeline`; parameters: `ScanObstaclesConfig` (TurtleBot3 burger + LDS-01).
"""

from __future__ import annotations

import time

import rclpy
from geometry_msgs.msg import PolygonInstanceStamped, PoseWithCovarianceStamped
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
from nav_msgs.msg import Odometry
from rclpy.executors import ExternalShutdownException
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import LaserScan
from visualization_msgs.msg import MarkerArray

from bomp_ros.ros.conversions import MessageError, check_frame, declared_values, grid_from_message, planar_pose, to_ns
from bomp_ros.params import ConfigError
from bomp_ros.perception.beams import Scan, ScanError
from bomp_ros.world.localization import FrameError
from bomp_ros.world.odometry import OdometryError
from bomp_ros.perception.messages import obstacle_message, scan_from_message, track_markers
from bomp_ros.perception.pipeline import SPECS, ScanObstacles, ScanObstaclesConfig, config_from_values

NODE_NAME = "scan_obstacles"
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
OBSTACLES_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
LOCALIZATION_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)  # AMCL's and slam_toolbox's alike
WARN_THROTTLE_S = 5.0


class ScanObstaclesNode(Node):
    def __init__(self, **node_kwargs: object) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        self.config = self._declare_parameters()
        self.pipeline = ScanObstacles(self.config)
        self._pending: Scan | None = None
        self.skipped_scans = 0
        self.processed_scans = 0
        self.last_compute_s = 0.0
        self._obstacles_pub = self.create_publisher(PolygonInstanceStamped, "obstacles", OBSTACLES_QOS)
        self._markers_pub = self.create_publisher(MarkerArray, "scan_obstacles/markers", 10)
        self.create_subscription(LaserScan, "scan", self._on_scan, qos_profile_sensor_data)
        self.create_subscription(Odometry, "odom", self._on_odom, 50)
        self.create_subscription(OccupancyGridMsg, "map", self._on_map, LATCHED)
        if self.config.localization_pose_topic:
            self.create_subscription(PoseWithCovarianceStamped, self.config.localization_pose_topic,
                                     self._on_localization, LOCALIZATION_QOS)
        c = self.config
        self.get_logger().info(f"ready: obstacles in '{c.frame_id}' from ids {c.first_id}, sensor at "
                               f"({c.sensor_x_m}, {c.sensor_y_m}, {c.sensor_yaw_rad}) on base_footprint")

    def _declare_parameters(self) -> ScanObstaclesConfig:
        return config_from_values(declared_values(self, SPECS))

    def _warn(self, text: str) -> None:
        self.get_logger().warning(text, throttle_duration_sec=WARN_THROTTLE_S)

    def _on_odom(self, msg: Odometry) -> None:
        try:
            check_frame(msg.header.frame_id, self.config.frame_id, "odom")
            pose = planar_pose(msg.pose.pose, "odom")
            self.pipeline.add_odometry(to_ns(msg.header.stamp) * 1e-9, pose.x, pose.y, pose.theta)
        except (MessageError, OdometryError) as exc:
            self._warn(f"odometry dropped: {exc}")
            return
        if self._pending is not None and self.pipeline.ready(self._pending):
            scan, self._pending = self._pending, None
            self._process(scan)

    def _on_scan(self, msg: LaserScan) -> None:
        try:
            scan = scan_from_message(msg)
        except ScanError as exc:
            self._warn(f"scan dropped: {exc}")
            return
        if self.pipeline.ready(scan):
            self._process(scan)
            return
        if self._pending is not None:
            self.skipped_scans += 1
        oldest, _ = self.pipeline.poses.span_s
        if scan.stamp_s < oldest:
            self._warn(f"scan at {scan.stamp_s:.3f} s dropped: older than the odometry held (from {oldest:.3f} s)")
            return
        self._pending = scan

    def _process(self, scan: Scan) -> None:
        start = time.perf_counter()
        try:
            result = self.pipeline.process(scan)
        except (ScanError, OdometryError) as exc:
            self._warn(f"scan dropped: {exc}")
            return
        stamp_ns = round(scan.stamp_s * 1e9)
        for output in result.outputs:
            self._obstacles_pub.publish(obstacle_message(output, self.config.frame_id, stamp_ns))
        if self.config.publish_markers:
            self._markers_pub.publish(track_markers(self.pipeline.tracker.tracks, self.config.frame_id, stamp_ns))
        self.processed_scans += 1
        self.last_compute_s = time.perf_counter() - start

    def _on_localization(self, msg: PoseWithCovarianceStamped) -> None:
        try:
            check_frame(msg.header.frame_id, self.config.map_frame_id, self.config.localization_pose_topic)
            pose = planar_pose(msg.pose.pose, self.config.localization_pose_topic)
            self.pipeline.add_localization(to_ns(msg.header.stamp) * 1e-9, pose)
        except (MessageError, FrameError) as exc:
            self._warn(f"localisation pose dropped: {exc}")

    def _on_map(self, msg: OccupancyGridMsg) -> None:
        c = self.config
        try:
            check_frame(msg.header.frame_id, c.map_frame_id if c.localization_pose_topic else c.frame_id, "map")
            grid = grid_from_message(msg)
        except MessageError as exc:
            self._warn(f"map rejected: {exc}")
            return
        self.pipeline.set_map(grid)
        self.get_logger().info(f"map {grid.data.shape[1]} x {grid.data.shape[0]} cells: "
                               f"{self.pipeline.map_filter.occupied_cells} occupied cells' points are dropped")


def main(args: list[str] | None = None) -> int:
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = ScanObstaclesNode()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass  # Ctrl-C or context shutdown is a normal stop
    except ConfigError as exc:
        get_logger(NODE_NAME).fatal(f"invalid parameters: {exc}")
        code = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    raise SystemExit(main())
