"""The simulated lidar's geometry: ranges at the right beam indices, in base_scan as turtlebot3_gazebo has it."""

from __future__ import annotations

import math

import numpy as np
import pybullet
import pytest
import shapely
from pybullet_utils.bullet_client import BulletClient

from bomp_core.model.problem import Pose
from bomp_core.model.vehicles import BURGER
from sim.lidar import LIDARS, Lidar, LidarModel, lidar_spec
from sim.turtlebot import TurtleBotSim

LDS_01 = LIDARS[LidarModel.LDS_01]


def box_body(client: BulletClient, center: tuple[float, float], half: tuple[float, float], yaw: float = 0.0,
             height_m: float = 0.4) -> int:
    shape = client.createCollisionShape(pybullet.GEOM_BOX, halfExtents=(*half, height_m / 2))
    return client.createMultiBody(baseMass=0, baseCollisionShapeIndex=shape, basePosition=(*center, height_m / 2),
                                  baseOrientation=client.getQuaternionFromEuler((0, 0, yaw)))


def box_polygon(center: tuple[float, float], half: tuple[float, float], yaw: float = 0.0) -> shapely.Polygon:
    hx, hy = half
    corners = np.array([(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)])
    c, s = math.cos(yaw), math.sin(yaw)
    return shapely.Polygon(corners @ np.array([[c, s], [-s, c]]) + np.asarray(center))


def expected_ranges(origin_xy: np.ndarray, heading: float, polygon: shapely.Polygon, reach_m: float) -> np.ndarray:
    """Distance along each LDS-01 beam (angle i · 1° from the heading) to the polygon's boundary."""
    out = np.full(LDS_01.beam_count, np.inf)
    for i, angle in enumerate(LDS_01.angles_rad):
        d = np.array([math.cos(heading + angle), math.sin(heading + angle)])
        ray = shapely.LineString([origin_xy, origin_xy + reach_m * d])
        hit = ray.intersection(polygon.exterior)
        if not hit.is_empty:
            out[i] = min(shapely.Point(origin_xy).distance(shapely.Point(p)) for p in shapely.get_coordinates(hit))
    return out


@pytest.fixture
def world():
    client = BulletClient(connection_mode=pybullet.DIRECT)
    yield client
    client.disconnect()


def base_link_pose(client: BulletClient, x: float, y: float, yaw: float) -> tuple[tuple, tuple]:
    return (x, y, 0.010), client.getQuaternionFromEuler((0, 0, yaw))


def test_the_burger_lidar_is_turtlebot3_gazebos() -> None:
    assert LDS_01.offset_m == (-0.032, 0.0, 0.171) and LDS_01.frame_id == "base_scan"
    assert LDS_01.beam_count == 360 and LDS_01.angle_min_rad == 0.0
    assert LDS_01.angle_increment_rad == pytest.approx(math.pi / 180)
    assert LDS_01.angle_max_rad == pytest.approx(2 * math.pi - math.pi / 180)
    assert (LDS_01.range_min_m, LDS_01.range_max_m, LDS_01.rate_hz, LDS_01.noise_std_m) == (0.12, 3.5, 5.0, 0.01)
    lds02 = lidar_spec("LDS-02")
    assert (lds02.range_min_m, lds02.range_max_m) == (0.16, 8.0)
    with pytest.raises(ValueError, match="LDS-01"):
        lidar_spec("hokuyo")


def test_a_box_gives_its_ranges_at_its_beam_indices(world: BulletClient) -> None:
    # A box 1 m ahead and to the left of a robot turned by 0.3 rad; base_scan is 3.2 cm behind
    # base_link, so the ranges are measured from there.
    center, half, yaw = (1.0, 0.5), (0.15, 0.25), 0.2
    box_body(world, center, half, yaw)
    robot = (0.1, -0.1, 0.3)
    lidar = Lidar(world, LDS_01)
    ranges = lidar.true_ranges(*base_link_pose(world, *robot))
    sensor = np.array(robot[:2]) + (-0.032) * np.array([math.cos(robot[2]), math.sin(robot[2])])
    expected = expected_ranges(sensor, robot[2], box_polygon(center, half, yaw), LDS_01.range_max_m)
    hit = np.isfinite(expected)
    assert 15 <= hit.sum() <= 40, "the box covers a few tens of degrees"
    np.testing.assert_array_equal(np.isfinite(ranges), hit)
    np.testing.assert_allclose(ranges[hit], expected[hit], atol=1e-3)
    # The box is to the left of the robot's heading: counter-clockwise beams see it (REP 103).
    bearing = math.degrees(math.atan2(center[1] - sensor[1], center[0] - sensor[0]) - robot[2])
    assert round(bearing) in np.flatnonzero(hit)


