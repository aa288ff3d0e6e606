"""The plan library (the paper's database of solved cases): a new problem starts from the closest
solved one when it is close enough (`match`), kept on disk (`store`). A stored plan is only a
guess: every plan is validated as any other, and where stage 2 from it does not validate the
planner runs Algorithm 1 from its own guess, so an entry never makes a plan worse than none."""

from __future__ import annotations

from collections.abc import Callable

from bomp_core.library.match import MatchConfig
from bomp_core.library.store import DEFAULT_MAX_ENTRIES, ENV_LIBRARY, LibraryHit, PlanLibrary, default_library_path
from bomp_core.ocp.nlp import never
from bomp_core.planner import BompPlanner, PlanResult, PlanStatus
from bomp_core.model.problem import PlanningProblem

__all__ = ["DEFAULT_MAX_ENTRIES", "ENV_LIBRARY", "LibraryHit", "MatchConfig", "PlanLibrary", "default_library_path",
           "plan_with_library"]


def plan_with_library(planner: BompPlanner, library: PlanLibrary, problem: PlanningProblem,
                      time_limit_s: float | None = None,
                      cancelled: Callable[[], bool] = never) -> tuple[PlanResult, LibraryHit | None]:
    """Plan from the library's closest entry when there is one (else as without a library), and
    keep the optimum in the library."""
    hit = library.lookup(problem)
    result = planner.plan(problem, hit.guess if hit is not None else None, time_limit_s, cancelled)
    # The collocated optimum, on its own mesh, is what seeds stage 2 best; an escape's is the plan
    # from its end, another problem.
    keep = result.status is PlanStatus.SUCCESS and result.collocated is not None and result.escape is None
    if keep and not (hit is not None and hit.end_shift_m == 0.0):
        library.add(problem, result.collocated)
    return result, hit
