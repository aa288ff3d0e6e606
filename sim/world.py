"""What the pybullet robots share: the scenario's obstacles as prisms, the moving ones put where
their motion says each step, the contact watch that counts each touch once, and `SimRobot`, the
drive-independent half of a robot in the sim."""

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


class SimRobot:
    """What both pybullet robots (`sim.turtlebot.TurtleBotSim`, `sim.car.CarSim`) do alike: sim
    time by fixed steps, the held cmd_vel and its timeout, the moving obstacles' polygons now,
    the contact watch, and their private pybullet connection. A subclass sets `_client`, `config`
    (time_step_s, cmd_timeout_s), `moving`, `motion_start_s` and `_contacts`."""

    _client: BulletClient | None
    moving: tuple[MovingObstacle, ...]
    motion_start_s: float
    _contacts: ContactWatch
    _steps: int = 0
    _cmd: tuple[float, float] = (0.0, 0.0)
    _last_cmd_time_s: float = -math.inf

    @property
    def time_s(self) -> float:
        return self._steps * self.config.time_step_s

    def command(self, v_mps: float, omega_radps: float) -> None:
        """A cmd_vel arrives now (sim time); it holds until the next one or the timeout."""
        self._cmd = (float(v_mps), float(omega_radps))
        self._last_cmd_time_s = self.time_s

    @property
    def stopped_by_timeout(self) -> bool:
        return self.time_s - self._last_cmd_time_s > self.config.cmd_timeout_s

    def moving_polygons(self) -> list[np.ndarray]:
        """Where each moving obstacle is now."""
        return [m.at(self.time_s - self.motion_start_s) for m in self.moving]

    @property
    def contact_events(self) -> list[ContactEvent]:
        return self._contacts.events

    @property
    def contact_count(self) -> int:
        return len(self._contacts.events)

    def close(self) -> None:
        if self._client is not None:
            self._client.disconnect()
            self._client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
