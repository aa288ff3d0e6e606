"""The moving episodes' judgement and figure, on made-up ground truth: a robot that stands in a
crossing person's way is in contact, one that drives past ahead of them is not, and the figure
of planned footprints and obstacles at the same instants is drawn."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bomp_core.model.problem import Pose
from bomp_core.model.scenario import load_scenario
from sim.episode import EpisodeConfig, EpisodeResult, PlanPath
from sim.moving_episodes import FAMILIES, episode_config, judge, write_scene
from sim.moving_figure import draw_moving_figure


def episode(scene: Path, xs: np.ndarray, t: np.ndarray) -> EpisodeResult:
    truth = np.column_stack([t, xs, 0 * t, 0 * t, 0 * t, 0 * t])
    return EpisodeResult(config=EpisodeConfig(domain_id=1, scenario_path=scene), start=Pose(0.3, 0.0, 0.0),
                         goal=Pose(3.7, 0.0, 0.0), final_state="succeeded", reason="", timed_out="",
                         goal_sent_s=10.0, finished_s=float(t[-1]), wall_s=0.0, contacts=0, replan_count=0,
                         plan_events=(), plans=(PlanPath(truth[:, :4]),), status_changes=(), truth=truth, odom=truth,
                         commands=np.zeros((0, 3)), obstacles=())


def test_standing_in_a_crossing_persons_way_is_contact_and_driving_past_is_not(tmp_path: Path) -> None:
    scene = write_scene("crossing", 0, tmp_path)
    t = np.linspace(10.0, 30.0, 401)
    passing = judge(episode(scene, 0.3 + 3.4 * (t - 10.0) / 20.0, t))
    assert passing.contacts == 0 and passing.clearance_m > 0.05
    assert passing.arrival_s == 20.0 and passing.stops == 0
    standing = judge(episode(scene, np.full_like(t, 2.2), t))  # in the passage the person crosses
    assert standing.clearance_m == 0.0
    draw_moving_figure(episode(scene, 0.3 + 3.4 * (t - 10.0) / 20.0, t), tmp_path / "moving.png")
    assert (tmp_path / "moving.png").stat().st_size > 10_000


def test_every_family_writes_a_scene_with_something_moving(tmp_path: Path) -> None:
    for family in FAMILIES:
        problem = load_scenario(write_scene(family, 1, tmp_path))
        assert problem.is_dynamic, family


def test_the_car_family_is_the_car_judged_by_its_slots_tolerance(tmp_path: Path) -> None:
    config = episode_config("parking", 2, tmp_path, domain_id=1)
    problem = load_scenario(config.scenario_path)
    assert config.robot_model == "paper_car" and problem.is_dynamic
    parameters = dict(config.planner_parameters)
    assert parameters["goal_position_tolerance_m"] == problem.goal.position_tolerance_m == config.goal_position_tolerance_m
    assert parameters["goal_heading_tolerance_rad"] == problem.goal.heading_tolerance_rad
    crossing = episode_config("crossing", 2, tmp_path, domain_id=1)
    assert crossing.robot_model == "burger" and crossing.goal_position_tolerance_m == 0.05
