"""Validation of exactly what is executed: a plan's `Motion` (the integration of its commanded
signals, `bomp_core.ocp.rollout`).

Before any plan is called a success it is sampled so finely that no footprint vertex moves more
than `max_step_m` between samples (which bounds both travel and heading steps); the motion
between every two samples is proved free of every obstacle from their exact footprint
distances (`ObstacleSet.sweep_contacts`). Every bound holds at every sample of the commanded
signals with no allowance but round-off (`BOUND_REL_TOL`): the signals are linear between
samples, so that bounds them everywhere. The motion must begin at the start, end at rest inside
the terminal set, and, when the collocated solution it came from is given, the distance between
the two is reported (`integration_error_m`). A motion that starts overlapping obstacles may touch
them only while it departs from them (`bomp_core.geometry.departure`): an escape.

Moving obstacles are checked at the same instant: the sweep is taken in each one's own frame
(`bomp_core.geometry.spacetime`), sampled so finely that the relative motion too moves no vertex
more than `max_step_m`, and the footprint at rest at the goal must stay clear of them for
`REST_HORIZON_S` after arrival.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from bomp_core.geometry.departure import Departure, departure_reasons, departures, excused
from bomp_core.geometry.footprint import Contacts, ObstacleSet, Sweep, sweep
from bomp_core.geometry.polygons import wrap_angle
from bomp_core.geometry.spacetime import REST_HORIZON_S, TimedObstacles
from bomp_core.model.problem import PlanningProblem
from bomp_core.ocp.rollout import Motion, integration_error
from bomp_core.ocp.trajectory import Trajectory
from bomp_core.model.vehicles import VehicleModel, footprint_array

BOUND_REL_TOL = 1e-6  # relative round-off allowed on every bound
TERMINAL_TOL = 1e-6  # absolute round-off on the terminal tolerances (m, rad)


@dataclass(frozen=True)
class Collision:
    time_s: float
    obstacle: int
    # True: the footprint overlaps the obstacle at this sample; False: it is so close at this
    # sample and the next that the motion in between is not proved free (see `ObstacleSet.sweep_contacts`).
    overlap: bool = True


@dataclass(frozen=True)
class ValidationReport:
    ok: bool
    reasons: tuple[str, ...]
    n_samples: int
    max_vertex_step_m: float
    min_clearance_m: float
    collisions: tuple[Collision, ...]
    max_bound_violation: float
    final_position_error_m: float
    final_heading_error_rad: float
    # Times (s) of the samples whose commanded signals exceed a bound.
    bound_violation_times_s: tuple[float, ...] = ()
    # Largest distance (m) and heading difference (rad) between the collocated solution and
    # the motion its commands produce; NaN when no collocated solution was given.
    integration_error_m: float = float("nan")
    integration_error_rad: float = float("nan")
    # The obstacles the start overlaps, which the motion departs from (an escape), and how deep.
    departed: tuple[int, ...] = ()
    start_depth_m: float = 0.0
    # Smallest distance to a moving obstacle at the same instant (inf without one).
    min_clearance_moving_m: float = float("inf")


def swept_contacts(problem: PlanningProblem, path: Motion | Trajectory, max_step_m: float = 0.01,
                   max_heading_step_rad: float = 0.01) -> list[Collision]:
    """Where the footprint swept along path (sampled as `validate` samples) is not proved clear
    of the obstacles."""
    obstacles = problem.timed_obstacles()
    swept = timed_sweep(path, obstacles, max_step_m, max_heading_step_rad)
    return _collisions(obstacles, swept)[0]


def timed_sweep(path: Motion | Trajectory, obstacles: TimedObstacles, max_step_m: float,
                max_heading_step_rad: float) -> Sweep:
    """`sweep`, resampled where a moving obstacle's relative motion would step further."""
    swept = sweep(path, obstacles.footprint, max_step_m, max_heading_step_rad)
    if not obstacles.has_moving:
        return swept
    factor = obstacles.relative_step_m(swept) / max_step_m
    if factor <= 1.0:
        return swept
    times = np.linspace(0.0, path.t_final_s, int(np.ceil(1.1 * factor * len(swept.times_s))) + 1)
    states, _ = path.at(times)
    poses = np.ascontiguousarray(states[:3].T)
    return Sweep(times, poses, obstacles.static.place(poses))


