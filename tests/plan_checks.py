"""Checks of a plan that many tests make, written once: independent of the planner's own
validation (shapely for contact, the vehicle's limits read directly), so that a test using them
can catch the planner's checks being wrong too."""

from __future__ import annotations

import numpy as np
import shapely

from bomp_core.geometry.polygons import footprints_at
from bomp_core.model.problem import PlanningProblem
from bomp_core.model.vehicles import BURGER, VehicleModel, footprint_array
from bomp_core.ocp.rollout import Motion, rollout, sample_times

ROUND_OFF = 1e-9  # relative allowance on a limit: round-off only


def straight_motion(length_m: float = 1.0, t_final_s: float = 6.0, vehicle: VehicleModel = BURGER) -> Motion:
    """Straight ahead from the origin: v ramps up over the first fifth, cruises, ramps down over
    the last (the distance covered is `length_m`); no turning."""
    times = sample_times(t_final_s, np.array([0.0, 0.2, 0.8, 1.0]))
    cruise = length_m / (0.8 * t_final_s)
    v = np.interp(times, [0.0, 0.2 * t_final_s, 0.8 * t_final_s, t_final_s], [0.0, cruise, cruise, 0.0])
    return rollout(vehicle, times, np.zeros(3), np.vstack([v, np.zeros_like(v)]))


def assert_at_rest_at_both_ends(motion: Motion, tol: float = 1e-9) -> None:
    """Speed zero at the first and the last sample."""
    v = motion.controls[0]
    assert abs(v[0]) <= tol and abs(v[-1]) <= tol, (v[0], v[-1])


def assert_limits_hold(motion: Motion, vehicle: VehicleModel | None = None, rel_tol: float = ROUND_OFF) -> None:
    """Every commanded signal within its limit at every sample: speed; for a car the steering
    angle and its rate (the samples' slopes too); for a differential drive the yaw rate, the
    wheels' rim speeds and their change over each interval against the spin-up limit."""
    veh = vehicle or motion.vehicle
    grow = 1.0 + rel_tol
    v = motion.controls[0]
    assert np.all(np.abs(v) <= veh.v_max_mps * grow), float(np.max(np.abs(v)))
    if veh.is_car:
        steer = motion.states[3]
        assert np.all(np.abs(steer) <= veh.steer_max_rad * grow)
        slopes = np.diff(steer) / np.diff(motion.times_s)
        assert np.all(np.abs(slopes) <= veh.steer_rate_max_radps * grow)
        assert np.all(np.abs(motion.controls[1]) <= veh.steer_rate_max_radps * grow)
        return
    omega = motion.controls[1]
    assert np.all(np.abs(omega) <= veh.omega_max_radps * grow)
    half = 0.5 * veh.wheel_separation_m
    rims = np.vstack([v + half * omega, v - half * omega])
    assert np.all(np.abs(rims) <= veh.wheel_rim_speed_max_mps * grow)
    if np.isfinite(veh.wheel_accel_max_radps2):
        change = np.max(np.abs(np.diff(rims, axis=1)), axis=0)
        allowed = veh.wheel_radius_m * veh.wheel_accel_max_radps2 * np.diff(motion.times_s)
        assert np.all(change <= allowed * grow + ROUND_OFF)


def shapely_hits(footprints: np.ndarray, problem: PlanningProblem) -> np.ndarray:
    """(m,) whether each placed footprint (m, k, 2) touches any obstacle, by GEOS."""
    obstacles = shapely.union_all([shapely.Polygon(o) for o in problem.obstacles])
    return shapely.intersects(shapely.polygons(footprints), obstacles)


def dense_poses(poses: np.ndarray, footprint: np.ndarray, step_m: float = 0.01) -> np.ndarray:
    """Poses between the path's samples, so that no footprint vertex moves more than step_m."""
    reach = float(np.max(np.linalg.norm(footprint, axis=1)))
    out = [poses[:1]]
    for a, b in zip(poses[:-1], poses[1:], strict=True):
        move = float(np.hypot(*(b[:2] - a[:2]))) + reach * abs(float(b[2] - a[2]))
        n = max(1, int(np.ceil(move / step_m)))
        out.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
    return np.vstack(out)


def assert_footprint_clear(problem: PlanningProblem, poses: np.ndarray, step_m: float = 0.01) -> None:
    """The vehicle's true footprint, placed along the poses at vertex steps of at most step_m,
    touches no obstacle (GEOS)."""
    footprint = footprint_array(problem.vehicle)
    dense = dense_poses(poses, footprint, step_m)
    hits = shapely_hits(footprints_at(footprint, dense), problem)
    assert not hits.any(), f"footprint touches an obstacle at pose {dense[int(np.argmax(hits))]}"
