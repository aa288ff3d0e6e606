"""The search's path as a plan: a motion a robot can start driving at once, before the optimum.

`search_plan` runs the planner's Hybrid A* (its warm start, `bomp_core.search.warmstart`) in the
problem's local frame, drives the path exactly under the vehicle's limits (`bomp_core.search.drive`,
rest to rest on every piece) and validates that motion like every plan. It is the bench's `search`
method, and `BompPlanner.plan_quick`: the node's first motion towards a goal from rest, driven
while the optimised plan (seeded with its rest) is computed, which then takes over in motion; for
that the search keeps the clearance the safety margin gives the optimised plans
(`margin_clearance_m`). `drive_and_validate` is the same for any geometric path (the OMPL peers').

A start in motion (a replan that takes over from a running plan) first brakes to rest under the
limits the path is driven at (`bomp_core.search.drive.braking`); the search plans from where that
stops, with moving obstacles where they will be then, and the two are validated as one motion.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import numpy as np

from bomp_core.geometry.polygons import halfplanes
from bomp_core.model.problem import PlanningProblem, Pose, Start
from bomp_core.model.vehicles import footprint_array, footprint_center
from bomp_core.ocp.rollout import Motion, joined
from bomp_core.planner.config import PlannerConfig
from bomp_core.planner.result import PlanResult, PlanStatus, StageKind, StageStats, blocked_result
from bomp_core.search.drive import UndrivablePath, braking, drive, path_pieces
from bomp_core.search.pieces import GeometricPath, Piece
from bomp_core.search.spacetime import YieldConfig, warped_motion, yield_timing, yielding_search
from bomp_core.search.warmstart import TimingConfig
from bomp_core.search.warmstart import search_guess
from bomp_core.validation import ValidationReport, validate


def drive_and_validate(problem: PlanningProblem, pieces: list[Piece], stages: list[StageStats],
                       t0: float) -> PlanResult:
    """The pieces driven from the start under the limits (and, among moving obstacles, timed to
    yield to them: `bomp_core.search.spacetime`) and validated; a failure says why."""
    t = time.perf_counter()
    try:
        motion = _driven(problem, pieces)
    except UndrivablePath as exc:
        return PlanResult(PlanStatus.FAILED, f"not drivable within the limits: {exc}", problem,
                          stages=tuple(stages), total_s=time.perf_counter() - t0)
    if problem.is_dynamic:
        warp, _ = yield_timing(problem, _poses_of(motion), motion.t_final_s)
        motion = warped_motion(motion, warp) if warp is not None else motion
    return _validated(problem, motion, stages, t, t0)


def _driven(problem: PlanningProblem, pieces: list[Piece]) -> Motion:
    return drive(problem.vehicle, problem.start.pose.as_array(), pieces, problem.beta, problem.start.steer_rad)


def _poses_of(motion: Motion) -> Callable[[np.ndarray], np.ndarray]:
    return lambda t: motion.at(t)[0][:3].T


def _validated(problem: PlanningProblem, motion: Motion, stages: list[StageStats], t: float, t0: float) -> PlanResult:
    report = validate(problem, motion)
    stages.append(StageStats("drive+validate", None, len(motion.times_s), 0, "validated" if report.ok else "failed",
                             time.perf_counter() - t, 0.0, 0, 0, StageKind.SEARCH))
    return validated_plan(problem, motion, report, stages, t0)


def validated_plan(problem: PlanningProblem, motion: Motion, report: ValidationReport, stages: list[StageStats],
                   t0: float) -> PlanResult:
    """A driven motion as a plan by its validation: SUCCESS when it holds, else FAILED with the
    reasons and the motion kept as unvalidated; total_s counts from t0."""
    total = time.perf_counter() - t0
    if report.ok:
        return PlanResult(PlanStatus.SUCCESS, "validated", problem, motion, stages=tuple(stages), total_s=total,
                          validation=report)
    return PlanResult(PlanStatus.FAILED, "validation failed: " + "; ".join(report.reasons), problem,
                      stages=tuple(stages), total_s=total, validation=report, unvalidated=motion)


def margin_clearance_m(problem: PlanningProblem) -> float:
    """The clearance the MJ safety margin δ keeps at the footprint's sides: J ≥ δ keeps the
    footprint scaled by 1/(1 − δ) about its centre off every obstacle (`bomp_core.collision.j2`),
    which moves each edge out by δ/(1 − δ) times its distance from the centre; the largest."""
    footprint = footprint_array(problem.vehicle) - footprint_center(problem.vehicle)
    _, h = halfplanes(footprint)
    delta = problem.safety_margin
    return float(delta / (1.0 - delta) * np.max(h))


def search_plan(problem: PlanningProblem, config: PlannerConfig = PlannerConfig(),
                stop: Callable[[], bool] | None = None) -> PlanResult:
    """The search's path, driven and validated (SUCCESS: of this method; see the module docstring).
    stop: polled by the search (`hybrid_astar`), e.g. a plan's deadline or cancellation."""
    t0 = time.perf_counter()
    blocked = blocked_result(problem)
    if blocked is not None:
        return blocked
    brake = _braking(problem)
    if brake is not None:
        return _after_braking(problem, brake, config, t0, stop)
    dx, dy = -problem.start.pose.x, -problem.start.pose.y
    local = problem.translated(dx, dy)
    if local.is_dynamic:
        result = _yielding_search_plan(local, config, t0, stop)
    else:
        found = search_guess(local, config.stage1.nodes, config.search, stop=stop)
        stages = [_search_stage(found, t0)]
        result = (drive_and_validate(local, path_pieces(_geometric(found[1])), stages, t0) if found is not None
                  else _no_path(local, stages, t0))
    move = (lambda m: m.translated(-dx, -dy) if m is not None else None)
    return PlanResult(result.status, result.reason, problem, move(result.trajectory), stages=result.stages,
                      total_s=result.total_s, validation=result.validation, unvalidated=move(result.unvalidated))


