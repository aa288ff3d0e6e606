"""Open-loop execution with replanning: the planner node's state machine, without ROS.

It decides *when* to plan and *what* to command; `bomp_core` decides *how* to plan. Every input
(goal, odometry, obstacles, control tick, planner outcome) is a method call with the current time
in seconds of the node clock, and every reaction is returned as `Effects` (a velocity command, a
planning request, a plan to publish, log lines), which the node turns into messages. So the
whole behaviour is unit-testable without DDS.

States: idle → planning → executing ⇄ replanning (⇄ stopping) → succeeded | failed; a new goal
preempts from any state. A replan (drift, an obstacle on the rest of the plan, a new goal, a failed
plan) is made in motion where it can be (`bomp_ros.execution.handover`): the running plan keeps driving while
the planner works from the state predicted at the handover time, and the new plan takes over then.
The robot stops to plan from rest (state stopping, then replanning at rest) only when stopping is
the safe answer: the rest of the plan meets an obstacle too soon, the plan has run out, the new
plan came too late for an obstacle, or planning keeps failing. A plan whose end comes before any
handover could is driven to its end and judged once odometry shows the robot at rest: the goal is
reached, or the next plan starts from where the robot stands. While planning for a first goal or
at rest the command is zero; after stopping for good (idle, succeeded, failed) zero is sent for
`stop_publish_s`, then nothing.

Planner results: "success" and "partial" are executed (`bomp_ros.planning.requests`); "failed" is retried,
up to `max_replans` in a row. Requests from rest wait for the robot to rest
(`bomp_ros.planning.requests.Requests`); while an obstacle update is known to be on its way (a map being
converted), `hold_planning` keeps them waiting too. The plan is driven by a
`bomp_ros.execution.follower.Follower` and checked against obstacle updates by `bomp_ros.world.plan_check`; where
a plan starts from is `bomp_ros.decisions.replanning`'s part.
"""

from __future__ import annotations

import math

import numpy as np

from bomp_core.model.problem import Goal, Pose
from bomp_core.ocp.rollout import Motion
from bomp_ros.world.maps import obstacle_label
from bomp_ros.world.odometry import Odometry, goal_distance_problem, pose_error
from bomp_ros.params import ExecutionConfig
from bomp_ros.world.plan_check import ObstaclesInForce
from bomp_ros.planning.requests import REST_TIMEOUT_S, PlanCause, PlanOutcome
from bomp_ros.decisions.effects import ZERO, Effects
from bomp_ros.decisions.replanning import Replanning
from bomp_ros.status import ACTIVE, Severity, format_number, format_pose
from bomp_ros.decisions.transitions import Ask, Event, Move, NoHandover, Phase, decide, in_time


# A plan predicted to end beyond this fraction of the goal tolerances is replanned before its end:
# the rest of the way adds the robot's own error.
END_CHECK_FRACTION = 0.75


