"""Which stored plan a new problem may start from, and that plan bent to the new start and goal.

A stored plan is a guess for a problem with the same vehicle, objective and margin, the same
obstacles within `obstacle_tolerance_m` (each matched to one of the other set, by the Hausdorff
distance of their outlines), and a start and goal each within `end_shift_fraction` of the stored
start-to-goal distance. Only static problems qualify: a plan among moving obstacles is tied to the
instants it was made for; one from a moving start (a replan in motion), to that start's speed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
import shapely

from bomp_core.geometry.polygons import wrap_angle
from bomp_core.model.problem import PlanningProblem, Pose
from bomp_core.ocp.trajectory import Trajectory


@dataclass(frozen=True)
class MatchConfig:
    obstacle_tolerance_m: float = 0.02  # a box moved by more than this is another scene
    end_shift_fraction: float = 0.15  # of the stored start-to-goal distance, for the start and for the goal
    end_heading_rad: float = 0.6  # the largest heading change of the start and of the goal


def scene_key(problem: PlanningProblem) -> str:
    """What must be equal for a stored plan to be a guess: vehicle, weight β, margin δ."""
    return repr((problem.vehicle, round(problem.beta, 9), round(problem.safety_margin, 9)))


def storable(problem: PlanningProblem) -> bool:
    """Static problems from rest: a plan from a moving start seeds another such start only."""
    return not problem.is_dynamic and problem.start.v_mps == 0.0 and problem.start.omega_radps == 0.0


def span_m(start: Pose, goal: Pose) -> float:
    """The start-to-goal distance."""
    return math.hypot(goal.x - start.x, goal.y - start.y)


def end_shift_m(stored_start: Pose, stored_goal: Pose, problem: PlanningProblem, config: MatchConfig) -> float | None:
    """How far the new ends are from the stored ones (start + goal, metres), or None when either
    is too far (position or heading) for the stored plan to be a guess."""
    limit = config.end_shift_fraction * span_m(stored_start, stored_goal)
    shifts = []
    for old, new in ((stored_start, problem.start.pose), (stored_goal, problem.goal.pose)):
        d = math.hypot(new.x - old.x, new.y - old.y)
        if d > limit or abs(float(wrap_angle(new.theta - old.theta))) > config.end_heading_rad:
            return None
        shifts.append(d)
    return sum(shifts)


def same_obstacles(stored: list[np.ndarray], current: list[np.ndarray], tolerance_m: float) -> bool:
    """Every obstacle matched one to one with another within tolerance_m (Hausdorff)."""
    if len(stored) != len(current):
        return False
    if not stored:
        return True
    # Here, not at import: scipy.optimize adds 0.25 s to every `bomp plan`, and only a lookup needs it.
    from scipy.optimize import linear_sum_assignment

    a = np.array([o.mean(axis=0) for o in stored])
    b = np.array([o.mean(axis=0) for o in current])
    rows, cols = linear_sum_assignment(np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2))
    for i, j in zip(rows, cols, strict=True):
        if np.linalg.norm(a[i] - b[j]) > tolerance_m:
            return False
        if shapely.hausdorff_distance(shapely.Polygon(stored[i]), shapely.Polygon(current[j])) > tolerance_m:
            return False
    return True


def adapted(traj: Trajectory, stored_start: Pose, stored_goal: Pose, problem: PlanningProblem) -> Trajectory:
    """The stored plan bent to the new ends: the start's offset fades out and the goal's fades in,
    linearly in time, in position and heading."""
    s = 0.5 * (np.asarray(traj.tau) + 1.0)
    d0 = problem.start.pose.as_array() - stored_start.as_array()
    d1 = problem.goal.pose.as_array() - stored_goal.as_array()
    d0[2], d1[2] = float(wrap_angle(d0[2])), float(wrap_angle(d1[2]))
    states = traj.states.copy()
    states[:3] += d0[:, None] * (1.0 - s)[None, :] + d1[:, None] * s[None, :]
    return replace(traj, states=states)
