"""Mesh refinement driven by the integration error of the commanded controls (GPOPS-II's
criterion, in metres).

On each segment k the commanded signals are integrated from the collocated state at the
segment's start and compared with the collocated states inside it:

    e_k = max_{t ∈ segment k} ( ‖p̂(t) − p(t)‖ + r ‖θ̂(t) − θ(t)‖ )

(p the body origin, θ the heading, r the footprint radius: e_k bounds how far any footprint
vertex of the executed motion strays from the collocated one over the segment). Segments whose
error exceeds the tolerance get more of the mesh: the breaks are placed anew so that each segment
carries an equal share of Σ e_k^(1/q) (q the method's order: error ≈ C h^q, so equal shares equalise
the errors), keeping a break at every gear change. That keeps the NLP structure and its build;
only when a segment cannot be narrowed enough does the structure grow to the next size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bomp_core.ocp.mesh import Mesh, breaks_at
from bomp_core.ocp.rollout import commanded_signals, rollout, sample_times
from bomp_core.ocp.trajectory import Trajectory
from bomp_core.model.vehicles import VehicleModel


@dataclass(frozen=True)
class MeshErrors:
    per_segment_m: np.ndarray  # e_k, metres
    tolerance_m: float

    @property
    def max_m(self) -> float:
        return float(np.max(self.per_segment_m)) if len(self.per_segment_m) else 0.0

    @property
    def ok(self) -> bool:
        return self.max_m <= self.tolerance_m


def segment_errors(traj: Trajectory, vehicle: VehicleModel, radius_m: float, tolerance_m: float,
                   points: int = 16) -> MeshErrors:
    """e_k of every segment of traj's mesh (see the module docstring)."""
    mesh, tf = traj.mesh, traj.t_final_s
    times = sample_times(tf, mesh.control_knots())
    signals = commanded_signals(traj, vehicle, times)
    errors = np.zeros(mesh.n_segments)
    for k in range(mesh.n_segments):
        a, b = tf * mesh.breaks[k], tf * mesh.breaks[k + 1]
        inside = (times >= a - 1e-12) & (times <= b + 1e-12)
        local_t = times[inside]
        start, _ = traj.at(np.array([a]))
        local_signals = signals[:, inside]
        if vehicle.is_car:  # the segment starts from the collocated steering angle
            local_signals = local_signals.copy()
            local_signals[1] += start[3, 0] - local_signals[1, 0]
        motion = rollout(vehicle, local_t - a, start[:3, 0], local_signals)
        probe = np.linspace(a, b, points)
        col, _ = traj.at(probe)
        rol, _ = motion.at(probe - a)
        errors[k] = np.max(np.hypot(*(col[:2] - rol[:2])) + radius_m * np.abs(col[2] - rol[2]))
    return MeshErrors(errors, tolerance_m)


def gear_changes(traj: Trajectory, samples: int = 400) -> np.ndarray:
    """Normalized times where the commanded speed changes sign (cusps of the motion)."""
    t = np.linspace(0.0, traj.t_final_s, samples)
    _, controls = traj.at(t)
    v = controls[0]
    moving = np.abs(v) > 1e-3 * max(float(np.max(np.abs(v))), 1e-9)
    idx = np.flatnonzero(moving)
    cusps = []
    for i, j in zip(idx[:-1], idx[1:]):
        if np.sign(v[i]) != np.sign(v[j]):
            cusps.append(0.5 * (t[i] + t[j]) / traj.t_final_s)
    return np.asarray(cusps)


def initial_mesh(structure: Mesh, seed: Trajectory) -> Mesh:
    """The structure's segments spread evenly, with a break at every gear change of the seed."""
    return structure.with_breaks(breaks_at(gear_changes(seed), structure.n_segments))


def redistributed(mesh: Mesh, errors: MeshErrors, cusps: np.ndarray, order: int, min_width: float = 0.01) -> Mesh | None:
    """The same structure with the breaks placed to equalise the predicted errors (module
    docstring), the nearest break moved onto every gear change; None when even that predicts
    an error over the tolerance."""
    k = mesh.n_segments
    density = np.maximum(errors.per_segment_m, 1e-12) ** (1.0 / order)  # mass of each old segment
    cdf = np.concatenate([[0.0], np.cumsum(density)])
    total = float(cdf[-1])
    if (total / k) ** order > errors.tolerance_m or k < 2:
        return None
    inner = np.interp(np.arange(1, k) * total / k, cdf, np.asarray(mesh.breaks))
    for c in np.atleast_1d(cusps):
        inner[int(np.argmin(np.abs(inner - c)))] = c
    breaks = np.concatenate([[0.0], np.sort(inner), [1.0]])
    if np.any(np.diff(breaks) < min_width):
        return None
    return mesh.with_breaks(breaks)


def grown(mesh: Mesh, errors: MeshErrors, sizes: tuple[int, ...], order: int) -> Mesh | None:
    """The next structure size (segments of sizes) that the error estimate asks for, None when
    the largest is not enough. Segment k of width h with error e needs
    ceil((e / tol)^(1/order)) pieces."""
    pieces = np.ceil(np.maximum(errors.per_segment_m / errors.tolerance_m, 1.0) ** (1.0 / order))
    need = int(np.sum(pieces))
    bigger = [s for s in sizes if s > mesh.n_segments and s >= need]
    if not bigger:
        bigger = [s for s in sizes if s > mesh.n_segments]
        if not bigger:
            return None
    size = bigger[0]
    return Mesh.uniform(size, mesh.nodes_per_segment[0], mesh.scheme)


def method_order(mesh: Mesh) -> int:
    """Order of the collocation error in the segment width: Radau with n − 1 points is of order
    2n − 3 at the segment ends, its interpolant between the points O(h^n). The interpolant
    governs e_k, so n is used."""
    return max(2, min(mesh.nodes_per_segment))


def structure_size(t_final_s: float, segment_s: float, sizes: tuple[int, ...]) -> int:
    """The smallest segment count in sizes with segments no longer than segment_s (the largest
    when none is)."""
    need = math.ceil(t_final_s / segment_s)
    return next((s for s in sizes if s >= need), sizes[-1])