class Supervisor(Replanning):
    """The node's decisions: goals, obstacles, odometry and control ticks in, `Effects` out."""

    @property
    def plan(self) -> Motion | None:
        """The plan being executed (or just replaced by a replan in flight), None without one."""
        return self._follower.plan if self._follower is not None else None

    @property
    def plan_clock(self) -> tuple[float, float] | None:
        """(node time at which the plan's clock starts, plan seconds per node second); None
        before it has (a plan from rest starts with its first control tick)."""
        follower = self._follower
        if follower is None or math.isnan(follower.start_s):
            return None
        return follower.start_s, follower.pace.rate

    # ------------------------------------------------------------------ inputs
    def configure(self, config: ExecutionConfig) -> None:
        """New limits clamp commands at once; model and tolerances apply from the next plan."""
        self.config = config

    def is_current(self, seq: int) -> bool:
        """Called on the planning thread: whether request seq is still wanted."""
        return self._requests.is_current(seq)

    def new_goal(self, pose: Pose, now_s: float, odom: Odometry | None) -> Effects:
        """A new goal preempts the current one; a robot driving a plan hands over to the new one
        in motion where it can."""
        fx = Effects(status_changed=True)
        cfg = self.config
        self.goal = Goal(pose, cfg.goal_position_tolerance_m, cfg.goal_heading_tolerance_rad)
        self.goal_count += 1
        self.replan_count = 0
        self.failures_in_row = 0
        if odom is None:
            fx.logs.append((Severity.INFO, f"goal {format_pose(pose)}: waiting for the robot's first odometry"))
            self._request(fx, now_s, odom, PlanCause.GOAL, None)
            self.reason = "waiting for the robot's first odometry"
            return fx
        problem = self._odom_problem(now_s, odom) or goal_distance_problem(pose, odom, cfg.max_goal_distance_m)
        if problem:
            return self._fail(fx, now_s, f"goal rejected: {problem}")
        fx.logs.append((Severity.INFO, f"goal {format_pose(pose)}, robot at {format_pose(odom.pose)}: planning"))
        if self._driving:
            self._stop_replan_in_flight()
        start = self._motion_start(now_s, odom, PlanCause.GOAL, guided=False)
        elapsed_s = self._follower.elapsed(now_s) if self._follower is not None else 0.0
        no_handover = start if isinstance(start, NoHandover) else None
        decision = decide(self._phase, Ask(PlanCause.GOAL, new_goal=True), no_handover, math.inf, elapsed_s,
                          cfg.control_period_s)
        if decision.move is Move.IN_MOTION:
            self._request_in_motion(fx, now_s, PlanCause.GOAL, None, start)
            return fx
        self._drop_plan(fx)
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
                      odom: Odometry | None, velocities: tuple[tuple[float, float], ...] = (),
                      horizon_s: float = math.inf, deviated: bool = False) -> Effects:
        """New obstacle set (their polygons at now_s, moving ones at velocities, predicted for
        horizon_s); replan when the rest of the current plan would now collide, or, in motion
        only, when a moving obstacle left its prediction (deviated) though the plan still clears it."""
        self._obstacles = ObstaclesInForce(obstacles, version, velocities, now_s, horizon_s)
        fx = Effects(status_changed=True)
        if not self._driving:
            return fx  # a plan in flight is re-checked against this set when it arrives
        return self._check_plan(fx, now_s, odom, deviated)

    def _check_plan(self, fx: Effects, now_s: float, odom: Odometry | None, deviated: bool = False) -> Effects:
        """Replan when the rest of the current plan (or the one waiting to take over) meets the
        obstacles in force, at the same instants."""
        detail = "the plan about to take over meets the new obstacles"
        nxt = self._next
        waiting_plan_hit = nxt is not None and self._obstacles.first_collision(nxt.plan, self.config.vehicle,
                                                                               nxt.start_s, nxt.pace.rate)
        if waiting_plan_hit:
            self._stop_replan_in_flight()
        elapsed = self._follower.elapsed(now_s)
        hit = self._obstacles.first_collision(self.plan.remainder(elapsed), self.config.vehicle,
                                              self._clock_s(now_s, elapsed), self._follower.pace.rate,
                                              self._lookahead_s())
        contact_s = elapsed + hit[1] if hit is not None else math.inf
        if hit is not None:
            detail = f"the remaining plan now overlaps {obstacle_label(hit[0])} at t={contact_s:.2f} s"
        if self._handover is not None:
            optional = self.last_requested_cause.optional and hit is not None
            if in_time(self._handover.plan_time_s, contact_s) and not optional:
                return fx  # the replan in flight takes over in time; it is checked against this set
            # (An optional replan may come late while the running plan drives on into the
            # obstacle: an obstacle replan, whose lateness stops the robot, instead.)
            self._stop_replan_in_flight()
        elif hit is None and not waiting_plan_hit:
            if deviated and self._next is None:
                return self._replan(fx, now_s, odom, PlanCause.PREDICTION,
                                    "a moving obstacle left the prediction the plan was made around", None)
            return fx
        return self._replan(fx, now_s, odom, PlanCause.OBSTACLE, detail, None, contact_s=contact_s)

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
            if problem and not self._requests.awaits_first_odometry(now_s, odom):
                return self._fail(fx, now_s, f"stopped: {problem}")
        if self._driving and self._obstacles.motions:
            self._check_plan(fx, now_s, odom)  # what moves comes nearer the plan tick by tick
        if self._driving:
            self._execute(fx, now_s, odom)
        elif self.state in ACTIVE:
            fx.command = ZERO
            if not self._standing_clear(now_s, odom):
                deferred = self._requests.deferred
                cause = deferred.cause if deferred is not None else self.last_requested_cause
                return self._evade(fx, now_s, odom, cause, "standing to plan from rest", None)
            self._maybe_start(fx, now_s, odom)
        elif now_s - self._stopped_s <= self.config.stop_publish_s:
            fx.command = ZERO
        return fx

    def after_command(self, now_s: float, odom: Odometry | None) -> Effects:
        """What a tick leaves until its command is sent, because it cannot change that command:
        asking for the optimum of a quick plan whose clock the tick started (a command sent late
        is held for less than its period, and the robot turns short). Called after `tick`."""
        fx = Effects()
        if self._optimise_due and self._driving and not math.isnan(self._follower.start_s):
            self._optimise_due = False
            self._replan(fx, now_s, odom, PlanCause.OPTIMISE, "optimising the search's path",
                         self._follower.guide(0.0))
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
        handover = self._handover
        if handover is not None:
            self._stop_replan_in_flight()  # the old plan drives on; whatever follows may go in motion too
        if not request.quick:  # a quick plan's latency is the search's, not a replan's
            # Its own latency: not the time it waited behind a superseded request (its search runs
            # on when cancelled), which would set every handover's lead by a one-off.
            own_s = min(now_s - request.requested_s, outcome.latency_s + self.config.control_period_s)
            self._latency.record(_latency_without_builds(own_s, outcome), request.initial_guess is not None)
        # A replan in motion that ran out of its time (until its handover) is late, not failed.
        if handover is not None and (now_s >= handover.at_s if outcome.ok else outcome.out_of_time):
            return self._late(fx, now_s, odom, request.cause, handover, outcome)
        if not outcome.ok:
            return self._plan_failed(fx, now_s, odom, outcome)
        traj = outcome.result.trajectory
        # Checked again when the obstacles changed meanwhile, or move: planned from rest, it starts now.
        if request.obstacles_version != self._obstacles.version or self._obstacles.motions:
            start_s = handover.at_s if handover is not None else max(now_s, self._rest_start_s)
            hit = self._obstacles.first_collision(traj, self.config.vehicle, start_s, self._pace().rate)
            if hit is not None:
                detail = f"obstacles changed while planning; the new plan overlaps {obstacle_label(hit[0])}"
                return self._replan(fx, now_s, odom, PlanCause.OBSTACLE, detail, None)
        if handover is not None:
            return self._accept_in_motion(fx, now_s, request, traj, outcome, handover)
        return self._accept(fx, now_s, request, traj, outcome)

    def shutdown(self, now_s: float) -> Effects:
        fx = Effects(command=ZERO, status_changed=True)
        self._requests.cancel()
        self._enter(Event.SHUTDOWN, "shutting down")
        self._stopped_s = now_s
        return fx

    # ------------------------------------------------------------------ execution
    def _execute(self, fx: Effects, now_s: float, odom: Odometry) -> None:
        follower = self._follower
        if math.isnan(follower.start_s) and now_s < self._rest_start_s:
            fx.command = ZERO  # a plan from rest waits for the moving obstacles to be where it was planned
            return
        follower.start(now_s)
        if self._next is not None and now_s >= self._next.start_s:
            self._take_over(fx, now_s)
        elif follower.plan_time(odom.stamp_s) >= follower.plan.t_final_s:
            self._finish(fx, now_s, odom)  # reached, or a replan from where the plan came to rest
            return
        elif self._handover is not None and now_s >= self._handover.at_s:
            self._late(fx, now_s, odom, self.last_requested_cause, self._handover)
            if not self._driving:
                return
        follower = self._follower
        plan = follower.plan
        t_odom = follower.plan_time(odom.stamp_s)
        if t_odom >= 0.0:
            self._speed.update(plan, t_odom, odom, follower.pace.gains)
        # A replan is on its way: no second one for drift, unless it is optional (the running plan
        # was followed well so far; drift then calls for a replan from where the robot really is).
        in_flight = self._phase in (Phase.REPLANNING_IN_MOTION, Phase.HANDING_OVER) and not self.last_requested_cause.optional
        stop = self._stop_due(now_s, odom, in_flight)
        if stop is not None:
            cause, detail = stop
            self._stop_replan_in_flight()
            self._stop_or_evade(fx, now_s, odom, cause, f"{detail}; the predicted contact is near", None,
                                max(t_odom, 0.0))
            return
        if t_odom >= 0.0 and not in_flight and not follower.settling and follower.stop_for is None:
            t_on_plan, *error = follower.tracking(odom, min(t_odom, plan.t_final_s), self.config)
            if self._check_odometry(fx, now_s, odom, t_on_plan, error) or self._check_end(fx, now_s, odom, t_odom):
                if self._driving:
                    fx.command = follower.command(follower.plan_time(now_s), self.config)
                return
        elapsed = follower.plan_time(now_s)
        if elapsed < plan.t_final_s:
            self._requests.moving()
            fx.command = follower.command(elapsed, self.config)
        else:
            fx.command = ZERO
            self._requests.stopped(now_s)

    def _check_odometry(self, fx: Effects, now_s: float, odom: Odometry, t_s: float, error: list[float]) -> bool:
        """Replan when odometry is off the plan (closest at plan time t_s, `Follower.tracking`) by
        `error` beyond the replan tolerances; True when a replan started."""
        cfg = self.config
        pos_err, head_err = error
        self.last_error = (pos_err, head_err)
        if pos_err <= cfg.replan_position_tolerance_m and head_err <= cfg.replan_heading_tolerance_rad:
            return False
        detail = (f"odometry {format_pose(odom.pose)} is {pos_err:.3f} m / {head_err:.3f} rad off the plan at "
                  f"t={t_s:.2f} s (tolerance {cfg.replan_position_tolerance_m} m / "
                  f"{cfg.replan_heading_tolerance_rad} rad)")
        self._replan(fx, now_s, odom, PlanCause.DRIFT, detail, self._follower.guide(t_s), t_s)
        return True

    def _check_end(self, fx: Effects, now_s: float, odom: Odometry, t_odom_s: float) -> bool:
        """Once the plan's end is two replan latencies away: where odometry says the robot will come
        to rest, if it drives the rest of the plan (from `_driven_from_s`, at its speed ratio);
        outside END_CHECK_FRACTION of the goal tolerances, the next plan is asked for now, to take
        over there (and not after a stop at the end). True when a replan started."""
        follower, goal = self._follower, self.goal
        # Two leads ahead of the end, so that the next plan can still take over in motion; a plan
        # too short for that is judged where it comes to rest (`_finish`).
        lead = self._latency.lead_s(guided=False)  # the replan it asks for is from scratch
        if (follower.end_checked or self._ends_before_handover(now_s, guided=False)
                or follower.plan.t_final_s - t_odom_s > 2.0 * lead + self.config.control_period_s):
            return False
        follower.end_checked = True
        end = follower.predicted_start(odom, self._driven_from_odometry_s(odom), follower.plan.t_final_s,
                                       self.config.vehicle, self._ratios()).pose
        pos_err, head_err = pose_error(goal.pose.as_array(), end)
        if (pos_err <= END_CHECK_FRACTION * goal.position_tolerance_m
                and head_err <= END_CHECK_FRACTION * goal.heading_tolerance_rad):
            return False
        detail = f"the plan will end {pos_err:.3f} m / {head_err:.3f} rad from the goal, near its tolerance"
        self._replan(fx, now_s, odom, PlanCause.GOAL_NOT_REACHED, detail, None)
        return True

    def _finish(self, fx: Effects, now_s: float, odom: Odometry) -> None:
        """The plan's time has run out: once odometry shows the robot at rest (a robot's response
        lags its commands), the goal is reached, or the next plan starts from where it stands."""
        fx.command = ZERO
        follower, goal = self._follower, self.goal
        end_s = follower.node_time(follower.plan.t_final_s)
        self._requests.stopped(end_s)
        if self._handover is not None or self._next is not None:
            self._stop_replan_in_flight()  # a plan from where the robot comes to rest follows if needed
        if not odom.at_rest_after(self._requests.moving_until_s) and now_s - end_s < REST_TIMEOUT_S:
            if not follower.settling:
                follower.settling = True
                self.reason = "the plan has ended: waiting for the robot to come to rest"
                fx.status_changed = True
            return
        pos_err, head_err = pose_error(goal.pose.as_array(), odom.pose)
        if pos_err <= goal.position_tolerance_m and head_err <= goal.heading_tolerance_rad:
            self._requests.cancel()  # a replan still in flight is not wanted any more
            self._handover = self._next = None
            self._enter(Event.GOAL_REACHED, f"goal reached: {pos_err:.3f} m / {head_err:.3f} rad from the goal")
            self._stopped_s = now_s
            fx.command = ZERO
            fx.status_changed = True
            fx.logs.append((Severity.INFO, self.reason))
            return
        detail = f"plan finished {pos_err:.3f} m / {head_err:.3f} rad from the goal, outside its tolerance"
        fx.logs.append((Severity.WARN, f"replanning ({PlanCause.GOAL_NOT_REACHED}): {detail}"))
        self._request(fx, now_s, odom, PlanCause.GOAL_NOT_REACHED, None)

    def status(self, now_s: float, odom: Odometry | None) -> dict[str, str]:
        """The key/values of bomp/status (documented in planner_node)."""
        goal = self.goal
        elapsed = self._follower.elapsed(now_s) if self._driving else math.nan
        return {
            "state": self.state.value,
            "phase": self.phase.value,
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


def _latency_without_builds(latency_s: float, outcome: PlanOutcome) -> float:
    """A plan's latency on the node clock without the share its NLP builds took (wall clock): a
    later replan on the same structures will not build them again."""
    result = outcome.result
    if result is None or outcome.compute_s <= 0.0:
        return latency_s
    built_s = sum(stage.build_s for stage in result.stages)
    return latency_s * max(0.0, 1.0 - built_s / outcome.compute_s)
