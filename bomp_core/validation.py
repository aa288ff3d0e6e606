"""Dense validation of a trajectory between its collocation nodes.

Collocation enforces constraints only at points; a footprint can cut an obstacle corner between
them. Before any trajectory is called a success it is sampled so finely that no footprint vertex
moves more than `max_step_m` between samples (which bounds both travel and heading steps); the
motion between every two samples is proved free of every obstacle from their exact footprint
distances (shapely/GEOS; see `_collisions`), and the bounds, the start and the terminal set are
checked too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely

from bomp_core.geometry import footprints_at, polygon_array, wrap_angle
from bomp_core.problem import PlanningProblem
from bomp_core.trajectory import Trajectory
from bomp_core.vehicles import footprint_array, footprint_radius


@dataclass(frozen=True)
class Collision:
    time_s: float
    obstacle: int
    # True: the footprint overlaps the obstacle at this sample; False: it is so close at this
    # sample and the next that the motion in between is not proved free (see `_collisions`).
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
    # Times (s) of the samples whose bound excess between nodes is beyond tolerance.
    bound_violation_times_s: tuple[float, ...] = ()


def dense_times(traj: Trajectory, radius_m: float, max_step_m: float, max_heading_step_rad: float) -> np.ndarray:
    """Uniform times fine enough that vertex travel ≤ max_step_m and heading steps ≤ the bound.

    The rate bound comes from the interpolant's own derivative on a pilot grid, with a 25 %
    allowance for the polynomial between pilot samples; the result is checked after sampling.
    """
    pilot = np.linspace(0.0, traj.t_final_s, 400)
    rates = traj.state_rates(pilot)
    speed = np.hypot(rates[0], rates[1])
    turn = np.abs(rates[2])
    need = max(np.max(speed + radius_m * turn) / max_step_m, np.max(turn) / max_heading_step_rad)
    n = int(np.ceil(1.25 * need * traj.t_final_s)) + 2
    return np.linspace(0.0, traj.t_final_s, max(n, 50))


def validate(
    problem: PlanningProblem,
    traj: Trajectory,
    max_step_m: float = 0.01,
    max_heading_step_rad: float = 0.01,
    tol: float = 1e-5,  # solver round-off allowed on bounds and terminal tolerances
    bound_rel_tol: float = 0.02,
    clearance: bool = True,
) -> ValidationReport:
    """Check traj against problem; clearance=False skips the (costlier) distance computation."""
    vehicle = problem.vehicle
    radius = footprint_radius(vehicle)
    times = dense_times(traj, radius, max_step_m, max_heading_step_rad)
    states, controls = traj.at(times)
    poses = states[:3].T
    verts = footprints_at(footprint_array(vehicle), poses)
    step = float(np.max(np.linalg.norm(np.diff(verts, axis=0), axis=2))) if len(times) > 1 else 0.0
    reasons: list[str] = []
    if step > max_step_m * 1.5:
        reasons.append(f"sampling too coarse: vertex step {step:.4f} m")

    collisions, min_clear = _collisions(problem, verts, times, clearance)
    overlaps = [c for c in collisions if c.overlap]
    if overlaps:
        first = overlaps[0]
        reasons.append(
            f"footprint overlaps obstacle {first.obstacle} at t={first.time_s:.3f} s "
            f"({len(collisions)} colliding samples)"
        )
    elif collisions:
        first = collisions[0]
        reasons.append(
            f"footprint not proved clear of obstacle {first.obstacle} after t={first.time_s:.3f} s "
            f"({len(collisions)} samples too close for their spacing)"
        )

    # Bounds hold exactly at the nodes; between them the polynomial interpolant of a bang-bang
    # input may overshoot a little, which is allowed up to bound_rel_tol of the bound.
    node_violation = max(_bound_violation(vehicle, traj.states, traj.controls, 0.0), _accel_violation(vehicle, traj))
    excess = _bound_excess(vehicle, states, controls, bound_rel_tol)
    violation = max(float(np.max(excess)), 0.0)
    if node_violation > tol:
        reasons.append(f"bounds exceeded at a node by {node_violation:.3g}")
    if violation > tol:
        reasons.append(f"bounds exceeded between nodes by {violation:.3g} beyond {bound_rel_tol:.0%} of the bound")

    start = problem.start.pose.as_array()
    start_err = float(np.max(np.abs(np.append(states[:2, 0] - start[:2], wrap_angle(states[2, 0] - start[2])))))
    if start_err > 1e-5:
        reasons.append(f"trajectory does not begin at the start pose (error {start_err:.3g})")

    goal = problem.goal
    final = traj.states[:, -1]
    pos_err = float(np.hypot(final[0] - goal.pose.x, final[1] - goal.pose.y))
    head_err = float(abs(wrap_angle(final[2] - goal.pose.theta)))
    if pos_err > goal.position_tolerance_m + tol:
        reasons.append(f"final position error {pos_err:.4f} m exceeds {goal.position_tolerance_m} m")
    if head_err > goal.heading_tolerance_rad + tol:
        reasons.append(f"final heading error {head_err:.4f} rad exceeds {goal.heading_tolerance_rad} rad")
    if not np.all(np.isfinite(traj.states)) or not np.all(np.isfinite(traj.controls)):
        reasons.append("trajectory contains NaN")
    return ValidationReport(
        ok=not reasons,
        reasons=tuple(reasons),
        n_samples=len(times),
        max_vertex_step_m=step,
        min_clearance_m=min_clear,
        collisions=tuple(collisions),
        max_bound_violation=violation,
        bound_violation_times_s=tuple(float(t) for t in times[excess > tol]),
        final_position_error_m=pos_err,
        final_heading_error_rad=head_err,
    )


def _collisions(
    problem: PlanningProblem, verts: np.ndarray, times: np.ndarray, with_clearance: bool
) -> tuple[list[Collision], float]:
    """Samples in contact, judged over the whole motion to the next sample, and the clearance.

    A body point moves at most m_i (the largest vertex travel, footprint convex) from sample i
    to i + 1, so at any time in between it lies within a of its place at sample i and within
    m_i − a of its place at i + 1. If it were inside an obstacle then, the distances d_i and
    d_(i+1) from the two sampled footprints to that obstacle would sum to at most m_i. Hence
    d_i + d_(i+1) > m_i proves the interval free; otherwise sample i counts as a contact. The
    chord stands for the vertex arc with a 10 % allowance (the arcs are ≤ 1 cm long).
    """
    if not problem.obstacles:
        return [], float("inf")
    feet = shapely.polygons(verts)
    obstacles = polygon_array(problem.obstacles)
    travel = 1.1 * np.max(np.linalg.norm(np.diff(verts, axis=0), axis=2), axis=1) if len(verts) > 1 else np.zeros(0)
    reach = float(np.max(travel)) if len(travel) else 0.0
    near = shapely.dwithin(feet[:, None], obstacles[None, :], reach)  # only these can fail
    dist = np.full(near.shape, np.inf)
    i, j = np.nonzero(near)
    dist[i, j] = shapely.distance(feet[i], obstacles[j])
    bad = np.zeros(near.shape, dtype=bool)
    bad[:-1] = dist[:-1] + dist[1:] <= travel[:, None]
    overlap = dist <= 0.0
    bad |= overlap
    found = [Collision(float(times[a]), int(b), bool(overlap[a, b])) for a, b in zip(*np.nonzero(bad))]
    found.sort(key=lambda c: (c.time_s, c.obstacle))
    clearance = _min_clearance(feet, obstacles, verts) if with_clearance else float("nan")
    return found, clearance


def _min_clearance(feet: np.ndarray, obstacles: np.ndarray, verts: np.ndarray, stride: int = 10) -> float:
    """Smallest footprint–obstacle distance over the samples, exact but without all the pairs.

    The distance to an obstacle changes by at most the Hausdorff distance between two
    footprints, which for convex footprints is at most their largest vertex displacement. So
    distances at every stride-th sample bound those of the samples around it from below, and
    only the pairs whose bound is under the best coarse distance are computed exactly.
    """
    coarse = np.arange(0, len(feet), stride)
    d = shapely.distance(feet[coarse][:, None], obstacles[None, :])  # (coarse samples, obstacles)
    best = float(d.min())
    nearest = np.minimum(np.rint(np.arange(len(feet)) / stride).astype(int), len(coarse) - 1)
    moved = np.max(np.linalg.norm(verts - verts[coarse[nearest]], axis=2), axis=1)  # per sample
    bound = d[nearest] - moved[:, None]
    i, j = np.nonzero(bound < best)
    if len(i):
        best = min(best, float(np.min(shapely.distance(feet[i], obstacles[j]))))
    return best


def _accel_violation(vehicle, traj: Trajectory) -> float:
    """Excess of the wheels' rim-speed change over r α_max Δt on each node interval, m/s (the
    controls are linear between nodes, so the interval's slope is the acceleration there). In
    speed, not acceleration, units so that solver round-off on a short end interval is not
    magnified by 1/Δt."""
    if vehicle.kind != "unicycle" or not np.isfinite(vehicle.wheel_accel_max_radps2):
        return 0.0
    half = 0.5 * vehicle.wheel_separation_m
    rims = np.vstack([traj.controls[0] + half * traj.controls[1], traj.controls[0] - half * traj.controls[1]])
    allowed = vehicle.wheel_radius_m * vehicle.wheel_accel_max_radps2 * np.diff(traj.node_times)
    return max(0.0, float(np.max(np.abs(np.diff(rims, axis=1)) - allowed[None, :])))


def _bound_violation(vehicle, states: np.ndarray, controls: np.ndarray, rel_tol: float) -> float:
    """Largest excess over the bounds widened by rel_tol of their magnitude (0 when within)."""
    return max(float(np.max(_bound_excess(vehicle, states, controls, rel_tol))), 0.0)


def _bound_excess(vehicle, states: np.ndarray, controls: np.ndarray, rel_tol: float) -> np.ndarray:
    """Per sample, the largest excess over the bounds widened by rel_tol of their magnitude
    (negative or −inf when within)."""
    lo_u, hi_u = vehicle.control_bounds()
    lo_x, hi_x = vehicle.state_bounds()
    worst = np.full(states.shape[1], -np.inf)
    if vehicle.kind == "unicycle" and np.isfinite(vehicle.wheel_speed_max_radps):
        rim = np.abs(controls[0]) + 0.5 * vehicle.wheel_separation_m * np.abs(controls[1])
        worst = np.maximum(worst, rim - vehicle.wheel_rim_speed_max_mps * (1.0 + rel_tol))
    for vals, lo, hi in ((controls, lo_u, hi_u), (states, lo_x, hi_x)):
        finite = np.isfinite(lo) & np.isfinite(hi)
        lo = np.where(finite, lo - rel_tol * np.abs(np.where(finite, lo, 0.0)), lo)
        hi = np.where(finite, hi + rel_tol * np.abs(np.where(finite, hi, 0.0)), hi)
        excess = np.maximum(vals - hi[:, None], lo[:, None] - vals)
        excess = np.where(np.isfinite(excess), excess, -np.inf)
        if len(excess):
            worst = np.maximum(worst, np.max(excess, axis=0))
    return worst
