"""End to end among moving obstacles: the real `bomp_planner` drives the pybullet TurtleBot3 down a
corridor a person (a kinematic box, its true stamped polygon published at 10 Hz) crosses, and
arrives at the goal without touching it or anything else, judged on the sim's ground truth and
contact watch. Also: the sim moves a box at its scenario velocity and counts its contacts."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bomp_core.geometry.motion import ConstantVelocity
from bomp_core.model.problem import Pose
from bomp_core.model.vehicles import BURGER
from sim.episode import EpisodeConfig
from sim.episode_runner import run_episode
from sim.moving_episodes import judge, write_scene
from sim.moving_obstacles import MovingObstacle
from sim.turtlebot import TurtleBotSim

DOMAIN_IDS = range(80, 100)
BOX = np.array([[-0.15, -0.15], [0.15, -0.15], [0.15, 0.15], [-0.15, 0.15]])




def test_the_sim_moves_a_box_and_its_contact_counts() -> None:
    walker = MovingObstacle(1, BOX + (0.0, -1.0), ConstantVelocity((0.0, 0.5)))
    with TurtleBotSim(BURGER, [], Pose(0.0, 0.0, 0.0), moving=[walker]) as sim:
        sim.motion_start_s = float("inf")  # as the sim node holds them until the first goal
        sim.step(int(1.0 * sim.config.physics_rate_hz))
        assert np.allclose(sim.moving_polygons()[0].mean(axis=0), (0.0, -1.0), atol=1e-6), "it waits"
        sim.motion_start_s = sim.time_s
        sim.step(int(1.0 * sim.config.physics_rate_hz))
        assert np.allclose(sim.moving_polygons()[0].mean(axis=0), (0.0, -0.5), atol=1e-6)
        assert sim.contact_count == 0
        sim.step(int(2.0 * sim.config.physics_rate_hz))
        assert sim.contact_count == 1, "it walked into the robot standing in its way"


def test_a_person_crossing_is_let_through_and_the_goal_reached(ros_domain: int, tmp_path: Path) -> None:
    scene = write_scene("crossing", 0, tmp_path)
    result = run_episode(EpisodeConfig(domain_id=ros_domain, scenario_path=scene, real_time_factor=1.0,
                                       sim_time_limit_s=90.0, wall_time_limit_s=240.0))
    outcome = judge(result)
    why = f"{outcome}; {result.final_state} ({result.reason}); plans {[e.cause for e in result.plan_events]}"
    assert outcome.reached and outcome.contacts == 0, why
    assert outcome.clearance_m > 0.0, why
