"""Warm start for stage 1: a collision-checked Hybrid A* path turned into a timed trajectory.

`search_guess(problem)` is the entry point. It runs the search of `bomp_core.search.hybrid_astar` and times the
path with a trapezoidal speed profile per direction segment (the vehicle stops at every gear
change, and a unicycle also around each turn in place), then samples states and controls at the
LGL nodes that stage 1 uses. The segments are returned too, since a controller must stop at each.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from bomp_core.ocp.collocation import lgl_nodes
from bomp_core.model.problem import PlanningProblem
from bomp_core.ocp.trajectory import Trajectory
from bomp_core.model.vehicles import VehicleModel
from bomp_core.search.config import SearchConfig
from bomp_core.search.hybrid_astar import goal_unreachable, hybrid_astar
from bomp_core.search.motion import motion_model
from bomp_core.search.pieces import GeometricPath

__all__ = [
    "SearchResult",
    "Segment",
    "TimedPath",
    "TimingConfig",
    "cruise_speed_mps",
    "search_guess",
    "time_segments",
    "timed_guess",
]


@dataclass(frozen=True)
class TimingConfig:
    """How a geometric path is timed. None values are derived from the objective and the limits."""

    cruise_speed_mps: float | None = None  # None: cruise_speed_mps(vehicle, beta, cruise_cap_fraction)
    cruise_cap_fraction: float = 0.9  # stay inside |v| ≤ v_max so the guess is interior
    ramp_s: float = 1.0  # time to reach cruise speed from rest (the model has no acceleration limit)
    turn_rate_fraction: float = 0.9  # of omega_max, for turns in place
    min_duration_s: float = 0.1  # t_f floor for a path that hardly moves


@dataclass(frozen=True)
class Segment:
    """One stretch between stops: direction +1 forward, −1 reverse, 0 turn in place."""

    direction: int
    t_start_s: float
    t_end_s: float
    length_m: float
    turn_rad: float = 0.0


@dataclass(frozen=True)
class SearchResult:
    """The searched path (poses (m, 3) with continuous θ, directions (m,), steering curvature (m,)
    of the motion arriving at each pose, as in `GeometricPath`) and its timed segments."""

    poses: np.ndarray
    directions: np.ndarray
    curvatures_per_m: np.ndarray
    length_m: float
    segments: tuple[Segment, ...]
    expansions: int
    seconds: float
    coarse: bool = False  # found on the coarser retry's lattice: the fine search spent its budget

    @property
    def gear_changes(self) -> int:
        """Switches between forward and reverse (turns in place in between do not count)."""
        signs = [s.direction for s in self.segments if s.direction != 0]
        return sum(a != b for a, b in zip(signs, signs[1:]))


def cruise_speed_mps(vehicle: VehicleModel, beta: float, cap_fraction: float = 0.9) -> float:
    """Speed that minimizes β T + (1 − β) ∫ v² dt over a fixed length d at constant v.

    T = d / v and ∫ v² dt = v d, so J(v) = d (β / v + (1 − β) v), minimal at v = √(β / (1 − β)):
    1 m/s for the paper's β = 0.5. It is capped below v_max (and floored, for β → 0).
    """
    cap = cap_fraction * vehicle.v_max_mps
    if beta >= 1.0:
        return cap
    return float(np.clip(math.sqrt(beta / (1.0 - beta)), 0.1 * cap, cap))


# ---------------------------------------------------------------------------- speed profile
@dataclass(frozen=True)
class _Trapezoid:
    """Rest → ramp → cruise → ramp → rest over `amount` (m or rad)."""

    amount: float
    peak: float
    ramp_time: float
    duration: float

    @staticmethod
    def make(amount: float, cruise: float, ramp_s: float) -> _Trapezoid:
        accel = cruise / ramp_s
        if amount >= cruise * ramp_s:  # room to reach cruise speed
            return _Trapezoid(amount, cruise, ramp_s, amount / cruise + ramp_s)
        peak = math.sqrt(amount * accel)
        return _Trapezoid(amount, peak, peak / accel, 2.0 * peak / accel)

    def position(self, t: np.ndarray) -> np.ndarray:
        a = self.peak / self.ramp_time if self.ramp_time > 0 else 0.0
        t = np.clip(t, 0.0, self.duration)
        up = 0.5 * a * t**2
        cruise = 0.5 * a * self.ramp_time**2 + self.peak * (t - self.ramp_time)
        left = np.maximum(self.duration - t, 0.0)
        down = self.amount - 0.5 * a * left**2
        return np.where(t < self.ramp_time, up, np.where(t > self.duration - self.ramp_time, down, cruise))

    def speed(self, t: np.ndarray) -> np.ndarray:
        a = self.peak / self.ramp_time if self.ramp_time > 0 else 0.0
        t = np.clip(t, 0.0, self.duration)
        return np.minimum(np.minimum(a * t, a * (self.duration - t)), self.peak)


@dataclass(frozen=True)
class _Piece:
    """One direction segment of the path: pose indices [first, last] and its arc parameter."""

    direction: int
    first: int
    last: int
    param: np.ndarray  # cumulative metres (translation) or radians (turn) from poses[first]
    profile: _Trapezoid


def _split(path: GeometricPath | SearchResult) -> list[tuple[int, int, int]]:
    """(direction, first, last) runs; consecutive runs share the pose where the vehicle stops."""
    d = path.directions
    runs, first = [], 0
    for i in range(2, len(d)):
        if d[i] != d[i - 1]:
            runs.append((int(d[i - 1]), first, i - 1))
            first = i - 1
    runs.append((int(d[-1]), first, len(d) - 1))
    return runs


def _pieces(path: GeometricPath | SearchResult, vehicle: VehicleModel, beta: float,
            timing: TimingConfig) -> list[_Piece]:
    v = timing.cruise_speed_mps or cruise_speed_mps(vehicle, beta, timing.cruise_cap_fraction)
    omega = timing.turn_rate_fraction * motion_model(vehicle).turn_rate_max_radps
    out = []
    for direction, first, last in _split(path):
        seg = path.poses[first : last + 1]
        if direction == 0:
            step = np.abs(np.diff(seg[:, 2]))
            rate = omega
        else:
            step = np.hypot(*np.diff(seg[:, :2], axis=0).T)
            rate = v
        param = np.concatenate([[0.0], np.cumsum(step)])
        out.append(_Piece(direction, first, last, param, _Trapezoid.make(float(param[-1]), rate, timing.ramp_s)))
    return out


def time_segments(path: GeometricPath | SearchResult, vehicle: VehicleModel, beta: float = 0.5,
                  timing: TimingConfig = TimingConfig()) -> tuple[Segment, ...]:
    """The path's direction segments with the start and end times of its speed profile."""
    segments, t = [], 0.0
    for p in _pieces(path, vehicle, beta, timing):
        turn = float(path.poses[p.last, 2] - path.poses[p.first, 2]) if p.direction == 0 else 0.0
        length = 0.0 if p.direction == 0 else p.profile.amount
        segments.append(Segment(p.direction, t, t + p.profile.duration, length, turn))
        t += p.profile.duration
    return tuple(segments)


