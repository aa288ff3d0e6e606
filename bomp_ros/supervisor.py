"""Open-loop execution with replanning: the planner node's state machine, without ROS.

It decides *when* to plan and *what* to command; `bomp_core` decides *how* to plan. Every input
(goal, odometry, obstacles, control tick, planner outcome) is a method call with the current time
in seconds of the node clock, and every reaction is returned as `Effects` (a velocity command, a
planning request, a plan to publish, log lines), which the node turns into messages. So the
whole behaviour is unit-testable without DDS.

States: idle → planning → executing ⇄ replanning → succeeded | failed; a new goal preempts from any
state. While planning or replanning the command is zero; after stopping for good (idle, succeeded,
failed) zero is sent for `stop_publish_s`, then nothing.

Planner results: "success" and "partial" are executed (`bomp_ros.planning`); "failed" is retried,
up to `max_replans` in a row. Requests wait for the robot to rest (`bomp_ros.planning.Requests`);
while an obstacle update is known to be on its way (a map being converted), `hold_planning` keeps
them waiting too. The plan is driven by a `bomp_ros.follower.Follower` and checked against
obstacle updates by `bomp_ros.plan_check`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from bomp_core.model.problem import EndpointCollision, Goal, PlanningProblem, Pose, Start, endpoint_collision
from bomp_core.ocp.rollout import Motion
from bomp_core.planner import PlanStatus
from bomp_ros.follower import Follower
from bomp_ros.maps import obstacle_label
from bomp_ros.odometry import Odometry, pose_error
from bomp_ros.params import ExecutionConfig
from bomp_ros.plan_check import ObstaclesInForce
from bomp_ros.planning import Deferred, PlanCause, PlanOutcome, PlanRequest, Requests
from bomp_ros.status import ACTIVE, Severity, State, format_number, format_pose

ZERO = (0.0, 0.0)
# The planner is asked for this fraction of the goal tolerances. A time-optimal plan ends on the
# boundary of its terminal set, so planning to the full tolerance would leave any tracking error
# outside it; and a "goal not reached" replan from outside the success tolerance then always has
# a real distance to cover.
PLAN_TOLERANCE_FRACTION = 0.5


@dataclass
class Effects:
    command: tuple[float, float] | None = None  # (v m/s, omega rad/s); None: publish nothing
    request: PlanRequest | None = None
    plan: Motion | None = None  # a newly accepted plan to publish
    clear_plan: bool = False  # the published plan no longer holds
    logs: list[tuple[Severity, str]] = field(default_factory=list)
    status_changed: bool = False


class Supervisor:
    def __init__(self, config: ExecutionConfig) -> None:
        self.config = config
        self.state = State.IDLE
        self.reason = "waiting for a goal"
        self.goal: Goal | None = None
        self.replan_count = 0
        self.failures_in_row = 0
        self.goal_count = 0
        self.last_plan_compute_s = math.nan
        self.last_plan_stamp_s = math.nan
        self.last_plan_cause = ""
        self.last_plan_status = ""
        self.last_replan_latency_s = math.nan
        self.last_error = (math.nan, math.nan)
        self._follower: Follower | None = None
        self._requests = Requests()
        self._obstacles = ObstaclesInForce()
        self._stopped_s: float | None = None

    @property
    def plan(self) -> Motion | None:
        """The plan being executed (or just replaced by a replan in flight), None without one."""
        return self._follower.plan if self._follower is not None else None

    # ------------------------------------------------------------------ inputs
    def configure(self, config: ExecutionConfig) -> None:
        """New limits clamp commands at once; model and tolerances apply from the next plan."""
        self.config = config

    def is_current(self, seq: int) -> bool:
        """Called on the planning thread: whether request seq is still wanted."""
        return self._requests.is_current(seq)

    def new_goal(self, pose: Pose, now_s: float, odom: Odometry | None) -> Effects:
        fx = Effects(status_changed=True)
        self._drop_plan(fx)
        cfg = self.config
        self.goal = Goal(pose, cfg.goal_position_tolerance_m, cfg.goal_heading_tolerance_rad)
        self.goal_count += 1
        self.replan_count = 0
        self.failures_in_row = 0
        problem = self._odom_problem(now_s, odom)
        if problem:
            return self._fail(fx, now_s, f"goal rejected: {problem}")
        distance = math.hypot(pose.x - odom.pose.x, pose.y - odom.pose.y)
        if distance > cfg.max_goal_distance_m:
            return self._fail(fx, now_s, f"goal rejected: {distance:.2f} m away, beyond max_goal_distance_m "
                                         f"{cfg.max_goal_distance_m}")
        fx.logs.append((Severity.INFO, f"goal {format_pose(pose)}, robot at {format_pose(odom.pose)}: planning"))
        return self._request(fx, now_s, odom, PlanCause.GOAL, None)

    def reject_goal(self, now_s: float, reason: str) -> Effects:
        """A goal message that cannot be used (wrong frame, NaN, tilted). It still expresses a new
        intent, so the current goal is not silently continued: the robot stops and the goal fails."""
        fx = Effects(status_changed=True)
        self._drop_plan(fx)
        self.goal = None
        self.goal_count += 1
        return self._fail(fx, now_s, f"goal rejected: {reason}")

    def set_obstacles(self, obstacles: tuple[tuple[int, np.ndarray], ...], version: int, now_s: float,
                      odom: Odometry | None) -> Effects:
        """New obstacle set; replan when the rest of the current plan would now collide."""
        self._obstacles = ObstaclesInForce(obstacles, version)
        fx = Effects(status_changed=True)
        if self.state is not State.EXECUTING:
            return fx  # a plan in flight is re-checked against this set when it arrives
        elapsed = self._follower.elapsed(now_s)
        hit = self._obstacles.first_collision(self.plan.remainder(elapsed), self.config.vehicle)
        if hit is None:
            return fx
        detail = f"the remaining plan now overlaps {obstacle_label(hit[0])} at t={elapsed + hit[1]:.2f} s"
        return self._replan(fx, now_s, odom, PlanCause.OBSTACLE, detail, None)

    def hold_planning(self, reason: str) -> Effects:
        """An obstacle update is on its way (a map being converted): new planning requests wait
        for it, so no plan is made against obstacles about to be replaced. A running plan goes on."""
        self._requests.hold = reason
        if self._requests.deferred is not None:
            self.reason = self._stopping_reason(self._requests.deferred.cause)
        return Effects(status_changed=True)

    def release_planning(self, now_s: float, odom: Odometry | None) -> Effects:
        """The awaited update arrived (or failed): waiting requests start."""
        self._requests.hold = ""
        fx = Effects(status_changed=True)
        if self._requests.deferred is not None:
            self.reason = self._stopping_reason(self._requests.deferred.cause)
        return self._maybe_start(fx, now_s, odom)

    def tick(self, now_s: float, odom: Odometry | None) -> Effects:
        """One control period: the command to send, and any replan the odometry calls for."""
        fx = Effects()
        if self._stopped_s is None:
            self._stopped_s = now_s  # at start-up make sure the robot is at rest
        if self.state in ACTIVE:
            problem = self._odom_problem(now_s, odom)
            if problem:
                return self._fail(fx, now_s, f"stopped: {problem}")
        if self.state in (State.PLANNING, State.REPLANNING):
            fx.command = ZERO
            self._maybe_start(fx, now_s, odom)
        elif self.state is State.EXECUTING:
            self._execute(fx, now_s, odom)
        elif now_s - self._stopped_s <= self.config.stop_publish_s:
            fx.command = ZERO
        return fx

    def odometry(self, now_s: float, odom: Odometry) -> Effects:
        """New odometry: start a planning request that was waiting for the robot to stop."""
        return self._maybe_start(Effects(), now_s, odom)

    def plan_finished(self, outcome: PlanOutcome, now_s: float, odom: Odometry | None) -> Effects:
        fx = Effects()
        request = outcome.request
        if not self._requests.settle(request):
            return fx  # superseded by a newer goal or request
        self.last_plan_compute_s = outcome.compute_s
        self.last_plan_cause = request.cause.value
        self.last_plan_status = outcome.status
        fx.status_changed = True
        if not outcome.ok:
            return self._plan_failed(fx, now_s, odom, outcome)
        traj = outcome.result.trajectory
        if request.obstacles_version != self._obstacles.version:
            hit = self._obstacles.first_collision(traj, self.config.vehicle)
            if hit is not None:
                detail = f"obstacles changed while planning; the new plan overlaps {obstacle_label(hit[0])}"
                fx.logs.append((Severity.WARN, f"replanning (obstacle): {detail}"))
                return self._request(fx, now_s, odom, PlanCause.OBSTACLE, None)
        return self._accept(fx, now_s, request, traj, outcome)

    def shutdown(self, now_s: float) -> Effects:
        fx = Effects(command=ZERO, status_changed=True)
        self._requests.cancel()
        self.state = State.IDLE
        self.reason = "shutting down"
        self._stopped_s = now_s
        return fx

    # ------------------------------------------------------------------ execution
    def _execute(self, fx: Effects, now_s: float, odom: Odometry) -> None:
        follower = self._follower
        plan = follower.plan
        follower.start(now_s)
        t_odom = odom.stamp_s - follower.start_s
        if t_odom >= 0.0:
            if self._check_odometry(fx, now_s, odom, min(t_odom, plan.t_final_s)):
                return
            if t_odom >= plan.t_final_s:
                self._finish(fx, now_s, odom)
                return
        elapsed = now_s - follower.start_s
        if elapsed < plan.t_final_s:
            self._requests.moving()
            fx.command = follower.command(elapsed, self.config)
        else:
            fx.command = ZERO
            self._requests.stopped(now_s)

    def _check_odometry(self, fx: Effects, now_s: float, odom: Odometry, t_s: float) -> bool:
        """Replan when odometry is off the plan at t_s beyond the replan tolerances; True when a
        replan started."""
        cfg = self.config
        pos_err, head_err = self._follower.tracking_error(odom, t_s, cfg)
        self.last_error = (pos_err, head_err)
        if pos_err <= cfg.replan_position_tolerance_m and head_err <= cfg.replan_heading_tolerance_rad:
            return False
        detail = (f"odometry {format_pose(odom.pose)} is {pos_err:.3f} m / {head_err:.3f} rad off the plan at "
                  f"t={t_s:.2f} s (tolerance {cfg.replan_position_tolerance_m} m / "
                  f"{cfg.replan_heading_tolerance_rad} rad)")
        self._replan(fx, now_s, odom, PlanCause.DRIFT, detail, self.plan.remainder(t_s), t_s)
        return True

    def _finish(self, fx: Effects, now_s: float, odom: Odometry) -> None:
        goal = self.goal
        pos_err, head_err = pose_error(goal.pose.as_array(), odom.pose)
        if pos_err <= goal.position_tolerance_m and head_err <= goal.heading_tolerance_rad:
            self.state = State.SUCCEEDED
            self.reason = f"goal reached: {pos_err:.3f} m / {head_err:.3f} rad from the goal"
            self._stopped_s = now_s
            fx.command = ZERO
            fx.status_changed = True
            fx.logs.append((Severity.INFO, self.reason))
            return
        detail = f"plan finished {pos_err:.3f} m / {head_err:.3f} rad from the goal, outside its tolerance"
        self._replan(fx, now_s, odom, PlanCause.GOAL_NOT_REACHED, detail, None)

    # ------------------------------------------------------------------ planning
    def _replan(self, fx: Effects, now_s: float, odom: Odometry | None, cause: PlanCause, detail: str,
                guess: Motion | None, t_s: float | None = None) -> Effects:
        fx.logs.append((Severity.WARN, f"replanning ({cause}): {detail}"))
        fx.command = ZERO
        problem = self._odom_problem(now_s, odom)
        if problem:
            return self._fail(fx, now_s, f"stopped: {problem}")
        steer = None
        if self.config.vehicle.is_car and self._follower is not None and t_s is not None:
            steer = self._follower.steer_at(t_s)  # the wheels keep their angle while stopped
        return self._request(fx, now_s, odom, cause, guess, steer)

    def _request(self, fx: Effects, now_s: float, odom: Odometry, cause: PlanCause, guess: Motion | None,
                 steer_rad: float | None = None) -> Effects:
        """Stop, then plan as soon as odometry shows the robot at rest: every plan starts with
        v(0) = 0 from the pose it is given, so that pose must be where the robot stops, not where
        it was when the stop was sent."""
        self._requests.defer(Deferred(cause, guess, steer_rad, now_s))
        if cause is not PlanCause.GOAL:
            self.replan_count += 1
        self.state = State.REPLANNING if self.plan is not None or cause is not PlanCause.GOAL else State.PLANNING
        self.reason = self._stopping_reason(cause)
        fx.command = ZERO
        fx.status_changed = True
        return self._maybe_start(fx, now_s, odom)

    def _maybe_start(self, fx: Effects, now_s: float, odom: Odometry | None) -> Effects:
        deferred, warning = self._requests.due(now_s, odom)
        if warning:
            fx.logs.append((Severity.WARN, warning))
        if deferred is None:
            return fx
        return self._start_planning(fx, now_s, odom, deferred)

    def _start_planning(self, fx: Effects, now_s: float, odom: Odometry, deferred: Deferred) -> Effects:
        cfg = self.config
        cause = deferred.cause
        try:
            problem = PlanningProblem(
                cfg.vehicle, Start(odom.pose, deferred.steer_rad), self._planning_goal(),
                self._obstacles.polygons, cfg.safety_margin, cfg.beta,
                name=f"goal{self.goal_count}-{cause.value.replace(' ', '_')}",
            )
        except ValueError as exc:
            return self._fail(fx, now_s, f"cannot build the planning problem: {exc}")
        blocked = endpoint_collision(problem)
        if blocked:
            return self._fail(fx, now_s, f"infeasible: {self._name_obstacle(blocked)}")
        request = self._requests.issue(problem, deferred, self._obstacles.version)
        self.reason = f"planning ({cause})"
        fx.request = request
        fx.status_changed = True
        return fx

    def _accept(self, fx: Effects, now_s: float, request: PlanRequest, traj: Motion,
                outcome: PlanOutcome) -> Effects:
        # The robot was held at rest while planning, so the plan starts now from where it stands; a
        # robot that coasted meanwhile is caught by the drift check on the next tick.
        self._follower = Follower(traj)
        self.last_plan_stamp_s = now_s
        self.failures_in_row = 0
        self.state = State.EXECUTING
        self.reason = f"executing plan ({request.cause})"
        if request.cause is not PlanCause.GOAL:
            self.last_replan_latency_s = now_s - request.requested_s
        fx.plan = traj
        fx.logs.append((Severity.INFO, f"plan accepted ({request.cause}): duration {traj.t_final_s:.2f} s, "
                                       f"computed in {outcome.compute_s:.3f} s, "
                                       f"{now_s - request.requested_s:.3f} s after the request"))
        if outcome.status is PlanStatus.PARTIAL:
            fx.logs.append((Severity.WARN, f"the plan is partial (validated, not fully optimised): {outcome.reason}"))
        return fx

    def _plan_failed(self, fx: Effects, now_s: float, odom: Odometry | None, outcome: PlanOutcome) -> Effects:
        self.failures_in_row += 1
        reason = outcome.reason
        if outcome.infeasible or self.failures_in_row >= self.config.max_replans:
            return self._fail(fx, now_s, f"planning failed ({self.failures_in_row} in a row): {reason}")
        fx.logs.append((Severity.WARN, f"planning failed ({self.failures_in_row} of {self.config.max_replans} "
                                       f"allowed in a row): {reason}; retrying from a fresh initial guess"))
        problem = self._odom_problem(now_s, odom)
        if problem:
            return self._fail(fx, now_s, f"stopped: {problem}")
        return self._request(fx, now_s, odom, PlanCause.RETRY, None)

    # ------------------------------------------------------------------ helpers
    def _stopping_reason(self, cause: PlanCause) -> str:
        hold = self._requests.hold
        return f"stopping to plan ({cause})" + (f"; waiting for {hold}" if hold else "")

    def _planning_goal(self) -> Goal:
        goal = self.goal
        return Goal(goal.pose, PLAN_TOLERANCE_FRACTION * goal.position_tolerance_m,
                    PLAN_TOLERANCE_FRACTION * goal.heading_tolerance_rad)

    def _odom_problem(self, now_s: float, odom: Odometry | None) -> str:
        if odom is None:
            return "no odometry received yet"
        age = now_s - odom.received_s
        if age > self.config.odom_timeout_s:
            return f"odometry stale: last message {age:.2f} s ago (odom_timeout_s {self.config.odom_timeout_s})"
        return ""

    def _fail(self, fx: Effects, now_s: float, reason: str) -> Effects:
        self._requests.cancel()
        self._drop_plan(fx)
        self.state = State.FAILED
        self.reason = reason
        self._stopped_s = now_s
        fx.command = ZERO
        fx.request = None
        fx.status_changed = True
        fx.logs.append((Severity.ERROR, f"goal failed: {reason}"))
        return fx

    def _drop_plan(self, fx: Effects) -> None:
        self._requests.cancel()
        if self._follower is not None:
            fx.clear_plan = True
        self._follower = None

    def _name_obstacle(self, blocked: EndpointCollision) -> str:
        """bomp_core numbers obstacles by position; the user knows them by message id."""
        return f"{blocked.end} footprint overlaps {self._obstacles.label(blocked.obstacle)}"

    def status(self, now_s: float, odom: Odometry | None) -> dict[str, str]:
        """The key/values of bomp/status (documented in planner_node)."""
        goal = self.goal
        elapsed = self._follower.elapsed(now_s) if self.state is State.EXECUTING else math.nan
        return {
            "state": self.state.value,
            "reason": self.reason,
            "goal": format_pose(goal.pose) if goal else "",
            "goal_count": str(self.goal_count),
            "replan_count": str(self.replan_count),
            "failures_in_row": str(self.failures_in_row),
            "last_plan_time_s": format_number(self.last_plan_compute_s),
            "last_plan_stamp_s": format_number(self.last_plan_stamp_s),
            "last_plan_cause": self.last_plan_cause,
            "last_plan_status": self.last_plan_status,
            "last_replan_latency_s": format_number(self.last_replan_latency_s),
            "plan_duration_s": format_number(self.plan.t_final_s if self.plan is not None else math.nan),
            "plan_elapsed_s": format_number(elapsed),
            "position_error_m": format_number(self.last_error[0]),
            "heading_error_rad": format_number(self.last_error[1]),
            "odom_age_s": format_number(now_s - odom.received_s if odom is not None else math.nan),
        }
