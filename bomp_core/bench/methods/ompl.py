"""OMPL's geometric planners as `bomp bench` methods (`ompl-bitstar`, `ompl-rrtconnect`, …; the
`ompl` wheel, setup.py's `bench` extra).

The same scenario, footprint test and bounds as the rest of the bench: a state is valid when the
footprint, inflated by the search's clearance (`bomp_core.search.scales`: a few percent of its
size, shrunk near a tight start or goal), overlaps no obstacle by the one exact test
(`ObstacleSet`); motions are checked at steps short enough that no vertex moves more than twice
that clearance between checked states, so the true footprint's sweep is free as the search's is.

Spaces. The car plans in OMPL's Reeds–Shepp space at its minimum turning radius l / tan(steer_max).
The differential drive plans in a Reeds–Shepp space too, with the radius at which its cruise speed
needs its full turn rate (v / ω_max, 8 cm for the burger): a differential drive can follow every
such path (arcs tighter than that only slow it down), OMPL's native space keeps the planners' local
paths in C++ (the Python validity checker is the only callback), and its distance is the path
length, so the planners minimize what the robot drives. An SE(2) space with a turn–straight–turn
local planner would need a Python state space, and every interpolation would cross into Python.

Motions are checked by a motion validator of ours, not OMPL's discrete one: it samples the
project's shortest Reeds–Shepp path between the two states as the search samples its own motions
(`sample_pieces`, `is_free`: one vectorized test per motion rather than a Python call per state).
The simplified path (OMPL's shortcutting, within the budget) is rebuilt from those same
Reeds–Shepp pieces, so what is driven is exactly what was checked; it is driven under the
vehicle's limits (`bomp_core.search.drive`, stops at every curvature change) and validated like
every other method's plan.

Each solve runs in a fresh process forked from a server that has OMPL loaded: OMPL seeds its
random generators once per process, so only a fresh process reproduces a seed, and the process
exits without the bindings' leak report. The fork costs about 0.1 s, reported as `build_s` (apart
from T, as the collocation methods' NLP builds are).
"""

from __future__ import annotations

import math
import multiprocessing
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from bomp_core.planner.quick import drive_and_validate
from bomp_core.geometry.footprint import ObstacleSet, inflate_convex
from bomp_core.geometry.polygons import wrap_angle
from bomp_core.model.problem import PlanningProblem
from bomp_core.planner.result import blocked_result
from bomp_core.model.vehicles import VehicleModel, footprint_array
from bomp_core.planner import PlanResult, PlanStatus, StageKind, StageStats
from bomp_core.search.config import SearchConfig
from bomp_core.search.motion import motion_model
from bomp_core.search.pieces import Piece, is_free, sample_pieces
from bomp_core.search.reeds_shepp import reeds_shepp_paths
from bomp_core.search.scales import Scales, scales
from bomp_core.search.warmstart import cruise_speed_mps

OMPL_PREFIX = "ompl-"
GOAL_TOLERANCE_FRACTION = 0.3  # of the goal tolerances, for OMPL's goal threshold
# The anytime planners would spend a time budget on the search alone; this share of it goes to
# the solve, the rest (and whatever a planner that stops early leaves) to the shortcuts.
SOLVE_SHARE = 0.75


class OmplPlanner(StrEnum):
    BITSTAR = "bitstar"
    RRTCONNECT = "rrtconnect"
    AORRTC = "aorrtc"
    RRTSTAR = "rrtstar"

    @property
    def bench_name(self) -> str:
        return OMPL_PREFIX + self.value

    @property
    def class_name(self) -> str:
        return {"bitstar": "BITstar", "rrtconnect": "RRTConnect", "aorrtc": "AORRTC", "rrtstar": "RRTstar"}[self.value]


OMPL_NAMES = tuple(p.bench_name for p in OmplPlanner)


