"""What the search and the warm start need to know of a vehicle's kinematics: one motion model
per vehicle, chosen once by `motion_model`.

A car (bicycle) drives arcs at a few steering angles, forward and reverse, reaches a pose by a
Reeds–Shepp path and has a steering-angle state; a differential drive (unicycle) drives arcs and
turns in place, reaches a pose by rotate–straight–rotate, and pays for turning in place.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np

from bomp_core.geometry.polygons import wrap_angle
from bomp_core.model.vehicles import BicycleModel, UnicycleModel, VehicleModel
from bomp_core.search.config import SearchConfig
from bomp_core.search.pieces import Piece
from bomp_core.search.reeds_shepp import reeds_shepp_length, reeds_shepp_paths


class Primitive(NamedTuple):
    """A search motion from the origin pose, its cost, and its steer level index (which prices
    steering changes between consecutive primitives)."""

    piece: Piece
    cost: float
    level: int


class MotionModel(Protocol):
    """The vehicle-specific answers of the search and of the timed warm start."""

    @property
    def turn_cost_per_rad(self) -> float:
        """Cost of a radian turned in place, metres (0: the vehicle cannot turn in place)."""
        ...

    @property
    def turn_rate_max_radps(self) -> float:
        """Limit on the turn rate in place (0: the vehicle cannot turn in place)."""
        ...

    def steer_levels(self, config: SearchConfig) -> tuple[float, ...]:
        """Arc curvatures of the primitives, as fractions of the search's largest curvature."""
        ...

    def cells_per_length(self, config: SearchConfig) -> float: ...

    def turning_radius_m(self, config: SearchConfig, step_m: float) -> float:
        """Radius of the search's tightest arcs."""
        ...

    def turn_primitives(self, config: SearchConfig, level: int) -> list[Primitive]:
        """Turns in place, at the given (straight) steer level."""
        ...

    def shots(self, pose: np.ndarray, target: np.ndarray, radius_m: float, count: int) -> list[tuple[Piece, ...]]:
        """Exact obstacle-blind motions from pose to target, the most promising first."""
        ...

    def heuristic(self, h: np.ndarray, poses: np.ndarray, target: np.ndarray, radius_m: float,
                  range_m: float) -> np.ndarray:
        """h (a positional lower bound on the cost to target) tightened by the heading."""
        ...

    def guess(self, poses: np.ndarray, v: np.ndarray, speed: np.ndarray, curvature: np.ndarray,
              direction: np.ndarray, t: np.ndarray, start_steer_rad: float | None) -> tuple[np.ndarray, np.ndarray]:
        """(states, controls) of a timed path: poses (n, 3), signed speed v, unsigned speed, the
        steering curvature (for a turn in place, its sense), direction and times per sample."""
        ...


def motion_model(vehicle: VehicleModel) -> MotionModel:
    return CarMotion(vehicle) if vehicle.is_car else DiffDriveMotion(vehicle)


