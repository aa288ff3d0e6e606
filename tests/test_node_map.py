"""Occupancy-grid maps in the planner node and the planning time budget.

ROS-free: the map adapter (nav_msgs/OccupancyGrid → bomp_core OccupancyGrid → convex pieces with
ids that no message id can take), the map layer (newest map wins, a failed conversion keeps the
previous map), planning held while a map converts, partial plans executed, the time budget.
DDS: the node plans on a map published like map_server's, rejects a map in another frame,
replans when a map update blocks the remaining path, and honours planning_timeout_s.

DDS tests here use ROS domains 100–119 (this module's range; other modules use others). They run
with odom_timeout_s 2 s: on a loaded machine the executor can stall for half a second, and
stale odometry has its own test (test_node_safety).
"""

from __future__ import annotations

import math
import queue

import numpy as np
import pytest
import shapely
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg, Path
from rcl_interfaces.msg import Log
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from visualization_msgs.msg import MarkerArray

from bomp_core.geometry.polygons import footprints_at, is_convex_ccw
from bomp_core.geometry.gridmap import GridConversion, OccupancyGrid, load_map_yaml, occupied_mask
from bomp_core.planner import BompPlanner, PlanResult
from bomp_core.model.problem import Goal, PlanningProblem, Pose, Start
from bomp_core.model.scenario import SCENARIO_DIR, load_scenario
from bomp_core.validation import validate
from bomp_core.model.vehicles import BURGER, footprint_array
from bomp_ros.ros.conversions import MessageError, grid_from_message, grid_message
from bomp_ros.params import ExecutionConfig
from bomp_ros.planning.requests import PlanOutcome
from bomp_ros.status import State
from bomp_ros.decisions.supervisor import Supervisor
from bomp_ros.planning.worker import TimeLimitedPlanner
from bomp_ros.world.maps import MAP_ID_BASE, MapJob, MapLayer, convert_map, is_map_id, map_piece_id, obstacle_label
from plans import at_rest, line_plan

DOMAIN_IDS = range(100, 120)
ROOM = SCENARIO_DIR.parent / "maps" / "room.yaml"
SCENE = load_scenario(SCENARIO_DIR / "tb3_room.yaml")
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
ODOM_TIMEOUT_S = 2.0
ROSOUT = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
NODE_CONVERSION = GridConversion()  # the node's defaults: map_include_unknown false


# ---------------------------------------------------------------- helpers
def raw_cells(grid: OccupancyGrid, conv: GridConversion = NODE_CONVERSION) -> shapely.Geometry:
    return shapely.union_all(grid.cells_world(occupied_mask(grid, conv)))


def densify(poses: np.ndarray, k: int = 5) -> np.ndarray:
    """k poses per path segment (heading unwrapped), so footprints are checked between samples too."""
    poses = poses.copy()
    poses[:, 2] = np.unwrap(poses[:, 2])
    s = np.linspace(0.0, len(poses) - 1, k * (len(poses) - 1) + 1)
    return np.column_stack([np.interp(s, np.arange(len(poses)), poses[:, i]) for i in range(3)])


def assert_clear_of_cells(poses: np.ndarray, cells: shapely.Geometry) -> None:
    feet = shapely.polygons(footprints_at(footprint_array(BURGER), densify(poses)))
    hits = np.flatnonzero(shapely.intersects(feet, cells))
    assert len(hits) == 0, f"footprints overlap occupied cells at {len(hits)} dense path poses"


# ---------------------------------------------------------------- ROS-free: the adapter
@pytest.mark.parametrize("origin", [(0.0, 0.0, 0.0), (-1.5, 2.0, 0.7)])
def test_map_message_round_trips_and_converts_to_covering_pieces(origin):
    room = load_map_yaml(ROOM)
    grid = OccupancyGrid(room.data, room.resolution_m, *origin)
    msg = grid_message(grid, "odom", 123)
    assert (msg.info.width, msg.info.height, msg.header.frame_id) == (80, 80, "odom")
    back = grid_from_message(msg)
    assert np.array_equal(back.data, grid.data) and back.data.dtype == np.int8
    assert (back.resolution_m, back.origin_x_m, back.origin_y_m) == pytest.approx((0.05, origin[0], origin[1]))
    assert back.origin_yaw_rad == pytest.approx(origin[2])

    result = convert_map(MapJob(1, back, NODE_CONVERSION, "odom"))
    assert result.ok and 0 < len(result.pieces) < 60
    assert result.occupied_cells == int(np.count_nonzero(grid.data >= 65))
    ids = [i for i, _ in result.pieces]
    assert ids == [map_piece_id(k) for k in range(len(ids))] and all(is_map_id(i) for i in ids)
    union = shapely.union_all([shapely.Polygon(p) for _, p in result.pieces]).buffer(1e-9)
    cells = grid.cells_world(occupied_mask(grid, NODE_CONVERSION))
    assert all(union.covers(c) for c in cells), "an occupied cell is not covered"
    assert all(is_convex_ccw(p) for _, p in result.pieces)


