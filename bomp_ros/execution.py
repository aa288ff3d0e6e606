"""Open-loop execution with replanning: the planner node's state machine, without ROS.

It decides *when* to plan and *what* to command; `bomp_core` decides *how* to plan. Every input
(goal, odometry, obstacles, control tick, planner outcome) is a method call with the current time
in seconds of the node clock, and every reaction is returned as `Effects` (a velocity command, a
planning request, a plan to publish, log lines), which the node turns into messages. So the
whole behaviour is unit-testable without DDS.

States: idle → planning → executing ⇄ replanning → succeeded | failed; a new goal preempts from any
state. While planning or replanning the command is zero; after stopping for good (idle, succeeded,
failed) zero is sent for `stop_publish_s`, then nothing.

Planner results: "success" and "partial" (the time budget ran out, and the planner returned an
earlier trajectory that passed the same full validation) are both executed: a partial plan is
collision-free and within the limits, only not fully optimised, and stopping instead would leave
the robot standing for nothing. "failed" is retried, up to `max_replans` in a row.

Obstacles are (id, convex polygon) pairs; ids name them in logs (`bomp_ros.maps.obstacle_label`:
message ids, or "map piece k" for pieces of the occupancy map). While an obstacle update is known
to be on its way (a map being converted), `hold_planning` keeps new planning requests waiting.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from typing import Callable

import numpy as np
import shapely

from bomp_core.geometry.polygons import footprints_at, wrap_angle
from bomp_core.planner.core import BompPlanner, PlanResult
from bomp_core.model.problem import EndpointCollision, Goal, PlanningProblem, Pose, Start, endpoint_collision
from bomp_core.ocp.rollout import Motion
from bomp_core.validation import dense_times
from bomp_core.model.vehicles import VehicleModel, footprint_array, footprint_radius
from bomp_ros.maps import obstacle_label

ZERO = (0.0, 0.0)
# The planner is asked for this fraction of the goal tolerances. A time-optimal plan ends on the
# boundary of its terminal set, so planning to the full tolerance would leave any tracking error
# outside it; and a "goal not reached" replan from outside the success tolerance then always has
# a real distance to cover.
PLAN_TOLERANCE_FRACTION = 0.5
# Odometry twist below these, stamped after the stop command, counts as at rest. A robot that does
# not report rest within REST_TIMEOUT_S (e.g. odometry without twist and a creeping base) is
# planned for from its latest pose anyway.
REST_SPEED_MPS = 0.005
REST_YAW_RATE_RADPS = 0.02
REST_TIMEOUT_S = 1.0
# Footprint sampling of the remaining-plan collision check: bomp_core.validation.validate's defaults.
VALIDATION_STEP_M = 0.01
VALIDATION_STEP_RAD = 0.01


class State(Enum):
    IDLE = "idle"
    PLANNING = "planning"
    EXECUTING = "executing"
    REPLANNING = "replanning"
    SUCCEEDED = "succeeded"
    FAILED = "failed"


ACTIVE = (State.PLANNING, State.EXECUTING, State.REPLANNING)
EXECUTABLE_STATUSES = ("success", "partial")


@dataclass(frozen=True)
class ExecutionConfig:
    vehicle: VehicleModel
    control_period_s: float = 0.05
    goal_position_tolerance_m: float = 0.05
    goal_heading_tolerance_rad: float = 0.1
    replan_position_tolerance_m: float = 0.02
    replan_heading_tolerance_rad: float = 0.1
    replan_time_tolerance_s: float = 0.1
    max_replans: int = 3
    odom_timeout_s: float = 0.5
    safety_margin: float = 0.2
    beta: float = 0.5
    max_goal_distance_m: float = 10.0
    stop_publish_s: float = 1.0


@dataclass(frozen=True)
class Odometry:
    """A robot pose in the planning frame; stamp_s places it in time, received_s dates its arrival."""

    pose: Pose
    stamp_s: float
    received_s: float
    v_mps: float = 0.0  # reported twist, to tell when the robot has come to rest
    omega_radps: float = 0.0


def odometry_sample(pose: Pose, stamp_s: float, received_s: float, timeout_s: float,
                    twist: tuple[float, float] = (0.0, 0.0)) -> Odometry:
    # The stamp puts the pose on the plan's time axis. An unset stamp, or one further from the
    # arrival time than the staleness limit (unsynchronised clocks), would misplace it, so the
    # arrival time stands in for it.
    if stamp_s <= 0.0 or abs(received_s - stamp_s) > timeout_s:
        stamp_s = received_s
    return Odometry(pose, stamp_s, received_s, *twist)


@dataclass(frozen=True)
class _Deferred:
    """A planning request waiting for the robot to come to rest."""

    cause: str
    guess: Motion | None
    steer_rad: float | None
    since_s: float


@dataclass(frozen=True)
class PlanRequest:
    seq: int
    problem: PlanningProblem
    initial_guess: Motion | None
    cause: str  # goal, drift, obstacle, goal not reached, retry
    requested_s: float
    obstacles_version: int


@dataclass(frozen=True)
class PlanOutcome:
    request: PlanRequest
    result: PlanResult | None
    error: str = ""  # set when the planner raised instead of returning
    compute_s: float = 0.0

    @property
    def ok(self) -> bool:
        """A plan to execute: "success" or "partial", and validated (see the module docstring)."""
        r = self.result
        # Belt and braces: a plan is used only when the planner says it validated.
        return bool(r and r.status in EXECUTABLE_STATUSES and r.trajectory is not None
                    and r.validation is not None and r.validation.ok)

    @property
    def status(self) -> str:
        return self.result.status if self.result is not None else "failed"

    @property
    def reason(self) -> str:
        return self.result.reason if self.result is not None else self.error


@dataclass
class Effects:
    command: tuple[float, float] | None = None  # (v m/s, omega rad/s); None: publish nothing
    request: PlanRequest | None = None
    plan: Motion | None = None  # a newly accepted plan to publish
    clear_plan: bool = False  # the published plan no longer holds
    logs: list[tuple[str, str]] = field(default_factory=list)  # (severity, text)
    status_changed: bool = False


class TimeLimitedPlanner:
    """A BompPlanner whose calls get the current time budget (`time_limit_s()`, 0 = none).

    PlanWorker calls `plan(problem, initial_guess)`; the budget is read when the call starts, so
    a parameter change applies from the next planner call."""

    def __init__(self, planner: BompPlanner, time_limit_s: Callable[[], float]) -> None:
        self._planner = planner
        self._time_limit_s = time_limit_s

    def plan(self, problem: PlanningProblem, initial_guess: Motion | None = None) -> PlanResult:
        limit = self._time_limit_s()
        return self._planner.plan(problem, initial_guess, time_limit_s=limit if limit > 0 else None)


def pose_error(planned: np.ndarray, actual: Pose) -> tuple[float, float]:
    """Position (m) and absolute heading (rad) error between a planned (x, y, θ) and a pose."""
    return (float(math.hypot(actual.x - planned[0], actual.y - planned[1])),
            float(abs(wrap_angle(actual.theta - planned[2]))))


class Supervisor:
    def __init__(self, config: ExecutionConfig) -> None:
        self.config = config
        self.state = State.IDLE
        self.reason = "waiting for a goal"
        self.goal: Goal | None = None
        self.plan: Motion | None = None
        self.plan_start_s = math.nan
        self.pending_seq = -1  # read by the planning thread to skip superseded requests
        self.replan_count = 0
        self.failures_in_row = 0
        self.goal_count = 0
        self.last_plan_compute_s = math.nan
        self.last_plan_stamp_s = math.nan
        self.last_plan_cause = ""
        self.last_plan_status = ""
        self.last_replan_latency_s = math.nan
        self.last_error = (math.nan, math.nan)
        self._seq = 0
        self._pending: PlanRequest | None = None
        self._deferred: _Deferred | None = None
        self._moving_until_s = -math.inf  # +inf while moving commands go out, else when the stop went out
        self._obstacles: tuple[tuple[int, np.ndarray], ...] = ()
        self._obstacle_tree: shapely.STRtree | None = None
        self._obstacles_version = 0
        self._stopped_s: float | None = None
        self._last_v = 0.0
        self._hold = ""  # non-empty: why new planning requests wait (an obstacle update on its way)

    # ------------------------------------------------------------------ inputs
    def configure(self, config: ExecutionConfig) -> None:
        """New limits clamp commands at once; model and tolerances apply from the next plan."""
        self.config = config

    def is_current(self, seq: int) -> bool:
        return seq == self.pending_seq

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
        fx.logs.append(("info", f"goal {_fmt(pose)}, robot at {_fmt(odom.pose)}: planning"))
        return self._request(fx, now_s, odom, "goal", None)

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
        self._obstacles = obstacles
        self._obstacle_tree = shapely.STRtree([shapely.Polygon(p) for _, p in obstacles]) if obstacles else None
        self._obstacles_version = version
        fx = Effects(status_changed=True)
        if self.state is not State.EXECUTING:
            return fx  # a plan in flight is re-checked against this set when it arrives
        elapsed = self._elapsed(now_s)
        hit = self._collision(self.plan.remainder(elapsed))
        if hit is None:
            return fx
        detail = f"the remaining plan now overlaps {obstacle_label(hit[0])} at t={elapsed + hit[1]:.2f} s"
        return self._replan(fx, now_s, odom, "obstacle", detail, None)

    def hold_planning(self, reason: str) -> Effects:
        """An obstacle update is on its way (a map being converted): new planning requests wait
        for it, so no plan is made against obstacles about to be replaced. A running plan goes on."""
        self._hold = reason
        if self._deferred is not None:
            self.reason = self._stopping_reason(self._deferred.cause)
        return Effects(status_changed=True)

    def release_planning(self, now_s: float, odom: Odometry | None) -> Effects:
        """The awaited update arrived (or failed): waiting requests start."""
        self._hold = ""
        fx = Effects(status_changed=True)
        if self._deferred is not None:
            self.reason = self._stopping_reason(self._deferred.cause)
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
        if self._pending is None or request.seq != self._pending.seq:
            return fx  # superseded by a newer goal or request
        self._pending = None
        self.pending_seq = -1
        self.last_plan_compute_s = outcome.compute_s
        self.last_plan_cause = request.cause
        self.last_plan_status = outcome.status
        fx.status_changed = True
        if not outcome.ok:
            return self._plan_failed(fx, now_s, odom, outcome)
        traj = outcome.result.trajectory
        if request.obstacles_version != self._obstacles_version:
            hit = self._collision(traj)
            if hit is not None:
                detail = f"obstacles changed while planning; the new plan overlaps {obstacle_label(hit[0])}"
                fx.logs.append(("warn", f"replanning (obstacle): {detail}"))
                return self._request(fx, now_s, odom, "obstacle", None)
        return self._accept(fx, now_s, request, traj, outcome)

    def shutdown(self, now_s: float) -> Effects:
        fx = Effects(command=ZERO, status_changed=True)
        self._cancel_pending()
        self.state = State.IDLE
        self.reason = "shutting down"
        self._stopped_s = now_s
        return fx

    # ------------------------------------------------------------------ execution
    def _execute(self, fx: Effects, now_s: float, odom: Odometry) -> None:
        plan = self.plan
        if math.isnan(self.plan_start_s):
            # The plan's clock starts with its first command, not when it arrived: the robot is at
            # rest until then, and a plan that starts turning at 2.8 rad/s cannot afford the lag.
            self.plan_start_s = now_s
        t_odom = odom.stamp_s - self.plan_start_s
        if t_odom >= 0.0:
            if self._check_odometry(fx, now_s, odom, min(t_odom, plan.t_final_s)):
                return
            if t_odom >= plan.t_final_s:
                self._finish(fx, now_s, odom)
                return
        elapsed = now_s - self.plan_start_s
        if elapsed < plan.t_final_s:
            fx.command = self._command(elapsed)
        else:
            fx.command = ZERO
            self._moving_until_s = min(self._moving_until_s, now_s)

    def _check_odometry(self, fx: Effects, now_s: float, odom: Odometry, t_s: float) -> bool:
        """Compare odometry with the plan at the odometry's own time, allowing the robot to be up
        to replan_time_tolerance_s behind (command latency is not drift); True when a replan started."""
        cfg = self.config
        window = np.linspace(max(0.0, t_s - cfg.replan_time_tolerance_s), t_s, 6)
        states, _ = self.plan.at(window)
        errors = [pose_error(states[:3, k], odom.pose) for k in range(len(window))]
        pos_err, head_err = min(errors, key=lambda e: max(e[0] / cfg.replan_position_tolerance_m,
                                                        e[1] / cfg.replan_heading_tolerance_rad))
        self.last_error = (pos_err, head_err)
        if pos_err <= cfg.replan_position_tolerance_m and head_err <= cfg.replan_heading_tolerance_rad:
            return False
        detail = (f"odometry {_fmt(odom.pose)} is {pos_err:.3f} m / {head_err:.3f} rad off the plan at "
                  f"t={t_s:.2f} s (tolerance {cfg.replan_position_tolerance_m} m / "
                  f"{cfg.replan_heading_tolerance_rad} rad)")
        self._replan(fx, now_s, odom, "drift", detail, self.plan.remainder(t_s), t_s)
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
            fx.logs.append(("info", self.reason))
            return
        detail = f"plan finished {pos_err:.3f} m / {head_err:.3f} rad from the goal, outside its tolerance"
        self._replan(fx, now_s, odom, "goal not reached", detail, None)

    def _command(self, elapsed_s: float) -> tuple[float, float]:
        """The planned (v, ω) for the control period starting now, clamped to the limits.

        The robot holds each command for one period, so the plan is sampled at the middle of the
        period (midpoint rule: second-order accurate, where sampling at its start lags the plan).
        The last period is only partly inside the plan; its command is scaled by that part, so the
        robot does not keep turning past t_f (the planner fixes v(t_f) = 0, not ω(t_f)).
        """
        plan = self.plan
        period = self.config.control_period_s
        inside = min(period, plan.t_final_s - elapsed_s)
        states, controls = plan.at(np.array([elapsed_s + 0.5 * inside]))
        controls = controls * (inside / period)
        vehicle = self.config.vehicle
        self._moving_until_s = math.inf
        v = float(np.clip(controls[0, 0], -vehicle.v_max_mps, vehicle.v_max_mps))
        if self._last_v * v < 0.0:
            # A change of direction passes through a full stop: one period at zero, then on.
            v = 0.0
            self._last_v = 0.0
        elif v != 0.0:
            self._last_v = v
        if vehicle.kind == "bicycle":
            # cmd_vel carries the yaw rate; a car-like base turns it back into a steering angle.
            return v, v * math.tan(float(states[3, 0])) / vehicle.wheelbase_m
        return v, float(np.clip(controls[1, 0], -vehicle.omega_max_radps, vehicle.omega_max_radps))

    # ------------------------------------------------------------------ planning
    def _replan(self, fx: Effects, now_s: float, odom: Odometry | None, cause: str, detail: str,
                guess: Motion | None, t_s: float | None = None) -> Effects:
        fx.logs.append(("warn", f"replanning ({cause}): {detail}"))
        fx.command = ZERO
        problem = self._odom_problem(now_s, odom)
        if problem:
            return self._fail(fx, now_s, f"stopped: {problem}")
        steer = None
        if self.config.vehicle.kind == "bicycle" and self.plan is not None and t_s is not None:
            steer = float(self.plan.at(np.array([t_s]))[0][3, 0])  # the wheels keep their angle while stopped
        return self._request(fx, now_s, odom, cause, guess, steer)

    def _request(self, fx: Effects, now_s: float, odom: Odometry, cause: str, guess: Motion | None,
                 steer_rad: float | None = None) -> Effects:
        """Stop, then plan as soon as odometry shows the robot at rest: every plan starts with
        v(0) = 0 from the pose it is given, so that pose must be where the robot stops, not where
        it was when the stop was sent."""
        self._cancel_pending()
        self._deferred = _Deferred(cause, guess, steer_rad, now_s)
        self._moving_until_s = min(self._moving_until_s, now_s)
        if cause != "goal":
            self.replan_count += 1
        self.state = State.REPLANNING if self.plan is not None or cause != "goal" else State.PLANNING
        self.reason = self._stopping_reason(cause)
        fx.command = ZERO
        fx.status_changed = True
        return self._maybe_start(fx, now_s, odom)

    def _maybe_start(self, fx: Effects, now_s: float, odom: Odometry | None) -> Effects:
        deferred = self._deferred
        if deferred is None or odom is None or self._hold:
            return fx
        at_rest = (odom.stamp_s > self._moving_until_s and abs(odom.v_mps) <= REST_SPEED_MPS
                   and abs(odom.omega_radps) <= REST_YAW_RATE_RADPS)
        if not at_rest:
            if now_s - deferred.since_s < REST_TIMEOUT_S:
                return fx
            fx.logs.append(("warn", f"robot not at rest {REST_TIMEOUT_S} s after the stop command; planning "
                                    "from its latest pose anyway"))
        self._deferred = None
        return self._start_planning(fx, now_s, odom, deferred)

    def _start_planning(self, fx: Effects, now_s: float, odom: Odometry, deferred: _Deferred) -> Effects:
        cfg = self.config
        cause = deferred.cause
        try:
            problem = PlanningProblem(
                cfg.vehicle, Start(odom.pose, deferred.steer_rad), self._planning_goal(),
                tuple(p for _, p in self._obstacles), cfg.safety_margin, cfg.beta,
                name=f"goal{self.goal_count}-{cause.replace(' ', '_')}",
            )
        except ValueError as exc:
            return self._fail(fx, now_s, f"cannot build the planning problem: {exc}")
        blocked = endpoint_collision(problem)
        if blocked:
            return self._fail(fx, now_s, f"infeasible: {self._name_obstacle(blocked)}")
        self._seq += 1
        request = PlanRequest(self._seq, problem, deferred.guess, cause, deferred.since_s, self._obstacles_version)
        self._pending = request
        self.pending_seq = request.seq
        self.reason = f"planning ({cause})"
        fx.request = request
        fx.status_changed = True
        return fx

    def _accept(self, fx: Effects, now_s: float, request: PlanRequest, traj: Motion,
                outcome: PlanOutcome) -> Effects:
        # The robot was held at rest while planning, so the plan starts now from where it stands; a
        # robot that coasted meanwhile is caught by the drift check on the next tick.
        self.plan = traj
        self.plan_start_s = math.nan  # set by the first control tick
        self.last_plan_stamp_s = now_s
        self.failures_in_row = 0
        self._last_v = 0.0
        self.state = State.EXECUTING
        self.reason = f"executing plan ({request.cause})"
        if request.cause != "goal":
            self.last_replan_latency_s = now_s - request.requested_s
        fx.plan = traj
        fx.logs.append(("info", f"plan accepted ({request.cause}): duration {traj.t_final_s:.2f} s, computed in "
                                f"{outcome.compute_s:.3f} s, {now_s - request.requested_s:.3f} s after the request"))
        if outcome.status == "partial":
            fx.logs.append(("warn", f"the plan is partial (validated, not fully optimised): {outcome.reason}"))
        return fx

    def _plan_failed(self, fx: Effects, now_s: float, odom: Odometry | None, outcome: PlanOutcome) -> Effects:
        self.failures_in_row += 1
        reason = outcome.reason
        if reason.startswith("infeasible") or self.failures_in_row >= self.config.max_replans:
            return self._fail(fx, now_s, f"planning failed ({self.failures_in_row} in a row): {reason}")
        fx.logs.append(("warn", f"planning failed ({self.failures_in_row} of {self.config.max_replans} "
                                f"allowed in a row): {reason}; retrying from a fresh initial guess"))
        problem = self._odom_problem(now_s, odom)
        if problem:
            return self._fail(fx, now_s, f"stopped: {problem}")
        return self._request(fx, now_s, odom, "retry", None)

    def _collision(self, traj: Motion) -> tuple[int, float] | None:
        """(obstacle id, time) of the first overlap of traj with the current obstacles, or None.

        The footprint is sampled exactly as bomp_core's validation samples it, and tested exactly
        (GEOS), through a spatial index: a map brings many pieces, and this runs on the executor."""
        if self._obstacle_tree is None:
            return None
        vehicle = self.config.vehicle
        times = dense_times(traj, footprint_radius(vehicle), VALIDATION_STEP_M, VALIDATION_STEP_RAD)
        states, _ = traj.at(times)
        feet = shapely.polygons(footprints_at(footprint_array(vehicle), states[:3].T))
        sample, piece = self._obstacle_tree.query(feet, predicate="intersects")
        if len(sample) == 0:
            return None
        first = np.lexsort((piece, sample))[0]  # earliest sample, then the lowest obstacle index
        return self._obstacles[piece[first]][0], float(times[sample[first]])

    # ------------------------------------------------------------------ helpers
    def _stopping_reason(self, cause: str) -> str:
        return f"stopping to plan ({cause})" + (f"; waiting for {self._hold}" if self._hold else "")

    def _planning_goal(self) -> Goal:
        goal = self.goal
        return Goal(goal.pose, PLAN_TOLERANCE_FRACTION * goal.position_tolerance_m,
                    PLAN_TOLERANCE_FRACTION * goal.heading_tolerance_rad)

    def _elapsed(self, now_s: float) -> float:
        """Time into the current plan, 0 before its first command."""
        if math.isnan(self.plan_start_s):
            return 0.0
        return min(max(now_s - self.plan_start_s, 0.0), self.plan.t_final_s)

    def _odom_problem(self, now_s: float, odom: Odometry | None) -> str:
        if odom is None:
            return "no odometry received yet"
        age = now_s - odom.received_s
        if age > self.config.odom_timeout_s:
            return f"odometry stale: last message {age:.2f} s ago (odom_timeout_s {self.config.odom_timeout_s})"
        return ""

    def _fail(self, fx: Effects, now_s: float, reason: str) -> Effects:
        self._cancel_pending()
        self._drop_plan(fx)
        self.state = State.FAILED
        self.reason = reason
        self._stopped_s = now_s
        fx.command = ZERO
        fx.request = None
        fx.status_changed = True
        fx.logs.append(("error", f"goal failed: {reason}"))
        return fx

    def _drop_plan(self, fx: Effects) -> None:
        self._cancel_pending()
        if self.plan is not None:
            fx.clear_plan = True
        self.plan = None
        self.plan_start_s = math.nan

    def _cancel_pending(self) -> None:
        self._deferred = None
        self._pending = None
        self.pending_seq = -1

    def _name_obstacle(self, blocked: EndpointCollision) -> str:
        """bomp_core numbers obstacles by position; the user knows them by message id."""
        return f"{blocked.end} footprint overlaps {obstacle_label(self._obstacles[blocked.obstacle][0])}"

    def status(self, now_s: float, odom: Odometry | None) -> dict[str, str]:
        """The key/values of bomp/status (documented in planner_node)."""
        goal = self.goal
        elapsed = self._elapsed(now_s) if self.state is State.EXECUTING else math.nan
        return {
            "state": self.state.value,
            "reason": self.reason,
            "goal": _fmt(goal.pose) if goal else "",
            "goal_count": str(self.goal_count),
            "replan_count": str(self.replan_count),
            "failures_in_row": str(self.failures_in_row),
            "last_plan_time_s": _num(self.last_plan_compute_s),
            "last_plan_stamp_s": _num(self.last_plan_stamp_s),
            "last_plan_cause": self.last_plan_cause,
            "last_plan_status": self.last_plan_status,
            "last_replan_latency_s": _num(self.last_replan_latency_s),
            "plan_duration_s": _num(self.plan.t_final_s if self.plan is not None else math.nan),
            "plan_elapsed_s": _num(elapsed),
            "position_error_m": _num(self.last_error[0]),
            "heading_error_rad": _num(self.last_error[1]),
            "odom_age_s": _num(now_s - odom.received_s if odom is not None else math.nan),
        }


def _fmt(pose: Pose) -> str:
    return f"({pose.x:.3f}, {pose.y:.3f}, {pose.theta:.3f})"


def _num(value: float) -> str:
    return "" if not math.isfinite(value) else f"{value:.4f}"
