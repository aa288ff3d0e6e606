"""The planning problem: one object that declares what is to be solved, and nothing of how."""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from bomp_core.geometry.footprint import ObstacleSet
from bomp_core.geometry.polygons import convex_polygon, footprints_at
from bomp_core.model.vehicles import VehicleModel, footprint_array


@dataclass(frozen=True)
class Pose:
    x: float
    y: float
    theta: float

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.theta])


@dataclass(frozen=True)
class Start:
    """Initial pose of the body origin; steer_rad=None leaves the initial steering angle free (paper).

    v_mps and omega_radps are the commands in force at the start: zero for a robot at rest, the
    running plan's for a replan that takes over in motion. A plan's first commands are these;
    omega_radps is the differential drive's (a car's yaw rate follows from v and the steer angle).
    """

    pose: Pose
    steer_rad: float | None = None
    v_mps: float = 0.0
    omega_radps: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.v_mps) and math.isfinite(self.omega_radps)):
            raise ValueError(f"start commands must be finite, got v {self.v_mps}, omega {self.omega_radps}")


@dataclass(frozen=True)
class Goal:
    """Terminal set: body origin within position_tolerance_m (Euclidean) and heading within tolerance."""

    pose: Pose
    position_tolerance_m: float = 0.1
    heading_tolerance_rad: float = 0.17


@dataclass(frozen=True)
class PlanningProblem:
    """Start, goal, convex obstacles (world frame, CCW (n, 2) arrays) and the objective weight.

    Objective: β t_f + (1 − β) ∫ v² dt (eq. 2 with g = t_f, L = v²); β = 0.5 is the paper's
    t_f + ∫ v² dt up to the factor 1/2.
    """

    vehicle: VehicleModel
    start: Start
    goal: Goal
    obstacles: tuple[np.ndarray, ...] = field(default_factory=tuple)
    safety_margin: float = 0.05
    beta: float = 0.5
    name: str = "problem"

    def __post_init__(self) -> None:
        obstacles = tuple(
            convex_polygon(o, f"obstacle {i}") for i, o in enumerate(self.obstacles)
        )
        object.__setattr__(self, "obstacles", obstacles)
        if not 0.0 <= self.beta <= 1.0:
            raise ValueError(f"beta must lie in [0, 1], got {self.beta}")
        if not 0.0 <= self.safety_margin < 1.0:
            raise ValueError(f"safety_margin must lie in [0, 1), got {self.safety_margin}")

    def translated(self, dx: float, dy: float) -> PlanningProblem:
        """The same problem with every coordinate shifted by (dx, dy)."""
        shift = np.array([dx, dy])
        start = dataclasses.replace(self.start, pose=Pose(self.start.pose.x + dx, self.start.pose.y + dy, self.start.pose.theta))
        goal = dataclasses.replace(
            self.goal, pose=Pose(self.goal.pose.x + dx, self.goal.pose.y + dy, self.goal.pose.theta)
        )
        return self._unchecked(start=start, goal=goal, obstacles=tuple(o + shift for o in self.obstacles))

    def subset(self, indices: Sequence[int]) -> PlanningProblem:
        """The same problem with only the obstacles of indices, in that order."""
        return self._unchecked(obstacles=tuple(self.obstacles[i] for i in indices))

    def _unchecked(self, **changes: object) -> PlanningProblem:
        """A copy with changes that need no validation: obstacles already validated, moved or
        picked out (`__post_init__` costs a GEOS hull per obstacle)."""
        out = copy.copy(self)
        for name, value in changes.items():
            object.__setattr__(out, name, value)
        return out

    def footprint_at(self, pose: Pose) -> np.ndarray:
        return footprints_at(footprint_array(self.vehicle), pose.as_array()[None, :])[0]

    def obstacle_set(self) -> ObstacleSet:
        """The obstacles prepared for footprint tests of this vehicle (`bomp_core.geometry.footprint`)."""
        return ObstacleSet(footprint_array(self.vehicle), self.obstacles)


@dataclass(frozen=True)
class EndpointCollision:
    end: str  # "start" or "goal"
    obstacle: int  # index into problem.obstacles

    def __str__(self) -> str:
        return f"{self.end} footprint overlaps obstacle {self.obstacle}"


def endpoint_collision(problem: PlanningProblem) -> EndpointCollision | None:
    """Which end (start or goal) footprint overlaps which obstacle, or None when both are free;
    judged in the problem's local frame (start at the origin), exact far from the world origin."""
    local = problem.translated(-problem.start.pose.x, -problem.start.pose.y)
    first = local.obstacle_set().first_overlap(np.vstack([local.start.pose.as_array(), local.goal.pose.as_array()]))
    if first is None:
        return None
    end, obstacle = first
    return EndpointCollision(("start", "goal")[end], obstacle)