def test_malformed_map_messages_are_refused():
    good = grid_message(OccupancyGrid(np.zeros((4, 6), np.int8), 0.1), "odom", 0)
    short = grid_message(OccupancyGrid(np.zeros((4, 6), np.int8), 0.1), "odom", 0)
    short.info.width = 7
    with pytest.raises(MessageError, match="24 cells for width 7"):
        grid_from_message(short)
    flat = grid_message(OccupancyGrid(np.zeros((4, 6), np.int8), 0.1), "odom", 0)
    flat.info.resolution = 0.0
    with pytest.raises(MessageError, match="resolution"):
        grid_from_message(flat)
    tilted = grid_message(OccupancyGrid(np.zeros((4, 6), np.int8), 0.1), "odom", 0)
    tilted.info.origin.orientation.x, tilted.info.origin.orientation.w = 0.3, 0.95
    with pytest.raises(MessageError, match="tilted"):
        grid_from_message(tilted)
    assert grid_from_message(good).data.shape == (4, 6)


def test_map_ids_cannot_clash_with_message_ids_and_are_named_as_map_pieces():
    int64_min = -(2**63)
    assert map_piece_id(0) == MAP_ID_BASE < int64_min and map_piece_id(5) < map_piece_id(4)
    assert not is_map_id(int64_min) and not is_map_id(-1) and not is_map_id(2**63 - 1)
    assert obstacle_label(map_piece_id(7)) == "map piece 7"
    assert obstacle_label(-3) == "obstacle id -3" and obstacle_label(42) == "obstacle id 42"


def test_map_layer_takes_the_newest_map_and_keeps_the_previous_one_on_failure():
    results: queue.SimpleQueue = queue.SimpleQueue()
    layer = MapLayer(results.put)
    try:
        room = load_map_yaml(ROOM)
        empty = OccupancyGrid(np.zeros((10, 10), np.int8), 0.05)
        old = layer.submit(empty, NODE_CONVERSION, "odom")
        new = layer.submit(room, NODE_CONVERSION, "odom")
        assert layer.busy
        got = []  # one conversion at a time, so results come in submission order
        while not got or got[-1].job.seq != new.seq:
            got.append(results.get(timeout=10.0))
        updates = [layer.accept(result) for result in got]
        assert updates[-1] is not None and updates[-1].changed and "convex pieces" in updates[-1].text
        assert all(u is None for u in updates[:-1])  # the superseded map, if it was converted at all
        assert not layer.busy and layer.version == 1 and len(layer.pieces) > 0 and layer.grid is room
        assert old.seq < new.seq
        # A map that cannot be converted (here: cells that are not numbers) leaves the room in force.
        kept = layer.pieces
        layer.submit(OccupancyGrid(np.array([["x"]]), 0.05), NODE_CONVERSION, "odom")
        update = layer.accept(results.get(timeout=10.0))
        assert not update.changed and update.severity == "warn" and "stay in force" in update.text
        assert layer.pieces is kept and layer.version == 1 and not layer.busy
    finally:
        layer.shutdown()


# ---------------------------------------------------------------- ROS-free: supervisor and budget
def test_planning_waits_while_a_map_converts_and_map_pieces_are_named():
    sup = Supervisor(ExecutionConfig(vehicle=BURGER))
    sup.hold_planning("the map conversion")
    fx = sup.new_goal(Pose(0.5, 0.0, 0.0), 0.0, at_rest(0.0, 0.0))
    assert fx.request is None and fx.command == (0.0, 0.0) and "waiting for the map conversion" in sup.reason
    assert sup.tick(0.05, at_rest(0.0, 0.05)).request is None
    wall = np.array([(0.4, -0.2), (0.7, -0.2), (0.7, 0.2), (0.4, 0.2)])
    sup.set_obstacles(((map_piece_id(3), wall),), 1, 0.1, at_rest(0.0, 0.1))
    fx = sup.release_planning(0.1, at_rest(0.0, 0.1))
    assert sup.state is State.FAILED and "goal footprint overlaps map piece 3" in sup.reason


