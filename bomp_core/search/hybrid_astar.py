"""Hybrid A* over (x, y, θ) with the vehicle's own footprint: the geometric half of the warm start.

The search expands short motion primitives (bicycle: arcs at a few steering angles, forward and
reverse; unicycle: forward/reverse arcs and turns in place), keys the states by a coarse
(x, y, θ) grid so that each cell is expanded once, and tries an exact analytic shot to the goal
(Reeds–Shepp for the bicycle, rotate–straight–rotate for the unicycle) on the way. Every pose
of every primitive and shot is checked against all obstacles with the footprint inflated by a
clearance, at steps small enough that the true footprint's continuous sweep is collision-free
too (see `FootprintChecker`).

Distances and costs are metres of travel; a turn in place costs an equivalent length.
"""

from __future__ import annotations

import heapq
import math
import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from bomp_core.geometry.polygons import halfplanes, wrap_angle
from bomp_core.model.problem import PlanningProblem
from bomp_core.search.reeds_shepp import reeds_shepp_length, reeds_shepp_paths
from bomp_core.model.vehicles import BicycleModel, VehicleModel, footprint_array


@dataclass(frozen=True)
class SearchConfig:
    """Hybrid A* settings. Lengths given as None are derived from the footprint (see `_Scales`),
    so one configuration serves a 4.7 m car and an 18 cm TurtleBot."""

    clearance_m: float | None = None  # None: clearance_fraction × sqrt(footprint area)
    clearance_fraction: float = 0.03
    # A start or goal closer to an obstacle than the clearance would make the search fail at once,
    # so the clearance shrinks to this fraction of the smaller end gap when needed.
    end_clearance_fraction: float = 0.5
    check_step_m: float = 0.05  # upper bound on vertex motion between checked poses
    xy_cell_m: float | None = None  # None: footprint length / cells_per_length (below)
    # A car threads narrow passages only on a fine grid; a differential drive turns in place, so
    # half the resolution finds its paths with a quarter of the cells (a 31-box room: 6900 → 1500
    # expansions, the same path length to 2 %).
    cells_per_length: float = 10.0
    cells_per_length_unicycle: float = 5.0
    heading_bins: int = 72
    step_m: float | None = None  # primitive length; None: 1.5 × cell diagonal (leaves the cell)
    # The search turns at most this fraction of the steering limit, which leaves the optimizer room
    # under the steer-rate limit (a path cannot switch curvature instantly) and off the bound.
    steer_fraction: float = 0.95
    steer_levels: tuple[float, ...] = (-1.0, -0.5, 0.0, 0.5, 1.0)  # × steer_fraction × steer_max
    unicycle_turn_step_rad: float = math.pi / 8  # in-place turn primitive, and arc heading change
    reverse_cost_factor: float = 1.0  # the objective does not care which way the wheels turn
    gear_change_cost_m: float | None = None  # None: footprint length / 2 (a stop and restart)
    steer_change_cost_m: float | None = None  # per unit of steer level change; None: step / 10
    heuristic_weight: float = 2.5  # inflated A*: a first good path fast, not the optimal one
    reeds_shepp_heuristic_range_m: float | None = None  # RS lower bound only this near the goal
    shot_candidates: int = 4  # Reeds–Shepp candidates tried per analytic expansion
    shot_every: int = 5  # far from the goal, try a shot only every n-th expansion
    internal_tolerance_fraction: float = 0.3  # of the goal tolerances, for a primitive's end
    region_pad_m: float | None = None  # around start, goal and obstacles; None: derived
    bidirectional: bool = True  # also grow a tree from the goal (see hybrid_astar)
    polish_fraction: float = 0.25  # after the first solution, search this fraction longer for a better one
    polish_min_expansions: int = 30
    max_expansions: int = 20000
    time_limit_s: float = 3.0


class Piece(NamedTuple):
    """One motion: a translation of signed length_m at curvature_per_m, or a turn in place."""

    curvature_per_m: float
    length_m: float
    turn_rad: float = 0.0

    @property
    def direction(self) -> int:
        if self.turn_rad != 0.0:
            return 0
        return 1 if self.length_m > 0 else -1


@dataclass(frozen=True)
class GeometricPath:
    """Dense poses (m, 3) with θ continuous (unwrapped); directions[i] and curvatures_per_m[i]
    belong to the motion that arrives at pose i (index 0 copies index 1). Direction 0 is a turn
    in place (unicycle). The curvature is the steering's: dθ = κ ds with ds signed (negative in
    reverse), so tan(steer) = κ · wheelbase whichever way the car drives."""

    poses: np.ndarray
    directions: np.ndarray
    curvatures_per_m: np.ndarray
    expansions: int
    seconds: float

    @property
    def length_m(self) -> float:
        return float(np.sum(np.hypot(*np.diff(self.poses[:, :2], axis=0).T)))


