"""What the stages of one plan share: the problem in its local frame, the time budget, the stage
record, and the typed outcomes passed between stages."""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from bomp_core.collision.j2 import mj_values, to_vehicle_frame
from bomp_core.geometry.polygons import halfplanes
from bomp_core.model.problem import PlanningProblem
from bomp_core.model.vehicles import footprint_array, footprint_center
from bomp_core.ocp.nlp import NlpOutcome, never
from bomp_core.ocp.rollout import Motion, motion_of
from bomp_core.ocp.trajectory import Trajectory
from bomp_core.planner.result import PlanStatus, StageKind, StageStats
from bomp_core.validation import ValidationReport, validate

# The margin near a tight start or goal ramps up from this fraction of that end's own MJ value.
END_MARGIN_FRACTION = 0.9


@dataclass(frozen=True)
class Candidate:
    """A collocated solution, the motion its commands produce and that motion's validation."""

    traj: Trajectory
    motion: Motion
    report: ValidationReport

    @property
    def ok(self) -> bool:
        return self.report.ok

    def translated(self, dx: float, dy: float) -> Candidate:
        return Candidate(self.traj.translated(dx, dy), self.motion.translated(dx, dy), self.report)


@dataclass(frozen=True)
class Solved:
    """The outcome of Algorithm 1 on one obstacle subset, in the local frame."""

    best: Candidate | None
    stage1: Trajectory | None
    status: PlanStatus
    reason: str
    out_of_time: bool = False  # an NLP it needed would not have been ready within the time left


@dataclass(frozen=True)
class Budget:
    """When a plan call gives up: at time.perf_counter() `deadline_s`, or as soon as `cancelled()`
    (the caller no longer wants the plan: a superseded request), whichever comes first. Every
    stage checks it between solves, IPOPT at every iteration and the search at every expansion."""

    deadline_s: float = math.inf
    cancelled: Callable[[], bool] = never

    def spent(self) -> bool:
        return time.perf_counter() > self.deadline_s or self.cancelled()

    def left_s(self) -> float | None:
        """Seconds left before the deadline (None: no deadline; 0 once cancelled)."""
        if self.cancelled():
            return 0.0
        return None if math.isinf(self.deadline_s) else max(0.0, self.deadline_s - time.perf_counter())


@dataclass
class Context:
    problem: PlanningProblem  # in the local frame: start position at the origin
    stages: list[StageStats] = field(default_factory=list)
    budget: Budget = Budget()
    stage1_results: list[Trajectory] = field(default_factory=list)  # in the order solved

    def __post_init__(self) -> None:
        # The J2 frame: the footprint about its centroid (strictly inside it, as MJ needs).
        self.center_b = footprint_center(self.problem.vehicle)
        self.footprint_c = footprint_array(self.problem.vehicle) - self.center_b
        self.obstacles = self.problem.timed_obstacles()

    def out_of_time(self) -> bool:
        return self.budget.spent()

    def check(self, traj: Trajectory, clearance: bool = True) -> Candidate:
        """The motion traj commands, validated."""
        motion = motion_of(traj, self.problem.vehicle)
        return Candidate(traj, motion, validate(self.problem, motion, traj, clearance=clearance))

    def fallback(self) -> Candidate | None:
        """The latest stage-1 result whose motion passes the full validation (but for clearance
        reporting), None without one; validated only when asked, once stage 2 has failed."""
        for traj in reversed(self.stage1_results):
            cand = self.check(traj, clearance=False)
            if cand.ok:
                return cand
        return None

    def record(self, name: str, kind: StageKind, eps: float | None, nodes: int, out: NlpOutcome,
               solve_s: float, build_s: float) -> None:
        self.stages.append(StageStats(name, eps, nodes, out.iterations, out.status, solve_s, build_s,
                                      out.nlp.nx, out.nlp.ng, kind))

    def margins(self, taus: np.ndarray, epsilon: float, end_ramp: float, moving_margin: float = 0.0,
                moving_clearance_m: float = 0.0) -> np.ndarray:
        """Lower bounds on MJ − ε per (obstacle, τ): δ, except near a start or goal pose that
        itself clears an obstacle by less than ε + δ. There the bound ramps linearly from 90 % of
        that end's own value to ε + δ over the first (last) `end_ramp` of the time span, so a
        robot that starts close to a wall may still leave it. Moving obstacles get δ of at least
        moving_margin, and at least what keeps moving_clearance_m at every side."""
        problem = self.problem
        delta = np.full(len(problem.obstacles), problem.safety_margin)
        delta[list(problem.moving_indices)] = max(problem.safety_margin, moving_margin,
                                                  self.clearance_delta(moving_clearance_m))
        s = 0.5 * (np.asarray(taus) + 1.0)
        out = np.repeat(delta[:, None], len(s), axis=1)
        for j_end, dist in ((self._end_mj[0], s), (self._end_mj[1], 1.0 - s)):
            w = np.clip(dist / end_ramp, 0.0, 1.0)
            for j in np.flatnonzero(j_end < epsilon + delta):
                target = epsilon + delta[j]
                low = END_MARGIN_FRACTION * j_end[j]
                out[j] = np.minimum(out[j], low + w * (target - low) - epsilon)
        return out

    def clearance_delta(self, clearance_m: float) -> float:
        """The MJ margin that keeps clearance_m at every side of the footprint: J ≥ δ keeps the
        footprint scaled by 1/(1 − δ) about its centre off the obstacle (`bomp_core.collision.j2`),
        which moves an edge at distance h from the centre out by h δ/(1 − δ); the nearest edge
        sets it."""
        h_min = float(np.min(halfplanes(self.footprint_c)[1]))
        return clearance_m / (h_min + clearance_m) if clearance_m > 0.0 else 0.0

    @cached_property
    def _end_mj(self) -> np.ndarray:
        """(2, k): MJ of the start's and of the goal's footprint against each obstacle (at t = 0).
        A moving obstacle gets no ramp at the goal: it is not where it was when the robot arrives."""
        problem = self.problem
        values = [mj_values(self.footprint_c, [to_vehicle_frame(o, pose.as_array(), self.center_b)
                                               for o in problem.obstacles])
                  for pose in (problem.start.pose, problem.goal.pose)]
        out = np.array(values).reshape(2, len(problem.obstacles))
        out[1, list(problem.moving_indices)] = 1.0
        return out


def max_vertices(problem: PlanningProblem) -> int:
    """Vertices per obstacle slot: the largest obstacle's, at least 4 (boxes), so that most scenes
    share a built NLP."""
    return max([4, *(len(o) for o in problem.obstacles)])
