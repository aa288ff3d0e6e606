"""What the pybullet robots share: the scenario's obstacles as prisms, the moving ones put where
their motion says each step, and the contact watch that counts each touch once."""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import pybullet
from pybullet_utils.bullet_client import BulletClient

from sim.moving_obstacles import MovingObstacle

LOG = logging.getLogger(__name__)


@dataclass(frozen=True)
class ContactEvent:
    """The robot touched obstacle `obstacle_index` (0-based, scenario order) at sim time `time_s`."""

    time_s: float
    obstacle_index: int
    point_m: tuple[float, float]


def add_prism(client: BulletClient, polygon: np.ndarray, height_m: float, friction: float) -> int:
    """A static convex prism: the polygon extruded from the floor to height_m, its frame on the
    vertex mean."""
    center = polygon.mean(axis=0)
    local = polygon - center
    vertices = [(x, y, z) for z in (0.0, height_m) for x, y in local]
    shape = client.createCollisionShape(pybullet.GEOM_MESH, vertices=vertices)
    body = client.createMultiBody(baseMass=0, baseCollisionShapeIndex=shape, basePosition=(*center, 0.0))
    client.changeDynamics(body, -1, lateralFriction=friction)
    return body


def place_moving(client: BulletClient, moving: Sequence[MovingObstacle], bodies: Sequence[int],
                 elapsed_s: float) -> None:
    """Each moving obstacle's body where its motion puts it elapsed_s after their t = 0."""
    for obstacle, body in zip(moving, bodies):
        if not obstacle.moves:
            continue
        dx, dy, phi = obstacle.transform(elapsed_s)
        cx, cy = np.asarray(obstacle.polygon, dtype=float).mean(axis=0)
        c, s = math.cos(phi), math.sin(phi)
        position = (c * cx - s * cy + dx, s * cx + c * cy + dy, 0.0)
        client.resetBasePositionAndOrientation(body, position, (0.0, 0.0, math.sin(phi / 2), math.cos(phi / 2)))


class ContactWatch:
    """Contacts of the robot with the obstacles' bodies, once per touch (an obstacle that stays
    touched is not counted again). points(body): the touching points' world positions."""

    def __init__(self, bodies: Sequence[int], points: Callable[[int], list[tuple[float, float, float]]]) -> None:
        self.bodies = list(bodies)
        self._points = points
        self._touching: set[int] = set()
        self.events: list[ContactEvent] = []

    def update(self, time_s: float) -> list[ContactEvent]:
        touching, events = set(), []
        for index, body in enumerate(self.bodies):
            points = self._points(body)
            if not points:
                continue
            touching.add(index)
            if index not in self._touching:
                x, y, _ = points[0]
                event = ContactEvent(time_s, index, (float(x), float(y)))
                LOG.info("contact with obstacle %d at t=%.3f s, (%.3f, %.3f) m", index, time_s, x, y)
                events.append(event)
        self._touching = touching
        self.events.extend(events)
        return events
