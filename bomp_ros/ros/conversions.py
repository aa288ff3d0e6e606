"""ROS messages ↔ bomp_core values. Message modules only: no node, no middleware.

Conventions: REP 103 (x forward, y left, z up, metres, radians, counter-clockwise yaw) and REP 105
(one planning frame, default `odom`). Times cross as integer nanoseconds of the node clock.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Pose as PoseMsg
from geometry_msgs.msg import PoseStamped, Quaternion, Twist, TwistStamped
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
from nav_msgs.msg import Path
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType
from rclpy.exceptions import ParameterException
from rclpy.node import Node

from bomp_core.geometry.gridmap import OccupancyGrid
from bomp_core.model.problem import Pose
from bomp_core.ocp.rollout import Motion
from bomp_ros.params import ConfigError, ParamSpec

# A goal must be a rotation about z; rviz2 and hand-typed quaternions are well within this.
MAX_GOAL_TILT_RAD = 0.02
# A map origin likewise (map_server and SLAM write a yaw-only origin).
MAX_MAP_TILT_RAD = 0.02
PATH_SAMPLE_S = 0.05


class MessageError(ValueError):
    """A message the node cannot use; the text says why."""


def check_frame(frame_id: str, planning_frame: str, topic: str) -> None:
    if frame_id != planning_frame:
        raise MessageError(f"{topic} is in frame '{frame_id}', not the planning frame "
                           f"'{planning_frame}' (no tf2 here: publish in '{planning_frame}')")


def to_ns(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def time_msg(ns: int) -> Time:
    return Time(sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def yaw_and_tilt(q: Quaternion) -> tuple[float, float]:
    """Yaw about z and the tilt of the body z axis from vertical, both in radians."""
    values = np.array([q.x, q.y, q.z, q.w], dtype=float)
    norm = float(np.linalg.norm(values))
    if not np.all(np.isfinite(values)) or norm < 1e-9:
        raise MessageError(f"orientation is not a rotation (quaternion {values.tolist()})")
    x, y, z, w = values / norm
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    tilt = math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y))))
    return yaw, tilt


def planar_pose(msg: PoseMsg, what: str, max_tilt_rad: float | None = None) -> Pose:
    """(x, y, yaw) of a pose; z is ignored. With max_tilt_rad, a tilted orientation is refused."""
    p = msg.position
    if not all(math.isfinite(v) for v in (p.x, p.y, p.z)):
        raise MessageError(f"{what}: position is not finite ({p.x}, {p.y}, {p.z})")
    try:
        yaw, tilt = yaw_and_tilt(msg.orientation)
    except MessageError as exc:
        raise MessageError(f"{what}: {exc}") from None
    if max_tilt_rad is not None and tilt > max_tilt_rad:
        raise MessageError(f"{what}: orientation is tilted {tilt:.3f} rad out of the ground plane")
    return Pose(float(p.x), float(p.y), yaw)


def quaternion_from_yaw(yaw: float) -> Quaternion:
    return Quaternion(x=0.0, y=0.0, z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw))


def polygon_points(points: Sequence) -> list[tuple[float, float]]:
    """geometry_msgs/Point32 list → (x, y) pairs; validation is the obstacle store's job."""
    return [(float(p.x), float(p.y)) for p in points]


def grid_from_message(msg: OccupancyGridMsg) -> OccupancyGrid:
    """nav_msgs/OccupancyGrid → bomp_core OccupancyGrid (row-major, row 0 at the origin, both sides).

    The origin's z is ignored; a tilted origin, a non-positive resolution or a data array that does
    not match width × height is refused with MessageError. The frame is the caller's to check."""
    info = msg.info
    width, height = int(info.width), int(info.height)
    if len(msg.data) != width * height:
        raise MessageError(f"map: {len(msg.data)} cells for width {width} x height {height}")
    if not (math.isfinite(info.resolution) and info.resolution > 0.0):
        raise MessageError(f"map: resolution must be positive, got {info.resolution}")
    origin = planar_pose(info.origin, "map origin", MAX_MAP_TILT_RAD)
    data = np.array(msg.data, dtype=np.int8).reshape(height, width)
    # The resolution is a float32 on the wire: take the decimal the publisher wrote (0.05, not
    # 0.05000000074505806), so cell edges fall where the map file puts them.
    resolution_m = float(str(np.float32(info.resolution)))
    return OccupancyGrid(data, resolution_m, origin.x, origin.y, origin.theta)


