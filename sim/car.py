"""A car in the sim: a kinematic pybullet body in a scenario's world, for the car-like episodes.

The body is the car's footprint extruded to `CAR_HEIGHT_M`; it has no wheels, tyres or engine. It
drives on cmd_vel's (v, yaw rate) as a car-like base does: the speed clamped to the model's, the
yaw rate turned back into a steering angle (δ = atan(ω·l / v)) and clamped to the steering
limit, and the motion integrated exactly over each physics step (the kinematic bicycle at that
angle). No command for `cmd_timeout_s` of sim time stops it, as on the TurtleBot3. Its odometry
is exact (a car's wheel odometry is not modelled here), so an episode measures the meeting, not
drift. Contacts are geometric: Bullet's closest points between the body and each obstacle, since
it computes no contacts between two bodies that physics does not move.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pybullet
from pybullet_utils.bullet_client import BulletClient

from bomp_core.model.problem import Pose
from bomp_core.model.vehicles import BicycleModel, footprint_array
from sim.kinematics import unicycle_step
from sim.moving_obstacles import MovingObstacle
from sim.odometry import OdometryState
from sim.turtlebot import BodyState, SimConfig
from sim.world import ContactEvent, ContactWatch, SimRobot, add_prism, place_moving

CAR_HEIGHT_M = 1.5
# Below this speed a yaw rate implies no steering angle: the wheels keep theirs.
STANDSTILL_MPS = 1e-3


def car_yaw_rate(v_mps: float, omega_radps: float, model: BicycleModel) -> float:
    """The yaw rate a car-like base makes of a (v, ω) command: ω within what the steering limit
    allows at speed v (|ω| ≤ |v|·tan(δ_max)/l)."""
    limit = abs(v_mps) * math.tan(model.steer_max_rad) / model.wheelbase_m
    return float(np.clip(omega_radps, -limit, limit))


class CarSim(SimRobot):
    """The car, the ground and the obstacles in one private pybullet world (`TurtleBotSim`'s
    interface: command, step, odometry, ground truth, contacts; no lidar)."""

    lidar = None

    def __init__(self, model: BicycleModel, obstacles: Sequence[np.ndarray], start: Pose,
                 config: SimConfig = SimConfig(), moving: Sequence[MovingObstacle] = ()) -> None:
        self.model = model
        self.config = config
        self._client = BulletClient(connection_mode=pybullet.DIRECT)
        self._client.setPhysicsEngineParameter(fixedTimeStep=config.time_step_s, numSubSteps=0,
                                               deterministicOverlappingPairs=1)
        self._pose = np.array([start.x, start.y, start.theta], dtype=float)
        self._robot = add_prism(self._client, footprint_array(model), CAR_HEIGHT_M, 0.0)
        # The prism's frame sits on the footprint's vertex mean; the car's pose is its rear axle's.
        self._offset = footprint_array(model).mean(axis=0)
        self.moving = tuple(moving)
        self.motion_start_s = 0.0
        height, friction = config.obstacle_height_m, config.obstacle_friction
        bodies = [add_prism(self._client, np.asarray(o, dtype=float), height, friction) for o in obstacles]
        self._moving_bodies = [add_prism(self._client, np.asarray(m.polygon, dtype=float), height, friction)
                               for m in self.moving]
        self._contacts = ContactWatch(bodies + self._moving_bodies, self._touch_points)
        self._twist = (0.0, 0.0)
        self._place_robot()

    def step(self, steps: int = 1) -> list[ContactEvent]:
        """Advance `steps` physics steps; returns the contact events that began meanwhile."""
        events: list[ContactEvent] = []
        dt = self.config.time_step_s
        for _ in range(steps):
            v, omega = (0.0, 0.0) if self.stopped_by_timeout else self._cmd
            v = float(np.clip(v, -self.model.v_max_mps, self.model.v_max_mps))
            self._twist = (v, car_yaw_rate(v, omega, self.model))
            self._pose = unicycle_step(self._pose, *self._twist, dt)
            self._place_robot()
            place_moving(self._client, self.moving, self._moving_bodies, self.time_s + dt - self.motion_start_s)
            self._client.stepSimulation()
            self._steps += 1
            events.extend(self._contacts.update(self.time_s))
        return events

    def _place_robot(self) -> None:
        x, y, theta = self._pose
        c, s = math.cos(theta), math.sin(theta)
        ox, oy = self._offset
        position = (x + c * ox - s * oy, y + s * ox + c * oy, 0.0)
        self._client.resetBasePositionAndOrientation(self._robot, position,
                                                     (0.0, 0.0, math.sin(theta / 2), math.cos(theta / 2)))

    def _touch_points(self, body: int) -> list[tuple[float, float, float]]:
        return [p[5] for p in self._client.getClosestPoints(self._robot, body, 0.0) if p[8] <= 0.0]

    def ground_truth(self) -> BodyState:
        x, y, theta = self._pose
        return BodyState(Pose(float(x), float(y), float(theta)), *self._twist)

    def read_odometry(self) -> OdometryState:
        truth = self.ground_truth()
        return OdometryState(truth.pose, truth.v_mps, truth.omega_radps)

    def scan(self) -> np.ndarray:
        raise RuntimeError("the car in the sim has no lidar")
