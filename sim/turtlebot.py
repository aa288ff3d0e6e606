"""A headless pybullet TurtleBot3 in a scenario's world: drive, encoders, odometry, contacts.

One `TurtleBotSim` owns one private pybullet connection (DIRECT, never the global one), steps a
fixed time step and never real time, so runs are reproducible and as fast as the CPU allows.
Commands are (v, ω) like cmd_vel and go through what the real robot does with them: clamp to the
robot's speed limits, split into wheel speeds (v ∓ ω L/2)/r, clamp to the firmware's wheel-speed
limit, and drive velocity-controlled wheels with the motors' stall torque. No command for
`cmd_timeout_s` of sim time stops the wheels, as turtlebot3_node does. Moving obstacles
(`sim.moving_obstacles.MovingObstacle`) are kinematic bodies: each step puts them where their
motion says (pushed by nothing, pushing the robot), and the contact watch covers them too.
"""

from __future__ import annotations

import math
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pybullet
from pybullet_utils.bullet_client import BulletClient

from bomp_core.model.problem import Pose
from bomp_core.model.vehicles import UnicycleModel
from sim.lidar import Lidar, LidarSpec
from sim.moving_obstacles import MovingObstacle
from sim.odometry import OdometryErrors, OdometryState, WheelOdometry
from sim.urdf import RobotGeometry, robot_geometry, write_urdf
from sim.world import ContactEvent, ContactWatch, SimRobot, add_prism, place_moving


@dataclass(frozen=True)
class SimConfig:
    physics_rate_hz: float = 200.0
    cmd_timeout_s: float = 0.5
    obstacle_height_m: float = 0.3
    # Rubber on floor. The ball caster rolls freely, so it gets no friction at all; with these
    # values the open-loop motion matches the unicycle model (tests/test_sim_turtlebot.py).
    wheel_friction: float = 1.0
    ground_friction: float = 1.0
    obstacle_friction: float = 0.5
    # Bullet's contact solver (projected Gauss-Seidel) converges slowly here, as the wheels weigh
    # 1/60 of the body: unconverged, its friction lets the wheels creep when they spin up at the
    # acceleration limit. So it iterates until the residual is small (docs/decisions.md,
    # "The simulator's contact solver"; tests/test_sim_turtlebot.py).
    solver_iterations: int = 1000
    solver_residual_threshold: float = 1e-7
    gravity_mps2: float = 9.81

    def __post_init__(self) -> None:
        if not self.physics_rate_hz > 0 or not self.cmd_timeout_s > 0 or not self.obstacle_height_m > 0:
            raise ValueError("physics_rate_hz, cmd_timeout_s and obstacle_height_m must be positive")

    @property
    def time_step_s(self) -> float:
        return 1.0 / self.physics_rate_hz


@dataclass(frozen=True)
class BodyState:
    """Ground truth of base_footprint: world pose and body-frame twist."""

    pose: Pose
    v_mps: float
    omega_radps: float


def wheel_speeds(
    v_mps: float, omega_radps: float, model: UnicycleModel, max_wheel_radps: float
) -> tuple[float, float]:
    """(left, right) wheel angular velocities for a cmd_vel, clamped as turtlebot3 does."""
    v = float(np.clip(v_mps, -model.v_max_mps, model.v_max_mps))
    omega = float(np.clip(omega_radps, -model.omega_max_radps, model.omega_max_radps))
    half = omega * model.wheel_separation_m / 2
    wheels = np.array([v - half, v + half]) / model.wheel_radius_m
    # The firmware clamps each wheel on its own, which bends the path when a wheel saturates.
    left, right = np.clip(wheels, -max_wheel_radps, max_wheel_radps)
    return float(left), float(right)


