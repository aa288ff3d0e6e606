"""The Hybrid A* tree: best-first expansion of motion primitives from a root towards a target,
with analytic shots on the way (see `bomp_core.search.hybrid_astar`)."""

from __future__ import annotations

import heapq
import math
from typing import NamedTuple

import numpy as np

from bomp_core.geometry.footprint import ObstacleSet, inflate_convex
from bomp_core.geometry.polygons import wrap_angle
from bomp_core.model.problem import PlanningProblem
from bomp_core.model.vehicles import footprint_array
from bomp_core.search.config import SearchConfig
from bomp_core.search.grid import HeuristicGrid
from bomp_core.search.motion import motion_model, primitives
from bomp_core.search.pieces import (
    COARSE_EVERY, Chunk, Piece, batches_free, max_vertex_motion, sample_pieces, sample_pieces_every,
)
from bomp_core.search.scales import scales


def _end_gap(problem: PlanningProblem) -> float:
    """Smallest distance from the true footprint at the start or the goal to an obstacle."""
    if not problem.obstacles:
        return math.inf
    ends = np.vstack([problem.start.pose.as_array(), problem.goal.pose.as_array()])
    return float(problem.obstacle_set().distances(ends).min())


class _Node(NamedTuple):
    pose: np.ndarray
    g: float
    parent: int
    chunk: Chunk | None
    direction: int
    level: int


class Context:
    """What both search directions share: motion model, scales, the obstacles (tested with the
    footprint inflated by the clearance), region and primitives."""

    def __init__(self, problem: PlanningProblem, config: SearchConfig) -> None:
        self.problem, self.config = problem, config
        self.model = motion_model(problem.vehicle)
        footprint = footprint_array(problem.vehicle)
        self.sc = scales(footprint, self.model, config, _end_gap(problem))
        self.obstacles = ObstacleSet(inflate_convex(footprint, self.sc.clearance), problem.obstacles)
        self.start = problem.start.pose.as_array()
        self.goal = problem.goal.pose.as_array()
        corners = np.vstack([self.start[None, :2], self.goal[None, :2], *problem.obstacles])
        self.lo, self.hi = corners.min(axis=0) - self.sc.pad, corners.max(axis=0) + self.sc.pad
        self.primitives = primitives(self.model, config, self.sc.step, self.sc.radius)
        step, inflated = self.sc.check_step, self.obstacles.footprint
        self.prim_chunks = [sample_pieces(np.zeros(3), (p,), inflated, step) for p, _, _ in self.primitives]
        self.prim_motion = np.array([max_vertex_motion(inflated, p) for p, _, _ in self.primitives])
        # All primitives' body-frame samples in one array, so an expansion moves them at once.
        self.prim_poses = np.vstack([c.poses for c in self.prim_chunks])
        self.prim_starts = np.cumsum([0, *[len(c.poses) for c in self.prim_chunks]])[:-1]
        self.prim_of_row = np.repeat(np.arange(len(self.prim_chunks)), [len(c.poses) for c in self.prim_chunks])
        levels = self.model.steer_levels(config)
        self.straight_level = min(range(len(levels)), key=lambda i: abs(levels[i]))
        self.grid_cell = min(self.sc.cell, 0.5 * self.sc.inradius)
        self.blocked = HeuristicGrid.blocked_cells(problem.obstacles, self.lo, self.hi, self.grid_cell, self.sc.inradius)

    def key(self, pose: np.ndarray) -> tuple[int, int, int]:
        """The state cell, anchored at the start so that translating a scene changes nothing."""
        return self.keys(pose[None, :])[0]

    def keys(self, poses: np.ndarray) -> list[tuple[int, int, int]]:
        """`key` of each of (m, 3) poses."""
        b = self.config.grid.heading_bins
        ix = np.floor((poses[:, :2] - self.start[:2]) / self.sc.cell).astype(int)
        ih = np.floor((poses[:, 2] % (2 * math.pi)) / (2 * math.pi) * b).astype(int) % b
        return list(zip(ix[:, 0].tolist(), ix[:, 1].tolist(), ih.tolist()))

    def shots(self, pose: np.ndarray, target: np.ndarray) -> list[tuple[Piece, ...]]:
        return self.model.shots(pose, target, self.sc.radius, self.config.goal.shot_candidates)

    def pieces_cost(self, pieces: tuple[Piece, ...], direction: int) -> float:
        """Cost of driving pieces after arriving with direction (0 at the root: free start)."""
        cost = 0.0
        for piece in pieces:
            if piece.turn_rad:
                cost += abs(piece.turn_rad) * self.sc.turn_cost_per_rad
            else:
                cost += abs(piece.length_m) * (self.config.costs.reverse_cost_factor if piece.length_m < 0 else 1.0)
            if direction != 0 and piece.direction != direction:
                cost += self.sc.gear_change_cost
            direction = piece.direction
        return cost


