"""Hand-made plans and planner outcomes for the supervisor's ROS-free tests: straight drives
along x, odometry on or beside them, and a supervisor executing one."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from bomp_core.model.problem import Goal, Pose
from bomp_core.model.vehicles import BURGER
from bomp_core.ocp.collocation import lgl_nodes
from bomp_core.ocp.rollout import Motion, motion_of
from bomp_core.ocp.trajectory import Trajectory
from bomp_core.planner import PlanResult
from bomp_core.validation import validate
from bomp_ros.world.odometry import Odometry
from bomp_ros.params import ExecutionConfig
from bomp_ros.planning.requests import PlanOutcome
from bomp_ros.status import State
from bomp_ros.decisions.supervisor import Supervisor

RAMP_S = 0.2


def line(v_of_t, t_final: float = 2.0, n: int = 15) -> Motion:
    """A straight drive along x with speed profile v_of_t, ramped from and to rest over RAMP_S
    (the motion its node controls command)."""
    t = 0.5 * t_final * (lgl_nodes(n) + 1.0)
    fine = np.linspace(0.0, t_final, 4001)
    x = np.interp(t, fine, np.concatenate([[0.0], np.cumsum(v_of_t(fine[1:]) * np.diff(fine))]))
    states = np.vstack([x, np.zeros(n), np.zeros(n)])
    ramp = np.clip(np.minimum(t, t_final - t) / RAMP_S, 0.0, 1.0)  # at rest at both ends, within the wheels' acceleration
    controls = np.vstack([v_of_t(t) * ramp, np.zeros(n)])
    return motion_of(Trajectory(BURGER.state_names, BURGER.control_names, states, controls, t_final), BURGER)


def at_rest(x: float, now: float, y: float = 0.0) -> Odometry:
    return Odometry(Pose(x, y, 0.0), now, now)


def outcome_for(request, traj: Motion, ok: bool = True) -> PlanOutcome:
    report = validate(request.problem, traj)
    result = PlanResult("success" if ok else "failed", "validated" if ok else "stage 2 solver failed",
                        request.problem, traj if ok else None, validation=report)
    return PlanOutcome(request, result, compute_s=0.1)


def executing(traj: Trajectory, **cfg) -> tuple[Supervisor, float]:
    """A supervisor executing traj, planned from rest for a goal (no quick start: traj is the optimum)."""
    sup = Supervisor(ExecutionConfig(vehicle=BURGER, **({"quick_start": False} | cfg)))
    fx = sup.new_goal(Pose(float(traj.states[0, -1]), 0.0, 0.0), 0.0, at_rest(0.0, 0.0))
    assert fx.request is not None and fx.command == (0.0, 0.0) and sup.state is State.PLANNING
    fx = sup.plan_finished(outcome_for(fx.request, traj), 0.1, at_rest(0.0, 0.1))
    assert fx.plan is traj and sup.state is State.EXECUTING
    return sup, 0.1


def drifted(traj: Motion, now: float, t_plan: float, y: float) -> Odometry:
    """Odometry at plan time t_plan: on the line's x there, y off it, moving at 0.1 m/s."""
    x = float(traj.at(np.array([t_plan]))[0][0, 0])
    return Odometry(Pose(x, y, 0.0), now + t_plan, now + t_plan, 0.1, 0.0)


def in_motion_plan(request, t_final: float = 4.0, fade_s: float = 1.0) -> Motion:
    """A plan from a request's (moving) start: straight on at the start's speed, ramping to rest
    over its last fade_s."""
    start = request.problem.start
    v0 = start.v_mps
    fade = lambda t: v0 * np.clip((t_final - t) / fade_s, 0.0, 1.0)  # noqa: E731
    n = 31
    t = 0.5 * t_final * (lgl_nodes(n) + 1.0)
    fine = np.linspace(0.0, t_final, 4001)
    x = np.interp(t, fine, np.concatenate([[0.0], np.cumsum(fade(fine[1:]) * np.diff(fine))]))
    states = np.vstack([start.pose.x + x, np.full(n, start.pose.y), np.zeros(n)])
    controls = np.vstack([fade(t), np.zeros(n)])
    return motion_of(Trajectory(BURGER.state_names, BURGER.control_names, states, controls, t_final), BURGER)


def accepted(request, traj: Motion) -> PlanOutcome:
    problem = dataclasses.replace(request.problem, goal=Goal(Pose(*traj.states[:3, -1]), 0.05, 0.1))
    return PlanOutcome(request, PlanResult("success", "validated", request.problem, traj,
                                           validation=validate(problem, traj)), compute_s=0.1)


def quick_outcome(request, traj: Motion) -> PlanOutcome:
    """What BompPlanner.plan_quick answers: the search's path, validated, status partial."""
    return PlanOutcome(request, PlanResult("partial", "the search's path, driven exactly (not optimised)",
                                           request.problem, traj, validation=validate(request.problem, traj)),
                       compute_s=0.05)


def line_plan(distance_m: float, t_final_s: float, n: int = 15) -> Motion:
    """Straight along x, v = v_peak sin(pi t / t_f): at rest at both ends, states exact on the nodes."""
    t = 0.5 * t_final_s * (lgl_nodes(n) + 1.0)
    v_peak = 0.5 * math.pi * distance_m / t_final_s
    x = 0.5 * distance_m * (1.0 - np.cos(math.pi * t / t_final_s))
    states = np.vstack([x, np.zeros(n), np.zeros(n)])
    controls = np.vstack([v_peak * np.sin(math.pi * t / t_final_s), np.zeros(n)])
    return motion_of(Trajectory(BURGER.state_names, BURGER.control_names, states, controls, t_final_s), BURGER)
