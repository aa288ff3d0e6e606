"""Scans to tracked obstacles in one call a scan, and the parameters of every step.

    pipeline = ScanObstacles(config_from_values({}))   # TurtleBot3 (burger, LDS-01) defaults
    pipeline.add_odometry(t_s, x_m, y_m, theta_rad)    # every odometry message
    result = pipeline.process(scan)                    # once odometry covers the scan

`ScanObstaclesConfig`'s fields declared with `parameter` are the node's ROS parameters: default,
description and range written once, there (as `bomp_ros.params.NodeConfig` does for the planner).

ROS-free.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from bomp_core.geometry.gridmap import OccupancyGrid
from bomp_core.model.problem import Pose
from bomp_core.model.vehicles import PRESETS
from bomp_ros.params import ConfigError, ParamSpec, checked_values, parameter, parse_footprint, specs_of
from bomp_ros.perception.beams import BeamPoints, Scan, SensorMount, beam_points
from bomp_ros.world.localization import Correction, MapOdom, transform_points
from bomp_ros.perception.clustering import gap_clusters, merge_close, split_large
from bomp_ros.perception.cover import CoverConfig, cover_polygon
from bomp_ros.perception.keep_out import KeepOut, clear_of, robot_keep_out
from bomp_ros.world.cv_filter import CvFilterConfig
from bomp_ros.perception.map_filter import MapFilter
from bomp_ros.perception.tracker import Detection, Tracker, TrackerConfig, TrackOutput

INT64_MAX = 2**63 - 1
KEEP_OUT_POSES = 3  # the footprint at the scan's first, middle and last beam (and as many ahead)
VELOCITY_BASE_S = 0.1  # the robot's velocity for the lookahead: over this much odometry before the scan's end


@dataclass(frozen=True)
class ScanObstaclesConfig:
    frame_id: str = parameter("odom", "Odometry frame: points, polygons and the map are in it (REP 105; no tf2).")
    sensor_x_m: float = parameter(-0.032, "Scanner frame (the scan's frame_id) in base_footprint: x, m (burger "
                               "base_scan; waffle_pi -0.064).", -2.0, 2.0)
    sensor_y_m: float = parameter(0.0, "Scanner frame in base_footprint: y, m.", -2.0, 2.0)
    sensor_yaw_rad: float = parameter(0.0, "Scanner frame in base_footprint: yaw, rad.", -math.pi, math.pi)
    max_range_m: float = parameter(3.5, "Readings farther than this are ignored (LDS-01: 3.5; LDS-02: 8).", 0.1, 100.0)
    odom_history_s: float = parameter(2.0, "Odometry kept for interpolating the pose at each beam's time, s.",
                                   0.2, 60.0)
    map_tolerance_m: float = parameter(0.1, "Points within this of an occupied map cell are the map's and "
                                    "dropped (lidar noise plus odometry drift against the map), m.", 0.0, 1.0)
    map_occupied_threshold: int = parameter(65, "Map cells with occupancy >= this (0..100) are occupied.", 1, 100)
    cluster_gap_m: float = parameter(0.1, "Neighbouring points closer than cluster_gap_m + cluster_gap_ratio * "
                                  "range are one object, m.", 0.01, 2.0)
    cluster_gap_ratio: float = parameter(0.00628, "Range-proportional part of the cluster gap.", 0.0, 0.5)
    merge_gap_m: float = parameter(0.2, "Groups whose points come closer than this are one object (a face seen "
                                "at a grazing angle); a burger does not pass such a gap once both sides have "
                                "their margins, m.", 0.0, 2.0)
    max_object_m: float = parameter(1.0, "Groups wider than this are split where they bend (a wall's corner), m.",
                                 0.1, 100.0)
    split_tolerance_m: float = parameter(0.05, "A group is straight (not split) when no point lies farther than "
                                      "this from its end-to-end chord, m.", 0.005, 1.0)
    min_cluster_points: int = parameter(2, "Groups of fewer points are dropped as noise.", 1, 1000)
    noise_margin_m: float = parameter(0.03, "Each polygon is grown by this for range noise (3 sigma of the "
                                   "LDS-01's 0.01 m), m.", 0.0, 0.5)
    min_depth_m: float = parameter(0.1, "Least depth assumed behind an object's lit side, m.", 0.0, 5.0)
    max_depth_m: float = parameter(0.5, "Largest depth assumed behind an object's lit side (the object is "
                                "assumed as deep as it is wide, within these bounds), m.", 0.0, 5.0)
    simplify_m: float = parameter(0.01, "Polygon simplification tolerance (given back as margin), m.", 0.0, 0.2)
    association_gate_m: float = parameter(0.5, "Largest distance between a track's predicted position and a "
                                       "detection matched to it, m.", 0.01, 10.0)
    max_misses: int = parameter(5, "Scans in a row without a detection after which an id is deleted (empty "
                             "polygon).", 1, 1000)
    hold_tolerance_m: float = parameter(0.05, "An id's polygon is republished unchanged while it still holds the "
                                     "lit points and is within this of the new one, or grown to hold them "
                                     "while that is within this of the new one, m.", 0.0, 0.5)
    position_std_m: float = parameter(0.04, "Velocity filter: noise of a detection's centroid (the mean of "
                                      "its lit points, which shifts with the beams that hit and the faces "
                                      "that show), m.", 0.001, 1.0)
    accel_std_mps2: float = parameter(0.3, "Velocity filter: white-noise acceleration of objects, m/s^2.",
                                   0.001, 20.0)
    gate_sigma: float = parameter(4.0, "Velocity filter: centroids farther than this many standard deviations "
                               "from the prediction are outliers.", 1.0, 100.0)
    max_rejections: int = parameter(3, "Velocity filter: outliers in a row after which it restarts.", 1, 100)
    first_id: int = parameter(1000, "Id of the first obstacle; later ones count up (keep clear of other "
                           "publishers' ids on obstacles).", 1, INT64_MAX)
    publish_markers: bool = parameter(True, "Publish scan_obstacles/markers (polygons, ids, velocities).")
    robot_model: str = parameter("burger", "Robot whose footprint no polygon may reach into (as the planner's "
                                 f"robot_model); one of: {', '.join(sorted(PRESETS))}.")
    footprint: str = parameter("", "Body-frame footprint '[[x, y], ...]' (as the planner's footprint); empty "
                               "keeps robot_model's.")
    footprint_clearance_m: float = parameter(0.05, "Polygons are cut back to this far from the robot's footprint "
                                             "over the scan (but never past a lit point), m.", 0.0, 1.0)
    footprint_lookahead_s: float = parameter(0.5, "The footprint kept clear covers where the robot will be this "
                                             "long after the scan at its present speed (the planner stops or "
                                             "replans there, after the scan's latency), s.", 0.0, 5.0)
    localization_pose_topic: str = parameter("", "geometry_msgs/PoseWithCovarianceStamped topic of the robot's "
                                             "pose in map_frame_id (e.g. amcl_pose): `map` is then taken in "
                                             "map_frame_id and scan points are placed in it by map -> odom, "
                                             "composed from that pose and odometry at its stamp. Empty: `map` "
                                             "must be in frame_id.")
    map_frame_id: str = parameter("map", "Frame of `map` and of the localisation pose when "
                                  "localization_pose_topic is set.")

    def __post_init__(self) -> None:
        if self.min_depth_m > self.max_depth_m:
            raise ConfigError(f"min_depth_m: {self.min_depth_m} exceeds max_depth_m {self.max_depth_m}")
        if self.noise_margin_m + self.simplify_m <= 0:
            raise ConfigError("noise_margin_m: noise_margin_m + simplify_m must be positive")
        if self.robot_model not in PRESETS:
            raise ConfigError(f"robot_model: unknown {self.robot_model!r}; known: {', '.join(sorted(PRESETS))}")
        parse_footprint(self.footprint)  # a ConfigError naming footprint
        for name in ("frame_id", "map_frame_id"):
            frame = getattr(self, name)
            if not frame or frame.startswith("/"):
                raise ConfigError(f"{name}: must be a frame name without a leading '/', got {frame!r}")

    @property
    def mount(self) -> SensorMount:
        return SensorMount(self.sensor_x_m, self.sensor_y_m, self.sensor_yaw_rad)

    @property
    def footprint_m(self) -> np.ndarray:
        """The robot's body-frame footprint (n, 2)."""
        return np.array(parse_footprint(self.footprint) or PRESETS[self.robot_model].footprint, dtype=float)

    @property
    def cover(self) -> CoverConfig:
        return CoverConfig(self.noise_margin_m, self.min_depth_m, self.max_depth_m, self.simplify_m)

    @property
    def tracker(self) -> TrackerConfig:
        cv = CvFilterConfig(position_std_m=self.position_std_m, accel_std_mps2=self.accel_std_mps2,
                            gate_sigma=self.gate_sigma, max_rejections=self.max_rejections)
        return TrackerConfig(self.association_gate_m, self.max_misses, self.hold_tolerance_m, self.first_id, cv,
                             margin_m=self.noise_margin_m + self.simplify_m)


