"""A geometric path driven exactly under the vehicle's limits: the commanded signals and the
`Motion` they produce (`bomp_core.ocp.rollout`), for paths that come from elsewhere than the
optimizer (the search alone, a sampling-based planner).

A path is a sequence of `Piece`s (arcs and straights at constant steering curvature, driven
forward or in reverse, and, for a differential drive, turns in place). Each piece is driven with
the warm start's trapezoidal speed profile (`bomp_core.search.warmstart`), from rest to rest, at
the speed that minimizes the objective (`cruise_speed_mps`) capped by every limit that the piece's
curvature couples to the speed. Stopping at every change of curvature is what makes the
integrated motion follow the path exactly: a car steers while standing (its steer changes at the
steer-rate limit, with v = 0), and a differential drive's rim speeds change only at the wheel
acceleration limit, so neither can switch curvature while moving without leaving the path.

Every commanded signal is linear between samples and within its limit at every sample, so the
motion satisfies every bound that `bomp_core.validation.validate` checks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bomp_core.model.vehicles import VehicleModel
from bomp_core.ocp.rollout import SAMPLE_STEP_S, Motion, rollout
from bomp_core.search.pieces import GeometricPath, Piece
from bomp_core.search.warmstart import _Trapezoid, cruise_speed_mps

_MIN_PIECE = 1e-9  # metres or radians: shorter pieces are dropped
_CURVATURE_TOL = 1e-9  # relative slack on the steering limit of a piece's curvature


class UndrivablePath(ValueError):
    """The path asks for more than the vehicle's limits allow (a turn in place for a car, a
    curvature beyond the steering limit)."""


@dataclass(frozen=True)
class DriveConfig:
    """How a path is timed. The bicycle has no acceleration limit, so its speed ramps over ramp_s
    (the fastest change the linear hold shows smoothly at the sample step); a differential drive
    accelerates at accel_fraction of its wheel acceleration limit. Its wheels spin up to each
    command at that limit, so an executor holding commands per control period can drive the
    path's integral only with room to spare (the node makes up for the spin-up on plans up to
    0.75 of the limit)."""

    cruise_cap_fraction: float = 1.0
    ramp_s: float = 0.1
    accel_fraction: float = 0.7
    step_s: float = SAMPLE_STEP_S


@dataclass(frozen=True)
class _Chunk:
    """Signals on [0, duration]: times from 0, v, and steer (bicycle) or ω (unicycle)."""

    times_s: np.ndarray
    v: np.ndarray
    second: np.ndarray


def _dense(corners: np.ndarray, step_s: float) -> np.ndarray:
    """The corner times with every gap cut into equal steps ≤ step_s."""
    out = [corners[:1]]
    for a, b in zip(corners[:-1], corners[1:]):
        n = max(1, int(math.ceil((b - a) / step_s - 1e-9)))
        out.append(a + (b - a) * np.arange(1, n + 1) / n)
    return np.concatenate(out)


def _profile(amount: float, peak_cap: float, accel: float, step_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(times, speeds) of the rest-to-rest trapezoid covering amount at ≤ peak_cap, ≤ accel."""
    shape = _Trapezoid.make(amount, peak_cap, peak_cap / accel)
    corners = np.unique(np.array([0.0, shape.ramp_time, shape.duration - shape.ramp_time, shape.duration]))
    times = _dense(corners, step_s)
    return times, shape.speed(times)


def _translation_limits(vehicle: VehicleModel, curvature: float, cruise: float,
                        config: DriveConfig) -> tuple[float, float]:
    """(speed cap, acceleration) on a piece of this steering curvature."""
    if vehicle.is_car:
        return cruise, cruise / config.ramp_s
    k = abs(curvature)
    cap = min(cruise, vehicle.omega_max_radps / k if k > 0 else math.inf)
    half = 0.5 * vehicle.wheel_separation_m
    if math.isfinite(vehicle.wheel_speed_max_radps):
        cap = min(cap, vehicle.wheel_rim_speed_max_mps / (1.0 + half * k))
    if math.isfinite(vehicle.wheel_accel_max_radps2):
        return cap, config.accel_fraction * vehicle.wheel_radius_m * vehicle.wheel_accel_max_radps2 / (1.0 + half * k)
    return cap, cap / config.ramp_s


