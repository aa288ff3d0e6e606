"""Episodes on the lidar alone: the planner plans on scan_obstacles' polygons, with a map or none.

`lidar_scenario` writes the scene: a 3 m x 2.4 m corridor between two walls with three boxes, the
first (box A) in the robot's way. `scenario_map` draws scenario obstacles into an occupancy grid,
as SLAM would have before box A was put down; `EpisodeConfig.map_obstacles` says which of them the
episode's `map` holds (None: no map at all).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import shapely
import yaml

from bomp_core.geometry.gridmap import OccupancyGrid
from bomp_core.model.problem import PlanningProblem

MAP_RESOLUTION_M = 0.05
MAP_PADDING_M = 0.5
BOX_A, BOX_B, BOX_C, NORTH_WALL, SOUTH_WALL = range(5)
SCENE = {
    "name": "tb3_lidar",
    "vehicle": {"model": "unicycle", "preset": "burger"},
    "limits": {"v_max_mps": 0.22, "omega_max_radps": 2.84},
    "start": {"x": 0.2, "y": 0.5, "theta": 0.0},
    "goal": {"x": 2.4, "y": 0.6, "theta": 0.0, "position_tolerance_m": 0.02, "heading_tolerance_rad": 0.1},
    "obstacles": [
        [[0.9, 0.3], [1.2, 0.3], [1.2, 0.7], [0.9, 0.7]],  # box A: in the way, placed after mapping
        [[1.6, 0.95], [1.9, 0.95], [1.9, 1.25], [1.6, 1.25]],  # box B
        [[1.5, -0.25], [1.8, -0.25], [1.8, 0.05], [1.5, 0.05]],  # box C
        [[0.0, 1.6], [2.8, 1.6], [2.8, 1.7], [0.0, 1.7]],  # the walls
        [[0.0, -0.7], [2.8, -0.7], [2.8, -0.6], [0.0, -0.6]],
    ],
    "safety_margin": 0.15,
}
WITHOUT_BOX_A = (BOX_B, BOX_C, NORTH_WALL, SOUTH_WALL)


def lidar_scenario(out_dir: Path) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "tb3_lidar.yaml"
    path.write_text(yaml.safe_dump(SCENE, sort_keys=False))
    return path


def scenario_map(problem: PlanningProblem, indices: tuple[int, ...],
                 resolution_m: float = MAP_RESOLUTION_M) -> OccupancyGrid:
    """The obstacles `indices` of the problem as occupied cells (every cell they touch)."""
    everything = np.vstack(problem.obstacles)
    x0, y0 = everything.min(axis=0) - MAP_PADDING_M
    x1, y1 = everything.max(axis=0) + MAP_PADDING_M
    cols, rows = int(np.ceil((x1 - x0) / resolution_m)), int(np.ceil((y1 - y0) / resolution_m))
    drawn = shapely.union_all([shapely.Polygon(problem.obstacles[i]) for i in indices])
    cells = shapely.box(x0 + np.arange(cols)[None, :] * resolution_m, y0 + np.arange(rows)[:, None] * resolution_m,
                        x0 + (np.arange(cols)[None, :] + 1) * resolution_m,
                        y0 + (np.arange(rows)[:, None] + 1) * resolution_m)
    occupied = shapely.intersects(cells, drawn) & ~shapely.touches(cells, drawn)
    return OccupancyGrid(np.where(occupied, 100, 0).astype(np.int8), resolution_m, float(x0), float(y0))
