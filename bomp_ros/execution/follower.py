"""Open-loop following of one plan: its clock, the command for each control period, and how far
odometry is off it."""

from __future__ import annotations

import math
from functools import cached_property

import numpy as np

from bomp_core.model.problem import Start
from bomp_core.model.vehicles import VehicleModel
from bomp_core.ocp.rollout import Motion, joined, rollout
from bomp_ros.execution.commands import Commands
from bomp_ros.execution.handover import Pace, driven_rest, predicted_start
from bomp_ros.world.odometry import Odometry, pose_error
from bomp_ros.params import ExecutionConfig
from bomp_ros.planning.requests import PlanCause

# Poses of the plan compared with one odometry sample, within replan_time_tolerance_s of its time.
TRACKING_WINDOW_SAMPLES = 11
# A handover on the search's path waits this long at most for its next rest between pieces.
REST_HANDOVER_WAIT_S = 0.5


def lead_in(plan: Motion, t_s: float, length_s: float, onto: Motion) -> Motion | None:
    """The last length_s of plan before plan time t_s, moved rigidly to end where onto starts
    (None when there is none): what a robot that lags its commands still drives when onto takes
    over from plan at t_s. Poses and commands are the plan's, so it is the integration of its
    commands from the moved start."""
    t0 = max(t_s - length_s, 0.0)
    if t_s - t0 < 1e-3:
        return None
    times = np.concatenate([[t0], plan.times_s[(plan.times_s > t0 + 1e-9) & (plan.times_s < t_s - 1e-9)], [t_s]])
    signals = np.array([np.interp(times, plan.times_s, row) for row in plan.commanded])
    ends, _ = plan.at(np.array([t0, t_s]))
    first, last = ends[:3, 0], ends[:3, 1]
    target = onto.states[:3, 0]
    turn = target[2] - last[2]
    c, s = math.cos(turn), math.sin(turn)
    dx, dy = first[0] - last[0], first[1] - last[1]
    start = np.array([target[0] + c * dx - s * dy, target[1] + s * dx + c * dy, first[2] + turn])
    return rollout(plan.vehicle, times - t0, start, signals)


