"""The search's path as a plan: a motion a robot can start driving at once, before the optimum.

`search_plan` runs the planner's Hybrid A* (its warm start, `bomp_core.search.warmstart`) in the
problem's local frame, drives the path exactly under the vehicle's limits (`bomp_core.search.drive`,
rest to rest on every piece) and validates that motion like every plan. It is the bench's `search`
method, and `BompPlanner.plan_quick`: the node's first motion towards a goal from rest, driven
while the optimised plan (seeded with its rest) is computed, which then takes over in motion; for
that the search keeps the clearance the safety margin gives the optimised plans
(`margin_clearance_m`). `drive_and_validate` is the same for any geometric path (the OMPL peers').
"""

from __future__ import annotations

import time

import numpy as np

from bomp_core.geometry.polygons import halfplanes
from bomp_core.model.problem import PlanningProblem
from bomp_core.model.vehicles import footprint_array, footprint_center
from bomp_core.planner.config import PlannerConfig
from bomp_core.planner.result import PlanResult, PlanStatus, StageKind, StageStats, blocked_result
from bomp_core.search.drive import UndrivablePath, drive, path_pieces
from bomp_core.search.pieces import GeometricPath, Piece
from bomp_core.search.warmstart import search_guess
from bomp_core.validation import validate


def drive_and_validate(problem: PlanningProblem, pieces: list[Piece], stages: list[StageStats],
                       t0: float) -> PlanResult:
    """The pieces driven from the start under the limits and validated; a failure says why."""
    t = time.perf_counter()
    try:
        motion = drive(problem.vehicle, problem.start.pose.as_array(), pieces, problem.beta, problem.start.steer_rad)
    except UndrivablePath as exc:
        return PlanResult(PlanStatus.FAILED, f"not drivable within the limits: {exc}", problem,
                          stages=tuple(stages), total_s=time.perf_counter() - t0)
    report = validate(problem, motion)
    stages.append(StageStats("drive+validate", None, len(motion.times_s), 0, "validated" if report.ok else "failed",
                             time.perf_counter() - t, 0.0, 0, 0, StageKind.SEARCH))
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


def search_plan(problem: PlanningProblem, config: PlannerConfig = PlannerConfig()) -> PlanResult:
    """The search's path, driven and validated (SUCCESS: of this method; see the module docstring)."""
    t0 = time.perf_counter()
    blocked = blocked_result(problem)
    if blocked is not None:
        return blocked
    dx, dy = -problem.start.pose.x, -problem.start.pose.y
    local = problem.translated(dx, dy)
    found = search_guess(local, config.stage1_nodes, config.search)
    stages = [StageStats("search", None, len(found[1].poses) if found else 0, found[1].expansions if found else 0,
                         "found" if found else "no path", time.perf_counter() - t0, 0.0, 0, 0, StageKind.SEARCH)]
    if found is None:
        return PlanResult(PlanStatus.FAILED, "the search found no path", problem, stages=tuple(stages),
                          total_s=time.perf_counter() - t0)
    res = found[1]
    path = GeometricPath(res.poses, res.directions, res.curvatures_per_m, res.expansions, res.seconds)
    result = drive_and_validate(local, path_pieces(path), stages, t0)
    move = (lambda m: m.translated(-dx, -dy) if m is not None else None)
    return PlanResult(result.status, result.reason, problem, move(result.trajectory), stages=result.stages,
                      total_s=result.total_s, validation=result.validation, unvalidated=move(result.unvalidated))