def test_a_partial_plan_is_executed_and_its_status_reported():
    sup = Supervisor(ExecutionConfig(vehicle=BURGER, quick_start=False))
    request = sup.new_goal(Pose(0.2, 0.0, 0.0), 0.0, at_rest(0.0, 0.0)).request
    traj = line_plan(0.2, 4.0)
    report = validate(request.problem, traj)
    assert report.ok
    result = PlanResult("partial", "time limit reached; returning the validated stage-1 trajectory",
                        request.problem, traj, validation=report)
    fx = sup.plan_finished(PlanOutcome(request, result, compute_s=0.2), 0.2, at_rest(0.0, 0.2))
    assert fx.plan is traj and sup.state is State.EXECUTING
    assert any(sev == "warn" and "partial" in text for sev, text in fx.logs)
    assert sup.status(0.2, at_rest(0.0, 0.2))["last_plan_status"] == "partial"
    # A "partial" result whose trajectory did not validate is not executed.
    sup2 = Supervisor(ExecutionConfig(vehicle=BURGER, max_replans=1, quick_start=False))
    request2 = sup2.new_goal(Pose(0.5, 0.0, 0.0), 0.0, at_rest(0.0, 0.0)).request
    bad = validate(request2.problem, traj)  # ends 0.3 m short of the goal
    result2 = PlanResult("partial", "time limit reached", request2.problem, traj, validation=bad)
    assert sup2.plan_finished(PlanOutcome(request2, result2), 0.2, at_rest(0.0, 0.2)).plan is None
    assert sup2.state is State.FAILED


def test_time_limited_planner_passes_the_budget_and_zero_means_none():
    problem = PlanningProblem(BURGER, Start(Pose(0.0, 0.0, 0.0)), Goal(Pose(0.6, 0.2, 0.0), 0.03, 0.1), (), 0.15)
    budget = [1e-3]
    planner = TimeLimitedPlanner(BompPlanner(), lambda: budget[0])
    tight = planner.plan(problem)
    assert tight.status == "failed" and "time limit" in tight.reason and tight.trajectory is None
    budget[0] = 0.0
    free = planner.plan(problem)
    assert free.status == "success" and free.validation.ok


# ---------------------------------------------------------------- DDS
class MapTools:
    """A latched map publisher, the node's log lines and markers, on the FakeRobot's node."""

    def __init__(self, robot) -> None:
        self.robot = robot
        self.logs: list[str] = []
        self.markers: list[MarkerArray] = []
        self.pub = robot.create_publisher(OccupancyGridMsg, "map", LATCHED)
        robot.create_subscription(Log, "/rosout", self._on_log, ROSOUT)
        robot.create_subscription(MarkerArray, "plan_markers", self.markers.append, LATCHED)

    def _on_log(self, msg: Log) -> None:
        if msg.name.endswith("bomp_planner"):
            self.logs.append(msg.msg)

    def publish(self, grid: OccupancyGrid, frame_id: str = "odom") -> None:
        self.pub.publish(grid_message(grid, frame_id, self.robot.get_clock().now().nanoseconds))

    def logged(self, fragment: str) -> bool:
        return any(fragment in line for line in self.logs)


def start_on_map(harness, grid: OccupancyGrid, **params):
    start = SCENE.start.pose
    robot = harness.start((start.x, start.y, start.theta), odom_timeout_s=ODOM_TIMEOUT_S, **params)
    tools = MapTools(robot)
    harness.spin_until(lambda: tools.pub.get_subscription_count() > 0, 10.0, "the map subscription")
    tools.publish(grid)
    harness.spin_until(lambda: robot.status().get("map_piece_count", "0") != "0", 10.0, "the map's pieces")
    return robot, tools


