"""How the supervisor plans: requests from rest (stop, wait for rest, plan) and in motion (the
running plan drives on while the planner works from the state predicted at a handover time,
`bomp_ros.execution.handover`), their outcomes, and the goal's failure. `bomp_ros.decisions.supervisor` holds the
inputs and the execution; this is the part that decides where a plan starts from.
"""

from __future__ import annotations

import math

from bomp_core.model.problem import Goal, PlanningProblem, Start, endpoint_collision
from bomp_core.ocp.rollout import Motion
from bomp_core.planner import PlanStatus
from bomp_ros.decisions.effects import ZERO, Effects
from bomp_ros.execution.follower import Follower, lead_in
from bomp_ros.decisions.contacts import Contacts, InMotion
from bomp_ros.execution.handover import ANSWER_RESERVE_S, Handover, LatencyEstimate, SpeedRatio
from bomp_ros.world.odometry import Odometry, goal_distance_problem, odometry_problem
from bomp_ros.params import ExecutionConfig
from bomp_ros.world.plan_check import ObstaclesInForce
from bomp_ros.planning.requests import Deferred, PlanCause, PlanOutcome, PlanRequest, Requests, planning_goal
from bomp_ros.status import Severity, State, format_pose
from bomp_ros.decisions.transitions import (Ask, Event, Move, NoHandover, NoHandoverWhy, Phase, decide,
                                            next_phase, stop_ahead_s, stop_or_evade)


