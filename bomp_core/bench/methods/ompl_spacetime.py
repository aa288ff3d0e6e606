"""OMPL in space-time as a `bomp bench --cases moving` method (`ompl-st`; the `ompl` wheel, setup.py's
`bench` extra): the field's standard answer to moving obstacles, a sampling planner with time as a
dimension.

The space is OMPL's `SpaceTimeStateSpace` over the Reeds–Shepp space of the static OMPL peers
(`bomp_core.bench.methods.ompl`: the same radius, region, inflated footprint and check step), with
the vehicle's cruise speed as its speed bound. A state (x, y, θ, t) is valid when the inflated
footprint at (x, y, θ) overlaps no obstacle where that obstacle is at t (`TimedObstacles`, the
project's one footprint test at an instant).

Edges are timed as they are driven (`spacetime_edges`). The robot cannot keep to OMPL's own
interpolation, constant speed along a Reeds–Shepp curve: it stops at every change of curvature and
ramps its speed under its limits (`bomp_core.search.drive`). So an edge from (a, t_a) to (b, t_b)
means: stand at a, then drive the shortest Reeds–Shepp path to b exactly as `drive` drives it,
arriving at t_b. The motion validator checks that timeline, standing and driving, against every
obstacle at each instant, and rejects an edge that goes back in time or whose drive does not fit
in t_b − t_a (which OMPL's speed bound alone would admit). The plan is the same edges driven one
after another, so what is driven is what was checked, at the times it was checked; it is then
validated against the true motion like every other method's plan. Standing before each drive
rather than after keeps every state's time exact, the goal's too.

The goal is a region over all arrival times: the goal pose at any time from which the footprint
at rest there stays clear for `REST_HORIZON_S` (as validation asks), sampled among the times of a
grid on which that holds. The planner is RRTConnect: its goal tree grows backward in time from
sampled arrivals, so it needs no guess of when to arrive. RRT (one tree, biased towards a sampled
arrival) solved fewer TurtleBot3 scenes within the same budget (docs/benchmarks.md). Neither
improves a plan, and the wheel has no STRRT*, the planner made for this space, so `solve_here`
bounds the time as STRRT* does: attempts with a growing time bound until a plan, then attempts
that must arrive sooner, within the budget.

The car is left out of the bench (`fits`). It plans in Reeds–Shepp × time at its minimum turning
radius, but every change of curvature is a stop with the wheels turned at rest (up to 1.4 s full
lock to full lock, `spacetime_edges`), so few sampled (state, time) pairs can be joined by a
drive, and each check integrates a drive in Python (about a millisecond): RRTConnect planned 1 of
the 20 parking scenes at 2 s, none of two at 12 s, nor the first with its pedestrian removed at
4 s. The burger (a differential drive) plans at the radius of its cruise speed and full turn
rate, as the static peers do. Each solve runs in a fresh process, so a seed reproduces the plan
(as `ompl.solve_fresh`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from bomp_core.bench.methods.ompl import SOLVE_SHARE, Budget, Found, exact_solve, in_fresh_process
from bomp_core.bench.methods.spacetime_edges import Checker, SpaceTime, space_time, timed_motion
from bomp_core.geometry.polygons import wrap_angle
from bomp_core.model.problem import PlanningProblem
from bomp_core.planner import PlanResult
from bomp_core.planner.quick import validated_plan
from bomp_core.planner.result import blocked_result
from bomp_core.validation import validate

METHOD_NAME = "ompl-st"
# Attempts (see solve_here): the first time bound is FIRST_BOUND_FACTOR × the earliest arrival
# plus FIRST_BOUND_EXTRA_S, grown by BOUND_GROWTH after an attempt that found nothing within its
# ATTEMPT_SHARE of the budget; after a plan, the next attempt must arrive IMPROVE_S sooner.
FIRST_BOUND_FACTOR = 1.2
FIRST_BOUND_EXTRA_S = 5.0
BOUND_GROWTH = 1.5
ATTEMPT_SHARE = 0.25
IMPROVE_S = 1.0
RANGE_FRACTION = 0.1  # the planner's extension step, of the space-time extent


def _put(state, pose: np.ndarray, t_s: float) -> None:
    state[0].setX(float(pose[0]))
    state[0].setY(float(pose[1]))
    state[0].setYaw(float(wrap_angle(pose[2])))  # OMPL's SO(2) bounds: [-π, π)
    state[1].position = float(t_s)


def _get(state) -> np.ndarray:
    return np.array([state[0].getX(), state[0].getY(), state[0].getYaw(), state[1].position])


def _validator(ob, info, checker: Checker):
    class Validator(ob.MotionValidator):
        def checkMotion(self, a, b, *last_valid) -> bool:
            x, y = _get(a), _get(b)
            return checker.edge_free(x[:3], x[3], y[:3], y[3])

    return Validator(info)


def _goal(ob, info, rs, checker: Checker, arrivals: np.ndarray, rng: np.random.Generator):
    """The goal pose at any arrival time from which it may rest there (see the module doc)."""
    goal_pose = checker.problem.goal.pose.as_array()
    target = rs.allocState()
    target.setX(float(goal_pose[0]))
    target.setY(float(goal_pose[1]))
    target.setYaw(float(wrap_angle(goal_pose[2])))
    threshold = checker.st.static.goal_threshold_m

    class Arrival(ob.GoalSampleableRegion):
        def __init__(self) -> None:
            super().__init__(info)
            self.setThreshold(threshold)

        def distanceGoal(self, state) -> float:
            d = rs.distance(state[0], target)
            if d <= threshold and not checker.rest_free(_get(state)[:3], state[1].position):
                return threshold + d + 1.0  # there, but run into while at rest
            return d

        def sampleGoal(self, state) -> None:
            _put(state, goal_pose, float(rng.choice(arrivals)))

        def maxSampleCount(self) -> int:
            return len(arrivals)

    return Arrival()


class SpaceTimePlanner(StrEnum):
    """The wheel's planners tried in space-time; the bench's method is RRTConnect."""

    RRTCONNECT = "RRTConnect"
    RRT = "RRT"


@dataclass(frozen=True)
class _Ompl:
    """The modules of the `ompl` wheel, the Reeds–Shepp space and the checker, for each attempt."""

    ob: object
    og: object
    rs: object
    checker: Checker
    planner: SpaceTimePlanner


def _reeds_shepp(ob, st: SpaceTime):
    rs = ob.ReedsSheppStateSpace(st.static.radius_m)
    bounds = ob.RealVectorBounds(2)
    for i in range(2):
        bounds.setLow(i, float(st.static.lo[i]))
        bounds.setHigh(i, float(st.static.hi[i]))
    rs.setBounds(bounds)
    return rs


def _attempt(o: _Ompl, arrivals: np.ndarray, bound_s: float, rng: np.random.Generator, stop) -> np.ndarray | None:
    """The planner in space-time with times up to bound_s and the given arrivals, until stop();
    the path's states, None without an exact solution."""
    ob, og, checker = o.ob, o.og, o.checker
    space = ob.SpaceTimeStateSpace(o.rs, checker.st.v_max_mps)
    space.setTimeBounds(checker.st.t_start_s, bound_s)
    setup = og.SimpleSetup(space)
    setup.setStateValidityChecker(lambda state: checker.state_free(*np.split(_get(state), [3])))
    info = setup.getSpaceInformation()
    info.setMotionValidator(_validator(ob, info, checker))
    start = space.allocState()
    _put(start, checker.problem.start.pose.as_array(), checker.st.t_start_s)
    setup.setStartState(start)
    setup.setGoal(_goal(ob, info, o.rs, checker, arrivals, rng))
    planner = getattr(og, o.planner.value)(info)
    extent = float(np.hypot(*(checker.st.static.hi - checker.st.static.lo)))
    planner.setRange(RANGE_FRACTION * (space.getSubspaceWeight(0) * extent + space.getSubspaceWeight(1) * bound_s))
    setup.setPlanner(planner)
    setup.setup()
    setup.solve(ob.PlannerTerminationCondition(stop))
    return _states(setup.getSolutionPath()) if setup.haveExactSolutionPath() else None


