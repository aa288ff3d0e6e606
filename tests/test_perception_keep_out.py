"""Polygons cut back from the robot's own footprint: never into it (plus the clearance), the lit
points still covered."""

from __future__ import annotations

import math

import numpy as np
import shapely

from bomp_core.model.problem import Pose
from bomp_core.model.vehicles import BURGER
from bomp_core.geometry.polygons import footprints_at
from bomp_ros.perception.beams import Scan
from bomp_ros.perception.keep_out import robot_keep_out
from bomp_ros.perception.pipeline import ScanObstacles, config_from_values
from sim.scan_scenes import Box, ScanWorld

PERIOD_S = 0.2
CLEARANCE_M = 0.05
FOOTPRINT = np.array(BURGER.footprint)


def zone_at(robot: Pose, clearance_m: float = CLEARANCE_M) -> shapely.Polygon:
    body = shapely.Polygon(footprints_at(FOOTPRINT, np.array([[robot.x, robot.y, robot.theta]]))[0])
    return body.buffer(clearance_m)


def drive(pipeline: ScanObstacles, world: ScanWorld, poses: list[Pose], scans_each: int = 5):
    """Scans from each pose in turn (the robot standing there meanwhile); the last scan's outputs."""
    t = 0.0
    outputs = ()
    for pose in poses:
        for _ in range(scans_each):
            for tick in np.arange(t, t + PERIOD_S + 1e-9, 0.02):
                pipeline.add_odometry(float(tick), pose.x, pose.y, pose.theta)
            outputs = pipeline.process(world.scan(pose, t).scan).outputs
            t += PERIOD_S + 0.02
    return outputs


def test_a_box_beside_the_robot_gives_a_polygon_clear_of_its_footprint_that_covers_the_seen_points() -> None:
    # A box's face 4.5 cm beside the burger's flank: the cover's 4 cm margin reaches within 1 cm.
    robot = Pose(0.0, 0.0, 0.0)
    box = Box((-0.03, 0.09 + 0.045 + 0.1), (0.3, 0.1))
    with ScanWorld([box], seed=3) as world:
        pipeline = ScanObstacles(config_from_values({"odom_history_s": 60.0}))
        unclipped = ScanObstacles(config_from_values({"odom_history_s": 60.0, "footprint_clearance_m": 0.0,
                                                      "footprint": "[[-0.5, -0.01], [-0.49, -0.01], [-0.49, 0.0]]"}))
        seen = world.scan(robot, 0.0)
        for p in (pipeline, unclipped):
            for tick in np.arange(0.0, 0.3, 0.02):
                p.add_odometry(float(tick), 0.0, 0.0, 0.0)
        before = unclipped.process(seen.scan).outputs
        outputs = pipeline.process(seen.scan).outputs
    zone = zone_at(robot)
    assert len(before) == 1 and shapely.Polygon(before[0].polygon).intersects(zone_at(robot, 0.01)), "a cut"
    assert len(outputs) == 1
    polygon = shapely.Polygon(outputs[0].polygon)
    assert polygon.is_valid and shapely.Polygon(outputs[0].polygon).convex_hull.equals_exact(polygon.convex_hull, 1e-9)
    lit = pipeline.tracker.tracks[0].points
    body = zone_at(robot, 0.0)
    nearest_m = float(np.min(shapely.distance(body, shapely.points(lit))))
    assert polygon.distance(body) >= min(CLEARANCE_M, nearest_m) - 0.005, "clear, but where the lidar saw"
    assert not polygon.intersects(zone_at(robot, 0.01))
    points = seen.true_points
    assert len(points) > 20
    assert shapely.intersects_xy(polygon.buffer(0.03), points[:, 0], points[:, 1]).all()
    assert shapely.intersects_xy(polygon, lit[:, 0], lit[:, 1]).all(), "every lit point stays covered"
    assert polygon.area > 0.5 * shapely.Polygon(before[0].polygon).area


def test_the_robot_standing_where_a_held_polygon_assumed_depth_gets_it_cut_back() -> None:
    """A plank seen face on is taken as deep as it is wide; the robot then stands behind it, where
    that depth was assumed. The held polygon is cut back; what the lidar sees stays covered."""
    plank = Box((1.0, 0.0), (0.03, 0.25))
    front, behind = Pose(0.3, 0.0, 0.0), Pose(1.0 + 0.03 + 0.09 + 0.1, 0.0, math.pi / 2)
    with ScanWorld([plank], seed=5) as world:
        pipeline = ScanObstacles(config_from_values({"odom_history_s": 60.0}))
        first = drive(pipeline, world, [front])
        assert len(first) == 1 and shapely.Polygon(first[0].polygon).intersects(zone_at(behind)), "the case needs a cut"
        outputs = drive(pipeline, world, [behind], scans_each=3)
        seen = world.scan(behind, 100.0).true_points
    track = pipeline.tracker.tracks[0]
    assert [o.obstacle_id for o in outputs] == [track.obstacle_id], "the same id, cut back"
    polygon = shapely.Polygon(track.polygon)
    assert shapely.Polygon(first[0].polygon).distance(zone_at(behind, 0.0)) == 0.0, "it held the robot's place"
    assert not polygon.intersects(zone_at(behind))
    assert shapely.intersects_xy(polygon, track.points[:, 0], track.points[:, 1]).all()
    assert shapely.intersects_xy(polygon.buffer(0.03), seen[:, 0], seen[:, 1]).all()