# ---------------------------------------------------------------------------- collision checking
def inflate_convex(ccw: np.ndarray, clearance_m: float) -> np.ndarray:
    """Every edge pushed out by clearance_m (mitred corners), which contains the clearance disc sum."""
    n, h = halfplanes(ccw)
    h = h + clearance_m
    n2, h2 = np.roll(n, 1, axis=0), np.roll(h, 1, axis=0)  # edge k−1 meets edge k at vertex k
    det = n2[:, 0] * n[:, 1] - n2[:, 1] * n[:, 0]
    x = (h2 * n[:, 1] - h * n2[:, 1]) / det
    y = (n2[:, 0] * h - n[:, 0] * h2) / det
    return np.stack([x, y], axis=1)


def _padded(polys: tuple[np.ndarray, ...]) -> np.ndarray:
    """(k, n_max, 2): shorter polygons repeat their last vertex, which changes no projection."""
    n_max = max(len(p) for p in polys)
    return np.stack([np.vstack([p, np.repeat(p[-1:], n_max - len(p), axis=0)]) for p in polys])


def _edge_normals(verts: np.ndarray) -> np.ndarray:
    """Unit normals of the edges of (…, n, 2) polygons; zero for the zero-length padding edges."""
    e = np.roll(verts, -1, axis=-2) - verts
    n = np.stack([e[..., 1], -e[..., 0]], axis=-1)
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    return np.divide(n, norm, out=np.zeros_like(n), where=norm > 1e-12)


class FootprintChecker:
    """Exact separating-axis test of the inflated footprint at many poses against convex obstacles.

    Two convex polygons are disjoint iff their projections on some edge normal of either are
    disjoint; touching counts as a collision. A pose–obstacle pair is skipped when the footprint's
    bounding disc lies wholly outside one of the obstacle's half-planes, a cheap sufficient test.

    Continuous safety: when no vertex moves more than 2 × clearance between consecutive checked
    poses, every point of the true footprint in between lies within clearance of its place at one
    of the two checked poses (point speed is a convex function of the body point, so vertices
    move most), hence inside an inflated footprint that was found free.
    """

    def __init__(self, problem: PlanningProblem, clearance_m: float) -> None:
        self.footprint = inflate_convex(footprint_array(problem.vehicle), clearance_m)
        self.body_normals = _edge_normals(self.footprint)
        self.center_b = self.footprint.mean(axis=0)
        self.radius = float(np.max(np.linalg.norm(self.footprint - self.center_b, axis=1)))
        self.n_obstacles = len(problem.obstacles)
        if self.n_obstacles:
            self.obstacles = _padded(problem.obstacles)
            self.obstacle_normals = _edge_normals(self.obstacles)
            # half-planes padded with a repeat of a real one, so that the max over edges is exact
            planes = [halfplanes(o) for o in problem.obstacles]
            n_max = self.obstacles.shape[1]
            self.plane_n = np.stack([np.vstack([n, np.repeat(n[-1:], n_max - len(n), axis=0)]) for n, _ in planes])
            self.plane_h = np.stack([np.concatenate([h, np.repeat(h[-1:], n_max - len(h))]) for _, h in planes])
            proj = np.einsum("ked,kjd->kej", self.obstacle_normals, self.obstacles)
            self.plane_min, self.plane_max = proj.min(axis=2), proj.max(axis=2)  # (k, E), 0 for padding
        body = self.footprint @ self.body_normals.T  # (na vertices, na normals)
        self.body_min, self.body_max = body.min(axis=0), body.max(axis=0)

    def centers(self, poses: np.ndarray) -> np.ndarray:
        c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        cb = self.center_b
        return np.stack([poses[:, 0] + c * cb[0] - s * cb[1], poses[:, 1] + s * cb[0] + c * cb[1]], axis=1)

    def disc_gap(self, poses: np.ndarray, only: np.ndarray | None = None) -> np.ndarray:
        """(m, k) lower bounds on the gap between each pose's bounding disc and each obstacle (or
        each obstacle of the index array `only`): positive means certainly disjoint, by at least
        that much."""
        n, h = (self.plane_n, self.plane_h) if only is None else (self.plane_n[only], self.plane_h[only])
        sep = np.einsum("md,ked->mke", self.centers(poses), n) - h[None]
        return sep.max(axis=2) - self.radius

    def collides(self, poses: np.ndarray, only: np.ndarray | None = None) -> np.ndarray:
        """(m, 3) poses → (m,) bool; only: the indices of the obstacles that can be hit at all
        (None: every obstacle)."""
        hit = np.zeros(len(poses), dtype=bool)
        if not self.n_obstacles or not len(poses) or (only is not None and not len(only)):
            return hit
        pi, oj = np.nonzero(self.disc_gap(poses, only) <= 0.0)
        if not len(pi):
            return hit
        if only is not None:
            oj = only[oj]
        pp = poses[pi]
        c, s = np.cos(pp[:, 2])[:, None], np.sin(pp[:, 2])[:, None]
        # Work in the body frame, where the footprint is constant: its projections on any axis are
        # a product with the fixed vertex matrix, and obstacle intervals on their own normals are
        # constants shifted by the pose.
        on = self.obstacle_normals[oj]  # (p, E, 2) world
        on_b = np.stack([c * on[..., 0] + s * on[..., 1], -s * on[..., 0] + c * on[..., 1]], axis=2)
        fp = on_b @ self.footprint.T  # (p, E, na): footprint on obstacle normals, minus n·t
        shift = on[..., 0] * pp[:, 0, None] + on[..., 1] * pp[:, 1, None]
        lo, hi = fp.min(axis=2) + shift, fp.max(axis=2) + shift
        sep_o = ((lo > self.plane_max[oj]) | (hi < self.plane_min[oj])).any(axis=1)
        todo = np.nonzero(~sep_o)[0]
        if not len(todo):
            return hit
        ob = self.obstacles[oj[todo]] - pp[todo, None, :2]  # (q, nb, 2) relative, world axes
        ct, st = c[todo], s[todo]
        ob_b = np.stack([ct * ob[..., 0] + st * ob[..., 1], -st * ob[..., 0] + ct * ob[..., 1]], axis=2)
        op = ob_b @ self.body_normals.T  # (q, nb, na): obstacle on footprint normals
        sep_f = ((op.min(axis=1) > self.body_max[None]) | (op.max(axis=1) < self.body_min[None])).any(axis=1)
        hit[pi[todo[~sep_f]]] = True
        return hit

    def max_vertex_motion(self, piece: Piece) -> float:
        """Largest distance any footprint vertex travels along the piece."""
        x, y = self.footprint[:, 0], self.footprint[:, 1]
        if piece.turn_rad:
            return abs(piece.turn_rad) * float(np.max(np.hypot(x, y)))
        k = piece.curvature_per_m
        return abs(piece.length_m) * float(np.max(np.hypot(1.0 - k * y, k * x)))


