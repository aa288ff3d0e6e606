"""A geometric path of a peer (the search alone, an OMPL planner) as a bench result: driven from
the start under the vehicle's limits (`bomp_core.search.drive`) and validated like every plan."""

from __future__ import annotations

import time

from bomp_core.model.problem import PlanningProblem
from bomp_core.planner import PlanResult, PlanStatus, StageKind, StageStats
from bomp_core.search.drive import UndrivablePath, drive
from bomp_core.search.pieces import Piece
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
