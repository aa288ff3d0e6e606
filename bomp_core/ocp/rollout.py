"""What is executed: the commanded signals of a plan and the motion their integration gives.

A plan leaves bomp_core as a `Motion`: commanded signals at sample times and the states that
integrating the kinematics under those signals produces. Every commanded signal is held
linearly between samples (`ControlHold.LINEAR`): for a differential drive (v, ω), for the
bicycle (v, steer), whose steer_rate is then constant on each sample interval. A robot that
executes the samples so (or, at a control rate, the mean over each period) drives exactly the
motion that validation checked.

In both kinematic models the heading rate depends on time only (ω(t), or v(t) tan(steer(t)) / l),
so the integration is a nested quadrature: θ(t) = θ₀ + ∫ θ̇ dt, then (x, y) = ∫ v (cos θ, sin θ) dt,
both by Simpson's rule on a grid `substeps` times finer than the samples (error ≈ 1e-10 m at a
0.05 s step). States between grid points are cubic Hermite interpolants of the grid values and
their exact derivatives (error of the same order), so `Motion.at` answers for the integration at
any time.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from functools import cached_property

import numpy as np

from bomp_core.ocp.mesh import Mesh
from bomp_core.ocp.trajectory import Trajectory
from bomp_core.model.vehicles import VehicleModel

SAMPLE_STEP_S = 0.05  # the largest step between samples of a plan
SUBSTEPS = 8


class ControlHold(str, Enum):
    LINEAR = "linear"


@dataclass(frozen=True)
class FineGrid:
    """The integration on its fine grid: times, poses (3 × g) and their exact rates (3 × g)."""

    times_s: np.ndarray
    poses: np.ndarray
    rates: np.ndarray

    def shifted(self, dx: float, dy: float) -> FineGrid:
        poses = self.poses.copy()
        poses[0] += dx
        poses[1] += dy
        return FineGrid(self.times_s, poses, self.rates)


@dataclass(frozen=True)
class Motion:
    """Samples of an executed plan. Rows as in the vehicle model: states (x, y, θ[, steer]) and
    controls (v, ω) or (v, steer_rate); the bicycle's steer_rate[k] is the slope of steer on
    [t_k, t_{k+1}] (the last entry repeats the one before)."""

    vehicle: VehicleModel
    times_s: np.ndarray
    states: np.ndarray
    controls: np.ndarray
    grid: FineGrid = field(repr=False, compare=False)
    hold: ControlHold = ControlHold.LINEAR

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.vehicle.state_names

    @property
    def control_names(self) -> tuple[str, ...]:
        return self.vehicle.control_names

    @property
    def t_final_s(self) -> float:
        return float(self.times_s[-1])

    @property
    def sample_step_s(self) -> float:
        return float(np.max(np.diff(self.times_s))) if len(self.times_s) > 1 else 0.0

    @cached_property
    def commanded(self) -> np.ndarray:
        """The two signals held linearly between samples: (v, ω) or (v, steer)."""
        if self.vehicle.is_car:
            return np.vstack([self.controls[0], self.states[3]])
        return self.controls[:2]

    def at(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(states, controls) at times clipped to [0, t_f], from the integration."""
        t = np.clip(np.atleast_1d(np.asarray(times, dtype=float)), 0.0, self.t_final_s)
        grid_t, pose, rate = self.grid.times_s, self.grid.poses, self.grid.rates
        j = np.clip(np.searchsorted(grid_t, t, side="right") - 1, 0, len(grid_t) - 2)
        h = grid_t[j + 1] - grid_t[j]
        a = (t - grid_t[j]) / h
        h00, h10 = 2 * a**3 - 3 * a**2 + 1, a**3 - 2 * a**2 + a
        h01, h11 = -2 * a**3 + 3 * a**2, a**3 - a**2
        poses = h00 * pose[:, j] + h10 * h * rate[:, j] + h01 * pose[:, j + 1] + h11 * h * rate[:, j + 1]
        signals = self._signals_at(t)
        k = np.clip(np.searchsorted(self.times_s, t, side="right") - 1, 0, len(self.times_s) - 1)
        if self.vehicle.is_car:
            return np.vstack([poses, signals[1]]), np.vstack([signals[0], self.controls[1, k]])
        return poses, signals

    def state_rates(self, times: np.ndarray) -> np.ndarray:
        """d/dt of the states at times (exact: the kinematics at the commanded signals)."""
        states, controls = self.at(times)
        return np.array(self.vehicle.rhs(states, controls, np))

    def uniform_times(self, dt_max_s: float) -> np.ndarray:
        n = max(2, int(np.ceil(self.t_final_s / dt_max_s)) + 1)
        return np.linspace(0.0, self.t_final_s, n)

    def remainder(self, t_from_s: float) -> Motion:
        """The motion after t_from_s, time restarting at 0: the same signals and states (the
        samples after t_from_s, with one at t_from_s itself)."""
        t0 = float(np.clip(t_from_s, 0.0, self.t_final_s))
        later = self.times_s[self.times_s > t0 + 1e-9]
        times = np.concatenate([[t0], later]) if len(later) else np.array([t0, t0 + 1e-3])
        start, _ = self.at(times[:1])
        return rollout(self.vehicle, times - t0, start[:3, 0], self._signals_at(times))

    def _signals_at(self, times: np.ndarray) -> np.ndarray:
        return np.array([np.interp(times, self.times_s, row) for row in self.commanded])

    def on_mesh(self, mesh: Mesh) -> Trajectory:
        """States and controls at the nodes of a mesh: a warm start for the collocation."""
        times = self.t_final_s * mesh.node_s
        states, controls = self.at(times)
        return Trajectory(self.state_names, self.control_names, states, controls, self.t_final_s, mesh)

    def translated(self, dx: float, dy: float) -> Motion:
        states = self.states.copy()
        states[0] += dx
        states[1] += dy
        return Motion(self.vehicle, self.times_s, states, self.controls, self.grid.shifted(dx, dy), self.hold)

    def column(self, name: str, states: np.ndarray, controls: np.ndarray) -> np.ndarray:
        if name in self.state_names:
            return states[self.state_names.index(name)]
        return controls[self.control_names.index(name)]

    def as_table(self) -> dict[str, list[float]]:
        """The samples, by column: t, the states and the controls."""
        table = {"t": [float(t) for t in self.times_s]}
        for name in self.state_names + self.control_names:
            table[name] = [float(v) for v in self.column(name, self.states, self.controls)]
        return table

    def integral_v2(self) -> float:
        """∫ v² dt, exact for v linear between samples."""
        v, dt = self.controls[0], np.diff(self.times_s)
        return float(np.sum(dt * (v[:-1] ** 2 + v[:-1] * v[1:] + v[1:] ** 2) / 3.0))