# ---------------------------------------------------------------------------- motion sampling
def sample_piece(pose: np.ndarray, piece: Piece, n: int) -> np.ndarray:
    """(n, 3) poses at fractions 1/n … 1 of the piece from pose (the start pose excluded)."""
    f = np.arange(1, n + 1) / n
    x, y, th = pose
    if piece.turn_rad:
        return np.stack([np.full(n, x), np.full(n, y), th + f * piece.turn_rad], axis=1)
    s = f * piece.length_m
    k = piece.curvature_per_m
    if abs(k) < 1e-12:
        return np.stack([x + s * math.cos(th), y + s * math.sin(th), np.full(n, th)], axis=1)
    th1 = th + k * s
    return np.stack([x + (np.sin(th1) - math.sin(th)) / k, y - (np.cos(th1) - math.cos(th)) / k, th1], axis=1)


class _Chunk(NamedTuple):
    poses: np.ndarray
    directions: np.ndarray
    curvatures: np.ndarray


def _sample_pieces(pose: np.ndarray, pieces: tuple[Piece, ...], checker: FootprintChecker, step: float) -> _Chunk:
    parts, dirs, curv = [], [], []
    for piece in pieces:
        n = max(1, math.ceil(checker.max_vertex_motion(piece) / step))
        samples = sample_piece(pose, piece, n)
        parts.append(samples)
        dirs.append(np.full(n, piece.direction))
        curv.append(np.full(n, 0.0 if piece.turn_rad else piece.curvature_per_m))
        pose = samples[-1]
    return _Chunk(np.vstack(parts), np.concatenate(dirs), np.concatenate(curv))


