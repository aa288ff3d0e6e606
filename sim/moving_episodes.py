"""Episode families among moving obstacles, for the sim (`sim.bench_moving`, `python -m sim.demo
--scenario`, the tests): each a seeded scene of `bomp_core.bench.moving_scenes`, written as a
scenario file the sim node loads, and how an episode went against them.

TurtleBot3 (burger) in a 1.2 m corridor: a person crossing, one walking head-on, two crossing,
overtaking a slow one. The car (`sim.car`): a perpendicular park with a pedestrian crossing the
aisle between car and slot. The scene's t = 0 is the goal's arrival at the sim (`sim.sim_node`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import yaml

from bomp_core.bench import moving_scenes
from bomp_core.bench.moving_scenes import _corridor, _crosser, _walls
from bomp_core.model.problem import PlanningProblem
from bomp_core.model.scenario import load_scenario, scenario_to_dict
from bomp_core.model.vehicles import footprint_array, preset
from sim.episode import EpisodeConfig, EpisodeResult
from sim.moving_obstacles import Clearance, MovingObstacle, clearance

# The sim's own safety margin for the scenes is the node's (its parameter), not the scene's.
SCENE_SAFETY_MARGIN = 0.2


def two_crossing(seed: int) -> PlanningProblem:
    """Two people crossing the corridor through two side passages."""
    rng = np.random.default_rng(seed)
    xs = (rng.uniform(1.2, 1.7), rng.uniform(2.4, 2.9))
    walls = _walls([(x - 0.45, x + 0.45) for x in xs])
    return _corridor(f"corr_two_{seed}", walls, [_crosser(rng, x, 0.35) for x in xs])


@dataclass(frozen=True)
class Family:
    """A family of scenes and the robot that meets them, with the planner parameters it needs."""

    scene: Callable[[int], PlanningProblem]
    robot_model: str = "burger"
    planner_parameters: tuple[tuple[str, object], ...] = ()


# A car's goals are tens of metres away, and at ten times a TurtleBot3's speed a control tick
# late by a loaded machine puts it centimetres off: its drift tolerances are a car's.
CAR_PLANNER_PARAMETERS: tuple[tuple[str, object], ...] = (
    ("max_goal_distance_m", 50.0), ("replan_position_tolerance_m", 0.15), ("replan_heading_tolerance_rad", 0.1))

FAMILIES: dict[str, Family] = {
    "crossing": Family(moving_scenes.corridor_crossing),
    "head_on": Family(moving_scenes.corridor_head_on),
    "two_crossing": Family(two_crossing),
    "overtaking": Family(moving_scenes.corridor_slow_ahead),
    "parking": Family(moving_scenes.parking_pedestrian, "paper_car", CAR_PLANNER_PARAMETERS),
}


def write_scene(family: str, seed: int, out_dir: Path) -> Path:
    """The scene as a scenario file in out_dir."""
    if family not in FAMILIES:
        raise ValueError(f"unknown family {family!r}; known: {', '.join(FAMILIES)}")
    problem = FAMILIES[family].scene(seed)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"{problem.name}.yaml"
    data = scenario_to_dict(problem)
    data["safety_margin"] = SCENE_SAFETY_MARGIN
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def episode_config(family: str, seed: int, out_dir: Path, **fields: object) -> EpisodeConfig:
    """An episode of the family's scene for its robot (fields: the rest of `EpisodeConfig`)."""
    scene = write_scene(family, seed, out_dir)
    kind = FAMILIES[family]
    parameters = dict(EpisodeConfig.planner_parameters) | dict(kind.planner_parameters)
    bar = {}
    if preset(kind.robot_model).is_car:  # a car parks within its slot's tolerance, and is judged by it
        goal = load_scenario(scene).goal
        bar = {"goal_position_tolerance_m": goal.position_tolerance_m,
               "goal_heading_tolerance_rad": goal.heading_tolerance_rad}
    return EpisodeConfig(scenario_path=scene, robot_model=kind.robot_model,
                         planner_parameters=tuple((parameters | bar).items()), **(bar | fields))


def movers(problem: PlanningProblem, start_s: float) -> list[MovingObstacle]:
    """The scene's moving obstacles, their t = 0 at sim time start_s."""
    return [MovingObstacle(j + 1, np.asarray(problem.obstacles[j]), problem.motion(j), start_s)
            for j in problem.moving_indices]


@dataclass(frozen=True)
class MovingOutcome:
    reached: bool
    contacts: int
    clearance_m: float  # to the moving obstacles, at the same instants, on the ground truth
    stops: int  # stops to plan from rest after the goal
    arrival_s: float  # from the goal to its end (succeeded), sim seconds; nan when not reached


def judge(result: EpisodeResult) -> MovingOutcome:
    problem = load_scenario(result.config.scenario_path)
    foot = footprint_array(preset(result.config.robot_model))
    truth = result.truth[result.truth[:, 0] >= result.goal_sent_s][:, :4]
    near: Clearance = clearance(truth, foot, movers(problem, result.goal_sent_s), every=5)
    cfg = result.config
    reached = (result.final_state == "succeeded" and result.position_error_m <= cfg.goal_position_tolerance_m
               and result.heading_error_rad <= cfg.goal_heading_tolerance_rad)
    arrival = result.finished_s - result.goal_sent_s if reached else math.nan
    return MovingOutcome(reached, result.contacts, near.min_m, len(result.stops), arrival)
