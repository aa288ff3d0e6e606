"""Occupancy grid → convex polygons: conservative, convex, few, fast; and planning on a map."""

import time

import numpy as np
import pytest
import shapely

from bomp_core.geometry.polygons import is_convex_ccw, signed_area
from bomp_core.geometry.gridmap import GridConversion, OccupancyGrid, grid_to_polygons, load_map_yaml, occupied_mask, read_pgm
from bomp_core.planner import BompPlanner
from bomp_core.model.scenario import SCENARIO_DIR, bundled_scenarios, load_scenario
from bomp_core.geometry.polygons import footprints_at
from bomp_core.geometry.footprint import sweep_times
from bomp_core.model.vehicles import footprint_array, footprint_radius

ROOM = SCENARIO_DIR.parent / "maps" / "room.yaml"


def _assert_covers(grid, conv, pieces):
    union = shapely.union_all([shapely.Polygon(p) for p in pieces])
    cells = grid.cells_world(occupied_mask(grid, conv))
    uncovered = [c for c in cells if not union.buffer(1e-9).covers(c)]
    assert not uncovered, f"{len(uncovered)} of {len(cells)} occupied cells are not covered"
    for p in pieces:
        assert signed_area(p) > 0 and is_convex_ccw(p)


@pytest.mark.parametrize("seed", range(6))
def test_random_grids_are_covered(seed):
    rng = np.random.default_rng(seed)
    data = np.where(rng.random((30, 40)) < 0.15, 100, 0).astype(np.int8)
    data[rng.random(data.shape) < 0.03] = -1
    grid = OccupancyGrid(data, 0.05, origin_x_m=1.5, origin_y_m=-2.0, origin_yaw_rad=0.3)
    for conv in (GridConversion(), GridConversion(include_unknown=True, simplify_m=0.0, inflation_m=0.02)):
        _assert_covers(grid, conv, grid_to_polygons(grid, conv))


def test_structured_grid_is_covered_and_inflated():
    data = np.zeros((40, 40), dtype=np.int8)
    data[5:35, 10:12] = 100  # a wall
    data[5:7, 10:30] = 100  # an L
    grid = OccupancyGrid(data, 0.05)
    conv = GridConversion(inflation_m=0.05)
    pieces = grid_to_polygons(grid, conv)
    _assert_covers(grid, conv, pieces)
    union = shapely.union_all([shapely.Polygon(p) for p in pieces])
    wall = shapely.box(10 * 0.05, 5 * 0.05, 12 * 0.05, 35 * 0.05)
    assert union.covers(wall.buffer(0.049, join_style="mitre"))
    assert len(pieces) <= 4


def test_empty_grid_has_no_obstacles():
    assert grid_to_polygons(OccupancyGrid(np.zeros((10, 10), dtype=np.int8), 0.1)) == []


def test_sample_map_count_and_time():
    grid = load_map_yaml(ROOM)
    assert grid.data.shape == (80, 80) and grid.resolution_m == 0.05
    conv = GridConversion(include_unknown=True)
    t0 = time.perf_counter()
    pieces = grid_to_polygons(grid, conv)
    elapsed_ms = (time.perf_counter() - t0) * 1e3
    print(f"sample map: {len(pieces)} convex polygons in {elapsed_ms:.1f} ms")
    _assert_covers(grid, conv, pieces)
    assert len(pieces) < 60


def test_pgm_orientation_row_zero_is_top(tmp_path):
    from bomp_core.geometry.gridmap import write_pgm

    img = np.full((4, 6), 254, dtype=np.uint8)
    img[0, 0] = 0  # top-left pixel occupied
    write_pgm(tmp_path / "m.pgm", img)
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.5\norigin: [1.0, 2.0, 0.0]\n")
    grid = load_map_yaml(tmp_path / "m.yaml")
    assert np.array_equal(read_pgm(tmp_path / "m.pgm"), img.astype(float))
    assert grid.data[3, 0] == 100 and np.sum(grid.data == 100) == 1  # top row of the image = last grid row
    (cell,) = grid.cells_world(grid.data == 100)
    assert cell.bounds == pytest.approx((1.0, 3.5, 1.5, 4.0))


def test_plan_on_sample_map_is_free_of_raw_cells():
    problem = load_scenario(bundled_scenarios("tb3_room")[0])
    result = BompPlanner().plan(problem)
    assert result.ok, result.reason
    grid = load_map_yaml(ROOM)
    cells = shapely.union_all(grid.cells_world(occupied_mask(grid, GridConversion(include_unknown=True))))
    traj = result.trajectory
    # Against every raw occupied cell, not the polygons: footprints at ≤ 1 cm vertex steps.
    times = sweep_times(traj, footprint_radius(problem.vehicle), 0.01, 0.01)
    states, _ = traj.at(times)
    feet = shapely.polygons(footprints_at(footprint_array(problem.vehicle), states[:3].T))
    assert not np.any(shapely.intersects(feet, cells))
    assert float(np.min(shapely.distance(feet, cells))) > 0.0
