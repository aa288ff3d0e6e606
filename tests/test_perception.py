"""Scans to obstacles, judged on seeded lidar scenes: coverage, no phantom obstacles, stable ids,
velocities, the map's points dropped."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from bomp_core.geometry.gridmap import OccupancyGrid
from bomp_core.model.problem import Pose
from bomp_ros.world.obstacles import ObstacleStore, to_pieces
from bomp_ros.params import ConfigError
from bomp_ros.perception.beams import Scan, ScanError, SensorMount, beam_points
from bomp_ros.world.localization import compose, inverse
from bomp_ros.world.odometry import OdometryError, PoseHistory
from bomp_ros.perception.clustering import gap_clusters
from bomp_ros.perception.cover import CoverConfig, cover_polygon
from bomp_ros.perception.pipeline import SPECS, ScanObstacles, config_from_values
from bomp_ros.perception.tracker import TrackEvent
from sim.scan_scenes import Box, ScanWorld, random_boxes

PERIOD_S = 0.2  # the LDS-01's 5 Hz


def pipeline_at(robot: Pose, until_s: float = 30.0, **params: object) -> ScanObstacles:
    """A pipeline whose odometry says the robot stood at `robot` from 0 to until_s."""
    pipeline = ScanObstacles(config_from_values({"odom_history_s": 60.0} | params))
    for t in np.arange(0.0, until_s, 0.02):
        pipeline.add_odometry(float(t), robot.x, robot.y, robot.theta)
    return pipeline


def covered(polygons: list[np.ndarray], points: np.ndarray) -> np.ndarray:
    union = shapely.union_all([shapely.Polygon(p) for p in polygons]) if polygons else shapely.Polygon()
    return shapely.intersects_xy(union, points[:, 0], points[:, 1]) if len(points) else np.zeros(0, dtype=bool)


# --- the pieces -------------------------------------------------------------------------------


def test_beams_become_odometry_points_at_their_own_time_with_the_mount() -> None:
    poses = PoseHistory()
    poses.add(0.0, 1.0, 0.0, 0.0)
    poses.add(1.0, 2.0, 0.0, math.pi / 2)
    ranges = np.array([1.0, np.inf, 0.5, -np.inf, np.nan, 0.05])
    # Beam i at angle i * 90 deg, measured at 0.1 * i s.
    scan = Scan(0.0, 0.0, math.pi / 2, 0.1, 0.12, 3.5, ranges)
    points = beam_points(scan, SensorMount(x_m=-0.1), poses)
    np.testing.assert_array_equal(points.beams, [0, 2])
    # Beam 0 at t = 0: robot (1, 0, 0), sensor at (0.9, 0), 1 m along +x.
    np.testing.assert_allclose(points.points[0], [1.9, 0.0], atol=1e-12)
    # Beam 2 at t = 0.2: robot (1.2, 0, 0.1 pi), sensor 0.1 m behind it, beam at 0.1 pi + pi.
    heading = 0.1 * math.pi
    sensor = np.array([1.2 - 0.1 * math.cos(heading), -0.1 * math.sin(heading)])
    np.testing.assert_allclose(points.points[1], sensor + 0.5 * np.array([math.cos(heading + math.pi),
                                                                          math.sin(heading + math.pi)]), atol=1e-12)
    with pytest.raises(OdometryError, match="no odometry"):
        beam_points(Scan(0.95, 0.0, math.pi / 2, 0.1, 0.12, 3.5, ranges), SensorMount(), poses)
    with pytest.raises(ScanError, match="angle_increment"):
        Scan(0.0, 0.0, 0.0, 0.0, 0.12, 3.5, ranges)


def test_gap_clusters_split_by_distance_and_join_across_angle_zero() -> None:
    angles = np.radians(np.arange(360))
    ranges = np.full(360, np.inf)
    ranges[350:] = ranges[:10] = 1.0  # one object across angle 0
    ranges[90:100] = 2.0
    ranges[100:110] = 1.0  # a step of 1 m: another object
    valid = np.isfinite(ranges)
    points = np.column_stack([np.cos(angles), np.sin(angles)])[valid] * ranges[valid, None]
    groups = gap_clusters(points, ranges[valid], 0.1, 0.00628, wraps=True, min_points=2)
    sizes = sorted(len(g) for g in groups)
    assert sizes == [10, 10, 20]
    assert len(gap_clusters(points, ranges[valid], 0.1, 0.00628, wraps=False)) == 4


def test_the_cover_of_a_lit_face_covers_the_box_behind_it() -> None:
    """A 0.3 m square box seen face on: the lit face, thickened by its width, covers the whole box."""
    box = Box((1.5, 0.0), (0.15, 0.15))
    with ScanWorld([box], seed=1) as world:
        seen = world.scan(Pose(0.0, 0.0, 0.0), 0.0)
    pipeline = pipeline_at(Pose(0.0, 0.0, 0.0), noise_margin_m=0.03)
    found = pipeline.detect(seen.scan)
    assert len(found.detections) == 1
    polygon = shapely.Polygon(found.detections[0].polygon)
    assert polygon.buffer(1e-9).covers(box.polygon())
    assert polygon.area < 2.5 * box.polygon().area, "covering, not swallowing the room"
    assert shapely.Polygon(found.detections[0].polygon).exterior.is_ccw
    single = cover_polygon(np.array([[1.0, 0.0]]), np.array([[0.0, 0.0]]), CoverConfig())
    assert shapely.Polygon(single).area > 0
    # A sliver along the line of sight (a wall seen end on), thinner than the simplification.
    sliver = np.array([[1.0, 0.0], [1.2, 0.001], [1.4, 0.0025]])
    polygon = shapely.Polygon(cover_polygon(sliver, np.zeros((3, 2)), CoverConfig()))
    assert polygon.area > 0 and polygon.covers(shapely.MultiPoint(sliver))


# --- seeded scenes ----------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [1, 2, 3, 4, 5])
def test_polygons_cover_every_seen_point_and_noise_makes_no_obstacle(seed: int) -> None:
    boxes = random_boxes(seed, 5)
    robot = Pose(0.0, 0.0, 0.7 * seed)
    pipeline = pipeline_at(robot)
    with ScanWorld(boxes, seed=seed) as world:
        for k in range(10):
            seen = world.scan(robot, k * PERIOD_S)
            result = pipeline.process(seen.scan)
            polygons = [t.polygon for t in pipeline.tracker.tracks]
            inside = covered(polygons, seen.true_points)
            assert inside.all(), f"scan {k}: {np.count_nonzero(~inside)} seen points outside every polygon"
            # One obstacle per box the lidar sees with enough points, never one more.
            visible = {b for b in set(seen.hit_box.tolist()) if np.count_nonzero(seen.hit_box == b) >= 2}
            assert len(result.found.detections) == len(visible)
            assert len(pipeline.tracker.tracks) == len(visible)
    assert len(visible) >= 2, "the scene shows several boxes"


def test_an_empty_world_and_far_walls_give_no_obstacle() -> None:
    pipeline = pipeline_at(Pose(0.0, 0.0, 0.0))
    with ScanWorld([Box((5.0, 0.0), (0.1, 3.0))], seed=9) as world:  # beyond the LDS-01's 3.5 m
        for k in range(20):
            assert pipeline.process(world.scan(Pose(0.0, 0.0, 0.0), k * PERIOD_S).scan).outputs == ()


def test_ids_stay_stable_over_50_noisy_scans_of_a_still_scene() -> None:
    boxes = random_boxes(11, 6)
    robot = Pose(0.1, -0.1, 0.4)
    pipeline = pipeline_at(robot)
    events: list[TrackEvent] = []
    with ScanWorld(boxes, seed=11) as world:
        first = pipeline.process(world.scan(robot, 0.0).scan)
        ids = {o.obstacle_id for o in first.outputs}
        assert len(ids) >= 3 and all(o.event == TrackEvent.NEW for o in first.outputs)
        for k in range(1, 51):
            result = pipeline.process(world.scan(robot, k * PERIOD_S).scan)
            assert {o.obstacle_id for o in result.outputs} == ids, f"scan {k}"
            events += [o.event for o in result.outputs]
    assert TrackEvent.NEW not in events and TrackEvent.DELETED not in events
    # Noise alone rarely changes a polygon: most scans republish it unchanged.
    assert events.count(TrackEvent.HELD) > 0.8 * len(events)
    for track in pipeline.tracker.tracks:
        assert np.hypot(*track.estimate.velocity) < 0.03, "a still object is estimated still"


@pytest.mark.parametrize(("speed_mps", "heading_rad"), [(0.3, math.pi / 2), (0.5, math.pi / 2 + 0.3), (0.2, -2.0)])
def test_a_crossing_box_gets_its_velocity_within_20_percent(speed_mps: float, heading_rad: float) -> None:
    start = np.array([1.5, 0.0]) - 1.2 * np.array([math.cos(heading_rad), math.sin(heading_rad)])
    velocity = speed_mps * np.array([math.cos(heading_rad), math.sin(heading_rad)])
    robot = Pose(0.0, 0.0, 0.0)
    pipeline = pipeline_at(robot)
    ids, estimates = set(), []
    with ScanWorld([Box(tuple(start), (0.15, 0.15))], seed=21) as world:
        steps = round(2.4 / speed_mps / PERIOD_S)
        for k in range(steps):
            t = k * PERIOD_S
            world.move(0, tuple(start + velocity * t))
            result = pipeline.process(world.scan(robot, t).scan)
            ids |= {o.obstacle_id for o in result.outputs if o.event != TrackEvent.DELETED}
            if k >= 10:
                estimates.append(result.outputs[0].velocity_mps)
    assert len(ids) == 1, "one id while it crosses"
    errors = np.linalg.norm(np.array(estimates) - velocity, axis=1) / speed_mps
    assert errors.max() <= 0.2, errors


def test_an_id_that_vanishes_is_deleted_after_max_misses() -> None:
    robot = Pose(0.0, 0.0, 0.0)
    pipeline = pipeline_at(robot, max_misses=3)
    with ScanWorld([Box((1.0, 0.5), (0.1, 0.1))], seed=5) as world:
        (new,) = pipeline.process(world.scan(robot, 0.0).scan).outputs
        world.move(0, (20.0, 20.0))  # gone
        outputs = [pipeline.process(world.scan(robot, k * PERIOD_S).scan).outputs for k in range(1, 6)]
    assert outputs[:3] == [(), (), ()]
    (deleted,) = outputs[3]
    assert deleted.obstacle_id == new.obstacle_id and deleted.event == TrackEvent.DELETED
    assert deleted.polygon.shape == (0, 2) and outputs[4] == ()


def room_grid(resolution_m: float = 0.05) -> OccupancyGrid:
    """A 4 m x 4 m room from (-2, -2), walls one cell thick."""
    n = round(4.0 / resolution_m)
    data = np.zeros((n, n), dtype=np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    return OccupancyGrid(data, resolution_m, -2.0, -2.0)


def test_map_points_are_dropped_and_what_the_map_lacks_is_kept() -> None:
    r = 0.05
    walls = [Box((0.0, -2.0 + r / 2), (2.0, r / 2)), Box((0.0, 2.0 - r / 2), (2.0, r / 2)),
             Box((-2.0 + r / 2, 0.0), (r / 2, 2.0)), Box((2.0 - r / 2, 0.0), (r / 2, 2.0))]
    chair = Box((0.8, 0.6), (0.2, 0.2), 0.3)  # placed after mapping
    robot = Pose(-0.5, -0.3, 0.2)
    with ScanWorld(walls + [chair], seed=13) as world:
        scans = [world.scan(robot, k * PERIOD_S) for k in range(20)]
    unmapped = pipeline_at(robot).detect(scans[0].scan)
    assert len(unmapped.detections) >= 2, "without the map the walls are obstacles too"
    pipeline = pipeline_at(robot)
    pipeline.set_map(room_grid(r))
    for seen in scans:
        result = pipeline.process(seen.scan)
        found = result.found
        on_wall = seen.hit_box < 4
        assert on_wall.sum() > 200
        np.testing.assert_array_equal(found.on_map, on_wall), "exactly the walls' points are the map's"
        assert len(found.detections) == 1, "the chair, and no wall again"
    chair_points = scans[-1].true_points[scans[-1].hit_box == 4]
    assert covered([t.polygon for t in pipeline.tracker.tracks], chair_points).all()


def test_a_map_in_the_map_frame_is_placed_by_the_localisation_pose() -> None:
    """Odometry in odom, the map and the localisation pose in map: the walls are the map's once the
    robot is localised, and only then."""
    r = 0.05
    walls = [Box((0.0, -2.0 + r / 2), (2.0, r / 2)), Box((0.0, 2.0 - r / 2), (2.0, r / 2)),
             Box((-2.0 + r / 2, 0.0), (r / 2, 2.0)), Box((2.0 - r / 2, 0.0), (r / 2, 2.0))]
    robot = Pose(-0.5, -0.3, 0.2)  # in map
    map_odom = Pose(0.4, -0.2, 0.5)
    in_odom = compose(inverse(map_odom), robot)
    with ScanWorld(walls, seed=13) as world:
        seen = world.scan(robot, 1.0)
    pipeline = pipeline_at(in_odom, localization_pose_topic="amcl_pose")
    pipeline.set_map(room_grid(r))
    assert not pipeline.detect(seen.scan).on_map.any(), "not localised: the map cannot be placed"
    assert pipeline.add_localization(0.9, robot) is not None
    found = pipeline.detect(seen.scan)
    np.testing.assert_array_equal(found.on_map, seen.hit_box < 4)
    assert found.detections == ()


# --- parameters -------------------------------------------------------------------------------


def test_every_parameter_is_described_with_a_range_and_checked() -> None:
    for spec in SPECS:
        assert spec.description
        if isinstance(spec.default, (int, float)) and not isinstance(spec.default, bool):
            assert spec.min_value <= spec.default <= spec.max_value, spec.name
    defaults = config_from_values({})
    assert (defaults.sensor_x_m, defaults.max_range_m, defaults.frame_id) == (-0.032, 3.5, "odom")
    with pytest.raises(ConfigError, match="noise_margin_m"):
        config_from_values({"noise_margin_m": 2.0})
    with pytest.raises(ConfigError, match="max_misses"):
        config_from_values({"max_misses": 1.5})
    with pytest.raises(ConfigError, match="min_depth_m"):
        config_from_values({"min_depth_m": 1.0, "max_depth_m": 0.2})
    with pytest.raises(ConfigError, match="unknown"):
        config_from_values({"scan_topic": "x"})


def test_a_driving_robot_keeps_ids_and_covers_what_it_sees() -> None:
    """The robot drives 1 m at 0.2 m/s past still boxes, its pose known only from odometry."""
    boxes = [Box((1.0, 0.8), (0.15, 0.2), 0.4), Box((1.6, -0.7), (0.2, 0.1)), Box((2.4, 0.3), (0.1, 0.1))]
    pipeline = ScanObstacles(config_from_values({"odom_history_s": 60.0}))
    for t in np.arange(0.0, 6.0, 0.02):
        pipeline.add_odometry(float(t), 0.2 * t, 0.05 * math.sin(t), 0.1 * math.sin(t))
    ids = None
    with ScanWorld(boxes, seed=17) as world:
        for k in range(25):
            t = k * PERIOD_S
            seen = world.scan(Pose(0.2 * t, 0.05 * math.sin(t), 0.1 * math.sin(t)), t)
            result = pipeline.process(seen.scan)
            ids = ids or {o.obstacle_id for o in result.outputs}
            assert {o.obstacle_id for o in result.outputs} == ids, f"scan {k}"
            assert covered([t.polygon for t in pipeline.tracker.tracks], seen.true_points).all(), f"scan {k}"
    assert len(ids) == 3
    for track in pipeline.tracker.tracks:
        assert np.hypot(*track.estimate.velocity) < 0.1, "boxes the robot drives past stay (nearly) still"


def test_published_polygons_are_convex_as_the_planner_reads_them() -> None:
    """Point32 carries float32: each polygon, read back so, is one convex piece for the obstacle store."""
    boxes = random_boxes(23, 6)
    robot = Pose(0.0, 0.0, 0.0)
    pipeline = pipeline_at(robot)
    store = ObstacleStore()
    with ScanWorld(boxes, seed=23) as world:
        for k in range(30):
            for output in pipeline.process(world.scan(robot, k * PERIOD_S).scan).outputs:
                wire = output.polygon.astype(np.float32).astype(float)
                np.testing.assert_array_equal(wire, output.polygon)
                if len(wire):
                    pieces, note = to_pieces(wire, f"obstacle id {output.obstacle_id}")
                    assert len(pieces) == 1 and note == "", note
                store.update(output.obstacle_id, wire, k * PERIOD_S)
    assert store.rejected_count == 0 and len(store) >= 3


def test_a_still_box_driven_past_keeps_what_every_view_saw_and_changes_seldom() -> None:
    """The robot drives past still boxes: each polygon holds every point the lidar saw of its box
    from every viewpoint so far, and changes only when a reading falls outside it."""
    boxes = [Box((1.0, 0.5), (0.15, 0.2), 0.4), Box((1.6, -0.6), (0.2, 0.1))]
    pipeline = ScanObstacles(config_from_values({"odom_history_s": 60.0}))
    for t in np.arange(0.0, 12.0, 0.02):
        pipeline.add_odometry(float(t), 0.2 * t, 0.0, 0.0)
    seen: dict[int, list[np.ndarray]] = {}
    changes = scans = 0
    with ScanWorld(boxes, seed=29) as world:
        for k in range(50):
            t = k * PERIOD_S
            result = pipeline.process(world.scan(Pose(0.2 * t, 0.0, 0.0), t).scan)
            changes += sum(o.event is TrackEvent.MOVED for o in result.outputs)
            scans += len(result.outputs)
            for track in pipeline.tracker.tracks:
                seen.setdefault(track.obstacle_id, []).append(track.points)
                everything = np.vstack(seen[track.obstacle_id])
                assert covered([track.polygon], everything).all(), f"scan {k}, id {track.obstacle_id}"
    assert len(seen) == 2
    assert changes < 0.3 * scans, f"{changes} changes in {scans} polygons published"