def _braking(problem: PlanningProblem) -> Motion | None:
    start, vehicle = problem.start, problem.vehicle
    second = (start.steer_rad or 0.0) if vehicle.is_car else start.omega_radps
    return braking(vehicle, start.pose.as_array(), start.v_mps, second, problem.beta)


def _after_braking(problem: PlanningProblem, brake: Motion, config: PlannerConfig, t0: float,
                   stop: Callable[[], bool] | None) -> PlanResult:
    """The start in motion braked to rest, then the search's plan from there (module docstring)."""
    end = brake.states[:, -1]
    steer = float(end[3]) if problem.vehicle.is_car else None
    at_rest = dataclasses.replace(problem, start=Start(Pose(*map(float, end[:3])), steer)).advanced(brake.t_final_s)
    then = search_plan(at_rest, config, stop)
    stages = list(then.stages)
    if then.trajectory is None:
        return PlanResult(then.status, f"after braking to rest: {then.reason}", problem, stages=tuple(stages),
                          total_s=time.perf_counter() - t0, validation=then.validation)
    return _validated(problem, joined(brake, then.trajectory), stages, time.perf_counter(), t0)


def _yielding_search_plan(local: PlanningProblem, config: PlannerConfig, t0: float,
                          stop: Callable[[], bool] | None) -> PlanResult:
    """Among moving obstacles: the search's path driven, timed to yield, searched again around a
    meeting that no timing avoids (`bomp_core.search.spacetime.yielding_search`)."""

    def timed(found):
        try:
            motion = _driven(local, path_pieces(_geometric(found[1])))
        except UndrivablePath:
            return None, None
        return _poses_of(motion), motion

    found, motion, warp = yielding_search(local, config.stage1.nodes, config.search, TimingConfig(), YieldConfig(),
                                          timed, stop)
    stages = [_search_stage(found, t0)]
    if found is None or motion is None:
        return _no_path(local, stages, t0)
    return _validated(local, warped_motion(motion, warp) if warp is not None else motion, stages,
                      time.perf_counter(), t0)


def _geometric(res) -> GeometricPath:
    return GeometricPath(res.poses, res.directions, res.curvatures_per_m, res.expansions, res.seconds)


def _search_stage(found, t0: float) -> StageStats:
    return StageStats("search", None, len(found[1].poses) if found else 0, found[1].expansions if found else 0,
                      "found" if found else "no path", time.perf_counter() - t0, 0.0, 0, 0, StageKind.SEARCH)


def _no_path(problem: PlanningProblem, stages: list[StageStats], t0: float) -> PlanResult:
    return PlanResult(PlanStatus.FAILED, "the search found no path", problem, stages=tuple(stages),
                      total_s=time.perf_counter() - t0)