class Replanning(Contacts):
    """Planning requests and their outcomes, for `bomp_ros.decisions.supervisor.Supervisor`."""

    def __init__(self, config: ExecutionConfig) -> None:
        self.config = config
        self._phase = Phase.IDLE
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
        self.last_requested_cause = PlanCause.GOAL
        self.last_error = (math.nan, math.nan)
        self._follower: Follower | None = None
        self._requests = Requests()
        self._obstacles = ObstaclesInForce()
        self._stopped_s: float | None = None
        self._latency = LatencyEstimate()
        self._speed = SpeedRatio()
        self._handover: Handover | None = None  # of the replan in flight while the robot drives on
        self._next: Follower | None = None  # a replan accepted in motion, waiting for its handover
        self._optimise_due = False  # a quick plan was accepted: its optimum is asked for on its first tick
        self._rest_checked_s = -math.inf  # when a robot standing to plan was last checked against what moves
        self._rest_start_s = -math.inf  # the start a plan from rest among moving obstacles is planned for

    @property
    def state(self) -> State:
        """bomp/status's state (`Phase.state`)."""
        return self._phase.state

    @property
    def phase(self) -> Phase:
        return self._phase

    @property
    def obstacles(self) -> ObstaclesInForce:
        """The obstacles in force: plans are made and checked against them."""
        return self._obstacles

    def _enter(self, event: Event, reason: str | None = None) -> None:
        """The one place the phase changes: by `bomp_ros.decisions.transitions.TABLE`."""
        self._phase = next_phase(self._phase, event)
        if reason is not None:
            self.reason = reason

    def _stop_replan_in_flight(self) -> None:
        """Forget the replan in flight (or waiting for its handover); the old plan drives on."""
        self._requests.cancel()
        self._handover = self._next = None
        self._enter(Event.REPLAN_ENDED)

    @property
    def _driving(self) -> bool:
        """A plan is being driven: executing, or replanning in motion."""
        return self._phase.driving

    def _replan(self, fx: Effects, now_s: float, odom: Odometry | None, cause: PlanCause, detail: str,
                guess: Motion | None, t_s: float | None = None, contact_s: float = math.inf) -> Effects:
        """Replan in motion where a handover can come in time (before contact_s, plan time of the
        first contact of the rest of the plan, by STOP_MARGIN_S), else stop and plan from rest.
        guess: the rest of the plan (from t_s) for a replan from rest; in motion the rest of the
        plan from the handover is the guess whenever one is given. Without contact_s, it is where
        the rest of the plan as the robot drives it (`driven_rest`: from odometry's pose) first
        meets an obstacle, if it does."""
        if math.isinf(contact_s):
            contact_s = self._driven_contact_s(odom)
        start = self._motion_start(now_s, odom, cause, guess is not None, contact_s)
        no_handover = start if isinstance(start, NoHandover) else None
        elapsed_s = self._follower.elapsed(now_s) if self._follower is not None else 0.0
        decision = decide(self._phase, Ask(cause), no_handover, contact_s, elapsed_s, self.config.control_period_s,
                          no_handover is None or self._rest_clear(now_s, odom),
                          no_handover is None or self._rest_clear_ahead(stop_ahead_s(contact_s)))
        if decision.move is Move.IN_MOTION:
            motion_guess = self.plan.remainder(start.handover.driven_to_s) if guess is not None else None
            self._request_in_motion(fx, now_s, cause, motion_guess, start)
            severity = Severity.INFO if cause.optional else Severity.WARN
            fx.logs.append((severity, f"replanning ({cause}) in motion: {detail}"))
            return fx
        why = no_handover.detail
        if decision.move is Move.DRIVE_ON:
            fx.logs.append((Severity.INFO, f"no replan ({cause}, {detail}): {why}"))
            return fx
        if decision.move is Move.SETTLE:  # judged where the robot comes to rest (`Supervisor._finish`)
            self._follower.settling = True
            fx.logs.append((Severity.INFO, f"no replan ({cause}) now: {detail}; the plan ends in "
                                           f"{self._follower.plan.t_final_s - elapsed_s:.2f} s, "
                                           "before a new one could take over, and is judged where the robot comes to rest"))
            return fx
        if math.isfinite(contact_s) and no_handover.why is not NoHandoverWhy.CONTACT_FIRST:
            why += f"; driven on from here, the rest of the plan meets an obstacle at t={contact_s:.2f} s"
        if decision.move is Move.STOP_AHEAD:
            self._follower.stop_for = (cause, detail, decision.stop_at_s)
            fx.logs.append((Severity.WARN, f"replanning ({cause}): {detail}; not in motion: {why}; driving on, "
                                           f"to stop and plan from rest at t={decision.stop_at_s:.2f} s"))
            return fx
        if decision.move is Move.EVADE:
            return self._evade(fx, now_s, odom, cause, f"{detail}; not in motion: {why}", guess, t_s)
        return self._stop_to_plan(fx, now_s, odom, cause, f"{detail}; not in motion: {why}", guess, t_s)

    def _stop_or_evade(self, fx: Effects, now_s: float, odom: Odometry | None, cause: PlanCause, detail: str,
                       guess: Motion | None, t_s: float | None = None) -> Effects:
        """Stop and plan from rest, out of a moving obstacle's way first where standing here would meet it."""
        if stop_or_evade(self._rest_clear(now_s, odom)).move is Move.EVADE:
            return self._evade(fx, now_s, odom, cause, detail, guess, t_s)
        return self._stop_to_plan(fx, now_s, odom, cause, detail, guess, t_s)

    def _evade(self, fx: Effects, now_s: float, odom: Odometry, cause: PlanCause, detail: str,
               guess: Motion | None, t_s: float | None = None) -> Effects:
        """Drive out of the way of a moving obstacle that would meet the robot stopped where it is,
        to the end of the motion (`bomp_ros.execution.evasion.way_out`), and stop there to plan
        from rest (`Follower.stop_for`); a stop here when no motion is clearer."""
        out = self._way_out(now_s, odom)
        if out.stop and not self._driving:
            return fx  # standing already: no motion is clearer
        if out.stop:
            return self._stop_to_plan(fx, now_s, odom, cause, detail, guess, t_s)
        if self._phase in (Phase.REPLANNING_IN_MOTION, Phase.HANDING_OVER):
            self._stop_replan_in_flight()
        self._requests.cancel()  # a plan from rest here would start where the robot will not be
        self._optimise_due = False
        # Its time 0 is odometry's stamp: the robot has held its twist since (`evasion.HOLD_S`).
        follower = Follower(out.motion, start_s=odom.stamp_s, pace=self._pace())
        follower.stop_for = (cause, f"{detail}; out of a moving obstacle's way ({out.description})",
                             max(out.motion.t_final_s - self.config.control_period_s, 0.0))
        self._follower = follower
        clear = "clear of every prediction" if out.clear else f"its first predicted contact in {out.contact_s:.2f} s"
        self._enter(Event.EVADE, f"out of a moving obstacle's way ({cause}): {out.description}, then planning from rest")
        fx.logs.append((Severity.WARN, f"replanning ({cause}): {detail}; stopped here, a moving obstacle would run "
                                       f"into the robot: {out.description} first ({clear}), then planning from rest"))
        fx.plan = out.motion
        fx.command = follower.command(follower.elapsed(now_s), self.config)
        fx.status_changed = True
        return fx

    def _stop_to_plan(self, fx: Effects, now_s: float, odom: Odometry | None, cause: PlanCause, detail: str,
                      guess: Motion | None, t_s: float | None = None) -> Effects:
        """Stop, and plan from rest (`_request`)."""
        fx.logs.append((Severity.WARN, f"replanning ({cause}) from rest: {detail}"))
        fx.command = ZERO
        problem = self._odom_problem(now_s, odom)
        if problem:
            return self._fail(fx, now_s, f"stopped: {problem}")
        steer = None
        if self.config.vehicle.is_car and self._follower is not None and t_s is not None:
            steer = self._follower.steer_at(t_s)  # the wheels keep their angle while stopped
        return self._request(fx, now_s, odom, cause, guess, steer)

    def _request(self, fx: Effects, now_s: float, odom: Odometry | None, cause: PlanCause, guess: Motion | None,
                 steer_rad: float | None = None) -> Effects:
        """Stop, then plan as soon as odometry shows the robot at rest: a plan from rest starts with
        v(0) = 0 from the pose it is given, so that pose must be where the robot stops, not where
        it was when the stop was sent."""
        self._requests.defer(Deferred(cause, guess, steer_rad, now_s))
        self._handover = self._next = None
        if cause.is_replan:
            self.replan_count += 1
        first = self.plan is None and cause is PlanCause.GOAL
        self._enter(Event.GOAL_FROM_REST if first else Event.STOP_TO_REPLAN, self._stopping_reason(cause))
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

    def _problem(self, start: Start, cause: PlanCause, start_s: float) -> PlanningProblem:
        """The problem of a plan that starts at node time start_s: the moving obstacles where
        they will be then."""
        cfg = self.config
        polygons, motions = self._obstacles.at(start_s)
        return PlanningProblem(cfg.vehicle, start, planning_goal(self.goal), polygons, cfg.safety_margin, cfg.beta,
                               name=f"goal{self.goal_count}-{cause.value.replace(' ', '_')}", motions=motions)

    def _start_planning(self, fx: Effects, now_s: float, odom: Odometry, deferred: Deferred) -> Effects:
        cause = deferred.cause
        far = goal_distance_problem(self.goal.pose, odom, self.config.max_goal_distance_m) if cause is PlanCause.GOAL else ""
        if far:  # a goal that waited for the robot's first odometry
            return self._fail(fx, now_s, f"goal rejected: {far}")
        try:
            # From rest, the plan starts when it is ready: the search's path at once. Among moving
            # obstacles it starts when they are where it was planned around (`_accept`): a lead on.
            moving = bool(self._obstacles.motions)
            lead_s = self.config.control_period_s if self.config.quick_start and not moving else self._latency.lead_s(False)
            start_s = now_s + lead_s
            self._rest_start_s = start_s if moving else -math.inf
            problem = self._problem(Start(odom.pose, deferred.steer_rad), cause, start_s)
        except ValueError as exc:
            return self._fail(fx, now_s, f"cannot build the planning problem: {exc}")
        blocked = endpoint_collision(problem)
        if blocked and blocked.end == "start":
            fx.logs.append((Severity.WARN, f"{self._obstacles.blocked_label(blocked)}: planning an escape that only moves away "
                                           "from it, then on to the goal"))
        elif blocked:
            return self._fail(fx, now_s, f"infeasible: {self._obstacles.blocked_label(blocked)}")
        # From rest the search's path can be driven at once, its optimum following in motion.
        quick = self.config.quick_start and not blocked
        request = self._requests.issue(problem, deferred, self._obstacles.version, quick)
        self.last_requested_cause = cause
        self._enter(Event.REQUEST_FROM_REST)
        self.reason = f"planning ({cause})" + (" at rest" if self._phase is Phase.REPLANNING_AT_REST else "")
        fx.request = request
        fx.status_changed = True
        return fx

    def _request_in_motion(self, fx: Effects, now_s: float, cause: PlanCause, guess: Motion | None,
                           start: InMotion) -> None:
        """Ask for a plan from the handover's predicted state."""
        handover = start.handover
        # It must be ready a control period before the handover, when the tick that takes it over
        # runs, and its answer must have arrived by then.
        period = self.config.control_period_s
        limit = max(handover.at_s - now_s - period - ANSWER_RESERVE_S, period)
        request = self._requests.issue(start.problem, Deferred(cause, guess, handover.start.steer_rad, now_s),
                                       self._obstacles.version, time_limit_s=limit)
        self._handover, self._next = handover, None
        self.last_requested_cause = cause
        if cause.is_replan:
            self.replan_count += 1
        self._enter(Event.REQUEST_IN_MOTION, f"replanning ({cause}) while moving: the new plan takes over at "
                                             f"t={handover.plan_time_s:.2f} s of the current one, in "
                                             f"{handover.at_s - now_s:.2f} s")
        fx.request = request
        fx.status_changed = True

    def _accept_in_motion(self, fx: Effects, now_s: float, request: PlanRequest, traj: Motion,
                          outcome: PlanOutcome, handover: Handover) -> Effects:
        # A partial plan (the search's, braking first, when the optimum did not come in time) is
        # driven, as a quick plan is, until its optimum, asked for once it has taken over.
        partial = outcome.status is PlanStatus.PARTIAL
        if partial and request.cause.optional:
            # The running plan still serves (an optimum it was asked for, or a prediction it still
            # clears): another plan that is not the optimum would only be slower.
            self._stop_replan_in_flight()
            fx.logs.append((Severity.INFO, f"no {request.cause} plan better than the running one ({outcome.reason}); "
                                           "driving it on"))
            return fx
        self._next = Follower(traj, start_s=handover.at_s, searched=partial, lead_in=lead_in(
            self._follower.plan, handover.driven_to_s, self.config.replan_time_tolerance_s, traj), pace=self._pace())
        self._handover = handover
        self._enter(Event.PLAN_READY_IN_MOTION, f"new plan ({request.cause}) takes over in {handover.at_s - now_s:.2f} s")
        fx.logs.append((Severity.INFO, f"plan ready ({request.cause}): duration {traj.t_final_s:.2f} s, computed "
                                       f"in {outcome.compute_s:.3f} s, takes over in motion in "
                                       f"{handover.at_s - now_s:.3f} s"))
        if partial:
            fx.logs.append((Severity.WARN, f"the plan is partial (validated, not fully optimised): {outcome.reason}; "
                                           "its optimum is planned once it has taken over"))
        return fx

    def _take_over(self, fx: Effects, now_s: float) -> None:
        handover = self._handover
        self._follower, self._next, self._handover = self._next, None, None
        self._optimise_due = self._follower.searched
        self.last_plan_stamp_s = now_s
        self.failures_in_row = 0
        cause = self.last_requested_cause
        self._enter(Event.TAKE_OVER, f"executing plan ({cause}), taken over in motion")
        if cause.is_replan:
            self.last_replan_latency_s = now_s - handover.requested_s
        fx.plan = self._follower.plan
        fx.status_changed = True
        fx.logs.append((Severity.INFO, f"the new plan ({cause}) took over in motion at "
                                       f"{format_pose(handover.start.pose)}"))

    def _late(self, fx: Effects, now_s: float, odom: Odometry | None, cause: PlanCause, handover: Handover,
              outcome: PlanOutcome | None = None) -> Effects:
        """The replan was not ready at its handover time: its start is behind the robot. Try again
        in motion with a longer lead, or stop when contact is near or tries run out. outcome: what
        the planner answered, if it did."""
        self._stop_replan_in_flight()
        self._latency.record(now_s - handover.requested_s, handover.guided)  # at least this long
        guide = self._follower.guide(0.0)
        said = f" ({outcome.status.value} after {outcome.compute_s:.2f} s: {outcome.reason})" if outcome else ""
        if cause.optional and outcome is not None and not outcome.ok:
            # The planner answered that it could not plan in the time there was (an NLP it could
            # not load in a handover's lead): asked again at once, it would answer the same.
            fx.logs.append((Severity.INFO, f"no {cause} plan{said}; driving the running plan on"))
            return fx
        if cause.optional:  # no failure: the running plan drives on meanwhile
            return self._replan(fx, now_s, odom, cause, f"the {cause} plan was not ready at its handover time{said}", guide)
        self.failures_in_row += 1
        detail = f"the new plan was not ready at its handover time{said} ({self.failures_in_row} in a row)"
        if self.failures_in_row >= self.config.max_replans:
            fx.logs.append((Severity.WARN, f"replanning ({cause}): {detail}"))
            return self._request(fx, now_s, odom, cause, None)
        if cause is PlanCause.OBSTACLE and self._retry_would_lose_a_safe_stop(now_s, odom):
            return self._stop_to_plan(fx, now_s, odom, cause, f"{detail}; stopping while standing here is safe "
                                      "(another late plan would leave the robot where a moving obstacle meets it)", None)
        # From scratch for an obstacle (the rest of the plan crosses it); `_replan` checks contact.
        return self._replan(fx, now_s, odom, cause, detail, guide if cause is PlanCause.DRIFT else None)

    def _accept(self, fx: Effects, now_s: float, request: PlanRequest, traj: Motion,
                outcome: PlanOutcome) -> Effects:
        # Held at rest while planning, the robot starts the plan now; coasting shows as drift.
        escape = outcome.result.escape
        self._optimise_due = request.quick and outcome.status is PlanStatus.PARTIAL and escape is None
        self._follower = Follower(traj, searched=self._optimise_due, pace=self._pace())
        self.last_plan_stamp_s = now_s
        self.failures_in_row = 0
        self._enter(Event.PLAN_ACCEPTED, f"executing plan ({request.cause})")
        if self._optimise_due:
            self.reason = f"executing the search's path ({request.cause}) while its optimum is computed"
        if escape is not None:
            touched = ", ".join(self._obstacles.label(j) for j in escape.obstacles)
            self.reason += (f", first escaping from {touched} ({1000 * escape.depth_m:.1f} mm deep) by "
                            f"{escape.description}")
            fx.logs.append((Severity.WARN, f"the start overlaps {touched}: {self.reason}"))
        if request.cause.is_replan:
            self.last_replan_latency_s = now_s - request.requested_s
        fx.plan = traj
        fx.logs.append((Severity.INFO, f"plan accepted ({request.cause}): duration {traj.t_final_s:.2f} s, "
                                       f"computed in {outcome.compute_s:.3f} s, "
                                       f"{now_s - request.requested_s:.3f} s after the request"))
        if outcome.status is PlanStatus.PARTIAL and not self._optimise_due:
            fx.logs.append((Severity.WARN, f"the plan is partial (validated, not fully optimised): {outcome.reason}"))
        return fx

    def _plan_failed(self, fx: Effects, now_s: float, odom: Odometry | None, outcome: PlanOutcome) -> Effects:
        reason = outcome.reason
        if outcome.request.cause.optional:
            self._stop_replan_in_flight()
            fx.logs.append((Severity.WARN, f"no {outcome.request.cause} plan ({reason}); driving it on to the goal"))
            return fx
        self.failures_in_row += 1
        if outcome.infeasible or self.failures_in_row >= self.config.max_replans:
            return self._fail(fx, now_s, f"planning failed ({self.failures_in_row} in a row): {reason}")
        fx.logs.append((Severity.WARN, f"planning failed ({self.failures_in_row} of {self.config.max_replans} "
                                       f"allowed in a row): {reason}; retrying from a fresh initial guess"))
        problem = self._odom_problem(now_s, odom)
        if problem:
            return self._fail(fx, now_s, f"stopped: {problem}")
        if self._driving:
            return self._replan(fx, now_s, odom, PlanCause.RETRY, "retrying from a fresh initial guess", None)
        return self._request(fx, now_s, odom, PlanCause.RETRY, None)

    def _stopping_reason(self, cause: PlanCause) -> str:
        hold = self._requests.hold
        return f"stopping to plan ({cause})" + (f"; waiting for {hold}" if hold else "")

    def _odom_problem(self, now_s: float, odom: Odometry | None) -> str:
        return odometry_problem(now_s, odom, self.config.odom_timeout_s)

    def _fail(self, fx: Effects, now_s: float, reason: str) -> Effects:
        self._requests.cancel()
        self._drop_plan(fx)
        self._enter(Event.FAILURE, reason)
        self._stopped_s = now_s
        fx.command = ZERO
        fx.request = None
        fx.status_changed = True
        fx.logs.append((Severity.ERROR, f"goal failed: {reason}"))
        return fx

    def _drop_plan(self, fx: Effects) -> None:
        self._optimise_due = False
        self._requests.cancel()
        self._handover = self._next = None
        if self._follower is not None:
            fx.clear_plan = True
        self._follower = None