def _steer_of(vehicle: VehicleModel, curvature: float) -> float:
    steer = math.atan(curvature * vehicle.wheelbase_m)
    if abs(steer) > vehicle.steer_max_rad * (1.0 + _CURVATURE_TOL):
        raise UndrivablePath(f"curvature {curvature:.4f} /m needs steer {steer:.4f} rad beyond {vehicle.steer_max_rad}")
    return float(np.clip(steer, -vehicle.steer_max_rad, vehicle.steer_max_rad))


def _drive_piece(vehicle: VehicleModel, piece: Piece, cruise: float, config: DriveConfig) -> _Chunk:
    if piece.turn_rad:
        if vehicle.is_car:
            raise UndrivablePath("a car cannot turn in place")
        half = 0.5 * vehicle.wheel_separation_m
        cap = min(vehicle.omega_max_radps, vehicle.wheel_rim_speed_max_mps / half)
        accel = (config.accel_fraction * vehicle.wheel_radius_m * vehicle.wheel_accel_max_radps2 / half
                 if math.isfinite(vehicle.wheel_accel_max_radps2) else cap / config.ramp_s)
        t, rate = _profile(abs(piece.turn_rad), cap, accel, config.step_s)
        return _Chunk(t, np.zeros_like(t), math.copysign(1.0, piece.turn_rad) * rate)
    cap, accel = _translation_limits(vehicle, piece.curvature_per_m, cruise, config)
    t, speed = _profile(abs(piece.length_m), cap, accel, config.step_s)
    v = math.copysign(1.0, piece.length_m) * speed
    if vehicle.is_car:
        return _Chunk(t, v, np.full_like(t, _steer_of(vehicle, piece.curvature_per_m)))
    return _Chunk(t, v, piece.curvature_per_m * v)


def _resteer(vehicle: VehicleModel, steer_from: float, steer_to: float, config: DriveConfig) -> _Chunk | None:
    """The car at rest turning its wheels from one steer to the next at the steer-rate limit."""
    if abs(steer_to - steer_from) < 1e-12:
        return None
    duration = abs(steer_to - steer_from) / vehicle.steer_rate_max_radps
    t = _dense(np.array([0.0, duration]), config.step_s)
    return _Chunk(t, np.zeros_like(t), steer_from + (steer_to - steer_from) * t / duration)


def merged(pieces: list[Piece] | tuple[Piece, ...]) -> list[Piece]:
    """Consecutive pieces of one curvature and direction as one (no stop between them); pieces
    shorter than _MIN_PIECE dropped."""
    out: list[Piece] = []
    for p in pieces:
        if abs(p.length_m) < _MIN_PIECE and abs(p.turn_rad) < _MIN_PIECE:
            continue
        last = out[-1] if out else None
        if last and p.turn_rad and last.turn_rad and math.copysign(1, p.turn_rad) == math.copysign(1, last.turn_rad):
            out[-1] = Piece(0.0, 0.0, last.turn_rad + p.turn_rad)
        elif (last and not p.turn_rad and not last.turn_rad and last.direction == p.direction
              and abs(last.curvature_per_m - p.curvature_per_m) <= 1e-9 * max(1.0, abs(p.curvature_per_m))):
            out[-1] = Piece(last.curvature_per_m, last.length_m + p.length_m)
        else:
            out.append(Piece(p.curvature_per_m, p.length_m, p.turn_rad))
    return out