def _free(chunk: _Chunk, checker: FootprintChecker, batch: int = 256, coarse: int = 8) -> bool:
    """Collision-free check of every pose; every coarse-th pose first, since a blocked shot is
    usually blocked over many consecutive poses and so is rejected at a fraction of the cost."""
    if checker.collides(chunk.poses[::coarse]).any():
        return False
    for i in range(0, len(chunk.poses), batch):
        if checker.collides(chunk.poses[i : i + batch]).any():
            return False
    return True


# ---------------------------------------------------------------------------- scales and region
@dataclass(frozen=True)
class _Scales:
    """Lengths derived from the footprint and the config (metres)."""

    clearance: float
    check_step: float
    cell: float
    step: float
    radius: float  # turning radius of the search's arcs
    gear_change_cost: float
    steer_change_cost: float
    turn_cost_per_rad: float
    rs_range: float
    pad: float
    inradius: float  # of the inflated footprint around its vertex mean, for the 2-D grid


def _scales(vehicle: VehicleModel, config: SearchConfig, end_gap_m: float) -> _Scales:
    fp = footprint_array(vehicle)
    extent = fp.max(axis=0) - fp.min(axis=0)
    length = float(max(extent))
    area = float(shapely.Polygon(fp).area)
    clearance = config.clearance_m if config.clearance_m is not None else config.clearance_fraction * math.sqrt(area)
    clearance = min(clearance, config.end_clearance_fraction * end_gap_m)
    # 2 × clearance between checks keeps the continuous sweep free (FootprintChecker).
    check_step = min(config.check_step_m, 2.0 * clearance) if clearance > 0 else config.check_step_m
    per_length = config.cells_per_length if isinstance(vehicle, BicycleModel) else config.cells_per_length_unicycle
    cell = config.xy_cell_m or length / per_length
    step = config.step_m or 1.5 * math.sqrt(2.0) * cell
    if isinstance(vehicle, BicycleModel):
        radius = vehicle.wheelbase_m / math.tan(config.steer_fraction * vehicle.steer_max_rad)
    else:
        radius = step / config.unicycle_turn_step_rad
    inflated = inflate_convex(fp, clearance)
    n, h = halfplanes(inflated)
    inradius = float(np.min(h - n @ inflated.mean(axis=0)))
    return _Scales(
        clearance=clearance,
        check_step=check_step,
        cell=cell,
        step=step,
        radius=radius,
        gear_change_cost=config.gear_change_cost_m if config.gear_change_cost_m is not None else 0.5 * length,
        steer_change_cost=config.steer_change_cost_m if config.steer_change_cost_m is not None else 0.1 * step,
        turn_cost_per_rad=_turn_cost_per_rad(vehicle),
        rs_range=config.reeds_shepp_heuristic_range_m or 2.0 * radius + length,
        pad=config.region_pad_m if config.region_pad_m is not None else 2.0 * radius + length,
        inradius=inradius,
    )


def _turn_cost_per_rad(vehicle: VehicleModel) -> float:
    """A turn in place takes about as long per radian as driving v_max / ω_max metres."""
    if isinstance(vehicle, BicycleModel):
        return 0.0
    return vehicle.v_max_mps / vehicle.omega_max_radps


def _end_gap(problem: PlanningProblem) -> float:
    """Smallest distance from the true footprint at the start or the goal to an obstacle."""
    if not problem.obstacles:
        return math.inf
    obstacles = shapely.MultiPolygon([shapely.Polygon(o) for o in problem.obstacles])
    return min(shapely.Polygon(problem.footprint_at(pose)).distance(obstacles)
               for pose in (problem.start.pose, problem.goal.pose))


# ---------------------------------------------------------------------------- 2-D heuristic grid
class HeuristicGrid:
    """Shortest 8-connected grid distance from each cell to the goal for the footprint centre.

    A cell is blocked only when every point of it is closer to an obstacle than the footprint's
    inradius, i.e. when no pose whatever of the vehicle has its centre there. A vehicle path thus
    always maps to a grid path: an infinite cost proves the goal unreachable, and finite costs are
    a cheap cost-to-go around the obstacles.
    """

    def __init__(self, lo: np.ndarray, cell: float, blocked: np.ndarray, goal_xy: np.ndarray) -> None:
        self.lo, self.cell, self.shape = lo, cell, blocked.shape
        goal = self.index(goal_xy[None, :])[0]
        self.cost = self._dijkstra(blocked, goal) if goal >= 0 else np.full(self.shape, np.inf)

    @staticmethod
    def blocked_cells(problem: PlanningProblem, lo: np.ndarray, hi: np.ndarray, cell: float,
                      inradius: float) -> np.ndarray:
        """(ny, nx) mask of the cells that no footprint centre can occupy (see the class doc)."""
        shape = (int(math.ceil((hi[1] - lo[1]) / cell)) + 1, int(math.ceil((hi[0] - lo[0]) / cell)) + 1)
        xs, ys = lo[0] + cell * np.arange(shape[1]), lo[1] + cell * np.arange(shape[0])
        blocked = np.zeros(shape, dtype=bool)
        threshold = inradius - 0.5 * math.sqrt(2.0) * cell
        for obs in problem.obstacles:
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

    def lookup(self, xy: np.ndarray) -> np.ndarray:
        idx = self.index(xy)
        flat = self.cost.ravel()
        return np.where(idx >= 0, flat[np.maximum(idx, 0)], np.inf)