def heading_rate(vehicle: VehicleModel, signals: np.ndarray) -> np.ndarray:
    """θ̇ from the commanded signals: ω, or v tan(steer) / l."""
    if vehicle.is_car:
        return signals[0] * np.tan(signals[1]) / vehicle.wheelbase_m
    return signals[1]


def rollout(
    vehicle: VehicleModel, times_s: np.ndarray, start: np.ndarray, signals: np.ndarray, substeps: int = SUBSTEPS
) -> Motion:
    """Integrate the commanded signals (rows (v, ω) or (v, steer), linear between the sample
    times) from the start pose: the Motion they produce."""
    times_s = np.asarray(times_s, dtype=float)
    signals = np.asarray(signals, dtype=float)
    frac = np.arange(2 * substeps) / (2 * substeps)  # grid points and midpoints per sample interval
    dt = np.diff(times_s)
    fine = np.concatenate([(times_s[:-1, None] + frac[None, :] * dt[:, None]).ravel(), times_s[-1:]])
    sig = np.array([np.interp(fine, times_s, row) for row in signals])
    # fine[0::2] are the grid points, fine[1::2] the midpoints between them
    rate = heading_rate(vehicle, sig)
    theta = _cumulative_simpson(fine, rate, start[2])
    v = sig[0]
    x = _cumulative_simpson(fine, v * np.cos(theta), start[0])
    y = _cumulative_simpson(fine, v * np.sin(theta), start[1])
    grid = slice(0, None, 2)
    pose = np.vstack([x[grid], y[grid], theta[grid]])
    rates = np.vstack([v[grid] * np.cos(theta[grid]), v[grid] * np.sin(theta[grid]), rate[grid]])
    at_samples = np.arange(0, len(fine), 2 * substeps)
    states = np.vstack([x[at_samples], y[at_samples], theta[at_samples]])
    if vehicle.is_car:
        states = np.vstack([states, signals[1]])
        slope = np.diff(signals[1]) / dt
        controls = np.vstack([signals[0], np.append(slope, slope[-1] if len(slope) else 0.0)])
    else:
        controls = signals.copy()
    return Motion(vehicle, times_s, states, controls, FineGrid(fine[grid], pose, rates))