def planner_of(name: str) -> OmplPlanner:
    """"ompl-bitstar" → OmplPlanner.BITSTAR; ValueError for anything else."""
    if not name.startswith(OMPL_PREFIX):
        raise ValueError(f"not an OMPL method: {name!r}")
    return OmplPlanner(name[len(OMPL_PREFIX):])


def turning_radius_m(vehicle: VehicleModel, beta: float) -> float:
    """The Reeds–Shepp radius: the car's minimum, the differential drive's cruise speed over its
    turn rate (see the module doc)."""
    if vehicle.is_car:
        return vehicle.wheelbase_m / math.tan(vehicle.steer_max_rad)
    return cruise_speed_mps(vehicle, beta, 1.0) / vehicle.omega_max_radps


@dataclass(frozen=True)
class Setting:
    """What the validity checker and the space need: the inflated-footprint test, the region, the
    radius, the largest vertex motion between checked poses and OMPL's goal threshold."""

    obstacles: ObstacleSet
    lo: np.ndarray
    hi: np.ndarray
    radius_m: float
    check_step_m: float
    goal_threshold_m: float


def _search_scales(problem: PlanningProblem, config: SearchConfig) -> Scales:
    footprint = footprint_array(problem.vehicle)
    ends = np.vstack([problem.start.pose.as_array(), problem.goal.pose.as_array()])
    gap = float(problem.obstacle_set().distances(ends).min()) if problem.obstacles else math.inf
    return scales(footprint, motion_model(problem.vehicle), config, gap)


def setting(problem: PlanningProblem, config: SearchConfig = SearchConfig()) -> Setting:
    sc = _search_scales(problem, config)
    footprint = footprint_array(problem.vehicle)
    radius = turning_radius_m(problem.vehicle, problem.beta)
    corners = np.vstack([problem.start.pose.as_array()[None, :2], problem.goal.pose.as_array()[None, :2],
                         *problem.obstacles])
    goal = problem.goal
    threshold = GOAL_TOLERANCE_FRACTION * min(goal.position_tolerance_m, radius * goal.heading_tolerance_rad)
    return Setting(ObstacleSet(inflate_convex(footprint, sc.clearance), problem.obstacles),
                   corners.min(axis=0) - sc.pad, corners.max(axis=0) + sc.pad, radius, sc.check_step, threshold)


@dataclass(frozen=True)
class Found:
    """What a solve in the child process returns: the path's states (m, 3; in space-time m, 4 with
    the time last), whether it reaches the goal, the planner's status, the seconds it spent and the
    validity checks it made (states and motions)."""

    poses: np.ndarray
    exact: bool
    status: str
    setup_s: float
    solve_s: float
    simplify_s: float
    checks: int

    @property
    def planning_s(self) -> float:
        return self.setup_s + self.solve_s + self.simplify_s


@dataclass(frozen=True)
class Budget:
    """When a solve stops: after seconds of wall time, or after this many validity checks (a
    budget that a fixed seed reproduces exactly, since OMPL's work between checks does not depend
    on the clock); the simplification gets what the solve leaves of it."""

    seconds: float | None = 1.0
    checks: int | None = None

    def __post_init__(self) -> None:
        if self.seconds is None and self.checks is None:
            raise ValueError("a budget needs seconds or checks")

    @property
    def label(self) -> str:
        return f"{self.seconds:g}s" if self.checks is None else f"{self.checks}checks"


class _Checker:
    """The validity checker: the inflated footprint against the obstacles; counts its calls
    (states and motions)."""

    def __init__(self, s: Setting) -> None:
        self.setting, self.calls = s, 0

    def __call__(self, state) -> bool:
        self.calls += 1
        return not self.setting.obstacles.overlaps(np.array([_pose(state)]))[0]

    def motion_free(self, a, b) -> bool:
        """The motion between two OMPL states (see free)."""
        self.calls += 1
        return self.free(_pose(a), _pose(b))

    def free(self, start: tuple[float, float, float], end: tuple[float, float, float]) -> bool:
        """The shortest Reeds–Shepp path from start to end (as rebuilt_pieces rebuilds it), sampled
        and checked as the search checks its own motions."""
        s = self.setting
        pieces = tuple(Piece(k, d) for k, d in reeds_shepp_paths(start, end, s.radius_m)[0].pieces())
        if not pieces:
            return True
        return is_free(sample_pieces(np.array(start), pieces, s.obstacles.footprint, s.check_step_m), s.obstacles)

    def path_free(self, poses: np.ndarray) -> bool:
        return all(self.free(tuple(a), tuple(b)) for a, b in zip(poses, poses[1:]))


