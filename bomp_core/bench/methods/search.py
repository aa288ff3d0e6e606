"""The search alone as a bench method (`search`): the planner's Hybrid A* warm start
(`bomp_core.search.warmstart.search_guess`, in the planner's local frame, start at the origin),
its path driven under the vehicle's limits as the OMPL methods' paths are
(`bomp_core.search.drive`) and validated: the Nav2-Smac-like baseline."""

from __future__ import annotations

import time

from bomp_core.bench.methods.driven import drive_and_validate
from bomp_core.model.problem import PlanningProblem
from bomp_core.planner.result import blocked_result
from bomp_core.planner import PlanResult, PlanStatus, StageKind, StageStats
from bomp_core.search.drive import path_pieces
from bomp_core.search.pieces import GeometricPath
from bomp_core.search.warmstart import search_guess

SEARCH_NAME = "search"


class SearchMethod:
    name = SEARCH_NAME

    def plan(self, problem: PlanningProblem) -> PlanResult:
        t0 = time.perf_counter()
        blocked = blocked_result(problem)
        if blocked is not None:
            return blocked
        dx, dy = -problem.start.pose.x, -problem.start.pose.y
        local = problem.translated(dx, dy)
        found = search_guess(local)
        stages = [StageStats("search", None, len(found[1].poses) if found else 0, found[1].expansions if found else 0,
                             "found" if found else "no path", time.perf_counter() - t0, 0.0, 0, 0, StageKind.SEARCH)]
        if found is None:
            return PlanResult(PlanStatus.FAILED, "the search found no path", problem, stages=tuple(stages),
                              total_s=time.perf_counter() - t0)
        res = found[1]
        path = GeometricPath(res.poses, res.directions, res.curvatures_per_m, res.expansions, res.seconds)
        result = drive_and_validate(local, path_pieces(path), stages, t0)
        return _translated(result, problem, -dx, -dy)


def _translated(result: PlanResult, problem: PlanningProblem, dx: float, dy: float) -> PlanResult:
    """The local-frame result in the caller's frame (validation is translation-invariant)."""
    move = (lambda m: m.translated(dx, dy) if m is not None else None)
    return PlanResult(result.status, result.reason, problem, move(result.trajectory), stages=result.stages,
                      total_s=result.total_s, validation=result.validation, unvalidated=move(result.unvalidated))