# ---------------------------------------------------------------------------- primitives and shots
def _primitives(vehicle: VehicleModel, config: SearchConfig, sc: _Scales) -> list[tuple[Piece, float, int]]:
    """(piece, cost, steer level index) per primitive; the level index prices steering changes."""
    out = []
    levels = config.steer_levels if isinstance(vehicle, BicycleModel) else (-1.0, 0.0, 1.0)
    for direction in (1, -1):
        factor = 1.0 if direction > 0 else config.reverse_cost_factor
        for i, level in enumerate(levels):
            out.append((Piece(level / sc.radius, direction * sc.step), sc.step * factor, i))
    if not isinstance(vehicle, BicycleModel):
        turn = config.unicycle_turn_step_rad
        for sign in (1, -1):
            out.append((Piece(0.0, 0.0, sign * turn), turn * sc.turn_cost_per_rad, len(levels) // 2))
    return out


def _reeds_shepp_shots(pose: np.ndarray, goal: np.ndarray, sc: _Scales, count: int) -> list[tuple[Piece, ...]]:
    paths = reeds_shepp_paths(tuple(pose), tuple(goal), sc.radius)[:count]
    return [tuple(Piece(k, s) for k, s in p.pieces()) for p in paths]


def _rotate_straight_rotate(pose: np.ndarray, goal: np.ndarray) -> list[tuple[Piece, ...]]:
    """Unicycle shots: turn to face (or back towards) the goal, drive straight, turn to its heading."""
    dx, dy = goal[0] - pose[0], goal[1] - pose[1]
    dist = math.hypot(dx, dy)
    if dist < 1e-9:
        return [(Piece(0.0, 0.0, float(wrap_angle(goal[2] - pose[2]))),)]
    shots = []
    for direction in (1, -1):
        heading = math.atan2(dy, dx) + (0.0 if direction > 0 else math.pi)
        first = float(wrap_angle(heading - pose[2]))
        last = float(wrap_angle(goal[2] - heading))
        pieces = tuple(p for p in (Piece(0.0, 0.0, first), Piece(0.0, direction * dist), Piece(0.0, 0.0, last))
                       if p.turn_rad or p.length_m)
        shots.append(pieces)
    # the smaller total rotation first
    return sorted(shots, key=lambda ps: sum(abs(p.turn_rad) for p in ps))


# ---------------------------------------------------------------------------- the search
class _Node(NamedTuple):
    pose: np.ndarray
    g: float
    parent: int
    chunk: _Chunk | None
    direction: int
    level: int


class _Context:
    """What both search directions share: scales, collision checker, region and primitives."""

    def __init__(self, problem: PlanningProblem, config: SearchConfig) -> None:
        self.problem, self.config = problem, config
        self.vehicle = problem.vehicle
        self.is_bicycle = isinstance(self.vehicle, BicycleModel)
        self.sc = _scales(self.vehicle, config, _end_gap(problem))
        self.checker = FootprintChecker(problem, self.sc.clearance)
        self.start = problem.start.pose.as_array()
        self.goal = problem.goal.pose.as_array()
        corners = np.vstack([self.start[None, :2], self.goal[None, :2], *problem.obstacles])
        self.lo, self.hi = corners.min(axis=0) - self.sc.pad, corners.max(axis=0) + self.sc.pad
        self.primitives = _primitives(self.vehicle, config, self.sc)
        step = self.sc.check_step
        self.prim_chunks = [_sample_pieces(np.zeros(3), (p,), self.checker, step) for p, _, _ in self.primitives]
        self.prim_motion = np.array([self.checker.max_vertex_motion(p) for p, _, _ in self.primitives])
        # All primitives' body-frame samples in one array, so an expansion moves them at once.
        self.prim_poses = np.vstack([c.poses for c in self.prim_chunks])
        self.prim_starts = np.cumsum([0, *[len(c.poses) for c in self.prim_chunks]])[:-1]
        self.prim_of_row = np.repeat(np.arange(len(self.prim_chunks)), [len(c.poses) for c in self.prim_chunks])
        levels = config.steer_levels if self.is_bicycle else (-1.0, 0.0, 1.0)
        self.straight_level = min(range(len(levels)), key=lambda i: abs(levels[i]))
        self.grid_cell = min(self.sc.cell, 0.5 * self.sc.inradius)
        self.blocked = HeuristicGrid.blocked_cells(problem, self.lo, self.hi, self.grid_cell, self.sc.inradius)

    def key(self, pose: np.ndarray) -> tuple[int, int, int]:
        """The state cell, anchored at the start so that translating a scene changes nothing."""
        return self.keys(pose[None, :])[0]

    def keys(self, poses: np.ndarray) -> list[tuple[int, int, int]]:
        """`key` of each of (m, 3) poses."""
        b = self.config.heading_bins
        ix = np.floor((poses[:, :2] - self.start[:2]) / self.sc.cell).astype(int)
        ih = np.floor((poses[:, 2] % (2 * math.pi)) / (2 * math.pi) * b).astype(int) % b
        return list(zip(ix[:, 0].tolist(), ix[:, 1].tolist(), ih.tolist()))

    def shots(self, pose: np.ndarray, target: np.ndarray) -> list[tuple[Piece, ...]]:
        if self.is_bicycle:
            return _reeds_shepp_shots(pose, target, self.sc, self.config.shot_candidates)
        return _rotate_straight_rotate(pose, target)

    def pieces_cost(self, pieces: tuple[Piece, ...], direction: int) -> float:
        """Cost of driving pieces after arriving with direction (0 at the root: free start)."""
        cost = 0.0
        for piece in pieces:
            if piece.turn_rad:
                cost += abs(piece.turn_rad) * self.sc.turn_cost_per_rad
            else:
                cost += abs(piece.length_m) * (self.config.reverse_cost_factor if piece.length_m < 0 else 1.0)
            if direction != 0 and piece.direction != direction:
                cost += self.sc.gear_change_cost
            direction = piece.direction
        return cost


class _Tree:
    """A best-first search from root towards target, one expansion per `step`.

    Every successful analytic shot is recorded as a solution (cost, node, shot); the driver keeps
    searching a little after the first one and returns the cheapest.
    """

    def __init__(self, ctx: _Context, root: np.ndarray, target: np.ndarray, goal_tol: tuple[float, float]) -> None:
        self.ctx, self.root, self.target, self.goal_tol = ctx, root, target, goal_tol
        self.grid = HeuristicGrid(ctx.lo, ctx.grid_cell, ctx.blocked, ctx.checker.centers(target[None, :])[0])
        self.nodes = [_Node(root, 0.0, -1, None, 0, ctx.straight_level)]
        self.best_g = {ctx.key(root): 0.0}
        self.closed: set[tuple[int, int, int]] = set()
        self.heap = [(float(self.heuristic(root[None, :])[0]), 0)]
        self.expansions = 0
        self.solutions: list[tuple[float, int, _Chunk | None]] = []

    @property
    def unreachable(self) -> bool:
        return not np.isfinite(self.grid.lookup(self.ctx.checker.centers(self.root[None, :]))[0])

    @property
    def exhausted(self) -> bool:
        return not self.heap

    def best_cost(self) -> float:
        return min((c for c, _, _ in self.solutions), default=math.inf)

    def heuristic(self, poses: np.ndarray) -> np.ndarray:
        ctx, sc = self.ctx, self.ctx.sc
        h = np.maximum(self.grid.lookup(ctx.checker.centers(poses)), np.hypot(*(poses[:, :2] - self.target[:2]).T))
        if ctx.is_bicycle:
            for i in np.nonzero(h < sc.rs_range)[0]:
                h[i] = max(h[i], reeds_shepp_length(tuple(poses[i]), tuple(self.target), sc.radius))
        else:
            h += sc.turn_cost_per_rad * np.abs(wrap_angle(poses[:, 2] - self.target[2]))
        return h

    def step(self, bound: float) -> None:
        """Expand the best open node; bound is the cheapest solution of either direction so far."""
        while self.heap:
            f, idx = heapq.heappop(self.heap)
            node = self.nodes[idx]
            key = self.ctx.key(node.pose)
            if key not in self.closed:
                break
        else:
            return
        self.closed.add(key)
        self.expansions += 1
        h = (f - node.g) / self.ctx.config.heuristic_weight
        near = h < self.ctx.sc.rs_range
        if (self.expansions == 1 or near or self.expansions % self.ctx.config.shot_every == 0) and node.g + h < bound:
            self._shoot(idx)
        self._expand(idx)

    def _shoot(self, idx: int) -> None:
        node, ctx = self.nodes[idx], self.ctx
        for pieces in ctx.shots(node.pose, self.target):
            chunk = _sample_pieces(node.pose, pieces, ctx.checker, ctx.sc.check_step)
            if _free(chunk, ctx.checker):
                self.solutions.append((node.g + ctx.pieces_cost(pieces, node.direction), idx, chunk))
                return

    def _expand(self, idx: int) -> None:
        """Push the collision-free children of node idx; a child at the target is a solution."""
        ctx, node = self.ctx, self.nodes[idx]
        world = _moved(node.pose, ctx.prim_poses)
        ends = np.append(ctx.prim_starts[1:], len(world)) - 1
        blocked = self._blocked(node.pose, world)
        todo = []
        for p, key in enumerate(ctx.keys(world[ends])):
            if blocked[p]:
                continue
            piece, cost, level = ctx.primitives[p]
            g = node.g + cost + self._switch_cost(node, piece.direction, level)
            if key not in self.closed and g < self.best_g.get(key, math.inf):
                todo.append((p, key, g))
        if not todo:
            return
        # the heuristic (Reeds–Shepp near the target) only for the children that survive
        h = self.heuristic(world[[ends[p] for p, _, _ in todo]])
        for (p, key, g), h_p in zip(todo, h):
            if not np.isfinite(h_p) or g >= self.best_g.get(key, math.inf):
                continue
            (piece, _, level), body = ctx.primitives[p], ctx.prim_chunks[p]
            child = _Chunk(world[ctx.prim_starts[p] : ends[p] + 1], body.directions, body.curvatures)
            end = child.poses[-1]
            self.best_g[key] = g
            self.nodes.append(_Node(end, g, idx, child, piece.direction, level))
            if self._at_target(end):
                self.solutions.append((g, len(self.nodes) - 1, None))
            heapq.heappush(self.heap, (g + ctx.config.heuristic_weight * float(h_p), len(self.nodes) - 1))

    def _blocked(self, pose: np.ndarray, world: np.ndarray) -> np.ndarray:
        """Per primitive (world: all their samples from pose, `_Context.prim_poses` moved):
        leaves the region or hits an obstacle. No footprint point moves farther than the
        primitive's largest vertex motion, so a primitive whose motion stays below the pose's
        bounding-disc gap to every obstacle cannot hit anything and is not sampled, and the others
        are checked only against the obstacles within the largest such motion."""
        ctx = self.ctx
        outside = ~np.all((world[:, :2] >= ctx.lo) & (world[:, :2] <= ctx.hi), axis=1)
        blocked = np.logical_or.reduceat(outside, ctx.prim_starts)
        if not ctx.checker.n_obstacles:
            return blocked
        gaps = ctx.checker.disc_gap(pose[None, :])[0]
        check = ~blocked & (ctx.prim_motion >= gaps.min())
        if check.any():
            rows = check[ctx.prim_of_row]
            reach = np.flatnonzero(gaps <= ctx.prim_motion[check].max())
            hit = np.zeros(len(world), dtype=bool)
            hit[rows] = ctx.checker.collides(world[rows], reach)
            blocked |= np.logical_or.reduceat(hit, ctx.prim_starts)
        return blocked

    def _switch_cost(self, node: _Node, direction: int, level: int) -> float:
        if node.parent < 0:
            return 0.0  # the vehicle starts at rest: the first direction is free
        cost = self.ctx.sc.steer_change_cost * abs(level - node.level)
        return cost + (self.ctx.sc.gear_change_cost if direction != node.direction else 0.0)

    def _at_target(self, pose: np.ndarray) -> bool:
        return (math.hypot(pose[0] - self.target[0], pose[1] - self.target[1]) <= self.goal_tol[0]
                and abs(float(wrap_angle(pose[2] - self.target[2]))) <= self.goal_tol[1])

    def chunks(self, idx: int, shot: _Chunk | None) -> list[_Chunk]:
        """The motions from the root to node idx, then the shot."""
        out = [shot] if shot is not None else []
        while self.nodes[idx].chunk is not None:
            out.append(self.nodes[idx].chunk)
            idx = self.nodes[idx].parent
        return out[::-1]


def _moved(pose: np.ndarray, rel: np.ndarray) -> np.ndarray:
    """Body-frame poses (sampled from the origin) moved to start at pose."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    out = rel @ np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    out += pose
    return out


def _assemble(root: np.ndarray, chunks: list[_Chunk]) -> _Chunk:
    if not chunks:  # the root already satisfies the target
        return _Chunk(root[None, :].copy(), np.zeros(1, dtype=int), np.zeros(1))
    poses = np.vstack([root[None, :], *[c.poses for c in chunks]])
    dirs = np.concatenate([[chunks[0].directions[0]], *[c.directions for c in chunks]]).astype(int)
    curv = np.concatenate([[chunks[0].curvatures[0]], *[c.curvatures for c in chunks]])
    return _Chunk(poses, dirs, curv)


def _reversed(path: _Chunk) -> _Chunk:
    """The same curve driven the other way: pose order and direction (forward ↔ reverse) flip;
    the steering curvature (dθ / signed ds) does not, since both dθ and ds change sign."""
    poses = path.poses[::-1].copy()
    dirs = np.concatenate([[0], -path.directions[1:][::-1]])
    curv = np.concatenate([[0.0], path.curvatures[1:][::-1]])
    dirs[0], curv[0] = dirs[min(1, len(dirs) - 1)], curv[min(1, len(curv) - 1)]
    return _Chunk(poses, dirs, curv)


def hybrid_astar(problem: PlanningProblem, config: SearchConfig | None = None) -> GeometricPath | None:
    """A collision-free path from the start to the goal, or None when there is none (proved by the
    2-D grid) or the budget (max_expansions, time_limit_s) ran out.

    Two trees grow in turn, from the start and (config.bidirectional) from the goal: the second
    wins when the goal sits in a tight spot, from which getting out is easier than getting in.
    The path starts exactly at the start; it ends exactly at the goal after a shot, else within
    the internal tolerance.
    """
    config = config or SearchConfig()
    t0 = time.perf_counter()
    ctx = _Context(problem, config)
    if ctx.checker.collides(np.vstack([ctx.start, ctx.goal])).any():
        return None  # the inflated footprint touches an obstacle at an end
    tol = config.internal_tolerance_fraction
    goal_tol = (tol * problem.goal.position_tolerance_m, tol * problem.goal.heading_tolerance_rad)
    trees = [_Tree(ctx, ctx.start, ctx.goal, goal_tol)]
    if trees[0].unreachable:
        return None  # not even the footprint's inscribed disc gets through
    if config.bidirectional:
        trees.append(_Tree(ctx, ctx.goal, ctx.start, (0.0, 0.0)))  # the start must be met exactly
    first = None
    while sum(t.expansions for t in trees) < config.max_expansions and time.perf_counter() - t0 < config.time_limit_s:
        active = [t for t in trees if not t.exhausted]
        if not active:
            break
        for tree in active:
            tree.step(min(t.best_cost() for t in trees))
        total = sum(t.expansions for t in trees)
        if first is None and any(t.solutions for t in trees):
            first = total
        if first is not None and total >= first + max(config.polish_min_expansions, config.polish_fraction * first):
            break
    return _best_path(ctx, trees, sum(t.expansions for t in trees), time.perf_counter() - t0)


def _best_path(ctx: _Context, trees: list[_Tree], expansions: int, seconds: float) -> GeometricPath | None:
    found = [(cost, i, idx, shot) for i, t in enumerate(trees) for cost, idx, shot in t.solutions]
    if not found:
        return None
    _, i, idx, shot = min(found, key=lambda s: s[0])
    tree = trees[i]
    path = _assemble(tree.root, tree.chunks(idx, shot))
    if i == 1:
        path = _reversed(path)
        path.poses[-1] = ctx.goal  # the backward root: exact
    poses = path.poses
    poses[0] = ctx.start  # a shot ends on its target up to rounding; make the start exact
    poses[:, 2] = ctx.start[2] + np.concatenate([[0.0], np.cumsum(wrap_angle(np.diff(poses[:, 2])))])
    return GeometricPath(poses, path.directions, path.curvatures, expansions, seconds)


def goal_unreachable(problem: PlanningProblem, config: SearchConfig | None = None) -> bool:
    """True when the 2-D grid proves that no pose path joins start and goal: not even the
    footprint's inscribed disc gets through (a conservative proof, cells blocked only when no
    vehicle centre fits in them)."""
    ctx = _Context(problem, config or SearchConfig())
    return _Tree(ctx, ctx.start, ctx.goal, (0.0, 0.0)).unreachable