def test_a_cut_keeps_every_lit_point_and_the_most_of_the_polygon() -> None:
    keep_out = robot_keep_out(FOOTPRINT, np.array([[0.0, 0.0, 0.0]]), CLEARANCE_M)
    square = np.array([[-0.3, 0.095], [0.3, 0.095], [0.3, 0.6], [-0.3, 0.6]])  # 5 mm from the footprint
    lit = np.array([[-0.2, 0.2], [0.0, 0.2], [0.2, 0.2]])
    cut = shapely.Polygon(keep_out.cut(square, lit))
    assert not cut.intersects(keep_out.zone)
    assert shapely.intersects_xy(cut, lit[:, 0], lit[:, 1]).all()
    # The best cut is the zone's top edge, y = 0.09 + 0.05 (+ the 1 mm gap).
    assert math.isclose(cut.bounds[1], 0.141, abs_tol=2e-3) and math.isclose(cut.area, 0.6 * (0.6 - 0.141), rel_tol=0.01)
    # One 2.5 cm from the footprint is left as it is: cut only when it comes within 1 cm, so that a
    # robot driving past does not cut it anew on every scan.
    near_enough = square + [0.0, 0.02]
    assert keep_out.cut(near_enough, lit + [0.0, 0.02]) is near_enough
    # A point within the clearance is real: the cut passes just behind it, not through it.
    near = np.vstack([lit, [[0.0, 0.12]]])
    cut = shapely.Polygon(keep_out.cut(square, near))
    assert shapely.intersects_xy(cut, near[:, 0], near[:, 1]).all()
    assert not cut.intersects(keep_out.body)
    # A group whose hull wraps round the robot is split into runs each clear of it.
    wrap = np.array([[-0.3, 0.2], [0.0, 0.2], [0.2, 0.2], [0.2, 0.0], [0.2, -0.2], [-0.3, -0.2]])
    runs = keep_out.clear_runs(wrap, np.arange(len(wrap)))
    assert len(runs) > 1 and np.array_equal(np.concatenate(runs), np.arange(len(wrap)))
    assert not any(shapely.MultiPoint(wrap[r]).convex_hull.intersects(keep_out.body) for r in runs)


def test_points_inside_the_footprint_are_the_robots_own_and_dropped() -> None:
    pipeline = ScanObstacles(config_from_values({"odom_history_s": 60.0}))
    for tick in np.arange(0.0, 0.3, 0.02):
        pipeline.add_odometry(float(tick), 0.0, 0.0, 0.0)
    ranges = np.full(360, np.inf)
    ranges[178:183] = 0.125  # behind the sensor at x = -0.032: x = -0.157, outside the body
    ranges[85:95] = 0.13  # to the left: y = 0.13, outside the body
    ranges[175:178] = 0.06  # inside the body (below range_min: dropped as REP 117 says anyway)
    scan = Scan(0.0, 0.0, 2 * math.pi / 360, 0.0, 0.05, 3.5, ranges)
    found = pipeline.detect(scan)
    inside = found.keep_out.inside_body(found.beams.points)
    assert inside.sum() == 3
    for d in found.detections:
        assert not shapely.Polygon(d.polygon).intersects(found.keep_out.body)


def test_the_keep_out_reaches_where_the_moving_robot_will_be() -> None:
    pipeline = ScanObstacles(config_from_values({"odom_history_s": 60.0, "footprint_lookahead_s": 0.5}))
    for tick in np.arange(0.0, 1.0, 0.02):
        pipeline.add_odometry(float(tick), 0.2 * tick, 0.0, 0.0)  # 0.2 m/s along x
    scan = Scan(0.8, 0.0, 2 * math.pi / 360, 0.0, 0.12, 3.5, np.full(360, np.inf))
    zone = pipeline.keep_out(scan).zone
    # At 0.8 s the front is at 0.16 + 0.04; 0.5 s later 0.1 m farther, and the clearance beyond.
    assert math.isclose(zone.bounds[2], 0.2 * 0.8 + 0.04 + 0.1 + CLEARANCE_M, abs_tol=1e-6)
    still = ScanObstacles(config_from_values({"odom_history_s": 60.0}))
    for tick in np.arange(0.0, 1.0, 0.02):
        still.add_odometry(float(tick), 0.16, 0.0, 0.0)
    assert math.isclose(still.keep_out(scan).zone.bounds[2], 0.16 + 0.04 + CLEARANCE_M, abs_tol=1e-6)