def drive(vehicle: VehicleModel, start: np.ndarray, pieces: list[Piece] | tuple[Piece, ...], beta: float = 0.5,
          start_steer_rad: float | None = None, config: DriveConfig = DriveConfig()) -> Motion:
    """The Motion that drives the pieces from the start pose (x, y, θ) under the vehicle's limits,
    stopping between pieces; start_steer_rad: the car's fixed initial steer (None: free, the first
    piece's). Raises UndrivablePath."""
    pieces = merged(pieces)
    cruise = cruise_speed_mps(vehicle, beta, config.cruise_cap_fraction)
    chunks: list[_Chunk] = []
    steer = start_steer_rad
    for piece in pieces:
        chunk = _drive_piece(vehicle, piece, cruise, config)
        if vehicle.is_car:
            steer = chunk.second[0] if steer is None else steer
            turn = _resteer(vehicle, steer, float(chunk.second[0]), config)
            chunks += [turn] if turn else []
            steer = float(chunk.second[0])
        chunks.append(chunk)
    if not chunks:  # already there: stand still for one sample step
        rest = np.array([0.0, config.step_s])
        chunks = [_Chunk(rest, np.zeros(2), np.full(2, steer or 0.0))]
    times, v, second, offset = [chunks[0].times_s[:1]], [chunks[0].v[:1]], [chunks[0].second[:1]], 0.0
    for c in chunks:
        times.append(offset + c.times_s[1:])
        v.append(c.v[1:])
        second.append(c.second[1:])
        offset += float(c.times_s[-1])
    signals = np.vstack([np.concatenate(v), np.concatenate(second)])
    return rollout(vehicle, np.concatenate(times), np.asarray(start, dtype=float)[:3], signals)


def braking(vehicle: VehicleModel, start: np.ndarray, v_mps: float, second: float, beta: float = 0.5,
            config: DriveConfig = DriveConfig()) -> Motion | None:
    """From commands in force (v, and ω or the car's steer), to rest: both ramped linearly to zero
    (the car's steer held) as fast as the limits a path is driven at allow; None at rest. What a
    start in motion is driven by before a path that starts at rest."""
    if vehicle.is_car:
        if abs(v_mps) < 1e-9:
            return None
        cruise = cruise_speed_mps(vehicle, beta, config.cruise_cap_fraction)
        duration = abs(v_mps) / _translation_limits(vehicle, 0.0, cruise, config)[1]
        end = second
    else:
        if abs(v_mps) < 1e-9 and abs(second) < 1e-9:
            return None
        half = 0.5 * vehicle.wheel_separation_m
        rims = (abs(v_mps - half * second), abs(v_mps + half * second))
        if math.isfinite(vehicle.wheel_accel_max_radps2):
            duration = max(rims) / (config.accel_fraction * vehicle.wheel_radius_m * vehicle.wheel_accel_max_radps2)
        else:
            duration = config.ramp_s
        end = 0.0
    t = _dense(np.array([0.0, max(duration, config.step_s)]), config.step_s)
    fade = 1.0 - t / t[-1]
    signals = np.vstack([v_mps * fade, end + (second - end) * fade])
    return rollout(vehicle, t, np.asarray(start, dtype=float)[:3], signals)


def path_pieces(path: GeometricPath) -> list[Piece]:
    """The pieces of a searched path: runs of one direction and steering curvature, each from the
    pose before the run to its last pose (arc length from the heading change on arcs)."""
    d, k, poses = path.directions, path.curvatures_per_m, path.poses
    out: list[Piece] = []
    first = 1
    for i in range(1, len(d) + 1):
        if i < len(d) and d[i] == d[first] and k[i] == k[first]:
            continue
        a, b = poses[first - 1], poses[i - 1]
        if d[first] == 0:
            out.append(Piece(0.0, 0.0, float(b[2] - a[2])))
        elif abs(k[first]) > 1e-12:
            out.append(Piece(float(k[first]), float((b[2] - a[2]) / k[first])))
        else:
            out.append(Piece(0.0, float(d[first] * math.hypot(b[0] - a[0], b[1] - a[1]))))
        first = i
    return out


def max_turn_accel(motion: Motion) -> float:
    """The smoothness figure of a motion: max |d steer/dt| (a car) or max |dω/dt| (a
    differential drive) over its samples."""
    if motion.vehicle.is_car:
        return float(np.max(np.abs(motion.controls[1])))
    dt = np.diff(motion.times_s)
    return float(np.max(np.abs(np.diff(motion.controls[1]) / dt))) if len(dt) else 0.0
