"""Initial guesses τ₀ for Algorithm 1: the planner's own (search, line, constant) and a caller's
(e.g. the rest of the plan being driven), as collocated trajectories that begin at the start."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from bomp_core.geometry.polygons import wrap_angle
from bomp_core.model.problem import PlanningProblem
from bomp_core.model.vehicles import footprint_radius
from bomp_core.ocp.mesh import Mesh, Scheme
from bomp_core.ocp.rollout import Motion
from bomp_core.ocp.trajectory import Trajectory
from bomp_core.planner.config import InitialGuess, PlannerConfig
from bomp_core.planner.context import Budget
from bomp_core.planner.result import StageKind, StageStats
from bomp_core.search.config import SearchConfig
from bomp_core.search.hybrid_astar import goal_unreachable
from bomp_core.search.spacetime import spacetime_guess
from bomp_core.search.warmstart import SearchResult, search_guess, timed_guess

GUESS_SEGMENTS = 64  # the most linear segments a caller's Motion guess is resampled on
ANCHOR_FADE = 0.3  # fraction of t_f over which a guess's offset from the start fades out
GUESS_SAMPLES = 60  # footprints along a guess at which `relevant_obstacles` measures


@dataclass
class SearchMemo:
    """The searches of one plan call, by their settings (None: no path found), so that Algorithm 1
    again on more stage-1 nodes times the same path on them rather than searching again: among
    static obstacles the path does not depend on the nodes, and in a large scene its search takes
    seconds. Among moving ones the timing is the search's own work, and it runs again."""

    paths: dict[SearchConfig, SearchResult | None] = field(default_factory=dict)


def default_guess(
    config: PlannerConfig, problem: PlanningProblem, stages: list[StageStats], budget: Budget = Budget(),
    memo: SearchMemo | None = None,
) -> Trajectory | None:
    """The planner's own τ₀, None when the search proves the goal unreachable. SEARCH is a
    collision-free Hybrid A* path in the right homotopy (timed to yield to moving obstacles,
    `bomp_core.search.spacetime`); LINE runs the body origin along the
    straight segment to the goal (heading turning the short way) at half the speed limit;
    CONSTANT is the paper's: the start state held, zero controls. memo: the plan call's earlier
    searches of this problem (`SearchMemo`)."""
    kind = config.initial_guess
    if kind is InitialGuess.SEARCH:
        reuse = memo is not None and not problem.is_dynamic and config.search in memo.paths
        t = time.perf_counter()
        if reuse:
            found = _retimed(memo.paths[config.search], problem, config.stage1.nodes)
        else:
            search = config.search.within(budget.left_s())  # the search shares the plan's time budget
            guess = spacetime_guess if problem.is_dynamic else search_guess
            found = guess(problem, config.stage1.nodes, search, stop=budget.spent)
            if memo is not None and not problem.is_dynamic and not budget.spent():
                memo.paths[config.search] = found[1] if found else None
        status = "found" if found else "no path (straight-line guess instead)"
        its = found[1].expansions if found and not reuse else 0
        stages.append(StageStats("search", None, config.stage1.nodes, its, status + (" earlier" if reuse else ""),
                                 time.perf_counter() - t, 0.0, 0, 0, StageKind.SEARCH))
        if found is not None:
            return found[0]
        if not reuse and goal_unreachable(problem, config.search):
            return None
        kind = InitialGuess.LINE
    return simple_guess(problem, kind, config.stage1.nodes, config.t_final_guess_s)


def _retimed(path: SearchResult | None, problem: PlanningProblem, n_nodes: int) -> tuple[Trajectory, SearchResult] | None:
    """An earlier search's path timed on n_nodes, as `search_guess` times its own."""
    if path is None:
        return None
    return timed_guess(path, problem.vehicle, n_nodes, problem.beta, start_steer_rad=problem.start.steer_rad), path


def simple_guess(problem: PlanningProblem, kind: InitialGuess, n: int, t_final_s: float | None = None) -> Trajectory:
    """LINE or CONSTANT on one LGL segment of n nodes (see `default_guess`)."""
    vehicle = problem.vehicle
    start = problem.start.pose.as_array()
    goal = problem.goal.pose.as_array()
    dist = math.hypot(*(goal[:2] - start[:2]))
    tf = t_final_s or max(2.0, 2.0 * dist / vehicle.v_max_mps)
    x = np.zeros((len(vehicle.state_names), n))
    u = np.zeros((len(vehicle.control_names), n))
    x[:3] = start[:, None]
    if vehicle.is_car and problem.start.steer_rad is not None:
        x[3] = problem.start.steer_rad
    if kind is InitialGuess.LINE:
        s = Mesh.single(n).node_s
        x[:2] = start[:2, None] + s[None, :] * (goal[:2] - start[:2])[:, None]
        x[2] = start[2] + s * float(wrap_angle(goal[2] - start[2]))
        u[0, 1:-1] = dist / tf
    return Trajectory(vehicle.state_names, vehicle.control_names, x, u, tf)


def as_trajectory(guess: Trajectory | Motion) -> Trajectory:
    """A caller's guess as a collocated trajectory: a Motion on linear segments between its
    samples (at most GUESS_SEGMENTS of them), which keeps its gear changes."""
    if isinstance(guess, Trajectory):
        return guess
    knots = guess.times_s[np.linspace(0, len(guess.times_s) - 1, min(GUESS_SEGMENTS, len(guess.times_s) - 1) + 1).astype(int)]
    mesh = Mesh(tuple(knots / guess.t_final_s), (2,) * (len(knots) - 1), Scheme.LGR)
    return guess.on_mesh(mesh)


def anchored(guess: Trajectory, problem: PlanningProblem, fade: float = ANCHOR_FADE) -> Trajectory:
    """The guess moved to begin exactly at the start: the offset at t = 0 fades out linearly over
    the first `fade` of the time span. A replan's guess (the rest of the plan) begins where the
    robot should be, not where odometry says it is; starting the solver consistent with the
    fixed initial state saves iterations."""
    states = guess.states.copy()
    offset = problem.start.pose.as_array() - states[:3, 0]
    offset[2] = float(wrap_angle(offset[2]))
    weight = np.clip(1.0 - 0.5 * (guess.tau + 1.0) / fade, 0.0, 1.0)
    states[:3] += offset[:, None] * weight[None, :]
    return replace(guess, states=states)


def relevant_obstacles(problem: PlanningProblem, guess: Trajectory | Motion, config: PlannerConfig) -> set[int]:
    """Obstacles within `constraints.obstacle_horizon` footprint radii of the guessed footprints:
    the ones a plan from this guess starts with."""
    if not problem.obstacles:
        return set()
    radii = config.moving.obstacle_horizon if problem.is_dynamic else config.constraints.obstacle_horizon
    horizon = radii * footprint_radius(problem.vehicle)
    times = np.linspace(0.0, guess.t_final_s, GUESS_SAMPLES)
    states, _ = guess.at(times)
    near = problem.timed_obstacles().distances(states[:3].T, times).min(axis=0) <= horizon
    return set(np.flatnonzero(near).tolist())
