"""Where the running plan takes the robot, and what it meets there: the plan time from which the
robot still drives it, the rest of the plan as driven from odometry and its first predicted
contact with an obstacle (moving ones where they are at the same instants), when a stop is due,
and the handover a replan asked for now could have (`bomp_ros.execution.handover`), with its
problem. The part of `bomp_ros.decisions.replanning.Replanning` that predicts; it decides nothing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bomp_core.model.problem import PlanningProblem, endpoint_collision
from bomp_ros.execution.evasion import Evasion, stopped, way_out
from bomp_ros.execution.handover import STOP_MARGIN_S, Handover, Pace
from bomp_ros.planning.requests import PlanCause
from bomp_ros.world.odometry import Odometry
from bomp_ros.decisions.transitions import NoHandover, NoHandoverWhy, in_time


# A robot standing to plan from rest is checked against what moves this often (a tracker's rate).
REST_CHECK_PERIOD_S = 0.1
# A robot standing to plan gets out of a moving obstacle's way once its contact is this near: a
# step aside takes a TurtleBot3 about two seconds.
STANDING_S = 2.5


@dataclass(frozen=True)
class InMotion:
    """A replan that can go in motion: its handover, and the problem from the handover's state."""

    handover: Handover
    problem: PlanningProblem




class Contacts:
    """Predictions on the running plan, for `Replanning` (whose state it reads)."""

    def _driven_from_s(self, odom: Odometry, t_odom_s: float) -> float:
        """The plan time from which the robot will still drive the plan's commands. A robot at the
        commanded speed (`SpeedRatio` 1) that lags its commands still drives those it is behind
        on: from where it is on the plan (`Follower.tracking`), if it is on it. A slow one has
        driven them, slowly, and one off the plan (pushed, slipped) was moved, not delayed: from
        the odometry's time."""
        if self._ratios() != (1.0, 1.0):
            return t_odom_s
        cfg = self.config
        t_on_plan, pos_err, head_err = self._follower.tracking(odom, min(t_odom_s, self._follower.plan.t_final_s), cfg)
        on_plan = pos_err <= cfg.replan_position_tolerance_m and head_err <= cfg.replan_heading_tolerance_rad
        return t_on_plan if on_plan else t_odom_s

    def _ratios(self) -> tuple[float, float]:
        """The robot's `SpeedRatio` on the running plan's clock (`Pace.residual`)."""
        return self._follower.pace.residual(self._speed.ratios())

    def _pace(self) -> Pace:
        """The pace of a plan that starts now, for the robot's `SpeedRatio` as known now."""
        return Pace.for_ratios(self._speed.ratios(), self.config.vehicle.is_car)

    def _driven_from_odometry_s(self, odom: Odometry) -> float:
        """`_driven_from_s` at odometry's stamp, within the running plan."""
        end_s = self._follower.plan.t_final_s
        t_odom_s = min(max(self._follower.plan_time(odom.stamp_s), -self._follower.lead_s), end_s)
        return min(self._driven_from_s(odom, t_odom_s), end_s)

    def _driven_contact_s(self, odom: Odometry | None, horizon_s: float = math.inf) -> float:
        """Plan time at which the rest of the plan (its next horizon_s), driven from where odometry puts
        the robot (at its speed ratio), first overlaps an obstacle; inf when it does not (or nothing is driven)."""
        follower = self._follower
        if not self._driving or odom is None or follower is None or math.isnan(follower.start_s):
            return math.inf
        t_from = self._driven_from_odometry_s(odom)
        rest = follower.driven_rest(odom, t_from, self.config.vehicle, self._ratios(), t_from + horizon_s)
        hit = self._obstacles.first_collision(rest, self.config.vehicle, follower.node_time(t_from), follower.pace.rate)
        return math.inf if hit is None else t_from + hit[1]

    def _clock_s(self, now_s: float, elapsed_s: float) -> float:
        """The node time of the running plan's time elapsed_s; before its clock starts, when it
        will start (now at the earliest: a plan from rest among moving obstacles waits for its start)."""
        follower = self._follower
        return max(now_s, self._rest_start_s) if math.isnan(follower.start_s) else follower.node_time(elapsed_s)

    def _lookahead_s(self) -> float:
        """How far into the rest of the plan a moving obstacle's contact asks for a replan: the
        prediction horizon and the lead of a replan from scratch on top, so that the replan can
        still come in motion when the contact enters the horizon."""
        return self._obstacles.horizon_s + self._latency.lead_s(guided=False)

    def _stand_s(self) -> float:
        """How long a robot that stops now stands before a plan from rest takes it on: the lead of
        a plan from scratch, and the margin to stop short of a contact. Checked again on every
        tick it stands (`Supervisor.tick`), so the window slides."""
        return self._latency.lead_s(guided=False) + STOP_MARGIN_S

    def _twist(self, now_s: float, odom: Odometry) -> tuple[float, float]:
        """(v, ω) from odometry; a car's steering angle is the plan's (its wheels keep it)."""
        if not self.config.vehicle.is_car:
            return odom.v_mps, odom.omega_radps
        steer = self._follower.steer_at(self._follower.elapsed(now_s)) if self._follower is not None else 0.0
        return odom.v_mps, steer

    def _rest_clear(self, now_s: float, odom: Odometry | None) -> bool:
        """Whether the robot, stopped now where it is, stays clear of every moving obstacle's
        prediction while it stands (`bomp_ros.execution.evasion.stopped`)."""
        if odom is None or not self._obstacles.motions:
            return True
        return stopped(self._obstacles, self.config.vehicle, odom.pose.as_array(), self._twist(now_s, odom),
                       odom.stamp_s, self._stand_s() + now_s - odom.stamp_s).clear

    def _rest_clear_ahead(self, plan_time_s: float) -> bool:
        """`_rest_clear` of the robot stopped at plan time plan_time_s of the running plan."""
        follower = self._follower
        if (not self._obstacles.motions or follower is None or math.isnan(follower.start_s)
                or not math.isfinite(plan_time_s)):
            return True
        t_s = min(max(plan_time_s, 0.0), follower.plan.t_final_s)
        pose = follower.plan.at(np.array([t_s]))[0][:3, 0]
        return stopped(self._obstacles, self.config.vehicle, pose, (0.0, 0.0), follower.node_time(t_s),
                       self._stand_s()).clear

    def _retry_would_lose_a_safe_stop(self, now_s: float, odom: Odometry | None) -> bool:
        """Among moving obstacles, after a replan that came late: whether the robot stopped now
        stays clear of every prediction, but stopped where the next try would be known late (its
        handover, a lead further on) would not. Trying again in motion then stakes the safe stop
        on a planner that has just missed."""
        if not self._obstacles.motions or not self._driving or self._follower is None:
            return False
        next_late_s = self._follower.elapsed(now_s) + self._latency.lead_s(guided=False)
        return self._rest_clear(now_s, odom) and not self._rest_clear_ahead(next_late_s)

    def _standing_clear(self, now_s: float, odom: Odometry | None) -> bool:
        """Whether a robot standing to plan from rest stays clear of what moves for STANDING_S
        more, checked once every REST_CHECK_PERIOD_S: it gets out of the way only when a contact
        comes that near, so that an evasion does not cancel the plan from rest that would step
        aside from a box still far off."""
        if odom is None or not self._obstacles.motions or now_s - self._rest_checked_s < REST_CHECK_PERIOD_S:
            return True
        self._rest_checked_s = now_s
        return stopped(self._obstacles, self.config.vehicle, odom.pose.as_array(), self._twist(now_s, odom),
                       odom.stamp_s, STANDING_S + now_s - odom.stamp_s).clear

    def _way_out(self, now_s: float, odom: Odometry) -> Evasion:
        """The stop where it stays clear of what moves, else the motion out of its way (`way_out`)."""
        return way_out(self._obstacles, self.config.vehicle, odom.pose.as_array(), self._twist(now_s, odom),
                       odom.stamp_s, self._stand_s() + now_s - odom.stamp_s)

    def _stop_due(self, now_s: float, odom: Odometry, in_flight: bool) -> tuple[PlanCause, str] | None:
        """(cause, detail) when the robot must stop now to plan from rest: the stop it drives on to
        is due, or, while the drift check is off (that stop ahead, or a replan on its way), the rest
        of the plan comes near an obstacle (`_contact_near`)."""
        stop_for = self._follower.stop_for
        if stop_for is None and not in_flight:
            return None
        if stop_for is not None and self._follower.plan_time(now_s) >= stop_for[2] or self._contact_near(now_s, odom):
            return stop_for[:2] if stop_for is not None else (self.last_requested_cause, "a replan is on its way")
        return None

    def _contact_near(self, now_s: float, odom: Odometry) -> bool:
        """The plan driven on from where odometry puts the robot meets an obstacle within
        STOP_MARGIN_S of the next tick, and no handover comes STOP_MARGIN_S before that (the
        condition a replan in motion was asked for under). Checked on every tick where the drift
        check is off (a replan on its way, or driving on to a stop): drift that keeps growing
        meanwhile (late control ticks on a loaded machine, a robot that turns short) brings the
        contact nearer than predicted."""
        horizon_s = STOP_MARGIN_S + max(now_s - odom.stamp_s, 0.0) + self.config.control_period_s
        contact_s = self._driven_contact_s(odom, horizon_s)
        handover = self._handover
        return math.isfinite(contact_s) and (handover is None or not in_time(handover.plan_time_s, contact_s))

    def _handover_time_s(self, now_s: float, guided: bool) -> float:
        """The plan time at which a replan asked for now could take over (guided: with a guess)."""
        return self._follower.elapsed(now_s) + self._latency.lead_s(guided) * self._follower.pace.rate

    def _ends_before_handover(self, now_s: float, guided: bool) -> bool:
        """The plan being driven comes to rest before a replan asked for now could take over."""
        follower = self._follower
        return (self._driving and follower is not None
                and self._handover_time_s(now_s, guided) > follower.plan.t_final_s - self.config.control_period_s)

    def _motion_start(self, now_s: float, odom: Odometry | None, cause: PlanCause, guided: bool,
                      contact_s: float = math.inf) -> InMotion | NoHandover:
        """The handover of a replan started now while the robot drives on, and its problem; or why
        there is none: it must come a control period before the plan ends, `in_time` for contact_s
        (plan time), and from a state that can be planned from."""
        follower = self._follower
        if not self._driving or odom is None or follower is None or math.isnan(follower.start_s):
            return NoHandover(NoHandoverWhy.NOT_DRIVING, "no plan being driven", self._ends_before_handover(now_s, guided))
        if self._requests.hold:
            return NoHandover(NoHandoverWhy.HELD, f"planning waits for {self._requests.hold}",
                              self._ends_before_handover(now_s, guided))
        if self._ends_before_handover(now_s, guided):
            return NoHandover(NoHandoverWhy.ENDS_FIRST, "the plan ends before a new one could take over", True)
        t_h, driven_to = follower.handover_at(self._handover_time_s(now_s, guided), self.config)
        if not in_time(t_h, contact_s):
            return NoHandover(NoHandoverWhy.CONTACT_FIRST, f"the rest of the plan meets an obstacle at "
                                                           f"t={contact_s:.2f} s, before a handover could come")
        t_from = self._driven_from_odometry_s(odom)
        driven_to = max(driven_to, t_from)
        start = follower.predicted_start(odom, t_from, driven_to, self.config.vehicle, self._ratios())
        handover = Handover(t_h, follower.node_time(t_h), start, now_s, guided, driven_to)
        try:
            problem = self._problem(handover.start, cause, handover.at_s)
        except ValueError as exc:
            return NoHandover(NoHandoverWhy.BAD_START, f"cannot plan from the state predicted at the handover: {exc}")
        blocked = endpoint_collision(problem)
        if blocked:
            return NoHandover(NoHandoverWhy.BAD_START,
                              f"at the state predicted at the handover the {self._obstacles.blocked_label(blocked)}")
        return InMotion(handover, problem)

