"""Planning requests: their lifecycle in the supervisor, what the worker is handed, what comes back.

Planner results "success" and "partial" (the time budget ran out, and the planner returned an
earlier trajectory that passed the same full validation) are both executed: a partial plan is
collision-free and within the limits, only not fully optimised, and stopping instead would leave
the robot standing for nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

from bomp_core.model.problem import Goal, PlanningProblem
from bomp_core.ocp.rollout import Motion
from bomp_core.planner import PlanResult, PlanStatus
from bomp_ros.world.odometry import Odometry

# A robot that does not report rest (bomp_ros.world.odometry) within this time after the stop command
# (e.g. odometry without twist and a creeping base) is planned for from its latest pose anyway.
REST_TIMEOUT_S = 1.0
# The planner is asked for this fraction of the goal tolerances. A time-optimal plan ends on the
# boundary of its terminal set, so planning to the full tolerance would leave any tracking error
# outside it; and a "goal not reached" replan from outside the success tolerance then always has
# a real distance to cover.
PLAN_TOLERANCE_FRACTION = 0.5


def planning_goal(goal: Goal) -> Goal:
    """The goal the planner is asked for (PLAN_TOLERANCE_FRACTION of its tolerances)."""
    return Goal(goal.pose, PLAN_TOLERANCE_FRACTION * goal.position_tolerance_m,
                PLAN_TOLERANCE_FRACTION * goal.heading_tolerance_rad)


class PlanCause(StrEnum):
    """Why a plan was requested; the value is bomp/status's `last_plan_cause`."""

    GOAL = "goal"
    DRIFT = "drift"
    OBSTACLE = "obstacle"
    GOAL_NOT_REACHED = "goal not reached"
    RETRY = "retry"
    OPTIMISE = "optimise"  # the optimum of a quick plan being driven (`BompPlanner.plan_quick`)
    # A moving obstacle left the prediction the running plan was made around, which still clears it.
    PREDICTION = "prediction"

    @property
    def is_replan(self) -> bool:
        """A plan for the same goal because the running one no longer serves (what replan_count
        counts): not the goal's first plan, nor the optimum of its quick plan."""
        return self not in (PlanCause.GOAL, PlanCause.OPTIMISE)

    @property
    def optional(self) -> bool:
        """The running plan stays valid without it: if it fails, comes late or finds no time,
        the running plan drives on (no retry count, no stop); drift or an obstacle on the running
        plan supersede it."""
        return self in (PlanCause.OPTIMISE, PlanCause.PREDICTION)


@dataclass(frozen=True)
class PlanRequest:
    seq: int
    problem: PlanningProblem
    initial_guess: Motion | None
    cause: PlanCause
    requested_s: float
    obstacles_version: int
    quick: bool = False  # BompPlanner.plan_quick: the search's path, to drive at once
    # A replan in motion is of no use after its handover time: it gets until then (node-clock
    # seconds, spent as wall seconds).
    time_limit_s: float | None = None


@dataclass(frozen=True)
class PlanOutcome:
    request: PlanRequest
    result: PlanResult | None
    error: str = ""  # set when the planner raised instead of returning
    compute_s: float = 0.0  # wall seconds the planner call took (bomp/status's last_plan_time_s)
    node_compute_s: float | None = None  # the same on the node's clock; None: taken as compute_s

    @property
    def latency_s(self) -> float:
        """The planner call's duration on the node clock (leads and budgets are node time)."""
        return self.compute_s if self.node_compute_s is None else self.node_compute_s

    @property
    def ok(self) -> bool:
        """A plan to execute: "success" or "partial", and validated (see the module docstring)."""
        r = self.result
        # Belt and braces: a plan is used only when the planner says it validated.
        return bool(r and r.status.executable and r.trajectory is not None
                    and r.validation is not None and r.validation.ok)

    @property
    def status(self) -> PlanStatus:
        return self.result.status if self.result is not None else PlanStatus.FAILED

    @property
    def infeasible(self) -> bool:
        """No plan exists: retrying cannot help."""
        return self.result is not None and self.result.infeasible

    @property
    def out_of_time(self) -> bool:
        """Failed because its time limit came first (a replan in motion gets only until its
        handover): late, not a planner failure."""
        return self.result is not None and self.result.out_of_time

    @property
    def reason(self) -> str:
        return self.result.reason if self.result is not None else self.error


# A goal sent as the node and its robot start (a launch file, a script) can come before the robot's
# first odometry: its request waits this long for it, then the goal fails.
FIRST_ODOMETRY_WAIT_S = 5.0


@dataclass(frozen=True)
class Deferred:
    """A planning request waiting for the robot to come to rest."""

    cause: PlanCause
    guess: Motion | None
    steer_rad: float | None
    since_s: float


class Requests:
    """The lifecycle of planning requests: one waits (`defer`) until odometry shows the robot at
    rest after the stop command and no obstacle update is on its way (`hold`), then goes out with
    a new sequence number (`issue`); only the outcome of the one pending request counts (`settle`)."""

    def __init__(self) -> None:
        self.pending_seq = -1  # read by the planning thread to skip superseded requests
        self.hold = ""  # non-empty: why new planning requests wait (an obstacle update on its way)
        self.deferred: Deferred | None = None
        self.moving_until_s = -math.inf  # +inf while moving commands go out, else when the stop went out
        self._pending: PlanRequest | None = None
        self._seq = 0

    def is_current(self, seq: int) -> bool:
        return seq == self.pending_seq

    def defer(self, deferred: Deferred) -> None:
        self.cancel()
        self.deferred = deferred
        self.stopped(deferred.since_s)

    def moving(self) -> None:
        self.moving_until_s = math.inf

    def awaits_first_odometry(self, now_s: float, odom: Odometry | None) -> bool:
        """A request waits for the robot's first odometry, for at most FIRST_ODOMETRY_WAIT_S."""
        return odom is None and self.deferred is not None and now_s - self.deferred.since_s <= FIRST_ODOMETRY_WAIT_S

    def stopped(self, now_s: float) -> None:
        self.moving_until_s = min(self.moving_until_s, now_s)

    def due(self, now_s: float, odom: Odometry | None) -> tuple[Deferred | None, str]:
        """The waiting request to start now, if any, and a warning when it starts without the
        robot reporting rest."""
        deferred = self.deferred
        if deferred is None or odom is None or self.hold:
            return None, ""
        warning = ""
        if not odom.at_rest_after(self.moving_until_s):
            if now_s - deferred.since_s < REST_TIMEOUT_S:
                return None, ""
            warning = (f"robot not at rest {REST_TIMEOUT_S} s after the stop command; planning from its latest "
                       "pose anyway")
        self.deferred = None
        return deferred, warning

    def issue(self, problem: PlanningProblem, deferred: Deferred, obstacles_version: int,
              quick: bool = False, time_limit_s: float | None = None) -> PlanRequest:
        self._seq += 1
        request = PlanRequest(self._seq, problem, deferred.guess, deferred.cause, deferred.since_s, obstacles_version,
                              quick, time_limit_s)
        self._pending = request
        self.pending_seq = request.seq
        return request

    def settle(self, request: PlanRequest) -> bool:
        """Whether this is the outcome of the pending request (else it was superseded)."""
        if self._pending is None or request.seq != self._pending.seq:
            return False
        self._pending = None
        self.pending_seq = -1
        return True

    def cancel(self) -> None:
        self.deferred = None
        self._pending = None
        self.pending_seq = -1