def grid_message(grid: OccupancyGrid, frame_id: str, stamp_ns: int) -> OccupancyGridMsg:
    """bomp_core OccupancyGrid → nav_msgs/OccupancyGrid, as map_server publishes it."""
    msg = OccupancyGridMsg()
    msg.header.frame_id = frame_id
    msg.header.stamp = time_msg(stamp_ns)
    msg.info.map_load_time = time_msg(stamp_ns)
    msg.info.resolution = float(grid.resolution_m)
    msg.info.height, msg.info.width = (int(n) for n in grid.data.shape)
    msg.info.origin.position.x = float(grid.origin_x_m)
    msg.info.origin.position.y = float(grid.origin_y_m)
    msg.info.origin.orientation = quaternion_from_yaw(float(grid.origin_yaw_rad))
    msg.data = np.asarray(grid.data, dtype=np.int8).ravel().tobytes()
    return msg


def twist_message(v: float, omega: float, stamped: bool, stamp_ns: int, frame_id: str) -> Twist | TwistStamped:
    twist = Twist()
    twist.linear.x = float(v)
    twist.angular.z = float(omega)
    if not stamped:
        return twist
    msg = TwistStamped(twist=twist)
    msg.header.stamp = time_msg(stamp_ns)
    msg.header.frame_id = frame_id
    return msg


def trajectory_samples(traj: Motion, dt_s: float = PATH_SAMPLE_S) -> tuple[np.ndarray, np.ndarray]:
    """Times and (x, y, θ) poses (3 × m) along a trajectory, fine enough for display."""
    times = traj.uniform_times(dt_s)
    states, _ = traj.at(times)
    return times, states[:3]


def path_message(traj: Motion | None, frame_id: str, start_ns: int, rate: float = 1.0) -> Path:
    """The plan as nav_msgs/Path; each pose is stamped with the time it is due: plan time t at
    start_ns + t / rate (rate: plan seconds per node second). None → empty path."""
    path = Path()
    path.header.frame_id = frame_id
    path.header.stamp = time_msg(start_ns)
    if traj is None:
        return path
    times, poses = trajectory_samples(traj)
    for t, (x, y, theta) in zip(times, poses.T):
        pose = PoseStamped()
        pose.header.frame_id = frame_id
        pose.header.stamp = time_msg(start_ns + int(round(t / rate * 1e9)))
        pose.pose.position.x = float(x)
        pose.pose.position.y = float(y)
        pose.pose.orientation = quaternion_from_yaw(float(theta))
        path.poses.append(pose)
    return path


def diagnostics_message(name: str, level: bytes, values: dict[str, str], stamp_ns: int,
                        hardware_id: str = "") -> DiagnosticArray:
    status = DiagnosticStatus(level=level, name=name, message=values.get("state", ""), hardware_id=hardware_id,
                              values=[KeyValue(key=k, value=v) for k, v in values.items()])
    array = DiagnosticArray(status=[status])
    array.header.stamp = time_msg(stamp_ns)
    return array


def status_values(array: DiagnosticArray) -> dict[str, str]:
    """The key/values of the first status of a bomp/status message (for tools and tests)."""
    return {kv.key: kv.value for kv in array.status[0].values} if array.status else {}


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """The ROS descriptor of a parameter: type, description, range and read-only flag."""
    types = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
             float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}
    desc = ParameterDescriptor(name=spec.name, type=types[type(spec.default)], description=spec.description,
                               read_only=spec.read_only)
    if isinstance(spec.default, float):
        desc.floating_point_range = [FloatingPointRange(from_value=float(spec.min_value),
                                                        to_value=float(spec.max_value), step=0.0)]
    elif isinstance(spec.default, int) and not isinstance(spec.default, bool):
        desc.integer_range = [IntegerRange(from_value=int(spec.min_value), to_value=int(spec.max_value), step=1)]
    return desc


def declared_values(node: Node, specs: Sequence[ParamSpec]) -> dict[str, object]:
    """Every spec declared as a parameter of node, with its descriptor; the values it then has
    (a launch file's or the defaults). A value rclpy refuses is a ConfigError naming it."""
    values = {}
    for spec in specs:
        try:
            values[spec.name] = node.declare_parameter(spec.name, spec.default, descriptor(spec)).value
        except ParameterException as exc:
            raise ConfigError(f"{spec.name}: {exc}") from None
    return values
