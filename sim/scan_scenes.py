"""Lidar scenes for tests and benchmarks: boxes in a pybullet world, scanned from any robot pose.

`ScanWorld` holds static boxes (and walls: long thin boxes) that can be moved between scans; a scan
is what the sim node publishes (`sim.lidar`), handed over as the perception pipeline's `Scan`,
with the true hit points beside it to judge the pipeline by.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pybullet
import shapely
from pybullet_utils.bullet_client import BulletClient

from bomp_core.model.problem import Pose
from bomp_ros.perception.beams import Scan
from sim.lidar import LIDARS, Lidar, LidarModel, LidarSpec

BOX_HEIGHT_M = 0.4
BASE_LINK_HEIGHT_M = 0.010


@dataclass(frozen=True)
class Box:
    center_m: tuple[float, float]
    half_m: tuple[float, float]
    yaw_rad: float = 0.0

    def polygon(self) -> shapely.Polygon:
        hx, hy = self.half_m
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        corners = [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]
        return shapely.Polygon([(self.center_m[0] + c * x - s * y, self.center_m[1] + s * x + c * y) for x, y in corners])


@dataclass(frozen=True, eq=False)
class SceneScan:
    scan: Scan
    true_points: np.ndarray  # (n, 2): the hit point of every beam with a valid true range
    hit_box: np.ndarray  # (n,): index of the box each true point lies on


class ScanWorld:
    def __init__(self, boxes: Sequence[Box], spec: LidarSpec = LIDARS[LidarModel.LDS_01], seed: int = 0) -> None:
        self._client = BulletClient(connection_mode=pybullet.DIRECT)
        self.boxes = list(boxes)
        self._bodies = [self._add(b) for b in self.boxes]
        self.lidar = Lidar(self._client, spec, seed)

    def _add(self, box: Box) -> int:
        c = self._client
        shape = c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=(*box.half_m, BOX_HEIGHT_M / 2))
        return c.createMultiBody(baseMass=0, baseCollisionShapeIndex=shape,
                                 basePosition=(*box.center_m, BOX_HEIGHT_M / 2),
                                 baseOrientation=c.getQuaternionFromEuler((0, 0, box.yaw_rad)))

    def move(self, index: int, center_m: tuple[float, float], yaw_rad: float | None = None) -> None:
        box = self.boxes[index]
        yaw = box.yaw_rad if yaw_rad is None else yaw_rad
        self.boxes[index] = Box(center_m, box.half_m, yaw)
        self._client.resetBasePositionAndOrientation(self._bodies[index], (*center_m, BOX_HEIGHT_M / 2),
                                                     self._client.getQuaternionFromEuler((0, 0, yaw)))

    def scan(self, robot: Pose, stamp_s: float) -> SceneScan:
        spec = self.lidar.spec
        link = ((robot.x, robot.y, BASE_LINK_HEIGHT_M), self._client.getQuaternionFromEuler((0, 0, robot.theta)))
        true = self.lidar.true_ranges(*link)
        ranges = self.lidar.measure(true)
        scan = Scan(stamp_s, spec.angle_min_rad, spec.angle_increment_rad, 0.0, spec.range_min_m, spec.range_max_m,
                    ranges)
        origin = self.lidar.sensor_pose(*link)[0][:2]
        seen = (true >= spec.range_min_m) & (true <= spec.range_max_m)
        angles = robot.theta + spec.angles_rad[seen]
        points = origin + true[seen, None] * np.column_stack([np.cos(angles), np.sin(angles)])
        outlines = np.array([b.polygon().exterior for b in self.boxes])
        hit_box = np.argmin(shapely.distance(shapely.points(points)[:, None], outlines[None, :]), axis=1).reshape(-1)
        return SceneScan(scan, points, hit_box)

    def close(self) -> None:
        self._client.disconnect()

    def __enter__(self) -> ScanWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def random_boxes(seed: int, count: int, area: tuple[float, float, float, float] = (-2.5, -2.5, 2.5, 2.5),
                 keep_clear_m: float = 0.6, spacing_m: float = 0.45) -> list[Box]:
    """`count` boxes 0.1-0.5 m a side at random poses in `area`, none within keep_clear_m of the
    origin, at least spacing_m apart from each other (so that each is a separate object)."""
    rng = np.random.default_rng(seed)
    boxes: list[Box] = []
    x0, y0, x1, y1 = area
    while len(boxes) < count:
        box = Box((float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1))),
                  (float(rng.uniform(0.05, 0.25)), float(rng.uniform(0.05, 0.25))), float(rng.uniform(-math.pi, math.pi)))
        poly = box.polygon()
        if poly.distance(shapely.Point(0, 0)) < keep_clear_m:
            continue
        if any(poly.distance(b.polygon()) < spacing_m for b in boxes):
            continue
        boxes.append(box)
    return boxes
