"""The planning problem: one object that declares what is to be solved, and nothing of how."""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from bomp_core.geometry.footprint import ObstacleSet
from bomp_core.geometry.motion import STATIC, ObstacleMotion, advanced
from bomp_core.geometry.polygons import convex_polygon, footprints_at
from bomp_core.geometry.spacetime import TimedObstacles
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

    motions: one `ObstacleMotion` per obstacle (empty: all static); obstacles[j] is then the
    polygon at t = 0, the start state's time, and motions[j] moves it rigidly from there.
    """

    vehicle: VehicleModel
    start: Start
    goal: Goal
    obstacles: tuple[np.ndarray, ...] = field(default_factory=tuple)
    safety_margin: float = 0.05
    beta: float = 0.5
    name: str = "problem"
    motions: tuple[ObstacleMotion, ...] = ()

    def __post_init__(self) -> None:
        obstacles = tuple(
            convex_polygon(o, f"obstacle {i}") for i, o in enumerate(self.obstacles)
        )
        motions = tuple(self.motions)
        if motions and len(motions) != len(obstacles):
            raise ValueError(f"motions: {len(motions)} for {len(obstacles)} obstacles")
        if all(m.is_static for m in motions):
            motions = ()
        else:  # every polygon the one at t = 0 (a track may begin before it)
            moved = [advanced(o, m, 0.0) for o, m in zip(obstacles, motions)]
            obstacles = tuple(o if m.is_static else v for o, m, (v, _) in zip(obstacles, motions, moved))
            motions = tuple(STATIC if m.is_static else w for m, (_, w) in zip(motions, moved))
        object.__setattr__(self, "obstacles", obstacles)
        object.__setattr__(self, "motions", motions)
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
        return self._unchecked(start=start, goal=goal, obstacles=tuple(o + shift for o in self.obstacles),
                               motions=tuple(m.translated(dx, dy) for m in self.motions))

    def subset(self, indices: Sequence[int]) -> PlanningProblem:
        """The same problem with only the obstacles of indices, in that order."""
        motions = tuple(self.motions[i] for i in indices) if self.motions else ()
        if not any(not m.is_static for m in motions):
            motions = ()
        return self._unchecked(obstacles=tuple(self.obstacles[i] for i in indices), motions=motions)

    @property
    def is_dynamic(self) -> bool:
        """Whether some obstacle moves."""
        return bool(self.motions)

    def motion(self, j: int) -> ObstacleMotion:
        return self.motions[j] if self.motions else STATIC

    @property
    def moving_indices(self) -> tuple[int, ...]:
        return tuple(j for j, m in enumerate(self.motions) if not m.is_static)

    def static_part(self) -> PlanningProblem:
        """The same problem without its moving obstacles (what a path search plans among)."""
        if not self.motions:
            return self
        moving = set(self.moving_indices)
        return self.subset([j for j in range(len(self.obstacles)) if j not in moving])

    def frozen_at(self, t_s: float) -> PlanningProblem:
        """Every obstacle frozen where it is at t_s: a static snapshot."""
        if not self.motions:
            return self
        polygons = tuple(advanced(o, m, t_s)[0] for o, m in zip(self.obstacles, self.motions))
        return self._unchecked(obstacles=polygons, motions=())

    def advanced(self, dt_s: float) -> PlanningProblem:
        """The obstacles as seen from a clock started dt_s later (start and goal unchanged)."""
        if not self.motions:
            return self
        moved = [advanced(o, m, dt_s) for o, m in zip(self.obstacles, self.motions)]
        return self._unchecked(obstacles=tuple(v for v, _ in moved), motions=tuple(m for _, m in moved))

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
        """The obstacles (at t = 0) prepared for footprint tests of this vehicle
        (`bomp_core.geometry.footprint`)."""
        return ObstacleSet(footprint_array(self.vehicle), self.obstacles)

    def timed_obstacles(self) -> TimedObstacles:
        """The obstacles with their motions, for footprint tests at given times
        (`bomp_core.geometry.spacetime`); the static set's own tests when nothing moves."""
        return TimedObstacles(footprint_array(self.vehicle), self.obstacles, self.motions)


@dataclass(frozen=True)
class EndpointCollision:
    end: str  # "start" or "goal"
    obstacle: int  # index into problem.obstacles

    def __str__(self) -> str:
        return f"{self.end} footprint overlaps obstacle {self.obstacle}"


def endpoint_collision(problem: PlanningProblem) -> EndpointCollision | None:
    """Which end (start or goal) footprint overlaps which obstacle, or None when both are free;
    judged in the problem's local frame (start at the origin), exact far from the world origin.
    The start is judged at t = 0; the goal against the static obstacles and where the moving ones
    come to rest for good (one that passes over the goal is waited for, not an obstacle)."""
    local = problem.translated(-problem.start.pose.x, -problem.start.pose.y)
    ends = np.vstack([local.start.pose.as_array(), local.goal.pose.as_array()])
    if not local.motions:
        first = local.obstacle_set().first_overlap(ends)
    else:
        first = local.timed_obstacles().first_overlap(ends[:1], 0.0)
        if first is None:
            first = _goal_overlap(local, ends[1])
    if first is None:
        return None
    end, obstacle = first
    return EndpointCollision(("start", "goal")[end], obstacle)


def _goal_overlap(local: PlanningProblem, goal: np.ndarray) -> tuple[int, int] | None:
    """(1, obstacle) for the first obstacle that stays on the goal for good, else None."""
    rest = [j for j, m in enumerate(local.motions) if m.rests_from_s() is not None]
    if not rest:
        return None
    last = max(local.motions[j].rests_from_s() for j in rest)
    settled = local.subset(rest).frozen_at(last)
    hit = settled.obstacle_set().first_overlap(goal[None, :])
    return None if hit is None else (1, rest[hit[1]])