def solve_here(problem: PlanningProblem, budget: Budget, seed: int,
               planner: SpaceTimePlanner = SpaceTimePlanner.RRTCONNECT) -> Found:
    """One space-time solve in this process (reproducible only as the first in a process).

    The planner does not improve a plan, and sampling times up to a loose bound finds late
    arrivals, so attempts run in turn within the budget's solve share, as STRRT* bounds its time:
    the bound grows after an attempt that finds nothing within its share, and after a plan the
    next attempt must arrive sooner. The earliest plan is then shortcut (OMPL's simplifier, which
    calls the same validator) within what is left of the budget."""
    from ompl import base as ob, geometric as og, util as ou  # the `bench` extra, loaded where it runs

    t0 = time.perf_counter()
    ou.setLogLevel(ou.LOG_ERROR)
    ou.RNG.setSeed(seed)
    rng = np.random.default_rng(seed)
    st = space_time(problem)
    checker = Checker(problem, st)
    o = _Ompl(ob, og, _reeds_shepp(ob, st), checker, planner)
    arrivals = checker.arrivals() if checker.start_free() else np.zeros(0)
    t1 = time.perf_counter()
    deadline = math.inf if budget.seconds is None else t1 + budget.seconds
    most = math.inf if budget.checks is None else budget.checks

    def used(since_s: float, since_checks: int) -> float:
        """The share of the budget used since then."""
        return max((checker.calls - since_checks) / most, (time.perf_counter() - since_s) / (deadline - t1))

    best, bound, attempts = None, FIRST_BOUND_FACTOR * st.t_min_s + FIRST_BOUND_EXTRA_S, 0
    while len(arrivals) and used(t1, 0) < SOLVE_SHARE:
        mine = arrivals[arrivals <= bound]
        a_s, a_checks = time.perf_counter(), checker.calls
        stop = (lambda: used(t1, 0) >= SOLVE_SHARE or used(a_s, a_checks) >= ATTEMPT_SHARE)
        found = _attempt(o, mine, bound, rng, stop) if len(mine) else None
        attempts += 1
        if found is not None:
            best, bound = found, float(found[-1, 3]) - IMPROVE_S
        elif best is None:
            bound = min(BOUND_GROWTH * bound, st.t_max_s)
    t2 = time.perf_counter()
    status = (f"{attempts} attempts, arrival {best[-1, 3]:.2f} s" if best is not None else
              f"no plan in {attempts} attempts" if len(arrivals) else "no arrival at the goal stays clear")
    if best is None:
        return Found(np.zeros((0, 4)), False, status, t1 - t0, t2 - t1, 0.0, checker.calls)
    states = _simplified(o, best, lambda: used(t1, 0) >= 1.0)
    if not checker.path_free(states):
        states, status = best, status + "; simplified path rejected"
    return Found(states, True, status, t1 - t0, t2 - t1, time.perf_counter() - t2, checker.calls)


