"""Replanning in motion: the running plan keeps driving while the planner works from the state
the robot is predicted to be in at a handover time, and the new plan takes over then.

The handover time is the expected planning latency ahead (`LatencyEstimate`, from the latencies
of recent replans, request to outcome on the node clock). The predicted state is odometry's pose
moved on by the running plan's own motion up to that time, with the plan's commands there, so
the new plan begins with exactly the commands in force when it takes over (`Start.v_mps`,
`Start.omega_radps`, the steering angle for a car). A robot that drives slower or faster than
commanded is predicted as it drives (`SpeedRatio`).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from bomp_core.geometry.polygons import wrap_angle
from bomp_core.model.problem import Pose, Start
from bomp_core.model.vehicles import VehicleModel
from bomp_core.ocp.rollout import Motion, heading_rate, rollout
from bomp_ros.world.odometry import Odometry

# Before a kind of replan has been timed (`LatencyEstimate`): warm guided replans take 0.1–0.6 s,
# warm plans from scratch 0.5–1.3 s in the sim episodes' planning process (docs/benchmarks.md).
# With quick start no goal plan times the second kind: the optimum is its first.
DEFAULT_GUIDED_LEAD_S = 1.0
DEFAULT_SCRATCH_LEAD_S = 1.5
LEAD_FACTOR = 2.0  # margin over the slowest recent latency (solve times vary by scene)
MIN_LEAD_S = 0.5
MAX_LEAD_S = 4.0
LATENCY_HISTORY = 5
# What a planner's answer may take past its time limit: its last solver iteration (a car's stage 2
# iterates in 15-20 ms) and the result's way through the pipe to the node. Without it a replan
# stopped at its limit answered a few hundredths of a second after the tick that needed it.
ANSWER_RESERVE_S = 0.15
# A plan that must stop before an obstacle keeps this much time between the handover and the
# first contact of its rest: enough to brake from full speed within the wheels' acceleration
# limit (a TurtleBot3: 0.26 m/s at 2.5 m/s² is 0.1 s) plus a few control periods.
STOP_MARGIN_S = 0.5
# The speed ratio is told from this much planned travel (m) and turn (rad), and kept within bounds.
RATIO_MIN_TRAVEL_M = 0.3
RATIO_MIN_TURN_RAD = 3.0
RATIO_BOUNDS = (0.5, 1.5)
# Ratios this close to 1 are taken as 1: the odometry's own calibration (a wheel radius 2 % off
# scales its twist by as much) and the sim's response are of that order; a slow robot is not.
RATIO_DEADBAND = 0.05
RATIO_MAX_GAP_S = 0.25  # odometry samples further apart than this say nothing about the speed between
RATIO_SETTLE_S = 0.3  # the commands must have been steady this long (a TurtleBot3 settles in ~0.1 s)
RATIO_STEADY_FRACTION = 0.02  # steady: within this fraction of their value, which is above it × the limit


def cmd_vel_limits(vehicle: VehicleModel) -> np.ndarray:
    """The bounds of the (v, ω) sent on cmd_vel: the model's; a car's yaw rate follows from its
    speed and steering, and has none of its own."""
    return np.array([vehicle.v_max_mps, math.inf if vehicle.is_car else vehicle.omega_max_radps])


@dataclass(frozen=True)
class Handover:
    """When and from which state a replan takes over: `plan_time_s` into the running plan, at
    `at_s` on the node clock; asked for at `requested_s`; guided: the replan has a guess
    (`LatencyEstimate`). `driven_to_s` is how far into the running plan the robot will have
    driven by then (`Follower.handover_at`: behind `plan_time_s` by the lag it drives the plan
    with, none at a rest), and `start` is that state."""

    plan_time_s: float
    at_s: float
    start: Start
    requested_s: float
    guided: bool
    driven_to_s: float


class LatencyEstimate:
    """The lead of a handover: LEAD_FACTOR × the slowest of the recent latencies of the same kind of
    replan. A guided one (the rest of the running plan as its guess, straight to stage 2: drift)
    takes a fraction of one from scratch (the whole algorithm: a new goal, the goal not reached, an
    obstacle), so one lead for both would hand drift replans over late or not at all. A kind not
    timed yet gets its default lead; one that comes late is timed by it (`Replanning._late`)."""

    def __init__(self) -> None:
        self._recent: dict[bool, deque[float]] = {True: deque(maxlen=LATENCY_HISTORY),
                                                  False: deque(maxlen=LATENCY_HISTORY)}

    def record(self, latency_s: float, guided: bool) -> None:
        if math.isfinite(latency_s) and latency_s >= 0.0:
            self._recent[guided].append(latency_s)

    def lead_s(self, guided: bool) -> float:
        recent = self._recent[guided]
        if not recent:
            return DEFAULT_GUIDED_LEAD_S if guided else DEFAULT_SCRATCH_LEAD_S
        return float(np.clip(LEAD_FACTOR * max(recent), MIN_LEAD_S, MAX_LEAD_S))


class SpeedRatio:
    """How the robot moves for what it is commanded: the speed and yaw rate odometry reports over
    the plan's at the same instants, integrated over everything driven where the commands have
    been steady for a while (pose jumps, i.e. drift, and response lag do not count). A robot whose
    wheels run 8 % slow shows 0.92. The check of where a plan will end uses it, so that a slow
    robot is replanned in motion before it falls short of the goal, and so do handover starts, so
    that a slow robot's next plan starts where it will be, not 8 % of the lead's travel ahead of
    it. (Without the steady filter the estimate read 0.79–0.96 on the nominal pybullet TurtleBot3,
    its wheels' response lag, and put new plans' starts off the robot; with it, 1.) 1 until enough
    has been driven to tell (RATIO_MIN_TRAVEL_M, RATIO_MIN_TURN_RAD), or when odometry reports no
    twist at all."""

    def __init__(self) -> None:
        self._odom = np.zeros(2)  # ∫|v| dt, ∫|ω| dt
        self._plan = np.zeros(2)
        self._driven: Motion | None = None  # the plan the samples below belong to
        self._gains = np.ones(2)  # and the gains its commands were sent with
        self._samples: list[tuple[float, float, float]] = []  # (plan time, odometry's |v|, |ω|)

    def update(self, plan: Motion, t_odom_s: float, odom: Odometry, gains: tuple[float, float] = (1.0, 1.0)) -> None:
        """Record one odometry sample on the plan being driven, whose commands are sent times
        gains (`Pace`), at plan time t_odom_s (cheap: it runs every control tick; the sums are
        formed when `ratios` is asked for)."""
        if plan is not self._driven:
            self._flush()
            self._samples = []
            self._driven, self._gains = plan, np.array(gains, dtype=float)
        if not self._samples or t_odom_s > self._samples[-1][0]:
            self._samples.append((t_odom_s, abs(odom.v_mps), abs(odom.omega_radps)))

    def _flush(self) -> None:
        plan, samples = self._driven, np.array(self._samples).reshape(-1, 3)
        self._samples = self._samples[-1:]  # the next sums start from the last sample
        if plan is None or len(samples) < 2:
            return
        t = samples[:, 0]
        dt = np.diff(np.minimum(t, plan.t_final_s))
        dt[np.diff(t) > RATIO_MAX_GAP_S] = 0.0  # samples far apart say nothing about the speed between
        # Only where the commands have been steady for RATIO_SETTLE_S: a robot's response lags its
        # commands, and while they change the lag, not a scale, sets the difference.
        times = np.maximum(t[1:, None] - RATIO_SETTLE_S * np.linspace(1.0, 0.0, 4)[None, :], 0.0)  # (n, 4)
        signals = np.array([np.interp(times, plan.times_s, row) for row in plan.commanded])  # (2, n, 4)
        rates = np.abs(np.stack([signals[0], heading_rate(plan.vehicle, signals.reshape(2, -1)).reshape(times.shape)]))
        rates *= self._gains[:, None, None]  # what was commanded
        vehicle = plan.vehicle
        limits = cmd_vel_limits(vehicle)[:, None]
        now = rates[:, :, -1]  # (2, n)
        steady = (np.ptp(rates, axis=2) <= RATIO_STEADY_FRACTION * now) & (t[None, 1:] >= RATIO_SETTLE_S)
        steady &= now >= RATIO_STEADY_FRACTION * limits  # a car's yaw rate is not scaled
        self._plan += np.sum(np.where(steady, dt * now, 0.0), axis=1)
        self._odom += np.sum(np.where(steady, dt * samples[1:, 1:].T, 0.0), axis=1)

    def ratios(self) -> tuple[float, float]:
        """(speed, yaw rate) ratios, within RATIO_BOUNDS."""
        self._flush()
        enough = (self._plan >= (RATIO_MIN_TRAVEL_M, RATIO_MIN_TURN_RAD)) & (self._odom > 0.0)
        raw = np.where(enough, self._odom / np.where(enough, self._plan, 1.0), 1.0)
        raw = np.where(np.abs(raw - 1.0) > RATIO_DEADBAND, raw, 1.0)
        lo, hi = RATIO_BOUNDS
        return float(np.clip(raw[0], lo, hi)), float(np.clip(raw[1], lo, hi))


@dataclass(frozen=True)
class Pace:
    """How a plan is driven on a robot that moves at `SpeedRatio` × its commands: the plan's clock
    runs at `rate`, the smaller ratio (at most 1), and each command is the plan's times `gains`
    (rate / ratio), so that the robot drives the plan's path, at `rate` × its speed. Driven on
    the plan's own clock, a robot whose speed falls 8 % short but turns as commanded turns 8 %
    tighter than planned, and one 8 % slow throughout falls behind where the commands change.
    A car's steering angle is geometry: never scaled."""

    rate: float = 1.0
    gains: tuple[float, float] = (1.0, 1.0)

    @staticmethod
    def for_ratios(ratios: tuple[float, float], is_car: bool) -> Pace:
        speed, turn = ratios[0], 1.0 if is_car else ratios[1]
        rate = min(speed, turn, 1.0)
        return Pace(rate, (rate / speed, rate / turn))

    def residual(self, ratios: tuple[float, float]) -> tuple[float, float]:
        """The ratios per second of this pace's plan clock: (1, 1) while they are the ones it was
        set for, the robot then driving the plan itself."""
        scaled = [r * g / self.rate for r, g in zip(ratios, self.gains)]
        return tuple(1.0 if abs(x - 1.0) < 1e-9 else float(x) for x in scaled)