def validate(
    problem: PlanningProblem,
    motion: Motion,
    reference: Trajectory | None = None,
    max_step_m: float = 0.01,
    max_heading_step_rad: float = 0.01,
    clearance: bool = True,
) -> ValidationReport:
    """Check the motion against the problem; reference: the collocated solution it came from
    (for `integration_error_m`); clearance=False skips the (costlier) distance computation."""
    vehicle = problem.vehicle
    obstacles = problem.timed_obstacles()
    swept = timed_sweep(motion, obstacles, max_step_m, max_heading_step_rad)
    step = swept.max_vertex_step_m
    reasons: list[str] = []
    if step > max_step_m * 1.5:
        reasons.append(f"sampling too coarse: vertex step {step:.4f} m")
    collisions, left = _collisions(obstacles, swept)
    min_clear, min_moving = float("nan"), float("inf")
    if clearance or not obstacles.n_obstacles:
        static_clear, min_moving = obstacles.min_clearance(swept)
        min_clear = min(static_clear, min_moving)
    reasons += _collision_reasons(collisions) + departure_reasons(left) + _rest_reasons(obstacles, motion, max_step_m)
    excess = _bound_excess(vehicle, motion)
    violation = max(float(np.max(excess)), 0.0)
    if violation > 0.0:
        first = motion.times_s[int(np.argmax(excess > 0.0))]
        reasons.append(f"commanded signals exceed their bounds by {violation:.3g} (first at t={first:.3f} s)")
    reasons += _end_reasons(problem, motion)
    pos_err, head_err = _terminal_errors(problem, motion)
    if not (np.all(np.isfinite(motion.states)) and np.all(np.isfinite(motion.controls))):
        reasons.append("trajectory contains NaN")
    drift = integration_error(reference, motion) if reference is not None else (float("nan"), float("nan"))
    return ValidationReport(
        ok=not reasons,
        reasons=tuple(reasons),
        n_samples=len(swept.times_s),
        max_vertex_step_m=step,
        min_clearance_m=min_clear,
        collisions=tuple(collisions),
        max_bound_violation=violation,
        bound_violation_times_s=tuple(float(t) for t in motion.times_s[excess > 0.0]),
        final_position_error_m=pos_err,
        final_heading_error_rad=head_err,
        integration_error_m=drift[0],
        integration_error_rad=drift[1],
        departed=tuple(d.obstacle for d in left),
        start_depth_m=max((d.depth_m for d in left), default=0.0),
        min_clearance_moving_m=min_moving,
    )


def _rest_reasons(obstacles: TimedObstacles, motion: Motion, max_step_m: float) -> list[str]:
    """A robot at rest at the goal must not be run into by a moving obstacle it arrived before."""
    if not obstacles.has_moving:
        return []
    rest = obstacles.rest_sweep(motion.states[:3, -1], motion.t_final_s, max_step_m)
    _, hits = obstacles.sweep_contacts(rest)
    if not len(hits.samples):
        return []
    first = int(np.argmin(hits.samples))
    return [f"at rest at the goal, the footprint meets moving obstacle {int(hits.obstacles[first])} at "
            f"t={rest.times_s[hits.samples[first]]:.3f} s (within {REST_HORIZON_S:g} s of arrival)"]


def _collision_reasons(collisions: list[Collision]) -> list[str]:
    overlaps = [c for c in collisions if c.overlap]
    if overlaps:
        first = overlaps[0]
        return [f"footprint overlaps obstacle {first.obstacle} at t={first.time_s:.3f} s "
                f"({len(collisions)} colliding samples)"]
    if collisions:
        first = collisions[0]
        return [f"footprint not proved clear of obstacle {first.obstacle} after t={first.time_s:.3f} s "
                f"({len(collisions)} samples too close for their spacing)"]
    return []


def _terminal_errors(problem: PlanningProblem, motion: Motion) -> tuple[float, float]:
    goal, final = problem.goal, motion.states[:, -1]
    return (float(np.hypot(final[0] - goal.pose.x, final[1] - goal.pose.y)),
            float(abs(wrap_angle(final[2] - goal.pose.theta))))