class TurtleBotSim(SimRobot):
    """The robot, the ground and the obstacles in one private pybullet world."""

    def __init__(
        self,
        model: UnicycleModel,
        obstacles: Sequence[np.ndarray],
        start: Pose,
        config: SimConfig = SimConfig(),
        odometry_errors: OdometryErrors = OdometryErrors(),
        lidar: LidarSpec | None = None,
        lidar_seed: int = 0,
        moving: Sequence[MovingObstacle] = (),
    ) -> None:
        self.model = model
        self.config = config
        self.geometry: RobotGeometry = robot_geometry(model)
        self._client = BulletClient(connection_mode=pybullet.DIRECT)
        self._setup_physics()
        self._robot = self._load_robot(start)
        self._joints = self._joint_indices()
        self._set_robot_dynamics()
        self._obstacles = [self._add_obstacle(np.asarray(o, dtype=float)) for o in obstacles]
        # Indices after the static ones; each body's frame sits on its polygon's vertex mean at start_s.
        self.moving = tuple(moving)
        # Sim time of the moving obstacles' t = 0 (inf: they stand at their t = 0 polygons; `sim.sim_node`
        # starts them with the first goal).
        self.motion_start_s = 0.0
        self._moving_bodies = [self._add_obstacle(np.asarray(m.polygon, dtype=float)) for m in self.moving]
        self._obstacles += self._moving_bodies
        self.lidar = Lidar(self._client, lidar, lidar_seed, excluded_bodies=(self._robot,)) if lidar else None
        self._odometry = WheelOdometry(model.wheel_radius_m, model.wheel_separation_m, start, odometry_errors)
        self._odom_time_s = 0.0
        self._wheel_targets = (0.0, 0.0)
        self._contacts = ContactWatch(self._obstacles, self._touch_points)
        self._apply_wheels(0.0, 0.0)
        self.read_odometry()

    # --- world -------------------------------------------------------------------------------

    def _setup_physics(self) -> None:
        c = self._client
        c.setGravity(0, 0, -self.config.gravity_mps2)
        # Deterministic pair ordering makes two runs with the same commands bit-identical.
        c.setPhysicsEngineParameter(
            fixedTimeStep=self.config.time_step_s,
            numSubSteps=0,
            numSolverIterations=self.config.solver_iterations,
            solverResidualThreshold=self.config.solver_residual_threshold,
            deterministicOverlappingPairs=1,
        )
        plane = c.createCollisionShape(pybullet.GEOM_PLANE)
        self._ground = c.createMultiBody(baseMass=0, baseCollisionShapeIndex=plane)
        c.changeDynamics(self._ground, -1, lateralFriction=self.config.ground_friction)

    def _load_robot(self, start: Pose) -> int:
        c = self._client
        # pybullet parses the file during loadURDF, so it may go right after.
        with tempfile.TemporaryDirectory(prefix="bomp_sim_") as folder:
            path = write_urdf(self.geometry, Path(folder))
            robot = c.loadURDF(
                str(path),
                basePosition=(start.x, start.y, 0.0),
                baseOrientation=c.getQuaternionFromEuler((0, 0, start.theta)),
                flags=pybullet.URDF_USE_INERTIA_FROM_FILE,
            )
        return robot

    def _joint_indices(self) -> dict[str, int]:
        c, robot = self._client, self._robot
        joints = {}
        for j in range(c.getNumJoints(robot)):
            info = c.getJointInfo(robot, j)
            joints[info[1].decode()] = j
            joints[info[12].decode()] = j  # the child link has the joint's index
        joints["base_footprint"] = -1
        return joints

    def _set_robot_dynamics(self) -> None:
        c, robot = self._client, self._robot
        for name, index in self._joints.items():
            if name.startswith("caster"):
                friction = 0.0  # a free ball caster transmits no tangential force
            elif name.startswith("wheel"):
                friction = self.config.wheel_friction
            else:
                continue
            c.changeDynamics(robot, index, lateralFriction=friction, rollingFriction=0, spinningFriction=0)
        # pybullet damps every body by default; the real robot's losses are in its motors.
        for index in [-1, *range(c.getNumJoints(robot))]:
            c.changeDynamics(robot, index, linearDamping=0, angularDamping=0)

    def _add_obstacle(self, polygon: np.ndarray) -> int:
        body = add_prism(self._client, polygon, self.config.obstacle_height_m, self.config.obstacle_friction)
        # The wheels' spheres are wider than the tyres; the wheel guards stand in for them here.
        for wheel in ("wheel_left_link", "wheel_right_link"):
            self._client.setCollisionFilterPair(self._robot, body, self._joints[wheel], -1, enableCollision=0)
        return body

    # --- drive -------------------------------------------------------------------------------

    def _apply_wheels(self, left_radps: float, right_radps: float) -> None:
        torque = self.geometry.hardware.max_wheel_torque_nm
        self._client.setJointMotorControlArray(
            self._robot,
            [self._joints["wheel_left_joint"], self._joints["wheel_right_joint"]],
            pybullet.VELOCITY_CONTROL,
            targetVelocities=[left_radps, right_radps],
            forces=[torque, torque],
        )
        self._wheel_targets = (left_radps, right_radps)

    def _ramped(self, targets: tuple[float, float]) -> tuple[float, float]:
        """The wheel targets moved toward `targets` by at most one step of spin-up."""
        # The robot model's wheel spin-up limit (the one the planner plans with), standing in for
        # the Dynamixel's velocity loop: pybullet's velocity motor would otherwise reach any speed
        # in one step and spin the tyres on every step command, asymmetrically.
        limit = self.model.wheel_accel_max_radps2 * self.config.time_step_s
        current = self._wheel_targets
        return tuple(c + float(np.clip(t - c, -limit, limit)) for c, t in zip(current, targets))

    def step(self, steps: int = 1) -> list[ContactEvent]:
        """Advance `steps` physics steps; returns the contact events that began meanwhile."""
        events: list[ContactEvent] = []
        for _ in range(steps):
            v, omega = (0.0, 0.0) if self.stopped_by_timeout else self._cmd
            limit = self.model.wheel_speed_max_radps  # the limit the planner plans with
            self._apply_wheels(*self._ramped(wheel_speeds(v, omega, self.model, limit)))
            self._move_obstacles(self.time_s + self.config.time_step_s)
            self._client.stepSimulation()
            self._steps += 1
            events.extend(self._contacts.update(self.time_s))
        return events

    def _move_obstacles(self, t_s: float) -> None:
        place_moving(self._client, self.moving, self._moving_bodies, t_s - self.motion_start_s)

    # --- sensing -----------------------------------------------------------------------------

    def _touch_points(self, body: int) -> list[tuple[float, float, float]]:
        # Bullet keeps manifold points up to a small positive distance; only real touches count.
        return [p[5] for p in self._client.getContactPoints(self._robot, body) if p[8] <= 0.0]

    def _base_link(self) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
        """World position and orientation (x, y, z, w) of base_link."""
        link = self._client.getLinkState(self._robot, self._joints["base_link"], computeForwardKinematics=True)
        return link[4], link[5]

    def scan(self) -> np.ndarray:
        """One lidar scan from where base_link is now (REP 117 ranges, beam order of the spec)."""
        if self.lidar is None:
            raise RuntimeError("this TurtleBotSim has no lidar")
        return self.lidar.scan(*self._base_link())

    def ground_truth(self) -> BodyState:
        c = self._client
        (x, y, _), orientation = self._base_link()
        theta = c.getEulerFromQuaternion(orientation)[2]
        (vx, vy, _), (_, _, wz) = c.getBaseVelocity(self._robot)
        v = vx * math.cos(theta) + vy * math.sin(theta)
        return BodyState(Pose(float(x), float(y), float(theta)), float(v), float(wz))

    def wheel_angles_rad(self) -> tuple[float, float]:
        states = self._client.getJointStates(
            self._robot, [self._joints["wheel_left_joint"], self._joints["wheel_right_joint"]]
        )
        return float(states[0][0]), float(states[1][0])

    def read_odometry(self) -> OdometryState:
        """Read the encoders and integrate since the previous read (call it at the odom rate)."""
        dt = self.time_s - self._odom_time_s
        self._odom_time_s = self.time_s
        return self._odometry.update(*self.wheel_angles_rad(), dt)
