"""ROS messages of scan_obstacles: LaserScan in, PolygonInstanceStamped and rviz2 markers out.

Message modules only: no node, no middleware.

Markers (one MarkerArray a scan, after a DELETEALL): namespace "scan_obstacles" (each id's
polygon, LINE_STRIP), "scan_velocities" (an ARROW along the estimated velocity, one second long),
"scan_ids" (the id as TEXT_VIEW_FACING).
"""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point, Point32, PolygonInstanceStamped
from sensor_msgs.msg import LaserScan
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from bomp_ros.ros.conversions import time_msg, to_ns
from bomp_ros.perception.beams import Scan
from bomp_ros.perception.tracker import Track, TrackOutput

LINE_WIDTH_M = 0.01
TEXT_HEIGHT_M = 0.08
TRACK_RGBA = (0.95, 0.55, 0.1, 1.0)


def scan_from_message(msg: LaserScan) -> Scan:
    """sensor_msgs/LaserScan -> Scan; ScanError names a field the pipeline cannot use."""
    return Scan(to_ns(msg.header.stamp) * 1e-9, float(msg.angle_min), float(msg.angle_increment),
                float(msg.time_increment), float(msg.range_min), float(msg.range_max),
                np.asarray(msg.ranges, dtype=float))


def obstacle_message(output: TrackOutput, frame_id: str, stamp_ns: int) -> PolygonInstanceStamped:
    """One id's polygon (empty: the id is deleted), stamped with the scan's time."""
    msg = PolygonInstanceStamped()
    msg.header.frame_id = frame_id
    msg.header.stamp = time_msg(stamp_ns)
    msg.polygon.id = int(output.obstacle_id)
    msg.polygon.polygon.points = [Point32(x=float(x), y=float(y), z=0.0) for x, y in output.polygon]
    return msg


def _marker(ns: str, marker_id: int, kind: int, frame_id: str, stamp_ns: int) -> Marker:
    m = Marker(ns=ns, id=marker_id % 2**31, type=kind, action=Marker.ADD)
    m.header.frame_id = frame_id
    m.header.stamp = time_msg(stamp_ns)
    m.pose.orientation.w = 1.0
    m.color = ColorRGBA(r=TRACK_RGBA[0], g=TRACK_RGBA[1], b=TRACK_RGBA[2], a=TRACK_RGBA[3])
    return m


def track_markers(tracks: tuple[Track, ...], frame_id: str, stamp_ns: int) -> MarkerArray:
    markers = [Marker(action=Marker.DELETEALL)]
    for track in tracks:
        outline = _marker("scan_obstacles", track.obstacle_id, Marker.LINE_STRIP, frame_id, stamp_ns)
        outline.scale.x = LINE_WIDTH_M
        outline.points = [Point(x=float(x), y=float(y)) for x, y in np.vstack([track.polygon, track.polygon[:1]])]
        x, y = (float(v) for v in track.estimate.position)
        vx, vy = (float(v) for v in track.estimate.velocity)
        arrow = _marker("scan_velocities", track.obstacle_id, Marker.ARROW, frame_id, stamp_ns)
        arrow.scale.x, arrow.scale.y, arrow.scale.z = LINE_WIDTH_M, 2 * LINE_WIDTH_M, 2 * LINE_WIDTH_M
        arrow.points = [Point(x=x, y=y), Point(x=x + vx, y=y + vy)]
        label = _marker("scan_ids", track.obstacle_id, Marker.TEXT_VIEW_FACING, frame_id, stamp_ns)
        label.scale.z = TEXT_HEIGHT_M
        label.pose.position.x, label.pose.position.y = x, y
        label.text = str(track.obstacle_id)
        markers += [outline, arrow, label]
    return MarkerArray(markers=markers)
