"""Points on the known map dropped, so that the map's own walls are not published again as obstacles.

The planner already has the map (its `map` topic, as convex pieces); what the lidar adds is what
the map does not hold. A point is the map's when it lies within `tolerance_m` of an occupied cell
(occupancy >= the threshold): the tolerance absorbs the lidar's noise and the odometry's drift
against the map. Points off the grid and on free or unknown cells are kept. The distances come
from one Euclidean distance transform per map (scipy.ndimage), so each scan costs one lookup a point.

ROS-free: the grid is bomp_core's OccupancyGrid, in the odometry frame of the points.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from bomp_core.geometry.gridmap import OccupancyGrid


class MapFilter:
    """Which points lie on a map's occupied cells (within a tolerance)."""

    def __init__(self, grid: OccupancyGrid, tolerance_m: float, occupied_threshold: int = 65) -> None:
        if not tolerance_m >= 0:
            raise ValueError(f"map tolerance_m must be >= 0, got {tolerance_m}")
        self.grid = grid
        occupied = np.asarray(grid.data) >= occupied_threshold
        self.occupied_cells = int(np.count_nonzero(occupied))
        if self.occupied_cells:
            # Cell centre to the nearest occupied cell's centre, plus half a cell: a point anywhere in
            # a cell next to a wall is as far from the wall's face as that cell's centre is, at most.
            distance = ndimage.distance_transform_edt(~occupied) * grid.resolution_m
            self._near = distance <= tolerance_m + grid.resolution_m * (math.sqrt(2) / 2)
        else:
            self._near = np.zeros_like(occupied)

    def on_map(self, points: np.ndarray) -> np.ndarray:
        """Boolean (n,): each odometry-frame point is within the tolerance of an occupied cell."""
        g = self.grid
        c, s = math.cos(g.origin_yaw_rad), math.sin(g.origin_yaw_rad)
        dx, dy = points[:, 0] - g.origin_x_m, points[:, 1] - g.origin_y_m
        cols = np.floor((c * dx + s * dy) / g.resolution_m).astype(int)
        rows = np.floor((-s * dx + c * dy) / g.resolution_m).astype(int)
        height, width = self._near.shape
        inside = (rows >= 0) & (rows < height) & (cols >= 0) & (cols < width)
        out = np.zeros(len(points), dtype=bool)
        out[inside] = self._near[rows[inside], cols[inside]]
        return out
