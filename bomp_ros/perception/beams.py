"""Beams to points: a scan's valid ranges as points in the odometry frame at each beam's time.

A LaserScan's beam i points at angle_min + i·angle_increment in the sensor frame (REP 103,
counter-clockwise) and was measured at stamp + i·time_increment. The robot moves meanwhile (a
TurtleBot3's LDS turns in 0.2 s), so each beam gets the odometry pose at its own time, interpolated
between odometry samples (`bomp_ros.world.odometry.PoseHistory`), and the sensor's planar mount on
base_footprint (`SensorMount`, no tf2).
Valid ranges are finite and within [range_min, range_max] (REP 117: -inf too close, +inf no return,
NaN invalid; drivers that write 0 for no return are caught by range_min).

ROS-free: times are seconds of the node clock.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bomp_ros.world.odometry import PoseHistory


class ScanError(ValueError):
    """A scan or pose the pipeline cannot use; the message names the field."""


@dataclass(frozen=True, eq=False)
class Scan:
    """The parts of a sensor_msgs/LaserScan the pipeline reads."""

    stamp_s: float
    angle_min_rad: float
    angle_increment_rad: float
    time_increment_s: float
    range_min_m: float
    range_max_m: float
    ranges_m: np.ndarray

    def __post_init__(self) -> None:
        for name in ("stamp_s", "angle_min_rad", "angle_increment_rad", "time_increment_s", "range_min_m",
                     "range_max_m"):
            if not math.isfinite(getattr(self, name)):
                raise ScanError(f"scan {name} must be finite, got {getattr(self, name)}")
        if self.angle_increment_rad == 0.0:
            raise ScanError("scan angle_increment_rad must not be 0")
        if not 0.0 <= self.range_min_m < self.range_max_m:
            raise ScanError(f"scan needs 0 <= range_min < range_max, got {self.range_min_m}, {self.range_max_m}")
        if self.ranges_m.ndim != 1 or len(self.ranges_m) == 0:
            raise ScanError(f"scan ranges must be a non-empty list, got shape {self.ranges_m.shape}")

    @property
    def beam_count(self) -> int:
        return len(self.ranges_m)

    @property
    def end_s(self) -> float:
        """Time of the last beam."""
        return self.stamp_s + max(0.0, self.time_increment_s) * (self.beam_count - 1)

    @property
    def full_circle(self) -> bool:
        """The last beam is the first one's neighbour (a 360° scanner)."""
        return abs(self.angle_increment_rad) * self.beam_count >= 2 * math.pi - 1e-6

    def valid(self, max_range_m: float = math.inf) -> np.ndarray:
        r = self.ranges_m
        with np.errstate(invalid="ignore"):
            return np.isfinite(r) & (r >= self.range_min_m) & (r <= min(self.range_max_m, max_range_m))


@dataclass(frozen=True)
class SensorMount:
    """The scanner's frame in base_footprint: position and yaw (the burger's base_scan by default)."""

    x_m: float = -0.032
    y_m: float = 0.0
    yaw_rad: float = 0.0


@dataclass(frozen=True, eq=False)
class BeamPoints:
    """The valid beams of one scan, in the odometry frame: hit points, sensor positions, ranges."""

    points: np.ndarray  # (n, 2)
    origins: np.ndarray  # (n, 2): where base_scan was when the beam was measured
    ranges_m: np.ndarray  # (n,)
    beams: np.ndarray  # (n,) beam indices, increasing

    def __len__(self) -> int:
        return len(self.ranges_m)

    def subset(self, keep: np.ndarray) -> BeamPoints:
        return BeamPoints(self.points[keep], self.origins[keep], self.ranges_m[keep], self.beams[keep])


def beam_points(scan: Scan, mount: SensorMount, poses: PoseHistory, max_range_m: float = math.inf) -> BeamPoints:
    """Valid beams of `scan` as odometry-frame points; OdometryError if odometry does not cover the scan."""
    beams = np.flatnonzero(scan.valid(max_range_m))
    ranges = scan.ranges_m[beams].astype(float)
    times = scan.stamp_s + max(0.0, scan.time_increment_s) * beams
    if not len(beams):
        return BeamPoints(np.empty((0, 2)), np.empty((0, 2)), ranges, beams)
    robot = poses.at(times)
    c, s = np.cos(robot[:, 2]), np.sin(robot[:, 2])
    origins = robot[:, :2] + np.column_stack([c * mount.x_m - s * mount.y_m, s * mount.x_m + c * mount.y_m])
    angles = robot[:, 2] + mount.yaw_rad + scan.angle_min_rad + scan.angle_increment_rad * beams
    points = origins + ranges[:, None] * np.column_stack([np.cos(angles), np.sin(angles)])
    return BeamPoints(points, origins, ranges, beams)