def _end_reasons(problem: PlanningProblem, motion: Motion) -> list[str]:
    """Start pose, rest at the end and the terminal set, on the integrated motion."""
    reasons = []
    start = problem.start.pose.as_array()
    first = motion.states[:3, 0]
    start_err = float(np.max(np.abs(np.append(first[:2] - start[:2], wrap_angle(first[2] - start[2])))))
    if start_err > 1e-6:
        reasons.append(f"trajectory does not begin at the start pose (error {start_err:.3g})")
    begin = _start_command_error(problem, motion)
    if begin > 1e-6:
        reasons.append(f"the commands do not begin with the start's (error {begin:.3g})")
    end_speed = float(np.max(np.abs(motion.commanded[:1 if problem.vehicle.is_car else 2, -1])))
    if end_speed > 1e-6:
        reasons.append(f"the commands do not end at rest ({end_speed:.3g})")
    pos_err, head_err = _terminal_errors(problem, motion)
    goal = problem.goal
    if pos_err > goal.position_tolerance_m + TERMINAL_TOL:
        reasons.append(f"final position error {pos_err:.4f} m exceeds {goal.position_tolerance_m} m")
    if head_err > goal.heading_tolerance_rad + TERMINAL_TOL:
        reasons.append(f"final heading error {head_err:.4f} rad exceeds {goal.heading_tolerance_rad} rad")
    return reasons


def _start_command_error(problem: PlanningProblem, motion: Motion) -> float:
    """How far the first commands are from those in force at the start (v and ω, or v and the
    steering angle when it is given)."""
    start = problem.start
    first = motion.commanded[:, 0]
    if problem.vehicle.is_car:
        steer = abs(float(motion.states[3, 0]) - start.steer_rad) if start.steer_rad is not None else 0.0
        return max(abs(float(first[0]) - start.v_mps), steer)
    return max(abs(float(first[0]) - start.v_mps), abs(float(first[1]) - start.omega_radps))


def _collisions(obstacles: TimedObstacles, swept: Sweep) -> tuple[list[Collision], tuple[Departure, ...]]:
    """Samples whose motion to the next sample is not proved clear (`ObstacleSet.sweep_contacts`,
    moving obstacles in their own frames), but for those of a departure from a static obstacle the
    start overlaps; and those departures (problem indices)."""
    (a, b, o), moving = obstacles.sweep_contacts(swept)
    static: ObstacleSet = obstacles.static
    left = departures(static, swept.poses, a, b) if len(a) else ()
    keep = ~excused(left, a, b)
    index = obstacles.static_idx
    left = tuple(replace(d, obstacle=int(index[d.obstacle])) for d in left)
    a, b, o = (np.concatenate([x[keep], y]) for x, y in zip((a, index[b], o), moving))
    order = np.lexsort((b, a))
    found = Contacts(a[order], b[order], o[order])
    return [Collision(float(swept.times_s[i]), int(j), bool(k)) for i, j, k in zip(*found)], left


def _bound_excess(vehicle: VehicleModel, motion: Motion) -> np.ndarray:
    """Per sample, the largest excess of a commanded signal over its bound (0 within round-off):
    v, ω and the wheels' rim speeds, or v, steer and steer_rate, at the samples; the rim-speed
    change over each sample interval against r α_max Δt."""
    excess = np.zeros(len(motion.times_s))
    lo_u, hi_u = vehicle.control_bounds()
    lo_x, hi_x = vehicle.state_bounds()
    rows = [(motion.controls[i], hi_u[i]) for i in range(len(hi_u))]
    rows += [(motion.states[i], hi_x[i]) for i in range(len(hi_x)) if np.isfinite(hi_x[i])]
    if not vehicle.is_car and np.isfinite(vehicle.wheel_speed_max_radps):
        half = 0.5 * vehicle.wheel_separation_m
        rims = np.vstack([motion.controls[0] + half * motion.controls[1], motion.controls[0] - half * motion.controls[1]])
        rows += [(np.max(np.abs(rims), axis=0), vehicle.wheel_rim_speed_max_mps)]
        if np.isfinite(vehicle.wheel_accel_max_radps2) and len(motion.times_s) > 1:
            allowed = vehicle.wheel_radius_m * vehicle.wheel_accel_max_radps2 * np.diff(motion.times_s)
            change = np.max(np.abs(np.diff(rims, axis=1)), axis=0) - allowed * (1.0 + BOUND_REL_TOL)
            excess[:-1] = np.maximum(excess[:-1], change - 1e-9)
    for values, bound in rows:
        excess = np.maximum(excess, np.abs(values) - bound * (1.0 + BOUND_REL_TOL))
    return np.maximum(excess, 0.0)