# ---------------------------------------------------------------------------- timed guess
def timed_guess(path: GeometricPath | SearchResult, vehicle: VehicleModel, n_nodes: int, beta: float = 0.5,
                timing: TimingConfig = TimingConfig(), start_steer_rad: float | None = None) -> Trajectory:
    """States and controls of the timed path at the n_nodes LGL nodes of [0, t_f].

    v is signed (negative in reverse) and zero at every stop; the bicycle's steer follows the
    path's steering curvature (θ' = v tan(steer) / l = κ v), its steer rate is a finite difference
    over the nodes; the unicycle's ω is κ v or the turn rate. All are clipped to the limits.
    """
    timed = TimedPath.of(path, vehicle, beta, timing)
    t = 0.5 * timed.t_final_s * (lgl_nodes(n_nodes) + 1.0)
    poses, speed, curvature, direction = timed.at(t)
    return assemble_guess(vehicle, poses, speed, curvature, direction, t, timed.t_final_s, start_steer_rad)


@dataclass(frozen=True)
class TimedPath:
    """A path with its speed profile: rest to rest on every direction piece (`time_segments`)."""

    path: GeometricPath | SearchResult
    pieces: tuple[_Piece, ...]
    t_final_s: float

    @staticmethod
    def of(path: GeometricPath | SearchResult, vehicle: VehicleModel, beta: float = 0.5,
           timing: TimingConfig = TimingConfig()) -> TimedPath:
        pieces = tuple(_pieces(path, vehicle, beta, timing))
        total = float(sum(p.profile.duration for p in pieces))
        return TimedPath(path, pieces, max(total, timing.min_duration_s))

    def at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(poses (m, 3), speed, curvature, direction) at times t of the profile."""
        pieces, path = self.pieces, self.path
        n = len(t)
        durations = np.array([p.profile.duration for p in pieces])
        starts = np.concatenate([[0.0], np.cumsum(durations)])
        poses, speed, curvature, direction = np.zeros((n, 3)), np.zeros(n), np.zeros(n), np.zeros(n, dtype=int)
        which = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(pieces) - 1)
        for k, p in enumerate(pieces):
            mask = which == k
            local = t[mask] - starts[k]
            s = p.profile.position(local)
            seg = path.poses[p.first : p.last + 1]
            for c in range(3):
                poses[mask, c] = np.interp(s, p.param, seg[:, c])
            speed[mask] = p.profile.speed(local)
            # curvature of the motion that leads into the sample interval holding s
            j = np.clip(np.searchsorted(p.param, s, side="right"), 1, len(p.param) - 1)
            curvature[mask] = path.curvatures_per_m[p.first + j]
            if p.direction == 0:  # a turn in place: carry the turn's sense for ω
                curvature[mask] = np.sign(seg[-1, 2] - seg[0, 2])
            direction[mask] = p.direction
        return poses, speed, curvature, direction


def assemble_guess(vehicle: VehicleModel, poses: np.ndarray, speed: np.ndarray, curvature: np.ndarray,
              direction: np.ndarray, t: np.ndarray, t_final: float, start_steer_rad: float | None) -> Trajectory:
    speed[[0, -1]] = 0.0  # at rest at both ends exactly, not up to the rounding of Σ durations
    v = np.clip(direction * speed, -vehicle.v_max_mps, vehicle.v_max_mps)
    states, controls = motion_model(vehicle).guess(poses, v, speed, curvature, direction, t, start_steer_rad)
    return Trajectory(vehicle.state_names, vehicle.control_names, states, controls, t_final)


# ---------------------------------------------------------------------------- entry point
def search_guess(problem: PlanningProblem, n_nodes: int = 15, config: SearchConfig = SearchConfig(),
                 timing: TimingConfig = TimingConfig(),
                 stop: Callable[[], bool] | None = None) -> tuple[Trajectory, SearchResult] | None:
    """A collision-free path to the goal and its timed guess on n_nodes LGL nodes, or None when the
    search proves the goal unreachable or spends its budget (config.max_expansions, time_limit_s)
    and that of its coarser retry (`SearchConfig.coarser`), or stop() (`hybrid_astar`) says so."""
    t0 = time.perf_counter()
    path = hybrid_astar(problem, config, stop)
    coarse = (path is None and config.coarse_factor > 1.0 and not (stop and stop())
              and not goal_unreachable(problem, config))
    if coarse:
        path = hybrid_astar(problem, config.coarser(), stop)
    if path is None:
        return None
    segments = time_segments(path, problem.vehicle, problem.beta, timing)
    result = SearchResult(path.poses, path.directions, path.curvatures_per_m, path.length_m, segments,
                          path.expansions, time.perf_counter() - t0, coarse)
    traj = timed_guess(path, problem.vehicle, n_nodes, problem.beta, timing, problem.start.steer_rad)
    return traj, result