class Follower:
    def __init__(self, plan: Motion, start_s: float = math.nan, searched: bool = False,
                 lead_in: Motion | None = None, pace: Pace = Pace()) -> None:
        self.plan = plan
        self.pace = pace  # the plan's clock runs at pace.rate × the node's
        self.searched = searched  # the search's path (`BompPlanner.plan_quick`), driven until its optimum
        # A plan that took over in motion: the previous plan's last commands before the handover
        # (`lead_in`), at plan times [-lead_s, 0). A robot that lags is still on them at first.
        self.lead_in = lead_in
        # Set by the first control tick, or given: a plan that takes over in motion starts at
        # its handover time.
        self.start_s = start_s
        self.end_checked = False  # whether the supervisor has checked where this plan will end
        # Driven to its end without further checks, and judged where the robot comes to rest.
        self.settling = False
        # (cause, detail, plan time): driven without further checks until then, then a stop to
        # plan from rest (a replan that could not go in motion before a predicted contact).
        self.stop_for: tuple[PlanCause, str, float] | None = None
        self._commands = Commands(plan, pace)

    def start(self, now_s: float) -> None:
        """The plan's clock starts with its first command, not when it arrived: the robot is at
        rest until then, and a plan that starts turning at 2.8 rad/s cannot afford the lag."""
        if math.isnan(self.start_s):
            self.start_s = now_s

    def plan_time(self, t_s: float) -> float:
        """The plan time of node time t_s (negative before the plan's clock started)."""
        return (t_s - self.start_s) * self.pace.rate

    def node_time(self, plan_t_s: float) -> float:
        return self.start_s + plan_t_s / self.pace.rate

    def elapsed(self, now_s: float) -> float:
        """Time into the plan, 0 before its first command."""
        if math.isnan(self.start_s):
            return 0.0
        return min(max(self.plan_time(now_s), 0.0), self.plan.t_final_s)

    @property
    def lead_s(self) -> float:
        return self.lead_in.t_final_s if self.lead_in is not None else 0.0

    @cached_property
    def _course(self) -> Motion:
        """The lead-in, then the plan, as one motion (time shifted by lead_s)."""
        return joined(self.lead_in, self.plan) if self.lead_in is not None else self.plan

    def _driven(self, t_s: float) -> tuple[Motion, float]:
        """The motion the robot drives from plan time t_s on, and the shift of its time axis."""
        return (self._course, self.lead_s) if t_s < 0.0 and self.lead_in is not None else (self.plan, 0.0)

    def tracking(self, odom: Odometry, t_s: float, cfg: ExecutionConfig) -> tuple[float, float, float]:
        """(plan time, position error, heading error) of the plan's pose closest to odometry
        (stamped at plan time t_s), relative to the replan tolerances, among those up to
        replan_time_tolerance_s behind or ahead: command latency, a robot's response lag, and
        control ticks that come late or early on a loaded machine are not drift. The plan time is
        where the robot effectively is on the plan (negative: still on the lead-in); what it will
        still drive starts there."""
        window = np.linspace(max(-self.lead_s, t_s - cfg.replan_time_tolerance_s),
                             min(self.plan.t_final_s, t_s + cfg.replan_time_tolerance_s), TRACKING_WINDOW_SAMPLES)
        states, _ = self.plan.at(window)
        if self.lead_in is not None and window[0] < 0.0:
            behind = window < 0.0
            states[:, behind] = self.lead_in.at(window[behind] + self.lead_s)[0][:states.shape[0]]
        errors = [pose_error(states[:3, k], odom.pose) for k in range(len(window))]
        best = min(range(len(window)), key=lambda k: max(errors[k][0] / cfg.replan_position_tolerance_m,
                                                          errors[k][1] / cfg.replan_heading_tolerance_rad))
        return float(window[best]), *errors[best]

    def driven_rest(self, odom: Odometry, t_s: float, vehicle: VehicleModel, ratios: tuple[float, float],
                    until_s: float = math.inf) -> Motion:
        """`handover.driven_rest` from plan time t_s to until_s (at most the plan's end), the lead-in
        included when t_s is on it."""
        motion, shift = self._driven(t_s)
        return driven_rest(motion, odom, t_s + shift, vehicle, ratios, min(until_s, self.plan.t_final_s) + shift)

    def predicted_start(self, odom: Odometry, t_s: float, t_handover_s: float, vehicle: VehicleModel,
                        ratios: tuple[float, float]) -> Start:
        """`handover.predicted_start` from plan time t_s, the lead-in included when t_s is on it."""
        motion, shift = self._driven(t_s)
        return predicted_start(motion, odom, t_s + shift, t_handover_s + shift, vehicle, ratios)

    def guide(self, t_s: float) -> Motion | None:
        """The rest of the plan from t_s, as a replan's initial guess (it goes straight to stage 2);
        None for the search's path: its rest-to-rest pieces are far from an optimum, and stage 2
        from them ends in an obstacle more often than not (docs/decisions.md, "Replan guesses"),
        after which the planner runs the whole algorithm anyway."""
        return None if self.searched else self.plan.remainder(t_s)

    def steer_at(self, t_s: float) -> float:
        """The planned steering angle (bicycle) at t_s."""
        return float(self.plan.at(np.array([t_s]))[0][3, 0])

    def handover_at(self, t_s: float, cfg: ExecutionConfig) -> tuple[float, float]:
        """(plan time of a handover that can come at t_s or later, how far into the plan the robot
        will have driven by then). On the search's path: its next rest between pieces, if one
        comes within REST_HANDOVER_WAIT_S, where the robot is at rest whatever its lag, and the
        optimum is planned from rest: from the path's moving states it is planned less reliably
        (docs/decisions.md, "Handover at a rest"). Elsewhere the robot is `Commands.lag_s` behind
        the plan."""
        rest = self._rest_after(t_s, REST_HANDOVER_WAIT_S * self.pace.rate) if self.searched else None
        if rest is not None:
            return rest, rest
        return t_s, t_s - self._commands.lag_s(cfg) * self.pace.rate

    def _rest_after(self, t_s: float, within_s: float) -> float | None:
        """The first sample time in [t_s, t_s + within_s], before the plan's end, at which it is
        at rest (a car's steering angle may change there)."""
        times, signals = self.plan.times_s, self.plan.commanded
        still = np.abs(signals[0]) < 1e-12
        if not self.plan.vehicle.is_car:
            still &= np.abs(signals[1]) < 1e-12
        hits = times[still & (times >= t_s) & (times <= t_s + within_s) & (times < self.plan.t_final_s - 1e-9)]
        return float(hits[0]) if len(hits) else None

    def command(self, elapsed_s: float, cfg: ExecutionConfig) -> tuple[float, float]:
        """The (v, ω) to send for the control period starting at plan time elapsed_s
        (`bomp_ros.execution.commands.Commands`)."""
        return self._commands.next(elapsed_s, cfg)