def driven_rest(plan: Motion, odom: Odometry, t_odom_s: float, vehicle: VehicleModel,
                ratios: tuple[float, float] = (1.0, 1.0), until_s: float | None = None) -> Motion:
    """The rest of plan from plan time t_odom_s (to until_s, default its end) as the robot will
    drive it from where odometry puts it: the plan's commands integrated from odometry's pose,
    speed and yaw rate scaled by its `SpeedRatio` (a car's steering is geometry and not scaled).
    Its time axis starts at 0 (plan time t_odom_s)."""
    rest = plan.remainder(t_odom_s)
    span = max((plan.t_final_s if until_s is None else until_s) - t_odom_s, 0.0)
    # A span within the sampling tolerance is no motion: one sample would give a grid of one time.
    times = np.append(rest.times_s[rest.times_s < span - 1e-9], span) if span > 1e-9 else np.array([0.0, 1e-9])
    signals = np.array([np.interp(times, rest.times_s, row) for row in rest.commanded])
    scale = np.array([ratios[0], 1.0 if vehicle.is_car else ratios[1]])
    return rollout(vehicle, times, np.array(odom.pose.as_array(), dtype=float), signals * scale[:, None])


def predicted_start(plan: Motion, odom: Odometry, t_odom_s: float, t_handover_s: float,
                    vehicle: VehicleModel, ratios: tuple[float, float] = (1.0, 1.0)) -> Start:
    """The robot's state at plan time t_handover_s if it keeps executing plan from where odometry
    (stamped at plan time t_odom_s) puts it (`driven_rest`), with the plan's commands at
    t_handover_s."""
    moved = driven_rest(plan, odom, t_odom_s, vehicle, ratios, until_s=t_handover_s)
    end = moved.states[:3, -1]
    pose = Pose(float(end[0]), float(end[1]), float(wrap_angle(end[2])))
    states, controls = plan.at(np.array([t_handover_s]))
    v = float(controls[0, 0])
    if vehicle.is_car:
        return Start(pose, float(states[3, 0]), v)
    return Start(pose, None, v, float(controls[1, 0]))