class Tree:
    """A best-first search from root towards target, one expansion per `step`.

    Every successful analytic shot is recorded as a solution (cost, node, shot); the driver keeps
    searching a little after the first one and returns the cheapest.
    """

    def __init__(self, ctx: Context, root: np.ndarray, target: np.ndarray, goal_tol: tuple[float, float]) -> None:
        self.ctx, self.root, self.target, self.goal_tol = ctx, root, target, goal_tol
        self.grid = HeuristicGrid(ctx.lo, ctx.grid_cell, ctx.blocked, ctx.obstacles.centers(target[None, :])[0])
        self.nodes = [_Node(root, 0.0, -1, None, 0, ctx.straight_level)]
        self.best_g = {ctx.key(root): 0.0}
        self.closed: set[tuple[int, int, int]] = set()
        self.heap = [(float(self.heuristic(root[None, :])[0]), 0)]
        self.expansions = 0
        self.solutions: list[tuple[float, int, Chunk | None]] = []

    @property
    def unreachable(self) -> bool:
        return not np.isfinite(self.grid.lookup(self.ctx.obstacles.centers(self.root[None, :]))[0])

    @property
    def exhausted(self) -> bool:
        return not self.heap

    def best_cost(self) -> float:
        return min((c for c, _, _ in self.solutions), default=math.inf)

    def heuristic(self, poses: np.ndarray) -> np.ndarray:
        ctx, sc = self.ctx, self.ctx.sc
        h = np.maximum(self.grid.lookup(ctx.obstacles.centers(poses)), np.hypot(*(poses[:, :2] - self.target[:2]).T))
        return ctx.model.heuristic(h, poses, self.target, sc.radius, sc.rs_range)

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
        if (self.expansions == 1 or near or self.expansions % self.ctx.config.goal.shot_every == 0) and node.g + h < bound:
            self._shoot(idx)
        self._expand(idx)

    def _shoot(self, idx: int) -> None:
        node, ctx = self.nodes[idx], self.ctx
        footprint, step = ctx.obstacles.footprint, ctx.sc.check_step
        for pieces in ctx.shots(node.pose, self.target):
            # `is_free`'s coarse poses first, so that a blocked shot is never sampled in full
            coarse = sample_pieces_every(node.pose, pieces, footprint, step, COARSE_EVERY)
            if self._surely_blocked(coarse) or ctx.obstacles.overlaps(coarse).any():
                continue
            chunk = sample_pieces(node.pose, pieces, footprint, step)
            if batches_free(chunk.poses, ctx.obstacles):
                self.solutions.append((node.g + ctx.pieces_cost(pieces, node.direction), idx, chunk))
                return

    def _expand(self, idx: int) -> None:
        """Push the collision-free children of node idx; a child at the target is a solution."""
        ctx, node = self.ctx, self.nodes[idx]
        world = moved(node.pose, ctx.prim_poses)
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
            child = Chunk(world[ctx.prim_starts[p] : ends[p] + 1], body.directions, body.curvatures)
            end = child.poses[-1]
            self.best_g[key] = g
            self.nodes.append(_Node(end, g, idx, child, piece.direction, level))
            if self._at_target(end):
                self.solutions.append((g, len(self.nodes) - 1, None))
            heapq.heappush(self.heap, (g + ctx.config.heuristic_weight * float(h_p), len(self.nodes) - 1))

    def _blocked(self, pose: np.ndarray, world: np.ndarray) -> np.ndarray:
        """Per primitive (world: all their samples from pose, `Context.prim_poses` moved):
        leaves the region or hits an obstacle. No footprint point moves farther than the
        primitive's largest vertex motion, so a primitive whose motion stays below the pose's
        bounding-disc gap to every obstacle cannot hit anything and is not sampled, and the others
        are checked only against the obstacles within the largest such motion."""
        ctx = self.ctx
        outside = ~np.all((world[:, :2] >= ctx.lo) & (world[:, :2] <= ctx.hi), axis=1)
        blocked = np.logical_or.reduceat(outside, ctx.prim_starts)
        if not ctx.obstacles.n_obstacles:
            return blocked
        gaps = ctx.obstacles.disc_gap(pose[None, :])[0]
        check = ~blocked & (ctx.prim_motion >= gaps.min())
        if check.any():
            rows = check[ctx.prim_of_row]
            reach = np.flatnonzero(gaps <= ctx.prim_motion[check].max())
            hit = np.zeros(len(world), dtype=bool)
            hit[rows] = ctx.obstacles.overlaps(world[rows], reach)
            blocked |= np.logical_or.reduceat(hit, ctx.prim_starts)
        return blocked

    def _surely_blocked(self, poses: np.ndarray) -> bool:
        """Some pose has its footprint centre in a cell that no centre can occupy (`HeuristicGrid`):
        a cheap, exact rejection before the separating-axis test."""
        return bool(self.grid.occupied(self.ctx.obstacles.centers(poses)).any())

    def _switch_cost(self, node: _Node, direction: int, level: int) -> float:
        if node.parent < 0:
            return 0.0  # the vehicle starts at rest: the first direction is free
        cost = self.ctx.sc.steer_change_cost * abs(level - node.level)
        return cost + (self.ctx.sc.gear_change_cost if direction != node.direction else 0.0)

    def _at_target(self, pose: np.ndarray) -> bool:
        return (math.hypot(pose[0] - self.target[0], pose[1] - self.target[1]) <= self.goal_tol[0]
                and abs(float(wrap_angle(pose[2] - self.target[2]))) <= self.goal_tol[1])

    def chunks(self, idx: int, shot: Chunk | None) -> list[Chunk]:
        """The motions from the root to node idx, then the shot."""
        out = [shot] if shot is not None else []
        while self.nodes[idx].chunk is not None:
            out.append(self.nodes[idx].chunk)
            idx = self.nodes[idx].parent
        return out[::-1]


def moved(pose: np.ndarray, rel: np.ndarray) -> np.ndarray:
    """Body-frame poses (sampled from the origin) moved to start at pose."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    out = rel @ np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    out += pose
    return out