def _pose(state) -> tuple[float, float, float]:
    return (state.getX(), state.getY(), state.getYaw())


def _motion_validator(ob, info, checker: _Checker):
    """An OMPL MotionValidator that asks the checker (one vectorized test per motion instead of
    one Python call per state)."""

    class Validator(ob.MotionValidator):
        def checkMotion(self, a, b, *last_valid) -> bool:
            return checker.motion_free(a, b)

    return Validator(info)


def solve_here(problem: PlanningProblem, planner: OmplPlanner, budget: Budget, seed: int) -> Found:
    """One OMPL solve in this process (reproducible only as the first in a process, see the module
    doc): setup, solve within the budget, then simplify (shortcuts) within what is left of it."""
    from ompl import base as ob, geometric as og, util as ou  # the `bench` extra, loaded where it runs

    t0 = time.perf_counter()
    ou.setLogLevel(ou.LOG_ERROR)
    ou.RNG.setSeed(seed)
    s = setting(problem)
    space = ob.ReedsSheppStateSpace(s.radius_m)
    bounds = ob.RealVectorBounds(2)
    for i in range(2):
        bounds.setLow(i, float(s.lo[i]))
        bounds.setHigh(i, float(s.hi[i]))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    checker = _Checker(s)
    setup.setStateValidityChecker(checker)
    ends = []
    for pose in (problem.start.pose, problem.goal.pose):
        state = space.allocState()
        state.setX(pose.x)
        state.setY(pose.y)
        state.setYaw(float(wrap_angle(pose.theta)))  # OMPL's SO(2) bounds: [-π, π)
        ends.append(state)
    setup.setStartAndGoalStates(ends[0], ends[1], s.goal_threshold_m)
    info = setup.getSpaceInformation()
    validator = _motion_validator(ob, info, checker)
    info.setMotionValidator(validator)
    setup.setPlanner(getattr(og, planner.class_name)(info))
    setup.setup()
    t1 = time.perf_counter()
    deadline = math.inf if budget.seconds is None else t1 + budget.seconds
    most = math.inf if budget.checks is None else budget.checks

    def spent(share: float = 1.0) -> bool:
        return checker.calls >= share * most or time.perf_counter() >= t1 + share * (deadline - t1)

    status = str(setup.solve(ob.PlannerTerminationCondition(lambda: spent(SOLVE_SHARE))))
    t2 = time.perf_counter()
    exact = bool(setup.haveExactSolutionPath())
    path = setup.getSolutionPath() if setup.haveSolutionPath() else None
    raw = _poses(path)
    if exact and not spent():
        setup.getPathSimplifier().simplify(path, ob.PlannerTerminationCondition(spent), False)
    poses = _poses(path)
    # A shortcut keeps the part of an edge up to a point that OMPL interpolates on its own
    # Reeds–Shepp curve, which is not always the project's (see rebuilt_pieces), so that part was
    # never checked as we drive it: every edge is checked again, and the planner's own path
    # (whose edges the validator saw) is kept when the simplified one fails.
    if not checker.path_free(poses):
        poses, status = raw, status + "; simplified path rejected"
    if not checker.path_free(poses):
        exact, status = False, status + "; an edge is not free"
    return Found(poses, exact, status, t1 - t0, t2 - t1, time.perf_counter() - t2, checker.calls)