def test_node_plans_on_a_published_map(harness):
    grid = load_map_yaml(ROOM)
    robot, tools = start_on_map(harness, grid)
    expected = convert_map(MapJob(1, grid, NODE_CONVERSION, "odom"))
    status = robot.status()
    assert status["map_piece_count"] == str(len(expected.pieces)) and status["obstacle_count"] == "0"
    print(f"\nnode map conversion: {status['map_piece_count']} convex pieces in "
          f"{float(status['map_conversion_s']) * 1e3:.1f} ms (sample map, {expected.occupied_cells} occupied cells)")
    harness.spin_until(lambda: tools.logged(f"-> {len(expected.pieces)} convex pieces"), 5.0, "the map log line")
    goal = SCENE.goal.pose
    robot.send_goal(goal.x, goal.y, goal.theta)
    status, outcomes = harness.wait_goal_end(60.0)
    assert status["state"] == "succeeded"
    harness.spin_for(0.2)

    cells = raw_cells(grid)
    plans = [p for p in robot.plans if p.poses]
    assert plans
    for plan in plans:
        poses = harness.path_poses(plan)
        assert_clear_of_cells(poses, cells)
        assert math.hypot(poses[-1, 0] - goal.x, poses[-1, 1] - goal.y) <= 0.05
    assert outcomes & {("goal", "success"), ("goal", "partial")}, outcomes
    assert math.hypot(robot.pose[0] - goal.x, robot.pose[1] - goal.y) <= 0.05
    final = harness.integrate_commands(robot.start, robot.commands, robot.commands[-1][0] + 0.1)
    assert math.hypot(final[0] - goal.x, final[1] - goal.y) <= 0.05
    # The map's pieces are in plan_markers, in their own namespace.
    harness.spin_until(lambda: tools.markers, 5.0, "markers")
    map_markers = [m for m in tools.markers[-1].markers if m.ns == "map_polygons"]
    assert len(map_markers) == 1
    assert len(map_markers[0].points) == 2 * sum(len(p) for _, p in expected.pieces)


def test_a_map_in_another_frame_is_rejected(harness):
    start = SCENE.start.pose
    robot = harness.start((start.x, start.y, start.theta), odom_timeout_s=ODOM_TIMEOUT_S)
    tools = MapTools(robot)
    harness.spin_until(lambda: tools.pub.get_subscription_count() > 0, 10.0, "the map subscription")
    grid = load_map_yaml(ROOM)
    tools.publish(grid, frame_id="map")
    harness.spin_until(lambda: tools.logged("map rejected"), 5.0, "the rejection")
    assert tools.logged("map is in frame 'map', not the planning frame 'odom'")
    harness.spin_for(0.3)
    assert robot.status()["map_piece_count"] == "0"
    # The node keeps working: the same map in the planning frame is taken, and a change of the
    # conversion parameters converts it again.
    tools.publish(grid)
    harness.spin_until(lambda: robot.status().get("map_piece_count", "0") != "0", 10.0, "the map in odom")
    assert harness.planner.set_parameters([Parameter("map_inflation_m", value=0.05)])[0].successful
    harness.spin_until(lambda: tools.logged("converting the map again")
                       and sum("convex pieces in" in line for line in tools.logs) >= 2, 10.0, "the re-conversion")
    refused = harness.planner.set_parameters([Parameter("map_occupied_threshold", value=0)])
    assert not refused[0].successful and "map_occupied_threshold" in refused[0].reason


def test_a_map_update_on_the_remaining_path_causes_a_replan(harness):
    grid = load_map_yaml(ROOM)
    robot, tools = start_on_map(harness, grid, prebuild_nlps=True)  # replans in motion must not wait for NLP builds
    goal = SCENE.goal.pose
    robot.send_goal(goal.x, goal.y, goal.theta)
    # The search's path drives first, and its optimum takes over in motion on another path: the
    # block goes on that optimum's remaining path.
    driven = harness.wait_optimum_driving(30.0)
    n_plans = len(robot.plans)
    block = _block_on_remaining_path(harness, robot, goal, driven)
    updated = OccupancyGrid(grid.data.copy(), grid.resolution_m)
    updated.data[block] = 100
    tools.publish(updated)
    def since() -> list[Path]:
        return [plan for plan in robot.plans[n_plans:] if plan.poses]
    harness.spin_until(lambda: tools.logged("plan accepted (obstacle)") and since(), 30.0, "a plan around the new obstacle")
    assert tools.logged("replanning (obstacle) from rest: the remaining plan now overlaps map piece")
    # It starts where the robot came to rest (which, on its own thread, may already be moving on).
    replanned = since()[0]
    assert np.allclose(harness.path_poses(replanned)[0], robot.pose_at(harness.path_times(replanned)[0]), atol=0.01)
    harness.wait_state("succeeded", 60.0)
    assert math.hypot(robot.pose[0] - goal.x, robot.pose[1] - goal.y) <= 0.05
    # Every plan since, the search's around the block and its optimum, clears the new cells.
    for plan in since():
        assert_clear_of_cells(harness.path_poses(plan), raw_cells(updated))


