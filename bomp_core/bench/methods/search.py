"""The search alone as a bench method (`search`): the planner's Hybrid A* warm start, its path
driven under the vehicle's limits as the OMPL methods' paths are and validated
(`bomp_core.planner.quick.search_plan`): the Nav2-Smac-like baseline."""

from __future__ import annotations

from bomp_core.model.problem import PlanningProblem
from bomp_core.planner import PlanResult
from bomp_core.planner.quick import search_plan

SEARCH_NAME = "search"


class SearchMethod:
    name = SEARCH_NAME

    def plan(self, problem: PlanningProblem) -> PlanResult:
        return search_plan(problem)
