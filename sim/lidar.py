"""A TurtleBot3 2-D lidar in a pybullet world: rays cast with rayTestBatch, ranges as REP 117 says.

As turtlebot3_gazebo's burger has it (models/turtlebot3_burger/model.sdf, sensor hls_lfcd_lds): the
frame `base_scan` sits at (-0.032, 0, 0.171) m from `base_link` without rotation, beam i points at
angle i · 2π/360 counter-clockwise from its x axis (REP 103), the LDS-01 measures 0.12-3.5 m at
5 Hz with Gaussian noise of σ 0.01 m. The increment is the real driver's 2π/360 (hls_lfcd_lds_driver
publishes angle_max = 2π - increment); Gazebo spreads its 360 samples over 0..6.28 rad instead,
which differs by 0.005° a beam. The LDS-02 (ld08_driver) measures 0.16-8 m.

Every beam is cast at once (time_increment 0), as Gazebo's gpu_lidar does. Ranges follow REP 117:
+inf where nothing is hit within range_max, -inf where the hit is closer than range_min; a valid
reading is the true distance plus noise, kept within [range_min, range_max]. The robot's own bodies
are never hit (their collision filter group is one the rays' mask leaves out).

ROS-free: `Lidar.scan` returns the ranges; `sim.sim_node` wraps them in a sensor_msgs/LaserScan.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from enum import Enum

import numpy as np
from pybullet_utils.bullet_client import BulletClient

# Rays test a body only where their mask meets its collision filter group. The excluded bodies
# are moved into a group of their own: every body collides with all groups by default, so their
# contacts stay what they were, and only the rays pass through them.
EXCLUDED_GROUP = 1 << 10
RAY_MASK = ~EXCLUDED_GROUP & 0xFFFF


@dataclass(frozen=True)
class LidarSpec:
    """A planar scanner: where it sits on base_link, its beams, range, rate and noise."""

    range_min_m: float
    range_max_m: float
    beam_count: int = 360
    angle_min_rad: float = 0.0
    rate_hz: float = 5.0
    noise_std_m: float = 0.01
    offset_m: tuple[float, float, float] = (-0.032, 0.0, 0.171)  # base_scan in base_link
    frame_id: str = "base_scan"

    def __post_init__(self) -> None:
        if not 0.0 < self.range_min_m < self.range_max_m:
            raise ValueError(f"lidar range must satisfy 0 < range_min_m < range_max_m, got "
                             f"{self.range_min_m}, {self.range_max_m}")
        if self.beam_count < 1 or not self.rate_hz > 0 or not self.noise_std_m >= 0:
            raise ValueError("lidar beam_count, rate_hz must be positive and noise_std_m non-negative")

    @property
    def angle_increment_rad(self) -> float:
        return 2 * math.pi / self.beam_count

    @property
    def angle_max_rad(self) -> float:
        return self.angle_min_rad + (self.beam_count - 1) * self.angle_increment_rad

    @property
    def angles_rad(self) -> np.ndarray:
        return self.angle_min_rad + self.angle_increment_rad * np.arange(self.beam_count)

    @property
    def scan_time_s(self) -> float:
        return 1.0 / self.rate_hz


class LidarModel(Enum):
    LDS_01 = "LDS-01"
    LDS_02 = "LDS-02"


# base_scan in base_link, from the ROBOTIS descriptions (the waffle_pi's scan_joint).
SENSOR_OFFSETS_M: dict[str, tuple[float, float, float]] = {
    "burger": (-0.032, 0.0, 0.171),
    "waffle_pi": (-0.064, 0.0, 0.122),
}

LIDARS: dict[LidarModel, LidarSpec] = {
    LidarModel.LDS_01: LidarSpec(range_min_m=0.12, range_max_m=3.5),
    LidarModel.LDS_02: LidarSpec(range_min_m=0.16, range_max_m=8.0),
}


def lidar_spec(name: str, robot_model: str = "burger", noise_std_m: float | None = None) -> LidarSpec:
    """The spec of 'LDS-01' or 'LDS-02' where `robot_model` carries it, optionally with another noise."""
    try:
        spec = LIDARS[LidarModel(name)]
    except ValueError:
        known = ", ".join(m.value for m in LidarModel)
        raise ValueError(f"lidar must be one of {known}, got {name!r}") from None
    if robot_model not in SENSOR_OFFSETS_M:
        raise ValueError(f"no lidar mount known for {robot_model!r}; known: {', '.join(SENSOR_OFFSETS_M)}")
    noise = spec.noise_std_m if noise_std_m is None else float(noise_std_m)
    return replace(spec, offset_m=SENSOR_OFFSETS_M[robot_model], noise_std_m=noise)


def rotate(quaternion_xyzw: Sequence[float], vectors: np.ndarray) -> np.ndarray:
    """Rows of `vectors` (n, 3) rotated by a unit quaternion (x, y, z, w)."""
    x, y, z, w = quaternion_xyzw
    q = np.array([x, y, z], dtype=float)
    t = 2.0 * np.cross(q, vectors)
    return vectors + w * t + np.cross(q, t)


class Lidar:
    """Casts `spec`'s beams in one pybullet world; the noise is seeded."""

    def __init__(self, client: BulletClient, spec: LidarSpec, seed: int = 0,
                 excluded_bodies: Sequence[int] = ()) -> None:
        self.spec = spec
        self._client = client
        for body in excluded_bodies:
            for link in range(-1, client.getNumJoints(body)):
                client.setCollisionFilterGroupMask(body, link, EXCLUDED_GROUP, -1)
        self._rng = np.random.default_rng(seed)
        angles = spec.angles_rad
        self._directions = np.column_stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)])

    def sensor_pose(self, link_position: Sequence[float], link_orientation: Sequence[float]) -> tuple[np.ndarray, tuple]:
        """World position of base_scan and its orientation, from base_link's world pose."""
        offset = rotate(link_orientation, np.asarray([self.spec.offset_m], dtype=float))[0]
        return np.asarray(link_position, dtype=float) + offset, tuple(link_orientation)

    def true_ranges(self, link_position: Sequence[float], link_orientation: Sequence[float]) -> np.ndarray:
        """Distance from base_scan to the first hit of each beam, +inf where nothing within range_max."""
        origin, orientation = self.sensor_pose(link_position, link_orientation)
        reach = self.spec.range_max_m
        tos = origin + rotate(orientation, self._directions) * reach
        froms = np.broadcast_to(origin, tos.shape)
        hits = self._client.rayTestBatch(froms.tolist(), tos.tolist(), collisionFilterMask=RAY_MASK)
        fractions = np.array([hit[2] if hit[0] >= 0 else np.inf for hit in hits])
        return fractions * reach

    def measure(self, true_ranges: np.ndarray) -> np.ndarray:
        """REP 117 readings of true ranges: noisy within range, -inf too close, +inf no return."""
        spec = self.spec
        noisy = true_ranges + self._rng.normal(0.0, spec.noise_std_m, size=true_ranges.shape)
        out = np.clip(noisy, spec.range_min_m, spec.range_max_m)
        out[true_ranges < spec.range_min_m] = -np.inf
        out[~(true_ranges <= spec.range_max_m)] = np.inf
        return out

    def scan(self, link_position: Sequence[float], link_orientation: Sequence[float]) -> np.ndarray:
        return self.measure(self.true_ranges(link_position, link_orientation))