def joined(first: Motion, second: Motion) -> Motion:
    """One motion: first, then second from where first ends (its commands as they were, times
    shifted), integrated again as one from first's start."""
    times = np.concatenate([first.times_s, first.t_final_s + second.times_s[1:]])
    signals = np.hstack([first.commanded, second.commanded[:, 1:]])
    return rollout(first.vehicle, times, first.states[:3, 0], signals)


def _cumulative_simpson(t: np.ndarray, f: np.ndarray, f0: float) -> np.ndarray:
    """F(t_i) = f0 + ∫_{t_0}^{t_i} f dt at every point of a grid whose odd points are the
    midpoints of the even ones: Simpson's rule on every even interval, and for an odd point the
    quadratic through the interval's three values integrated up to its midpoint."""
    t0, tm, f_a, f_m, f_b = t[0:-1:2], t[1::2], f[0:-1:2], f[1::2], f[2::2]
    h = 2.0 * (tm - t0)
    whole = h / 6.0 * (f_a + 4.0 * f_m + f_b)
    half = h / 24.0 * (5.0 * f_a + 8.0 * f_m - f_b)  # ∫ over the first half of the quadratic
    out = np.empty_like(f, dtype=float)
    starts = f0 + np.concatenate([[0.0], np.cumsum(whole)])
    out[0::2] = starts
    out[1::2] = starts[:-1] + half
    return out


def sample_times(t_final_s: float, knots: np.ndarray, step_s: float = SAMPLE_STEP_S) -> np.ndarray:
    """Times from 0 to t_f with every knot (normalized, 0 and 1 included) among them and each
    stretch between knots cut into equal steps ≤ step_s: the commanded signals are linear between
    knots, so samples there hold them exactly."""
    out = [np.zeros(1)]
    for a, b in zip(knots[:-1], knots[1:]):
        n = max(1, int(np.ceil((b - a) * t_final_s / step_s - 1e-9)))
        out.append(t_final_s * (a + (b - a) * np.arange(1, n + 1) / n))
    return np.concatenate(out)


def commanded_signals(traj: Trajectory, vehicle: VehicleModel, times_s: np.ndarray) -> np.ndarray:
    """The signals a collocated trajectory commands at times_s: its controls, linear between
    nodes, clipped to the limits (round-off of the solver); for the bicycle steer is the exact
    integral of the node-linear steer_rate from the initial steer, saturated at its limit."""
    _, controls = traj.at(times_s)
    lo, hi = vehicle.control_bounds()
    v = np.clip(controls[0], lo[0], hi[0])
    if vehicle.is_car:
        merged = np.union1d(traj.node_times, times_s)
        rate = np.clip(np.interp(merged, traj.node_times, traj.controls[1]), lo[1], hi[1])
        steer = traj.states[3, 0] + np.concatenate([[0.0], np.cumsum(0.5 * np.diff(merged) * (rate[1:] + rate[:-1]))])
        steer = np.clip(np.interp(times_s, merged, steer), -vehicle.steer_max_rad, vehicle.steer_max_rad)
        return np.vstack([v, steer])
    omega = np.clip(controls[1], lo[1], hi[1])
    if np.isfinite(vehicle.wheel_speed_max_radps):
        rim = np.abs(v) + 0.5 * vehicle.wheel_separation_m * np.abs(omega)
        scale = np.minimum(1.0, vehicle.wheel_rim_speed_max_mps / np.maximum(rim, 1e-12))
        v, omega = v * scale, omega * scale
    return np.vstack([v, omega])


def motion_of(traj: Trajectory, vehicle: VehicleModel, step_s: float = SAMPLE_STEP_S) -> Motion:
    """The Motion a collocated trajectory commands: its signals sampled every ≤ step_s,
    integrated from its initial pose."""
    times = sample_times(traj.t_final_s, traj.mesh.control_knots(), step_s)
    return rollout(vehicle, times, traj.states[:3, 0], commanded_signals(traj, vehicle, times))


def integration_error(traj: Trajectory, motion: Motion, n: int = 400) -> tuple[float, float]:
    """(position, heading) deviation between the collocated states and their rollout: the
    largest over n times of the body-origin distance (m) and of |Δθ| (rad)."""
    t = np.linspace(0.0, traj.t_final_s, n)
    col, _ = traj.at(t)
    rol, _ = motion.at(t)
    return float(np.max(np.hypot(*(col[:2] - rol[:2])))), float(np.max(np.abs(col[2] - rol[2])))
