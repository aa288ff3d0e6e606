"""The car in the sim (`sim.car.CarSim`): the kinematic bicycle on (v, yaw rate), its steering
limit, the command timeout, and the contact watch against still and moving obstacles."""

from __future__ import annotations

import math

import numpy as np

from bomp_core.geometry.motion import ConstantVelocity
from bomp_core.model.problem import Pose
from bomp_core.model.vehicles import PAPER_CAR
from sim.car import CarSim, car_yaw_rate
from sim.moving_obstacles import MovingObstacle
from sim.turtlebot import SimConfig

STEPS_PER_S = 200


def box(cx: float, cy: float, half: float) -> np.ndarray:
    return np.array([[cx - half, cy - half], [cx + half, cy - half], [cx + half, cy + half], [cx - half, cy + half]])


def drive(sim: CarSim, v: float, omega: float, seconds: float) -> list:
    events = []
    for _ in range(round(seconds * 20)):  # commands at 20 Hz, as the node sends them
        sim.command(v, omega)
        events += sim.step(STEPS_PER_S // 20)
    return events


def test_a_curve_within_the_steering_limit_is_the_bicycle_at_that_angle():
    steer = 0.3
    v = 1.5
    omega = v * math.tan(steer) / PAPER_CAR.wheelbase_m
    with CarSim(PAPER_CAR, [], Pose(1.0, -2.0, 0.4)) as sim:
        assert drive(sim, v, omega, 4.0) == []
        pose = sim.ground_truth().pose
        odom = sim.read_odometry().pose
    radius = PAPER_CAR.wheelbase_m / math.tan(steer)
    turned = 0.4 + v * 4.0 / radius
    expected = (1.0 + radius * (math.sin(turned) - math.sin(0.4)), -2.0 - radius * (math.cos(turned) - math.cos(0.4)))
    assert math.hypot(pose.x - expected[0], pose.y - expected[1]) < 1e-6
    assert abs(pose.theta - turned) < 1e-9
    assert (odom.x, odom.y, odom.theta) == (pose.x, pose.y, pose.theta)


def test_a_yaw_rate_beyond_the_steering_limit_turns_at_the_limit():
    limit = 1.0 * math.tan(PAPER_CAR.steer_max_rad) / PAPER_CAR.wheelbase_m
    assert car_yaw_rate(1.0, 5.0, PAPER_CAR) == limit
    assert car_yaw_rate(-1.0, -5.0, PAPER_CAR) == -limit
    assert car_yaw_rate(0.0, 1.0, PAPER_CAR) == 0.0  # at rest a car cannot turn on the spot
    with CarSim(PAPER_CAR, [], Pose(0.0, 0.0, 0.0)) as sim:
        drive(sim, 1.0, 5.0, 1.0)
        assert abs(sim.ground_truth().pose.theta - limit * 1.0) < 1e-9


def test_no_command_for_the_timeout_stops_the_car():
    with CarSim(PAPER_CAR, [], Pose(0.0, 0.0, 0.0), SimConfig(cmd_timeout_s=0.5)) as sim:
        sim.command(2.0, 0.0)
        sim.step(2 * STEPS_PER_S)
        x = sim.ground_truth().pose.x
    assert abs(x - 2.0 * (0.5 + 1.0 / STEPS_PER_S)) < 1e-9  # 0.5 s and the step that saw the timeout


def test_driving_into_a_box_is_one_contact_and_a_crossing_pedestrian_another():
    front = max(x for x, _ in PAPER_CAR.footprint)
    still = box(front + 3.0, 0.0, 0.5)
    walker = MovingObstacle(2, box(front - 1.0, 4.0, 0.3), ConstantVelocity((0.0, -2.0)), 0.0)
    with CarSim(PAPER_CAR, [still], Pose(0.0, 0.0, 0.0), moving=[walker]) as sim:
        assert drive(sim, 0.0, 0.0, 1.0) == []  # the walker starts 2.7 m from the car's side, closing at 2 m/s
        events = drive(sim, 0.0, 0.0, 2.0)
        assert [e.obstacle_index for e in events] == [1]
        # It walks through and away; then the car drives into the box and stays against it.
        drive(sim, 0.0, 0.0, 3.0)
        events = drive(sim, 1.0, 0.0, 4.0)
        assert [e.obstacle_index for e in events] == [0]
        assert sim.contact_count == 2
        assert 1.0 < events[0].time_s - 6.0 < 3.0
