"""The search's 2-D heuristic: grid distances to the goal for the footprint's centre."""

from __future__ import annotations

import math

import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra


class HeuristicGrid:
    """Shortest 8-connected grid distance from each cell to the goal for the footprint centre.

    A cell is blocked only when every point of it is closer to an obstacle than the footprint's
    inradius, i.e. when no pose whatever of the vehicle has its centre there. A vehicle path thus
    always maps to a grid path: an infinite cost proves the goal unreachable, and finite costs are
    a cheap cost-to-go around the obstacles.
    """

    def __init__(self, lo: np.ndarray, cell: float, blocked: np.ndarray, goal_xy: np.ndarray) -> None:
        self.lo, self.cell, self.shape, self.blocked = lo, cell, blocked.shape, blocked
        goal = self.index(goal_xy[None, :])[0]
        self.cost = self._dijkstra(blocked, goal) if goal >= 0 else np.full(self.shape, np.inf)

    @staticmethod
    def blocked_cells(obstacles: tuple[np.ndarray, ...], lo: np.ndarray, hi: np.ndarray, cell: float,
                      inradius: float) -> np.ndarray:
        """(ny, nx) mask of the cells that no footprint centre can occupy (see the class doc)."""
        shape = (int(math.ceil((hi[1] - lo[1]) / cell)) + 1, int(math.ceil((hi[0] - lo[0]) / cell)) + 1)
        xs, ys = lo[0] + cell * np.arange(shape[1]), lo[1] + cell * np.arange(shape[0])
        blocked = np.zeros(shape, dtype=bool)
        threshold = inradius - 0.5 * math.sqrt(2.0) * cell
        for obs in obstacles:
            # only the cells in the obstacle's box grown by the threshold can be blocked by it
            o_lo, o_hi = obs.min(axis=0) - max(threshold, 0.0), obs.max(axis=0) + max(threshold, 0.0)
            ix = np.nonzero((xs >= o_lo[0]) & (xs <= o_hi[0]))[0]
            iy = np.nonzero((ys >= o_lo[1]) & (ys <= o_hi[1]))[0]
            if not len(ix) or not len(iy):
                continue
            gx, gy = np.meshgrid(xs[ix], ys[iy])
            points, poly = shapely.points(gx.ravel(), gy.ravel()), shapely.Polygon(obs)
            near = shapely.intersects(poly, points) if threshold <= 0 else shapely.distance(poly, points) < threshold
            blocked[np.ix_(iy, ix)] |= near.reshape(len(iy), len(ix))
        return blocked

    def _dijkstra(self, blocked: np.ndarray, goal: int) -> np.ndarray:
        ny, nx = self.shape
        ids = np.arange(ny * nx).reshape(self.shape)
        rows, cols, weights = [], [], []
        for dy, dx in ((0, 1), (1, 0), (1, 1), (1, -1)):
            a = ids[max(0, -dy) : ny - max(0, dy), max(0, -dx) : nx - max(0, dx)]
            b = ids[max(0, dy) : ny + min(0, dy) or None, max(0, dx) : nx + min(0, dx) or None]
            ok = ~blocked.ravel()[a.ravel()] & ~blocked.ravel()[b.ravel()]
            rows.append(a.ravel()[ok])
            cols.append(b.ravel()[ok])
            weights.append(np.full(ok.sum(), self.cell * math.hypot(dx, dy)))
        r, c, w = np.concatenate(rows), np.concatenate(cols), np.concatenate(weights)
        graph = coo_matrix((w, (r, c)), shape=(ny * nx, ny * nx)).tocsr()
        if blocked.ravel()[goal]:
            return np.full(self.shape, np.inf)
        return dijkstra(graph, directed=False, indices=goal).reshape(self.shape)

    def index(self, xy: np.ndarray) -> np.ndarray:
        """Flat cell index per point; −1 outside the grid."""
        ij = np.rint((xy - self.lo) / self.cell).astype(int)
        ny, nx = self.shape
        inside = (ij[:, 0] >= 0) & (ij[:, 0] < nx) & (ij[:, 1] >= 0) & (ij[:, 1] < ny)
        return np.where(inside, ij[:, 1] * nx + ij[:, 0], -1)

    def occupied(self, xy: np.ndarray) -> np.ndarray:
        """(m,) bool: the footprint centre at xy surely overlaps an obstacle (a blocked cell); False
        says nothing, the exact test decides."""
        idx = self.index(xy)
        return (idx >= 0) & self.blocked.ravel()[np.maximum(idx, 0)]

    def lookup(self, xy: np.ndarray) -> np.ndarray:
        idx = self.index(xy)
        flat = self.cost.ravel()
        return np.where(idx >= 0, flat[np.maximum(idx, 0)], np.inf)
