"""BOMP, bilevel optimal motion planning: a pure Python planner library (no ROS).

    from bomp_core import BompPlanner, load_scenario, write_trajectory

    problem = load_scenario("bomp_core/scenarios/S1C1.yaml")
    result = BompPlanner().plan(problem)
    if result.ok:
        write_trajectory(result, "traj.json")

The names below are the public surface; each is loaded on first use, so that importing one
submodule (e.g. `bomp_core.geometry`) does not pay for CasADi.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

# Public name -> the module that defines it.
_EXPORTS: dict[str, str] = {
    # problems and scenario files
    "Pose": "bomp_core.model.problem",
    "Start": "bomp_core.model.problem",
    "Goal": "bomp_core.model.problem",
    "PlanningProblem": "bomp_core.model.problem",
    "load_scenario": "bomp_core.model.scenario",
    "parse_scenario": "bomp_core.model.scenario",
    "scenario_to_dict": "bomp_core.model.scenario",
    "bundled_scenarios": "bomp_core.model.scenario",
    "ScenarioError": "bomp_core.model.scenario",
    "SCENARIO_DIR": "bomp_core.model.scenario",
    "PolygonError": "bomp_core.geometry.polygons",
    # moving obstacles: one motion per obstacle (PlanningProblem.motions)
    "ObstacleMotion": "bomp_core.geometry.motion",
    "ConstantVelocity": "bomp_core.geometry.motion",
    "PoseTrack": "bomp_core.geometry.motion",
    "STATIC": "bomp_core.geometry.motion",
    # vehicles
    "BicycleModel": "bomp_core.model.vehicles",
    "UnicycleModel": "bomp_core.model.vehicles",
    "VehicleModel": "bomp_core.model.vehicles",
    "VehicleKind": "bomp_core.model.vehicles",
    "PRESETS": "bomp_core.model.vehicles",
    "preset": "bomp_core.model.vehicles",
    "PAPER_CAR": "bomp_core.model.vehicles",
    "BURGER": "bomp_core.model.vehicles",
    "WAFFLE_PI": "bomp_core.model.vehicles",
    # the planner and what it answers
    "BompPlanner": "bomp_core.planner",
    "PlannerConfig": "bomp_core.planner",
    "Stage1Config": "bomp_core.planner",
    "Stage2Config": "bomp_core.planner",
    "HpMeshConfig": "bomp_core.planner",
    "ConstraintConfig": "bomp_core.planner",
    "MovingConfig": "bomp_core.planner",
    "SearchConfig": "bomp_core.search.config",
    "config_from_mapping": "bomp_core.planner",
    "ConfigError": "bomp_core.planner",
    "InitialGuess": "bomp_core.planner",
    "MeshChoice": "bomp_core.planner",
    "PlanResult": "bomp_core.planner",
    "PlanStatus": "bomp_core.planner",
    "StageStats": "bomp_core.planner",
    "Motion": "bomp_core.ocp.rollout",
    "NlpStore": "bomp_core.ocp.nlp_store",
    # the plan library
    "PlanLibrary": "bomp_core.library",
    "plan_with_library": "bomp_core.library",
    # validation and TRAJ.json
    "validate": "bomp_core.validation",
    "ValidationReport": "bomp_core.validation",
    "result_to_dict": "bomp_core.report",
    "write_trajectory": "bomp_core.report",
}

__all__ = ["__version__", *_EXPORTS]

if TYPE_CHECKING:  # what a type checker and a reader see; at run time __getattr__ loads them
    from bomp_core.geometry.motion import STATIC, ConstantVelocity, ObstacleMotion, PoseTrack
    from bomp_core.geometry.polygons import PolygonError
    from bomp_core.model.problem import Goal, PlanningProblem, Pose, Start
    from bomp_core.model.scenario import (SCENARIO_DIR, ScenarioError, bundled_scenarios, load_scenario,
                                          parse_scenario, scenario_to_dict)
    from bomp_core.model.vehicles import (BURGER, PAPER_CAR, PRESETS, WAFFLE_PI, BicycleModel, UnicycleModel,
                                          VehicleKind, VehicleModel, preset)
    from bomp_core.library import PlanLibrary, plan_with_library
    from bomp_core.ocp.nlp_store import NlpStore
    from bomp_core.ocp.rollout import Motion
    from bomp_core.planner import (BompPlanner, ConfigError, ConstraintConfig, HpMeshConfig, InitialGuess,
                                   MeshChoice, MovingConfig, PlannerConfig, PlanResult, PlanStatus, Stage1Config,
                                   Stage2Config, StageStats, config_from_mapping)
    from bomp_core.search.config import SearchConfig
    from bomp_core.report import result_to_dict, write_trajectory
    from bomp_core.validation import ValidationReport, validate


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'bomp_core' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value  # later look-ups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
