"""The map frame without tf2: map -> odom from a localisation pose and the odometry at its stamp.

A robot with a map localises in it: AMCL or slam_toolbox publish its pose in `map` now and then
(geometry_msgs/PoseWithCovarianceStamped, e.g. `amcl_pose`), while odometry goes on in `odom`,
smooth but drifting. Odom's pose in map is the localisation pose composed with the inverse of the
odometry pose at the same stamp (`PoseHistory` interpolates the odometry there), as AMCL computes
the map -> odom transform it broadcasts on tf:

    T_map_odom = L_map(t) ∘ O_odom(t)^-1,   and the robot in map now:  T_map_odom ∘ O_odom(now).

So the planner plans in `map`, drives on `odom` at odometry's rate, and a localisation correction
moves the robot's map pose by the jump of T_map_odom: the node's drift check sees it as drift and
replans (in motion) when it exceeds the tolerance. `Frames` says which frames each input may be
in and brings it into the planning frame.

ROS-free: times are seconds of the node clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bomp_core.geometry.polygons import wrap_angle
from bomp_core.model.problem import Pose
from bomp_ros.world.odometry import OdometryError, PoseHistory

IDENTITY = Pose(0.0, 0.0, 0.0)


class FrameError(ValueError):
    """An input in a frame that cannot be brought into the planning frame (yet); the text says why."""


def compose(a: Pose, b: Pose) -> Pose:
    """a ∘ b: the pose b, given in the frame whose pose is a, in a's parent frame."""
    c, s = math.cos(a.theta), math.sin(a.theta)
    return Pose(a.x + c * b.x - s * b.y, a.y + s * b.x + c * b.y, float(wrap_angle(a.theta + b.theta)))


def inverse(a: Pose) -> Pose:
    c, s = math.cos(a.theta), math.sin(a.theta)
    return Pose(-c * a.x - s * a.y, s * a.x - c * a.y, float(wrap_angle(-a.theta)))


def transform_points(a: Pose, points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Points given in the frame whose pose is a, in a's parent frame."""
    c, s = math.cos(a.theta), math.sin(a.theta)
    return [(a.x + c * x - s * y, a.y + s * x + c * y) for x, y in points]


@dataclass(frozen=True)
class Correction:
    """A new map -> odom (odom's pose in map), and how far it moved the robot's map pose."""

    map_odom: Pose
    stamp_s: float
    shift_m: float = 0.0
    turn_rad: float = 0.0
    first: bool = False  # the first map -> odom: nothing moved


class MapOdom:
    """Odometry in odom and localisation poses in map -> the map -> odom transform in force.

    A localisation pose newer than the latest odometry waits for odometry that covers its stamp;
    one older than the odometry held is refused (FrameError)."""

    def __init__(self, history_s: float = 5.0) -> None:
        self.odometry = PoseHistory(history_s)
        self.map_odom: Pose | None = None
        self._pending: tuple[float, Pose] | None = None

    def add_odometry(self, t_s: float, pose: Pose) -> Correction | None:
        """The correction a waiting localisation pose makes now that odometry covers it, if any."""
        self.odometry.add(t_s, pose.x, pose.y, pose.theta)
        if self._pending is not None and self.odometry.covers(self._pending[0], self._pending[0]):
            (stamp_s, located), self._pending = self._pending, None
            return self._correct(stamp_s, located)
        return None

    def add_localization(self, t_s: float, pose: Pose) -> Correction | None:
        """The correction, or None while odometry does not reach t_s yet."""
        first, last = self.odometry.span_s
        if t_s < first:
            raise FrameError(f"localisation pose at {t_s:.3f} s is older than the odometry held "
                             f"({first:.3f}..{last:.3f} s)")
        if t_s > last:
            self._pending = (t_s, pose)
            return None
        return self._correct(t_s, pose)

    def _correct(self, t_s: float, located: Pose) -> Correction:
        x, y, theta = self.odometry.at(np.array([t_s]))[0]
        odom_pose = Pose(float(x), float(y), float(theta))
        new = compose(located, inverse(odom_pose))
        old, self.map_odom = self.map_odom, new
        if old is None:
            return Correction(new, t_s, first=True)
        before, after = compose(old, odom_pose), located
        return Correction(new, t_s, math.hypot(after.x - before.x, after.y - before.y),
                          abs(float(wrap_angle(after.theta - before.theta))))


class Frames:
    """Where each input is and how it reaches the planning frame.

    Without localisation (localized False) every input must be in the planning frame, as it always
    was. With it, odometry is in odom_frame and becomes a planning-frame pose through map -> odom;
    goals and obstacles may be in either frame."""

    def __init__(self, planning_frame: str, odom_frame: str, localized: bool, history_s: float = 5.0) -> None:
        self.planning_frame = planning_frame
        self.odom_frame = odom_frame
        self.localized = localized
        self.map_odom = MapOdom(history_s)

    def odometry(self, frame_id: str, stamp_s: float, pose: Pose) -> Pose | None:
        """The robot's planning-frame pose; None until the first localisation."""
        if not self.localized:
            self._check(frame_id, self.planning_frame, "odom")
            return pose
        self._check(frame_id, self.odom_frame, "odom")
        try:
            self.map_odom.add_odometry(stamp_s, pose)
        except OdometryError as exc:
            raise FrameError(f"odom: {exc}") from None
        transform = self.map_odom.map_odom
        return None if transform is None else compose(transform, pose)

    def localization(self, frame_id: str, stamp_s: float, pose: Pose) -> Correction | None:
        self._check(frame_id, self.planning_frame, "localization pose")
        return self.map_odom.add_localization(stamp_s, pose)

    def into_plan(self, frame_id: str, topic: str) -> Pose:
        """The pose of frame_id in the planning frame (IDENTITY for the planning frame itself)."""
        if frame_id == self.planning_frame:
            return IDENTITY
        if self.localized and frame_id == self.odom_frame:
            if self.map_odom.map_odom is None:
                raise FrameError(f"{topic} is in '{frame_id}': no localisation yet to bring it into "
                                 f"'{self.planning_frame}'")
            return self.map_odom.map_odom
        if not self.localized:
            self._check(frame_id, self.planning_frame, topic)
        raise FrameError(f"{topic} is in frame '{frame_id}', not the planning frame '{self.planning_frame}' or "
                         f"odometry's '{self.odom_frame}' (no tf2 here)")

    def _check(self, frame_id: str, expected: str, topic: str) -> None:
        if frame_id != expected:
            which = "the planning frame" if expected == self.planning_frame else "odometry's frame"
            raise FrameError(f"{topic} is in frame '{frame_id}', not {which} '{expected}' (no tf2 here: publish "
                             f"in '{expected}')")