def _poses(path) -> np.ndarray:
    states = [path.getState(i) for i in range(path.getStateCount())] if path is not None else []
    return np.array([_pose(st) for st in states]).reshape(-1, 3)


def in_fresh_process(module: str, solve: Callable[..., Found], budget: Budget, *args: object) -> Found:
    """solve(*args) in a fresh process forked from a server that has OMPL and module loaded (OMPL
    seeds its generators once per process); RuntimeError when the process dies or overruns."""
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["ompl.geometric", module])
    with ProcessPoolExecutor(1, mp_context=ctx, max_tasks_per_child=1) as pool:
        try:
            future = pool.submit(solve, *args)
            return future.result(timeout=3.0 * (budget.seconds or 60.0) + 60.0)
        except (BrokenProcessPool, TimeoutError) as exc:
            raise RuntimeError(f"OMPL process failed: {type(exc).__name__}") from exc


def solve_fresh(problem: PlanningProblem, planner: OmplPlanner, budget: Budget, seed: int) -> Found:
    """solve_here in a fresh process; RuntimeError when the process dies or overruns."""
    return in_fresh_process(__name__, solve_here, budget, problem, planner, budget, seed)


def rebuilt_pieces(found: Found, radius_m: float) -> list[Piece]:
    """The pieces between consecutive states: the project's shortest Reeds–Shepp paths, the very
    motions the validator checked (OMPL's own Reeds–Shepp code sometimes returns a longer word;
    its distance then overestimates the edge, which costs the planner only optimality)."""
    pieces: list[Piece] = []
    for a, b in zip(found.poses, found.poses[1:]):
        pieces += [Piece(k, s) for k, s in reeds_shepp_paths(tuple(a), tuple(b), radius_m)[0].pieces()]
    return pieces


def exact_solve(problem: PlanningProblem, name: str, budget: Budget, solve: Callable[[], Found],
                t0: float) -> tuple[Found, list[StageStats]] | PlanResult:
    """A solve in a fresh process as one bench stage (its build_s the process's cost): the exact
    path found and its stage, or the failed result (the process lost, or no exact solution
    within the budget)."""
    try:
        found = solve()
    except RuntimeError as exc:
        return PlanResult(PlanStatus.FAILED, str(exc), problem, total_s=time.perf_counter() - t0)
    spawn_s = max(time.perf_counter() - t0 - found.planning_s, 0.0)
    stages = [StageStats(name, None, len(found.poses), found.checks, found.status, found.planning_s, spawn_s,
                         0, 0, StageKind.SEARCH)]
    if not found.exact:
        return PlanResult(PlanStatus.FAILED, f"no exact solution within {budget.label} ({found.status})", problem,
                          stages=tuple(stages), total_s=time.perf_counter() - t0)
    return found, stages


class OmplMethod:
    """One OMPL planner with a fixed budget and seed, as a bench method."""

    def __init__(self, planner: OmplPlanner, budget: Budget, seed: int) -> None:
        self.planner, self.budget, self.seed = planner, budget, int(seed)
        self.name = f"{planner.bench_name}@{budget.label}"

    def plan(self, problem: PlanningProblem) -> PlanResult:
        t0 = time.perf_counter()
        blocked = blocked_result(problem)
        if blocked is not None:
            return blocked
        solved = exact_solve(problem, self.planner.bench_name, self.budget,
                             lambda: solve_fresh(problem, self.planner, self.budget, self.seed), t0)
        if isinstance(solved, PlanResult):
            return solved
        found, stages = solved
        miss = float(np.hypot(*(found.poses[-1, :2] - problem.goal.pose.as_array()[:2])))
        if miss > problem.goal.position_tolerance_m:
            return PlanResult(PlanStatus.FAILED, f"OMPL's exact solution ends {miss:.3f} m from the goal", problem,
                              stages=tuple(stages), total_s=time.perf_counter() - t0)
        pieces = rebuilt_pieces(found, turning_radius_m(problem.vehicle, problem.beta))
        return drive_and_validate(problem, pieces, stages, t0)
