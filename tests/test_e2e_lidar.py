"""End to end on the lidar alone: the planner plans on scan_obstacles' polygons, never the scenario's.

Each test runs one episode (`sim.episode_runner.run_episode` with `lidar_only`): the sim publishes
`scan` and no polygons, `scan_obstacles` turns the scans into obstacles, the planner drives on
them. Judged on the sim's ground truth: no contact, ever, and a plan that goes round the box only
the lidar saw. Whether the goal is reached is the benchmark's figure (`python -m sim.bench_lidar`):
about one episode in ten or five still fails to plan within the time limit from where the robot
stopped, which a test cannot assert away.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sim.episode import EpisodeConfig, EpisodeResult
from sim.episode_runner import run_episode
from sim.lidar_episodes import WITHOUT_BOX_A, lidar_scenario
from sim.moving_episodes import judge, write_scene

DOMAIN_IDS = range(140, 160)
WALL_LIMIT_S = 150.0
PLANNER = (("prebuild_nlps", False), ("goal_position_tolerance_m", 0.03))




def why(r: EpisodeResult) -> str:
    return (f"{r.final_state} {r.timed_out} ({r.reason}); {r.position_error_m:.3f} m / {r.heading_error_rad:.3f} rad "
            f"from the goal, {r.contacts} contacts, {r.replan_count} replans, {r.wall_s:.1f} s wall")


def on_lidar(ros_domain: int, tmp_path: Path, seed: int, scenario: Path | None = None, **overrides) -> EpisodeResult:
    """One episode on the lidar alone; it must never touch anything, and must have planned."""
    scenario = scenario or lidar_scenario(tmp_path)
    config = EpisodeConfig(domain_id=ros_domain, scenario_path=scenario, real_time_factor=1.0,
                           wall_time_limit_s=WALL_LIMIT_S, planner_parameters=PLANNER, lidar_only=True,
                           lidar_seed=seed, **overrides)
    result = run_episode(config)
    assert result.contacts == 0, why(result)
    assert result.plans, why(result)
    return result


def test_no_map_at_all(ros_domain: int, tmp_path: Path) -> None:
    r = on_lidar(ros_domain, tmp_path, seed=1)
    # Box A stands between start and goal: the lidar's polygon of it made the planner go round.
    assert any(np.abs(p.poses[:, 2] - 0.5).max() > 0.25 for p in r.plans), why(r)


def test_a_box_the_map_lacks(ros_domain: int, tmp_path: Path) -> None:
    r = on_lidar(ros_domain, tmp_path, seed=3, map_obstacles=WITHOUT_BOX_A)
    assert any(np.abs(p.poses[:, 2] - 0.5).max() > 0.25 for p in r.plans), "it went round box A, which only the lidar saw"


def test_a_person_crossing_the_corridor_seen_by_the_lidar_alone(ros_domain: int, tmp_path: Path) -> None:
    # The person is a kinematic body the rays hit: scan_obstacles tracks it, and the robot keeps
    # clear of it at every instant, judged against its true motion.
    r = on_lidar(ros_domain, tmp_path, seed=1, scenario=write_scene("crossing", 1, tmp_path))
    outcome = judge(r)
    assert outcome.contacts == 0 and outcome.clearance_m > 0.0, (outcome, why(r))
