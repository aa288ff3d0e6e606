"""What the planner answers: a status, the validated motion, and the record of its stages."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

from bomp_core.model.problem import PlanningProblem, endpoint_collision
from bomp_core.ocp.nlp import CONVERGED_STATUSES
from bomp_core.ocp.rollout import Motion
from bomp_core.ocp.trajectory import Trajectory
from bomp_core.validation import ValidationReport


class PlanStatus(StrEnum):
    """SUCCESS: the validated optimum. PARTIAL: validated, but not the final stage (the budget ran
    out, or stage 2 failed and an earlier stage's motion validated). FAILED: nothing validated."""

    SUCCESS = "success"
    PARTIAL = "partial"
    FAILED = "failed"

    @property
    def executable(self) -> bool:
        return self is not PlanStatus.FAILED


class StageKind(StrEnum):
    """Which part of the algorithm a `StageStats` entry records (its `name` says which round)."""

    SEARCH = "search"
    STAGE1 = "stage1"
    STAGE2 = "stage2"


@dataclass(frozen=True)
class StageStats:
    name: str
    epsilon: float | None
    nodes: int
    iterations: int
    status: str  # the solver's own return status, or the search's outcome
    solve_s: float
    build_s: float
    n_variables: int
    n_constraints: int
    kind: StageKind = StageKind.STAGE2

    @property
    def converged(self) -> bool:
        return self.status in CONVERGED_STATUSES

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass(frozen=True)
class Escape:
    """The motion out of contact: from the start, at rest, to a pose clear of every obstacle."""

    motion: Motion
    obstacles: tuple[int, ...]  # those the start overlaps (the problem's numbering)
    depth_m: float  # the deepest overlap at the start
    description: str

    def summary(self) -> str:
        return (f"escaped from obstacle(s) {', '.join(map(str, self.obstacles))} ({1000 * self.depth_m:.1f} mm deep) "
                f"by {self.description} in {self.motion.t_final_s:.2f} s")


@dataclass(frozen=True)
class PlanResult:
    status: PlanStatus
    reason: str
    problem: PlanningProblem
    trajectory: Motion | None = None  # what is executed: the integration of its commands, validated
    stage1: Trajectory | None = None
    stages: tuple[StageStats, ...] = ()
    total_s: float = 0.0
    validation: ValidationReport | None = None
    unvalidated: Motion | None = None  # the best failed candidate, for diagnosis only
    collocated: Trajectory | None = None  # the collocation solution whose commands `trajectory` executes
    # FAILED because no plan exists (an end pose in an obstacle, a goal without a passage), not
    # because the solver or the budget fell short: trying again cannot help.
    infeasible: bool = False
    # FAILED because the time limit came first: a plan may exist, given the time.
    out_of_time: bool = False
    # Set when the start overlapped obstacles: `trajectory` begins with this escape
    # (bomp_core.planner.escape); `collocated` and `stage1` are the plan from its end.
    escape: Escape | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "status", PlanStatus(self.status))

    @property
    def ok(self) -> bool:
        return self.status is PlanStatus.SUCCESS

    @property
    def objective(self) -> float:
        """β t_f + (1 − β) ∫ v² dt of the returned trajectory."""
        return objective_value(self.trajectory, self.problem.beta) if self.trajectory else math.nan

    @property
    def v_star(self) -> float:
        """The paper's reported value t_f + ∫ v² dt."""
        return objective_value(self.trajectory, 0.5) * 2.0 if self.trajectory else math.nan


def objective_value(motion: Motion, beta: float) -> float:
    """β t_f + (1 − β) ∫ v² dt of the executed motion."""
    return beta * motion.t_final_s + (1.0 - beta) * motion.integral_v2()


def blocked_result(problem: PlanningProblem) -> PlanResult | None:
    """The FAILED result of a problem whose start or goal footprint overlaps an obstacle (no plan
    exists), None when both ends are free. Every method checks this first."""
    blocked = endpoint_collision(problem)
    return PlanResult(PlanStatus.FAILED, f"infeasible: {blocked}", problem, infeasible=True) if blocked else None
