"""Hybrid A* over (x, y, θ) with the vehicle's own footprint: the geometric half of the warm start.

The search expands short motion primitives (bicycle: arcs at a few steering angles, forward and
reverse; unicycle: forward/reverse arcs and turns in place), keys the states by a coarse
(x, y, θ) grid so that each cell is expanded once, and tries an exact analytic shot to the goal
(Reeds–Shepp for the bicycle, rotate–straight–rotate for the unicycle) on the way. Every pose
of every primitive and shot is checked against all obstacles with the footprint inflated by a
clearance, at steps small enough that the true footprint's continuous sweep is collision-free
too (see `bomp_core.search.scales`).

Distances and costs are metres of travel; a turn in place costs an equivalent length.

Modules: `config` (settings), `motion` (one model per vehicle: primitives, shots, heuristic
terms), `pieces` (motions and their sampling), `scales` (derived lengths), `grid` (the 2-D
heuristic), `tree` (one search direction); this module drives the two trees.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from bomp_core.geometry.polygons import wrap_angle
from bomp_core.model.problem import PlanningProblem
from bomp_core.ocp.nlp import never
from bomp_core.search.config import SearchConfig
from bomp_core.search.pieces import GeometricPath, assemble, reversed_chunk
from bomp_core.search.tree import Context, Tree


def hybrid_astar(problem: PlanningProblem, config: SearchConfig | None = None,
                 stop: Callable[[], bool] | None = None) -> GeometricPath | None:
    """A collision-free path from the start to the goal, or None when there is none (proved by the
    2-D grid) or the budget (max_expansions, time_limit_s) ran out. stop: polled at every
    expansion; once true the search ends as at its time limit (a plan's deadline, or a caller
    that no longer wants the plan).

    Two trees grow in turn, from the start and (config.bidirectional) from the goal: the second
    wins when the goal sits in a tight spot, from which getting out is easier than getting in.
    The path starts exactly at the start; it ends exactly at the goal after a shot, else within
    the internal tolerance. A geometric search: it sees the static obstacles only (moving ones
    are yielded to by the timing, `bomp_core.search.spacetime`).
    """
    config = config or SearchConfig()
    t0 = time.perf_counter()
    ctx = Context(problem.static_part(), config)
    if ctx.obstacles.overlaps(np.vstack([ctx.start, ctx.goal])).any():
        return None  # the inflated footprint touches an obstacle at an end
    tol = config.goal.internal_tolerance_fraction
    goal_tol = (tol * problem.goal.position_tolerance_m, tol * problem.goal.heading_tolerance_rad)
    trees = [Tree(ctx, ctx.start, ctx.goal, goal_tol)]
    if trees[0].unreachable:
        return None  # not even the footprint's inscribed disc gets through
    if config.bidirectional:
        trees.append(Tree(ctx, ctx.goal, ctx.start, (0.0, 0.0)))  # the start must be met exactly
    first = None
    stop = stop or never
    while sum(t.expansions for t in trees) < config.max_expansions and time.perf_counter() - t0 < config.time_limit_s:
        if stop():
            break
        active = [t for t in trees if not t.exhausted]
        if not active:
            break
        for tree in active:
            tree.step(min(t.best_cost() for t in trees))
        total = sum(t.expansions for t in trees)
        if first is None and any(t.solutions for t in trees):
            first = total
        if first is not None and total >= first + max(config.goal.polish_min_expansions, config.goal.polish_fraction * first):
            break
    return _best_path(ctx, trees, sum(t.expansions for t in trees), time.perf_counter() - t0)


def _best_path(ctx: Context, trees: list[Tree], expansions: int, seconds: float) -> GeometricPath | None:
    found = [(cost, i, idx, shot) for i, t in enumerate(trees) for cost, idx, shot in t.solutions]
    if not found:
        return None
    _, i, idx, shot = min(found, key=lambda s: s[0])
    tree = trees[i]
    path = assemble(tree.root, tree.chunks(idx, shot))
    if i == 1:
        path = reversed_chunk(path)
        path.poses[-1] = ctx.goal  # the backward root: exact
    poses = path.poses
    poses[0] = ctx.start  # a shot ends on its target up to rounding; make the start exact
    poses[:, 2] = ctx.start[2] + np.concatenate([[0.0], np.cumsum(wrap_angle(np.diff(poses[:, 2])))])
    return GeometricPath(poses, path.directions, path.curvatures, expansions, seconds)


def goal_unreachable(problem: PlanningProblem, config: SearchConfig | None = None) -> bool:
    """True when the 2-D grid proves that no pose path joins start and goal: not even the
    footprint's inscribed disc gets through (a conservative proof, cells blocked only when no
    vehicle centre fits in them); static obstacles only, as the search sees them."""
    ctx = Context(problem.static_part(), config or SearchConfig())
    return Tree(ctx, ctx.start, ctx.goal, (0.0, 0.0)).unreachable
