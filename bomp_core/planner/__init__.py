"""The BOMP planner: `BompPlanner(PlannerConfig(...)).plan(problem)` → `PlanResult`.

config (what is asked), result (what is answered), guesses (τ₀), stage1 and stage2 (the two
stages of Algorithm 1), context (what the stages of one plan share), escape (out of contact first),
core (the orchestration).
"""

from bomp_core.planner.config import (
    DEFAULT_IPOPT, ConfigError, ConstraintConfig, HpMeshConfig, InitialGuess, MeshChoice, MovingConfig, PlannerConfig,
    Stage1Config, Stage2Config, config_from_mapping,
)
from bomp_core.planner.core import BompPlanner
from bomp_core.planner.result import PlanResult, PlanStatus, StageKind, StageStats

__all__ = [
    "DEFAULT_IPOPT", "BompPlanner", "ConfigError", "ConstraintConfig", "HpMeshConfig", "InitialGuess", "MeshChoice",
    "MovingConfig", "PlannerConfig", "PlanResult", "PlanStatus", "Stage1Config", "Stage2Config", "StageKind",
    "StageStats", "config_from_mapping",
]