def _simplified(o: _Ompl, states: np.ndarray, stop) -> np.ndarray:
    """OMPL's shortcuts on the path, until stop(). They end at states that OMPL interpolates on
    its own curve: solve_here checks the result again as it will be driven."""
    ob, og, checker = o.ob, o.og, o.checker
    space = ob.SpaceTimeStateSpace(o.rs, checker.st.v_max_mps)
    space.setTimeBounds(float(states[0, 3]), float(states[-1, 3]))
    info = ob.SpaceInformation(space)
    info.setStateValidityChecker(lambda state: checker.state_free(*np.split(_get(state), [3])))
    info.setMotionValidator(_validator(ob, info, checker))
    info.setup()
    path = og.PathGeometric(info)
    for x in states:
        state = space.allocState()
        _put(state, x[:3], x[3])
        path.append(state)
    if not stop():
        og.PathSimplifier(info).simplify(path, ob.PlannerTerminationCondition(stop), False)
    return _states(path)


def _states(path) -> np.ndarray:
    states = [path.getState(i) for i in range(path.getStateCount())] if path is not None else []
    return np.array([_get(s) for s in states]).reshape(-1, 4)


def solve_fresh(problem: PlanningProblem, budget: Budget, seed: int,
                planner: SpaceTimePlanner = SpaceTimePlanner.RRTCONNECT) -> Found:
    """solve_here in a fresh process; RuntimeError when the process dies or overruns."""
    return in_fresh_process(__name__, solve_here, budget, problem, budget, seed, planner)


def fits(problem: PlanningProblem) -> bool:
    """Whether the bench runs this method on the problem: not on a car (see the module doc)."""
    return not problem.vehicle.is_car


class SpaceTimeMethod:
    """An OMPL planner in space-time with a fixed budget and seed, as a moving-bench method."""

    def __init__(self, budget: Budget = Budget(2.0), seed: int = 1,
                 planner: SpaceTimePlanner = SpaceTimePlanner.RRTCONNECT) -> None:
        self.budget, self.seed, self.planner = budget, int(seed), planner
        self.name = f"{METHOD_NAME}@{budget.label}"

    def plan(self, problem: PlanningProblem) -> PlanResult:
        """The plan driven and validated; build_s of its stage is the fresh process's cost."""
        t0 = time.perf_counter()
        blocked = blocked_result(problem)
        if blocked is not None:
            return blocked
        solved = exact_solve(problem, METHOD_NAME, self.budget,
                             lambda: solve_fresh(problem, self.budget, self.seed, self.planner), t0)
        if isinstance(solved, PlanResult):
            return solved
        found, stages = solved
        motion = timed_motion(Checker(problem, space_time(problem)), found.poses)
        return validated_plan(problem, motion, validate(problem, motion), stages, t0)
