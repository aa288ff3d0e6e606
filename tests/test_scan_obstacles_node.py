"""scan_obstacles over DDS beside the sim's lidar: tracked polygons on obstacles, the map's points dropped."""

from __future__ import annotations


import numpy as np
import pytest
import rclpy
import shapely
from geometry_msgs.msg import PolygonInstanceStamped
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import LaserScan
from visualization_msgs.msg import Marker, MarkerArray

from bomp_core.geometry.gridmap import OccupancyGrid
from bomp_core.model.scenario import SCENARIO_DIR, load_scenario
from bomp_ros.ros.conversions import grid_message, to_ns
from bomp_ros.params import ConfigError
from bomp_ros.perception.node import ScanObstaclesNode
from sim.sim_node import SimNode
from spinning import spin_until

DOMAIN_IDS = range(120, 140)
SCENARIO = load_scenario(SCENARIO_DIR / "tb3_experiment.yaml")
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def scenario_grid(resolution_m: float = 0.02) -> OccupancyGrid:
    """The scenario's obstacles as a map (what SLAM would have drawn)."""
    n = round(2.5 / resolution_m)
    centres = (np.arange(n) + 0.5) * resolution_m - 0.5
    x, y = np.meshgrid(centres, centres)
    occupied = np.zeros((n, n), dtype=bool)
    for polygon in SCENARIO.obstacles:
        occupied |= shapely.contains_xy(shapely.Polygon(polygon).buffer(resolution_m), x, y)
    return OccupancyGrid(np.where(occupied, 100, 0).astype(np.int8), resolution_m, -0.5, -0.5)


@pytest.fixture
def context(ros_domain: int):
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain)
    yield ctx
    rclpy.try_shutdown(context=ctx)


def test_obstacles_come_from_the_scan_and_the_map_takes_them_away(context: Context) -> None:
    sim = SimNode(context=context, parameter_overrides=[Parameter("real_time_factor", value=4.0),
                                                        Parameter("publish_obstacles", value=False)])
    perception = ScanObstaclesNode(context=context, parameter_overrides=[Parameter("max_misses", value=2)])
    probe = Node("probe", context=context)
    obstacles: list[PolygonInstanceStamped] = []
    scans: list[LaserScan] = []
    markers: list[MarkerArray] = []
    probe.create_subscription(PolygonInstanceStamped, "obstacles", obstacles.append, 100)
    probe.create_subscription(LaserScan, "scan", scans.append, qos_profile_sensor_data)
    probe.create_subscription(MarkerArray, "scan_obstacles/markers", markers.append, 10)
    map_pub = probe.create_publisher(OccupancyGridMsg, "map", LATCHED)
    executor = SingleThreadedExecutor(context=context)
    for node in (sim, perception, probe):
        executor.add_node(node)
    try:
        spin_until(executor, lambda: perception.processed_scans >= 10, 30.0, "10 scans")
        before_map = list(obstacles)
        map_pub.publish(grid_message(scenario_grid(), "odom", 0))
        processed = perception.processed_scans
        spin_until(executor, lambda: perception.processed_scans >= processed + 10, 30.0, "10 more scans")
    finally:
        executor.shutdown()
        for node in (sim, perception, probe):
            node.destroy_node()

    assert perception.pipeline.map_filter is not None
    scan_stamps = {to_ns(s.header.stamp) for s in scans}
    ids = {m.polygon.id for m in before_map}
    assert 3 <= len(ids) <= len(SCENARIO.obstacles) and min(ids) >= 1000
    truth = shapely.union_all([shapely.Polygon(p) for p in SCENARIO.obstacles])
    for m in before_map:
        assert m.header.frame_id == "odom" and to_ns(m.header.stamp) in scan_stamps
        polygon = shapely.Polygon([(p.x, p.y) for p in m.polygon.polygon.points])
        assert polygon.intersects(truth), "no obstacle where there is nothing"
    assert any(mk.ns == "scan_obstacles" for array in markers for mk in array.markers)
    assert [mk.action for mk in markers[-1].markers] == [Marker.DELETEALL], "no track left to draw"
    # With the map every scenario point is the map's: each id is deleted and none comes back.
    after = obstacles[len(before_map):]
    deleted_at = {m.polygon.id: to_ns(m.header.stamp) for m in after if not m.polygon.polygon.points}
    assert set(deleted_at) == ids, "every id deleted, no new one"
    assert not [m for m in after if m.polygon.polygon.points and to_ns(m.header.stamp) > deleted_at[m.polygon.id]]


def test_bad_parameters_are_refused_by_name(context: Context) -> None:
    with pytest.raises(ConfigError, match="min_depth_m"):
        ScanObstaclesNode(context=context, parameter_overrides=[Parameter("min_depth_m", value=1.0),
                                                                Parameter("max_depth_m", value=0.5)])
