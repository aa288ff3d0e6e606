"""The commands that drive one plan open loop: for each control period the (v, ω) to send, such
that what the robot drives follows the plan's integral (`Commands`)."""

from __future__ import annotations

import math
from functools import cached_property

import numpy as np

from bomp_core.model.vehicles import VehicleModel
from bomp_core.ocp.rollout import Motion
from bomp_ros.execution import spinup
from bomp_ros.execution.handover import Pace, cmd_vel_limits
from bomp_ros.params import ExecutionConfig

# The share of a command's limit that may go to making up for control periods held longer or
# shorter than planned (`Commands.next`).
CATCH_UP_FRACTION = 0.5
# A command held longer than this many periods was not the robot's for all of it: its command
# timeout may have stopped it.
MAX_HELD_PERIODS = 2.0
# The spin-up is made up for on plans whose wheels accelerate at most this share of their limit:
# the optimum's (0.25–0.57 on the drift bench's scenes) and the search's path (timed at 0.7,
# `bomp_core.search.drive.DriveConfig`). At the limit no command can make up for it
# (docs/decisions.md, "The search's path at 0.7 of the wheels' limit").
SPIN_UP_HEADROOM = 0.75


class Commands:
    """The command stream of one plan, driven at `pace` (`next`: one per control period)."""

    def __init__(self, plan: Motion, pace: Pace = Pace()) -> None:
        self.plan = plan
        self.pace = pace
        self._last_v = 0.0
        # The last command sent and the plan time it was sent at, and what the robot still owes
        # the plan's integral (`next`).
        self._held: tuple[float, np.ndarray] | None = None
        self._owed = np.zeros(2)
        self._rim_speeds = np.zeros(2)  # a differential drive's, as its spin-up makes them (`bomp_ros.execution.spinup`)
        self._spin_up_headroom = self._leaves_headroom(plan)

    @cached_property
    def _cumulative(self) -> np.ndarray:
        """∫ of the commanded signals from 0 to each sample time (exact: they are linear between samples)."""
        signals, times = self.plan.commanded, self.plan.times_s
        steps = 0.5 * (signals[:, 1:] + signals[:, :-1]) * np.diff(times)
        return np.hstack([np.zeros((2, 1)), np.cumsum(steps, axis=1)])

    def _integral(self, t_s: float) -> np.ndarray:
        """∫₀ᵗ of the commanded signals, (v, ω) or (v, steer), for t clipped to [0, t_f]."""
        times, signals = self.plan.times_s, self.plan.commanded
        if len(times) < 2:
            return np.zeros(2)
        t = min(max(t_s, 0.0), self.plan.t_final_s)
        k = int(np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2))
        a, h = t - times[k], times[k + 1] - times[k]
        slope = (signals[:, k + 1] - signals[:, k]) / h if h > 0.0 else np.zeros(2)
        return self._cumulative[:, k] + signals[:, k] * a + 0.5 * slope * a * a

    @staticmethod
    def _leaves_headroom(plan: Motion) -> bool:
        """Whether the plan's wheels accelerate at most SPIN_UP_HEADROOM of their limit anywhere."""
        vehicle = plan.vehicle
        if vehicle.is_car or not math.isfinite(vehicle.wheel_accel_max_radps2) or len(plan.times_s) < 2:
            return True
        rim = spinup.rims(plan.commanded, 0.5 * vehicle.wheel_separation_m)
        accel = np.abs(np.diff(rim, axis=1)) / np.diff(plan.times_s)
        return float(accel.max()) <= SPIN_UP_HEADROOM * vehicle.wheel_radius_m * vehicle.wheel_accel_max_radps2

    def _spin_up(self, vehicle: VehicleModel) -> tuple[float, float] | None:
        """(half track m, rim acceleration m/s²) of a differential drive with a spin-up limit
        (`bomp_ros.execution.spinup`) on a plan that leaves the commands room to make up for it; None: each
        command is held as sent. (A plan that spins its wheels up at the limit leaves no room to
        make up for a period; its own lag, the same at every change, is then the smaller error:
        docs/decisions.md, "Commands that drive the plan's integral".)"""
        if vehicle.is_car or not math.isfinite(vehicle.wheel_accel_max_radps2) or not self._spin_up_headroom:
            return None
        return 0.5 * vehicle.wheel_separation_m, vehicle.wheel_radius_m * vehicle.wheel_accel_max_radps2

    def lag_s(self, cfg: ExecutionConfig) -> float:
        """How far behind its commands the robot drives the plan, in node seconds: half a control
        period on a plan whose wheels spin up at their limit (each command is the mean over its
        period, and the wheels reach it only at the period's end: the ramp is driven half a period
        late throughout), none where the commands make up for the spin-up or there is none."""
        return 0.0 if self._spin_up_headroom else 0.5 * cfg.control_period_s

    def _held_integral(self, sent: np.ndarray, span_s: float, vehicle: VehicleModel,
                       moved: bool = True) -> np.ndarray:
        """∫ of what the robot drives while it holds `sent` for span_s (node time) from its rim
        speeds now, spin-up included; moved: the rim speeds are then the ones at the end."""
        spin = self._spin_up(vehicle)
        if spin is None:
            return sent * span_s
        integral, end = spinup.held(self._rim_speeds, spinup.rims(sent, spin[0]), span_s, spin[1])
        if moved:
            self._rim_speeds = end
        return spinup.unicycle(integral, spin[0])

    def _to_send(self, integral: np.ndarray, period_s: float, vehicle: VehicleModel, last: bool = False) -> np.ndarray:
        """The command whose held integral over the control period is `integral`; last: the
        plan's last command, whose integral includes the wheels' spin-down after it (the node
        sends zero next, and nothing makes up for what the spin-down drives)."""
        spin = self._spin_up(vehicle)
        if spin is None:
            return integral / period_s
        solve = spinup.command_then_stop_for if last else spinup.command_for
        return spinup.unicycle(solve(self._rim_speeds, spinup.rims(integral, spin[0]), period_s, spin[1]), spin[0])

    def _beyond_reach(self, planned: np.ndarray, gains: np.ndarray, cfg: ExecutionConfig) -> bool:
        """Whether no command held over the control period drives the plan's integral over it."""
        vehicle, rate, period = cfg.vehicle, self.pace.rate, cfg.control_period_s
        limits = cmd_vel_limits(vehicle)
        wanted = planned * gains / rate
        command = self._to_send(wanted, period, vehicle)
        if np.any(np.abs(command) > limits + 1e-12):
            return True
        driven = self._held_integral(command, period, vehicle, moved=False)
        return bool(np.any(np.abs(driven - wanted)[: 1 if vehicle.is_car else 2] > 1e-9))

    def _owed_now(self, elapsed_s: float, limits: np.ndarray, period_s: float, vehicle: VehicleModel) -> np.ndarray:
        """What the robot has driven so far falls short of the plan's integral up to elapsed_s,
        per signal, in plan units (a car's second one, its steering angle, is geometry: never
        owed). Neither a command held longer than MAX_HELD_PERIODS (a node that stalled: the
        robot's command may have timed out) nor a shortfall beyond CATCH_UP_FRACTION of a period
        at the limit is made up."""
        rate, gains = self.pace.rate, np.array(self.pace.gains)
        if self._held is None:
            spin = self._spin_up(vehicle)
            self._rim_speeds = spinup.rims(self.plan.commanded[:, 0] * gains, spin[0]) if spin else np.zeros(2)
        else:
            t_prev, sent = self._held
            span = elapsed_s - t_prev
            if 0.0 <= span <= MAX_HELD_PERIODS * period_s:
                driven = self._held_integral(sent, span / rate, vehicle) * rate / gains
                self._owed += self._integral(elapsed_s) - self._integral(t_prev) - driven
            else:
                self._owed[:] = 0.0
                spin = self._spin_up(vehicle)
                self._rim_speeds = spinup.rims(sent, spin[0]) if spin else np.zeros(2)
        cap = CATCH_UP_FRACTION * limits * period_s
        self._owed = np.clip(self._owed, -cap, cap)
        if self.plan.vehicle.is_car:
            self._owed[1] = 0.0
        return self._owed

    def next(self, elapsed_s: float, cfg: ExecutionConfig) -> tuple[float, float]:
        """The (v, ω) for the control period starting now (plan time elapsed_s), clamped to the
        limits, times the pace's gains.

        The robot holds each command until the next one. The command is the one whose hold over
        the period drives the plan's integral over it, plus what the robot still owes the plan's
        integral up to now (`_owed_now`): a tick that comes late has held the previous command
        longer, and one that comes early shorter, and a differential drive's wheels spin up to
        each new command at their acceleration limit (`bomp_ros.execution.spinup`) rather than at once, so
        the distance driven and the heading turned would drift from the plan's at every change
        of command. The last period is only partly inside the plan: its integral counts the
        plan's part only, so the robot does not keep turning past t_f (the planner fixes
        v(t_f) = 0, not ω(t_f)).
        """
        plan, vehicle = self.plan, cfg.vehicle
        rate, gains = self.pace.rate, np.array(self.pace.gains)
        period = rate * cfg.control_period_s  # of plan time
        limits = cmd_vel_limits(vehicle)
        owed = self._owed_now(elapsed_s, limits, period, vehicle)
        planned = self._integral(elapsed_s + period) - self._integral(elapsed_s)
        last = elapsed_s + period >= plan.t_final_s
        wanted = (planned + owed) * gains / rate
        sent = np.clip(self._to_send(wanted, cfg.control_period_s, vehicle, last), -limits, limits)
        if vehicle.is_car:
            sent[1] = planned[1] / max(min(period, plan.t_final_s - elapsed_s), 1e-9)  # the mean steering angle
        v = float(sent[0])
        if self._last_v * v < 0.0:
            # A change of direction passes through a full stop: one period at zero, then on.
            v = 0.0
            self._last_v = 0.0
        elif v != 0.0:
            self._last_v = v
        sent[0] = v
        if self._beyond_reach(planned, gains, cfg):
            # The plan itself asks for more than the robot can do in this period (a limit, its
            # wheels already spinning up at full slope): what is not driven is not carried on, as
            # made up later it would be driven elsewhere on the path. The robot is then late on
            # the plan, which the tracking window allows for.
            delivered = self._held_integral(sent, cfg.control_period_s, vehicle, moved=False) * rate / gains
            self._owed -= planned + owed - delivered
            if vehicle.is_car:
                self._owed[1] = 0.0
        self._held = (elapsed_s, sent)
        if vehicle.is_car:
            # cmd_vel carries the yaw rate; a car-like base turns it back into a steering angle.
            return v, v * math.tan(float(sent[1])) / vehicle.wheelbase_m
        return v, float(sent[1])