def primitives(model: MotionModel, config: SearchConfig, step_m: float, radius_m: float) -> list[Primitive]:
    """Forward and reverse arcs of length step_m at every steer level, then the turns in place."""
    out = []
    levels = model.steer_levels(config)
    for direction in (1, -1):
        factor = 1.0 if direction > 0 else config.costs.reverse_cost_factor
        for i, level in enumerate(levels):
            out.append(Primitive(Piece(level / radius_m, direction * step_m), step_m * factor, i))
    return out + model.turn_primitives(config, len(levels) // 2)


@dataclass(frozen=True)
class CarMotion:
    vehicle: BicycleModel

    @property
    def turn_cost_per_rad(self) -> float:
        return 0.0

    @property
    def turn_rate_max_radps(self) -> float:
        return 0.0

    def steer_levels(self, config: SearchConfig) -> tuple[float, ...]:
        return config.primitives.steer_levels

    def cells_per_length(self, config: SearchConfig) -> float:
        return config.grid.cells_per_length

    def turning_radius_m(self, config: SearchConfig, step_m: float) -> float:
        return self.vehicle.wheelbase_m / math.tan(config.primitives.steer_fraction * self.vehicle.steer_max_rad)

    def turn_primitives(self, config: SearchConfig, level: int) -> list[Primitive]:
        return []

    def shots(self, pose: np.ndarray, target: np.ndarray, radius_m: float, count: int) -> list[tuple[Piece, ...]]:
        paths = reeds_shepp_paths(tuple(pose), tuple(target), radius_m)[:count]
        return [tuple(Piece(k, s) for k, s in p.pieces()) for p in paths]

    def heuristic(self, h: np.ndarray, poses: np.ndarray, target: np.ndarray, radius_m: float,
                  range_m: float) -> np.ndarray:
        """The Reeds–Shepp length, a lower bound, where h says the target is within range_m."""
        for i in np.nonzero(h < range_m)[0]:
            h[i] = max(h[i], reeds_shepp_length(tuple(poses[i]), tuple(target), radius_m))
        return h

    def guess(self, poses: np.ndarray, v: np.ndarray, speed: np.ndarray, curvature: np.ndarray,
              direction: np.ndarray, t: np.ndarray, start_steer_rad: float | None) -> tuple[np.ndarray, np.ndarray]:
        """steer follows the path's steering curvature (θ' = v tan(steer) / l = κ v); its rate is
        a finite difference over the samples."""
        car = self.vehicle
        steer = np.clip(np.arctan(curvature * car.wheelbase_m), -car.steer_max_rad, car.steer_max_rad)
        if start_steer_rad is not None:
            steer[0] = start_steer_rad
        rate = np.clip(np.gradient(steer, t), -car.steer_rate_max_radps, car.steer_rate_max_radps)
        return np.vstack([poses.T, steer[None, :]]), np.vstack([v, rate])


@dataclass(frozen=True)
class DiffDriveMotion:
    vehicle: UnicycleModel

    @property
    def turn_cost_per_rad(self) -> float:
        """A turn in place takes about as long per radian as driving v_max / ω_max metres."""
        return self.vehicle.v_max_mps / self.vehicle.omega_max_radps

    @property
    def turn_rate_max_radps(self) -> float:
        return self.vehicle.omega_max_radps

    def steer_levels(self, config: SearchConfig) -> tuple[float, ...]:
        return (-1.0, 0.0, 1.0)

    def cells_per_length(self, config: SearchConfig) -> float:
        return config.grid.cells_per_length_unicycle

    def turning_radius_m(self, config: SearchConfig, step_m: float) -> float:
        return step_m / config.primitives.unicycle_turn_step_rad

    def turn_primitives(self, config: SearchConfig, level: int) -> list[Primitive]:
        turn = config.primitives.unicycle_turn_step_rad
        return [Primitive(Piece(0.0, 0.0, sign * turn), turn * self.turn_cost_per_rad, level) for sign in (1, -1)]

    def shots(self, pose: np.ndarray, target: np.ndarray, radius_m: float, count: int) -> list[tuple[Piece, ...]]:
        """Turn to face (or back towards) the target, drive straight, turn to its heading."""
        dx, dy = target[0] - pose[0], target[1] - pose[1]
        dist = math.hypot(dx, dy)
        if dist < 1e-9:
            return [(Piece(0.0, 0.0, float(wrap_angle(target[2] - pose[2]))),)]
        shots = []
        for direction in (1, -1):
            heading = math.atan2(dy, dx) + (0.0 if direction > 0 else math.pi)
            first = float(wrap_angle(heading - pose[2]))
            last = float(wrap_angle(target[2] - heading))
            pieces = (Piece(0.0, 0.0, first), Piece(0.0, direction * dist), Piece(0.0, 0.0, last))
            shots.append(tuple(p for p in pieces if p.turn_rad or p.length_m))
        # the smaller total rotation first
        return sorted(shots, key=lambda ps: sum(abs(p.turn_rad) for p in ps))

    def heuristic(self, h: np.ndarray, poses: np.ndarray, target: np.ndarray, radius_m: float,
                  range_m: float) -> np.ndarray:
        """Plus the cost of turning in place to the target heading."""
        return h + self.turn_cost_per_rad * np.abs(wrap_angle(poses[:, 2] - target[2]))

    def guess(self, poses: np.ndarray, v: np.ndarray, speed: np.ndarray, curvature: np.ndarray,
              direction: np.ndarray, t: np.ndarray, start_steer_rad: float | None) -> tuple[np.ndarray, np.ndarray]:
        """ω is κ v, or the turn rate in place."""
        omega = np.where(direction == 0, np.sign(curvature) * speed, curvature * v)
        omega = np.clip(omega, -self.vehicle.omega_max_radps, self.vehicle.omega_max_radps)
        return poses.T.copy(), np.vstack([v, omega])