SPECS: tuple[ParamSpec, ...] = specs_of(ScanObstaclesConfig)
SPEC_BY_NAME = {s.name: s for s in SPECS}


def config_from_values(values: Mapping[str, Any]) -> ScanObstaclesConfig:
    """Check parameter values (missing ones take their defaults) and build the config."""
    return ScanObstaclesConfig(**checked_values(SPEC_BY_NAME, values))


@dataclass(frozen=True, eq=False)
class ScanDetections:
    """One scan's valid points, which of them are the map's, and the objects in the rest."""

    beams: BeamPoints
    on_map: np.ndarray  # (n,) bool
    detections: tuple[Detection, ...]
    keep_out: KeepOut


@dataclass(frozen=True, eq=False)
class ScanResult:
    stamp_s: float
    found: ScanDetections
    outputs: tuple[TrackOutput, ...]


class ScanObstacles:
    def __init__(self, config: ScanObstaclesConfig = ScanObstaclesConfig()) -> None:
        self.config = config
        self.map_odom = MapOdom(config.odom_history_s)
        self.poses = self.map_odom.odometry
        self.tracker = Tracker(config.tracker)
        self.map_filter: MapFilter | None = None
        self._footprint = config.footprint_m

    def set_map(self, grid: OccupancyGrid | None) -> None:
        c = self.config
        self.map_filter = None if grid is None else MapFilter(grid, c.map_tolerance_m, c.map_occupied_threshold)

    def add_odometry(self, t_s: float, x_m: float, y_m: float, theta_rad: float) -> None:
        self.map_odom.add_odometry(t_s, Pose(x_m, y_m, theta_rad))

    def add_localization(self, t_s: float, pose: Pose) -> Correction | None:
        """The robot's pose in map_frame_id (localization_pose_topic): where the map's points are."""
        return self.map_odom.add_localization(t_s, pose)

    def _on_map(self, points: np.ndarray) -> np.ndarray:
        """Which points lie on the map's occupied cells; none while the map cannot be placed (no map,
        or a map in map_frame_id before the first localisation pose)."""
        none = np.zeros(len(points), dtype=bool)
        if self.map_filter is None or not len(points):
            return none
        if not self.config.localization_pose_topic:
            return self.map_filter.on_map(points)
        if self.map_odom.map_odom is None:
            return none
        return self.map_filter.on_map(np.array(transform_points(self.map_odom.map_odom, points.tolist())))

    def ready(self, scan: Scan) -> bool:
        """Odometry covers every beam's time."""
        return self.poses.covers(scan.stamp_s, scan.end_s)

    def keep_out(self, scan: Scan) -> KeepOut:
        """The robot's footprint over the scan's time and the lookahead after it, and the clearance
        round it."""
        c = self.config
        poses = self.poses.at(np.linspace(scan.stamp_s, scan.end_s, KEEP_OUT_POSES))
        if c.footprint_lookahead_s > 0:
            before_s = max(self.poses.span_s[0], scan.end_s - VELOCITY_BASE_S)
            if before_s < scan.end_s:
                before, end = self.poses.at(np.array([before_s, scan.end_s]))
                rate = (end - before) / (scan.end_s - before_s)
                ahead = np.linspace(0.0, c.footprint_lookahead_s, KEEP_OUT_POSES)[1:]
                poses = np.vstack([poses, end + ahead[:, None] * rate])
        return robot_keep_out(self._footprint, poses, c.footprint_clearance_m)

    def detect(self, scan: Scan) -> ScanDetections:
        c = self.config
        keep_out = self.keep_out(scan)
        beams = beam_points(scan, c.mount, self.poses, c.max_range_m)
        on_map = self._on_map(beams.points)
        rest = beams.subset(~on_map & ~keep_out.inside_body(beams.points))
        groups = gap_clusters(rest.points, rest.ranges_m, c.cluster_gap_m, c.cluster_gap_ratio, wraps=scan.full_circle)
        groups = merge_close(rest.points, groups, c.merge_gap_m)
        pieces = [run for g in groups if len(g) >= c.min_cluster_points
                  for piece in split_large(rest.points, g, c.max_object_m, c.split_tolerance_m)
                  for run in keep_out.clear_runs(rest.points, piece)]
        covers = [(g, self._cover(rest, g, keep_out)) for g in pieces]
        detections = tuple(Detection(rest.points[g].mean(axis=0), polygon, rest.points[g])
                           for g, polygon in covers if len(polygon))
        return ScanDetections(beams, on_map, detections, keep_out)

    def _cover(self, beams: BeamPoints, group: np.ndarray, keep_out: KeepOut) -> np.ndarray:
        """The group's cover, cut back from the keep-out ((0, 2) in the rare case no cut keeps the
        lit points: the group is then left out this scan)."""
        polygon = cover_polygon(beams.points[group], beams.origins[group], self.config.cover)
        return clear_of(keep_out, polygon, beams.points[group])

    def process(self, scan: Scan) -> ScanResult:
        found = self.detect(scan)
        return ScanResult(scan.stamp_s, found, self.tracker.step(scan.stamp_s, list(found.detections), found.keep_out))
