"""The plan library (the paper's database of solved cases): a new problem starts from the closest
solved one when it is close enough (`match`), kept on disk (`store`). A stored plan is only a
guess: every plan is validated as any other, and where stage 2 from it does not validate within
the time the entry's own plan took, the plan is made as without a library, so an entry never
costs a plan and costs at most one plan's time."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace

from bomp_core.library.match import MatchConfig, span_m
from bomp_core.library.store import DEFAULT_MAX_ENTRIES, ENV_LIBRARY, LibraryHit, PlanLibrary, default_library_path
from bomp_core.ocp.nlp import never
from bomp_core.planner import BompPlanner, PlanResult, PlanStatus
from bomp_core.model.problem import PlanningProblem

# An entry's attempt may take as long as its own plan took without the library (at least
# MIN_ATTEMPT_S, which covers loading an NLP the entry's mesh needs): beyond that it is not saving
# time, and the plan without it follows, so an entry costs at most one plan's time more.
ATTEMPT_SHARE = 1.0
MIN_ATTEMPT_S = 1.0
# A plan from an entry that takes more than this many times the entry's time per metre of
# start-to-goal distance went to another local optimum than the entry's (the bent entry lay far
# from one for these ends): the plan without the library is made too, and the shorter kept, so
# that an entry does not make a plan longer than no entry would. The two plans longest against
# those without the library were above it, and all but one of those within 1 % below it
# (docs/decisions.md, "Plans from the library").
DETOUR_FACTOR = 1.25

__all__ = ["DEFAULT_MAX_ENTRIES", "ENV_LIBRARY", "LibraryHit", "MatchConfig", "PlanLibrary", "default_library_path",
           "detoured", "plan_from_entry", "plan_with_library"]


def plan_with_library(planner: BompPlanner, library: PlanLibrary, problem: PlanningProblem,
                      time_limit_s: float | None = None,
                      cancelled: Callable[[], bool] = never) -> tuple[PlanResult, LibraryHit | None]:
    """Plan from the library's closest entry when there is one, else (or when that does not
    validate in time, or makes a detour: `DETOUR_FACTOR`) as without a library; keep the optimum
    in the library. The hit returned is the entry the plan came from, None when it came from the
    planner's own guess."""
    t0 = time.perf_counter()
    hit, attempt = plan_from_entry(planner, library, problem, time_limit_s, cancelled)
    found = attempt is not None and attempt.status is PlanStatus.SUCCESS
    if found and not detoured(hit, attempt.trajectory.t_final_s, problem):
        result, plan_s = attempt, hit.stored_plan_s  # the time a plan of this scene takes without it
    else:
        left = None if time_limit_s is None else max(time_limit_s - (time.perf_counter() - t0), 1e-3)
        fresh = planner.plan(problem, None, left, cancelled)
        tried = attempt.stages if attempt is not None else ()
        fresh_shorter = (fresh.status is PlanStatus.SUCCESS and found
                         and fresh.trajectory.t_final_s < attempt.trajectory.t_final_s)
        kept = attempt if found and not fresh_shorter else fresh
        result = replace(kept, stages=tried + fresh.stages, total_s=time.perf_counter() - t0)
        hit, plan_s = (hit if kept is attempt else None), fresh.total_s
    # The collocated optimum, on its own mesh, is what seeds stage 2 best; an escape's is the plan
    # from its end, another problem.
    keep = result.status is PlanStatus.SUCCESS and result.collocated is not None and result.escape is None
    if keep and not (hit is not None and hit.end_shift_m == 0.0):
        library.add(problem, result.collocated, plan_s)
    return result, hit


def detoured(hit: LibraryHit, t_final_s: float, problem: PlanningProblem) -> bool:
    """Whether a plan from the entry takes more than `DETOUR_FACTOR` times the entry's time per
    metre of start-to-goal distance (multiplied out: a turn on the spot has no distance)."""
    span = span_m(problem.start.pose, problem.goal.pose)
    return t_final_s * hit.stored_span_m > DETOUR_FACTOR * hit.stored_t_final_s * span


def plan_from_entry(planner: BompPlanner, library: PlanLibrary, problem: PlanningProblem,
                    time_limit_s: float | None = None, cancelled: Callable[[], bool] = never,
                    ) -> tuple[LibraryHit | None, PlanResult | None]:
    """The closest entry and the plan from it, within the time its own plan took
    (`ATTEMPT_SHARE`); (None, None) when no entry is close enough. Nothing is kept."""
    hit = library.lookup(problem)
    if hit is None:
        return None, None
    budget = max(MIN_ATTEMPT_S, ATTEMPT_SHARE * hit.stored_plan_s)
    limit = budget if time_limit_s is None else min(budget, time_limit_s)
    return hit, planner.plan(problem, hit.guess, limit, cancelled)
