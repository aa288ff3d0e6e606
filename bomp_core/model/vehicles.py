"""Vehicle models: the paper's kinematic bicycle and a differential-drive unicycle.

Each model carries its kinematics, its bounds and one convex footprint polygon in the body frame
(REP 103: x forward, y left, metres). The same footprint is used by the planner, the dense
validation and the simulator.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from enum import StrEnum
from typing import Any

import numpy as np

from bomp_core.geometry.polygons import centroid, convex_polygon

Footprint = tuple[tuple[float, float], ...]


class VehicleKind(StrEnum):
    """Which kinematics a model has; also its `model:` name in scenario files and TRAJ.json."""

    BICYCLE = "bicycle"
    UNICYCLE = "unicycle"


def _rectangle(x_min: float, x_max: float, half_width: float) -> Footprint:
    return ((x_min, -half_width), (x_max, -half_width), (x_max, half_width), (x_min, half_width))


def _checked_footprint(points: Any) -> Footprint:
    ccw = convex_polygon(points, "vehicle footprint")
    return tuple((float(x), float(y)) for x, y in ccw)


@dataclass(frozen=True)
class BicycleModel:
    """Kinematic bicycle of eq. 1: ẋ = v cos θ, ẏ = v sin θ, θ̇ = v tan(steer)/l, steer' = steer_rate.

    The body origin is the rear-axle midpoint.
    """

    wheelbase_m: float
    footprint: Footprint
    v_max_mps: float
    steer_max_rad: float
    steer_rate_max_radps: float
    name: str = "bicycle"

    kind: VehicleKind = VehicleKind.BICYCLE
    state_names: tuple[str, ...] = ("x", "y", "theta", "steer")
    control_names: tuple[str, ...] = ("v", "steer_rate")

    def __post_init__(self) -> None:
        object.__setattr__(self, "footprint", _checked_footprint(self.footprint))
        for field in ("wheelbase_m", "v_max_mps", "steer_max_rad", "steer_rate_max_radps"):
            value = getattr(self, field)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{field} must be a positive finite number, got {value}")
        if self.steer_max_rad >= np.pi / 2:
            raise ValueError(f"steer_max_rad must be below π/2, got {self.steer_max_rad}")

    @property
    def is_car(self) -> bool:
        """Steered (bicycle) kinematics: a steering-angle state, no turn in place."""
        return True

    def rhs(self, state: Any, control: Any, lib: Any) -> list[Any]:
        """State derivative; lib is numpy or casadi (both provide cos, sin, tan)."""
        _, _, theta, steer = state
        v, steer_rate = control
        return [v * lib.cos(theta), v * lib.sin(theta), v * lib.tan(steer) / self.wheelbase_m, steer_rate]

    def state_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        inf = np.inf
        return np.array([-inf, -inf, -inf, -self.steer_max_rad]), np.array([inf, inf, inf, self.steer_max_rad])

    def control_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        bound = np.array([self.v_max_mps, self.steer_rate_max_radps])
        return -bound, bound

    def with_limits(self, **limits: float) -> BicycleModel:
        return dataclasses.replace(self, **limits)


@dataclass(frozen=True)
class UnicycleModel:
    """Differential drive: ẋ = v cos θ, ẏ = v sin θ, θ̇ = ω. The body origin is the wheel-axle midpoint.

    Wheel radius and separation are carried for the simulator and for wheel-speed limits.
    """

    footprint: Footprint
    v_max_mps: float
    omega_max_radps: float
    wheel_radius_m: float = 0.033
    wheel_separation_m: float = 0.160
    # Per-wheel speed limit: |v| + |ω| L/2 ≤ r · wheel_speed_max_radps couples the two limits
    # (a TurtleBot3 cannot drive at full v and full ω at once). inf: no coupling.
    wheel_speed_max_radps: float = math.inf
    # Per-wheel angular acceleration limit (spin-up of the wheel motors); inf: none.
    wheel_accel_max_radps2: float = math.inf
    name: str = "unicycle"

    kind: VehicleKind = VehicleKind.UNICYCLE
    state_names: tuple[str, ...] = ("x", "y", "theta")
    control_names: tuple[str, ...] = ("v", "omega")

    def __post_init__(self) -> None:
        object.__setattr__(self, "footprint", _checked_footprint(self.footprint))
        for field in ("v_max_mps", "omega_max_radps", "wheel_radius_m", "wheel_separation_m"):
            value = getattr(self, field)
            if not np.isfinite(value) or value <= 0:
                raise ValueError(f"{field} must be a positive finite number, got {value}")
        for field in ("wheel_speed_max_radps", "wheel_accel_max_radps2"):
            if not getattr(self, field) > 0:
                raise ValueError(f"{field} must be positive, got {getattr(self, field)}")

    @property
    def is_car(self) -> bool:
        return False

    @property
    def wheel_rim_speed_max_mps(self) -> float:
        return self.wheel_radius_m * self.wheel_speed_max_radps

    def rhs(self, state: Any, control: Any, lib: Any) -> list[Any]:
        _, _, theta = state
        v, omega = control
        return [v * lib.cos(theta), v * lib.sin(theta), omega]

    def state_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        inf = np.inf
        return np.array([-inf, -inf, -inf]), np.array([inf, inf, inf])

    def control_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        bound = np.array([self.v_max_mps, self.omega_max_radps])
        return -bound, bound

    def with_limits(self, **limits: float) -> UnicycleModel:
        return dataclasses.replace(self, **limits)


VehicleModel = BicycleModel | UnicycleModel


def footprint_array(model: VehicleModel) -> np.ndarray:
    return np.array(model.footprint, dtype=float)


def footprint_center(model: VehicleModel) -> np.ndarray:
    """Origin of the J2 frame: the footprint centroid, strictly inside the convex footprint."""
    return centroid(footprint_array(model))


def footprint_radius(model: VehicleModel) -> float:
    """Largest distance from the body origin to a footprint vertex, metres."""
    return float(np.max(np.linalg.norm(footprint_array(model), axis=1)))


def footprint_width(model: VehicleModel) -> float:
    """The footprint's extent across the heading (the body y axis), metres."""
    return float(np.ptp(footprint_array(model)[:, 1]))