def _block_on_remaining_path(harness, robot, goal: Pose, plan: Path) -> tuple[slice, slice]:
    """A 3 × 3-cell block on plan's remaining path, well clear of the robot and the goal."""
    poses = harness.path_poses(plan)
    here = int(np.argmin(np.hypot(poses[:, 0] - robot.pose[0], poses[:, 1] - robot.pose[1])))
    # Only the path ahead of the robot: a block behind it, on the part already driven, asks for no replan.
    clear = [p for p in poses[here:] if math.hypot(p[0] - robot.pose[0], p[1] - robot.pose[1]) > 0.45
             and math.hypot(p[0] - goal.x, p[1] - goal.y) > 0.45]
    assert clear, "the remaining path is too short to block"
    x, y = clear[len(clear) // 2][:2]
    r, c = int(y / 0.05), int(x / 0.05)
    return slice(r - 1, r + 2), slice(c - 1, c + 2)


def test_a_tiny_planning_timeout_fails_with_zero_velocity(harness):
    grid = load_map_yaml(ROOM)
    robot, _ = start_on_map(harness, grid, planning_timeout_s=0.001)
    goal = SCENE.goal.pose
    robot.send_goal(goal.x, goal.y, goal.theta)
    status = harness.wait_state("failed", 20.0)
    assert "time limit reached" in status["reason"] and status["last_plan_status"] == "failed"
    assert status["failures_in_row"] == "3"
    harness.spin_for(0.3)
    assert robot.commands and all(v == 0.0 and w == 0.0 for _, v, w in robot.commands)
    assert not any(p.poses for p in robot.plans)
    # With the budget lifted the same goal is planned and driven.
    assert harness.planner.set_parameters([Parameter("planning_timeout_s", value=0.0)])[0].successful
    robot.send_goal(goal.x, goal.y, goal.theta)
    harness.wait_state("succeeded", 60.0)


def test_remaining_plan_check_finds_the_first_overlap_like_validation():
    sup = Supervisor(ExecutionConfig(vehicle=BURGER))
    request = sup.new_goal(Pose(1.0, 0.0, 0.0), 0.0, at_rest(0.0, 0.0)).request
    traj = line_plan(1.0, 10.0)
    sup.plan_finished(PlanOutcome(request, PlanResult("success", "validated", request.problem, traj,
                                                      validation=validate(request.problem, traj))), 0.1,
                      at_rest(0.0, 0.1))
    assert sup.state is State.EXECUTING
    sup.tick(0.1, at_rest(0.0, 0.1))
    far = np.array([(0.5, 1.0), (0.7, 1.0), (0.7, 1.2), (0.5, 1.2)])
    post = np.array([(0.6, -0.05), (0.7, -0.05), (0.7, 0.05), (0.6, 0.05)])
    wall = np.array([(0.8, -0.3), (0.9, -0.3), (0.9, 0.3), (0.8, 0.3)])
    obstacles = ((-7, wall), (map_piece_id(0), far), (map_piece_id(1), post))
    fx = sup.set_obstacles(obstacles, 1, 0.1, at_rest(0.0, 0.1))
    assert sup.state is State.STOPPING  # the goal itself now overlaps the wall: no plan to hand over to
    problem = PlanningProblem(BURGER, request.problem.start, request.problem.goal, tuple(p for _, p in obstacles))
    first = next(c for c in validate(problem, traj).collisions if c.overlap)
    assert obstacles[first.obstacle][0] == map_piece_id(1)
    assert any(f"overlaps map piece 1 at t={first.time_s:.2f} s" in text for _, text in fx.logs), fx.logs
