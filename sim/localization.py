"""A stand-in for AMCL: the robot's pose in `map` on a PoseWithCovarianceStamped topic.

`FakeLocalizer` reads an odometry topic whose pose is the truth in its own frame (the kinematic
robot's `odom`, or the sim's `ground_truth/odom` with `map_from_source` the identity), places it in
`map` by a fixed transform (odom's pose in map), adds `error` (metres and radians, in map), and
publishes it every `every`-th message, stamped with the odometry's own stamp, as AMCL stamps its
pose with the scan it came from. A test changes `error` meanwhile to make the localisation jump.
"""

from __future__ import annotations

import threading

from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from bomp_core.model.problem import Pose
from bomp_ros.ros.conversions import planar_pose, quaternion_from_yaw
from bomp_ros.world.localization import compose

POSITION_VARIANCE_M2 = 0.02**2
HEADING_VARIANCE_RAD2 = 0.02**2


class FakeLocalizer(Node):
    def __init__(self, context: Context, map_from_source: Pose, source_topic: str = "odom",
                 topic: str = "amcl_pose", frame_id: str = "map", every: int = 10, sim_time: bool = False) -> None:
        super().__init__("fake_localizer", context=context,
                         parameter_overrides=[Parameter("use_sim_time", value=sim_time)])
        self.map_from_source = map_from_source
        self.frame_id = frame_id
        self.every = every
        self._lock = threading.Lock()
        self._error = Pose(0.0, 0.0, 0.0)
        self._count = 0
        self.published: list[tuple[float, Pose]] = []  # (stamp s, pose in map)
        self._pub = self.create_publisher(PoseWithCovarianceStamped, topic, 10)
        self.create_subscription(Odometry, source_topic, self._on_odometry, 50)

    @property
    def error(self) -> Pose:
        with self._lock:
            return self._error

    @error.setter
    def error(self, value: Pose) -> None:
        with self._lock:
            self._error = value

    def _on_odometry(self, msg: Odometry) -> None:
        self._count += 1
        if self._count % self.every:
            return
        truth = compose(self.map_from_source, planar_pose(msg.pose.pose, "odom"))
        error = self.error
        pose = Pose(truth.x + error.x, truth.y + error.y, truth.theta + error.theta)
        out = PoseWithCovarianceStamped()
        out.header.stamp = msg.header.stamp
        out.header.frame_id = self.frame_id
        out.pose.pose.position.x, out.pose.pose.position.y = pose.x, pose.y
        out.pose.pose.orientation = quaternion_from_yaw(pose.theta)
        covariance = [0.0] * 36
        covariance[0] = covariance[7] = POSITION_VARIANCE_M2
        covariance[35] = HEADING_VARIANCE_RAD2
        out.pose.covariance = covariance
        self._pub.publish(out)
        self.published.append((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, pose))
