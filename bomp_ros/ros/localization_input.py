"""The planner node's localisation input: a PoseWithCovarianceStamped topic (e.g. AMCL's amcl_pose)
that places odometry's frame in the planning frame (`bomp_ros.world.localization`).

QoS: reliable, volatile, depth 10, which matches AMCL's (reliable, transient local) and
slam_toolbox's (reliable, volatile) publishers alike. Off (no subscription) when the
`localization_pose_topic` parameter is empty: then every input is in `frame_id`, as without it.
"""

from __future__ import annotations

from geometry_msgs.msg import PoseWithCovarianceStamped
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from bomp_ros.params import NodeConfig
from bomp_ros.ros.conversions import MessageError, planar_pose, to_ns
from bomp_ros.world.localization import FrameError, Frames

LOCALIZATION_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
WARN_THROTTLE_S = 5.0


def localization_frames(node: Node, cfg: NodeConfig) -> Frames:
    """The node's frames; with a localisation topic, subscribed to it on `node`."""
    frames = Frames(cfg.frame_id, cfg.odom_frame_id, bool(cfg.localization_pose_topic))
    if not frames.localized:
        return frames
    logger = node.get_logger()

    def on_pose(msg: PoseWithCovarianceStamped) -> None:
        try:
            pose = planar_pose(msg.pose.pose, cfg.localization_pose_topic)
            correction = frames.localization(msg.header.frame_id, to_ns(msg.header.stamp) * 1e-9, pose)
        except (MessageError, FrameError) as exc:
            logger.warning(f"localisation pose dropped: {exc}", throttle_duration_sec=WARN_THROTTLE_S)
            return
        if correction is not None and correction.first:
            logger.info(f"localised: {cfg.odom_frame_id} at {correction.map_odom} in {cfg.frame_id}")
        elif correction is not None and (correction.shift_m > cfg.replan_position_tolerance_m
                                         or correction.turn_rad > cfg.replan_heading_tolerance_rad):
            logger.info(f"localisation moved the robot {correction.shift_m:.3f} m / {correction.turn_rad:.3f} rad")

    node.create_subscription(PoseWithCovarianceStamped, cfg.localization_pose_topic, on_pose, LOCALIZATION_QOS)
    logger.info(f"localisation on '{cfg.localization_pose_topic}': odometry in '{cfg.odom_frame_id}', "
                f"planning in '{cfg.frame_id}'")
    return frames