def test_readings_follow_rep_117_and_the_noise_is_seeded(world: BulletClient) -> None:
    box_body(world, (0.05, 0.0), (0.02, 1.0))  # a wall 4.8 cm ahead of base_scan (too close)
    box_body(world, (-2.0, 0.0), (0.02, 1.0))  # a wall 2 m behind
    pose = base_link_pose(world, 0.032, 0.0, 0.0)  # base_scan at the origin
    a, b = Lidar(world, LDS_01, seed=3), Lidar(world, LDS_01, seed=3)
    first, second = a.scan(*pose), b.scan(*pose)
    np.testing.assert_array_equal(first, second)
    assert first[0] == -np.inf, "a hit closer than range_min is -inf"
    assert first[90] == np.inf, "no hit within range_max is +inf"
    behind = first[175:186]
    assert np.all(np.isfinite(behind)) and np.all((behind >= 0.12) & (behind <= 3.5))
    truth = a.true_ranges(*pose)
    # 0.01 m noise over many scans of the wall behind.
    errors = np.concatenate([a.scan(*pose)[175:186] - truth[175:186] for _ in range(50)])
    assert abs(errors.mean()) < 0.003 and 0.008 < errors.std() < 0.012


def test_the_robots_own_body_is_not_seen(world: BulletClient) -> None:
    post = box_body(world, (0.3, 0.0), (0.02, 0.02), height_m=1.0)  # a part of the robot in beam 0's way
    box_body(world, (1.5, 0.0), (0.05, 0.5))
    pose = base_link_pose(world, 0.032, 0.0, 0.0)
    seen = Lidar(world, LDS_01).true_ranges(*pose)
    blind = Lidar(world, LDS_01, excluded_bodies=(post,)).true_ranges(*pose)
    assert seen[0] == pytest.approx(0.28, abs=1e-3)
    assert blind[0] == pytest.approx(1.45, abs=1e-3)
    assert np.isinf(blind[90])


def test_the_simulated_burger_scans_from_base_scan() -> None:
    start = Pose(0.2, -0.3, 1.0)
    square = np.array([(-0.2, -0.2), (0.2, -0.2), (0.2, 0.2), (-0.2, 0.2)])
    obstacle = square + np.array([0.2 + 1.2 * math.cos(1.0), -0.3 + 1.2 * math.sin(1.0)])
    with TurtleBotSim(BURGER, [obstacle], start, lidar=LDS_01) as sim:
        sim.step(40)
        truth = sim.ground_truth().pose
        ranges = sim.lidar.true_ranges(*sim._base_link())
        scan = sim.scan()
    sensor = np.array([truth.x, truth.y]) - 0.032 * np.array([math.cos(truth.theta), math.sin(truth.theta)])
    expected = expected_ranges(sensor, truth.theta, shapely.Polygon(obstacle), LDS_01.range_max_m)
    hit = np.isfinite(expected)
    assert hit.sum() > 10 and np.isfinite(expected[0])
    np.testing.assert_array_equal(np.isfinite(ranges), hit)
    # The sim's obstacles are convex meshes, which Bullet grows by its collision margin (for
    # contacts too): rays meet them a few millimetres early.
    np.testing.assert_allclose(ranges[hit], expected[hit], atol=4e-3)
    assert np.all(np.abs(scan[hit] - expected[hit]) < 0.06)
    assert np.all(scan[~hit] == np.inf), "the robot's own body is never seen"


def test_the_lidar_leaves_the_physics_as_it_was() -> None:
    """Moving the robot into the rays' excluded group changes no contact: the same run, bit for bit."""
    wall = np.array([[0.5, -1.0], [0.6, -1.0], [0.6, 1.0], [0.5, 1.0]])
    runs = []
    for lidar in (None, LDS_01):
        with TurtleBotSim(BURGER, [wall], Pose(0, 0, 0), lidar=lidar) as sim:
            for _ in range(1200):  # 6 s at 0.1 m/s: into the wall and pushing
                sim.command(0.1, 0.0)
                sim.step()
            runs.append((sim.ground_truth(), sim.contact_count))
    assert runs[0] == runs[1]
    assert runs[0][1] == 1