# The paper's Table of simulation parameters: l = 2.8, l1 = 0.96 (front), l2 = 0.929 (rear), W = 1.942.
PAPER_CAR = BicycleModel(
    wheelbase_m=2.8,
    footprint=_rectangle(-0.929, 2.8 + 0.96, 1.942 / 2),
    v_max_mps=2.0,
    steer_max_rad=0.714,
    steer_rate_max_radps=1.0,
    name="paper_car",
)

# ROBOTIS URDFs: burger body box 0.140 m centred 0.032 m behind the wheel axle, wheels 18 mm wide at
# y = ±0.080; waffle_pi body box 0.266 m centred 0.064 m behind the axle, wheels at y = ±0.1435.
# The polygons are the union's bounding rectangle, rounded outward to the next 5 mm. The OpenCR
# firmware clamps each wheel at 337 Dynamixel velocity units × 0.229 rpm = 8.08 rad/s.
TB3_WHEEL_SPEED_MAX_RADPS = 337 * 0.229 * 2 * math.pi / 60
# 75 rad/s² is 2.5 m/s² at the rim: the TurtleBot3 acceleration limit in ROBOTIS' Nav2 parameters.
TB3_WHEEL_ACCEL_MAX_RADPS2 = 75.0
BURGER = UnicycleModel(
    footprint=_rectangle(-0.105, 0.040, 0.090),
    v_max_mps=0.22,
    omega_max_radps=2.84,
    wheel_radius_m=0.033,
    wheel_separation_m=0.160,
    wheel_speed_max_radps=TB3_WHEEL_SPEED_MAX_RADPS,
    wheel_accel_max_radps2=TB3_WHEEL_ACCEL_MAX_RADPS2,
    name="burger",
)

WAFFLE_PI = UnicycleModel(
    footprint=_rectangle(-0.200, 0.070, 0.155),
    v_max_mps=0.26,
    omega_max_radps=1.82,
    wheel_radius_m=0.033,
    wheel_separation_m=0.287,
    wheel_speed_max_radps=TB3_WHEEL_SPEED_MAX_RADPS,
    wheel_accel_max_radps2=TB3_WHEEL_ACCEL_MAX_RADPS2,
    name="waffle_pi",
)

PRESETS: dict[str, VehicleModel] = {"paper_car": PAPER_CAR, "burger": BURGER, "waffle_pi": WAFFLE_PI}


def preset(name: str) -> VehicleModel:
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown vehicle preset {name!r}; known: {', '.join(sorted(PRESETS))}") from None
