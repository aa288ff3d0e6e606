"""BOMP's peers on the same OCP, for `bomp bench`: AC, MJAC, OBCA (15 and 30 nodes), circles.

    method = make_method("obca15")
    result = method.plan(problem)  # a bomp_core.planner.PlanResult, validated like BOMP's
"""

from __future__ import annotations

import dataclasses

from bomp_core.collision.peers import (
    AC_RATIO,
    AreaCriterion,
    Circles,
    Obca,
    VehicleGeometry,
    disc_cover,
    metric_margin_m,
    obca_dual_seed,
    obca_terms,
    triangle_fan_ratio,
)
from bomp_core.bench.methods.runner import (
    AcMethod,
    BompMethod,
    CollocationMethod,
    Method,
    MethodConfig,
    MjacMethod,
    SingleStageMethod,
    line_guess,
)
from bomp_core.ocp.nlp_store import NlpStore
from bomp_core.planner import PlannerConfig

METHOD_NAMES = ("bomp", "mjac", "ac", "obca15", "obca30", "circles")
_ALIASES = {"obca": ("obca15", "obca30")}


def expand_method_names(spec: str) -> tuple[str, ...]:
    """"bomp,mjac,obca" → ("bomp", "mjac", "obca15", "obca30"); unknown names raise ValueError."""
    names: list[str] = []
    for raw in spec.split(","):
        name = raw.strip().lower()
        if not name:
            continue
        for n in _ALIASES.get(name, (name,)):
            if n not in METHOD_NAMES:
                raise ValueError(f"unknown method {raw!r}; known: {', '.join(METHOD_NAMES + tuple(_ALIASES))}")
            if n not in names:
                names.append(n)
    return tuple(names)


def make_method(name: str, config: MethodConfig | None = None, planner_config: PlannerConfig | None = None,
                store: NlpStore | None = None) -> Method:
    """A fresh method (with its own NLP cache, also on disk with a store) by bench name. BOMP and
    MJAC's stage 1 get the straight-line guess whatever the planner's default, so that every
    method starts from the same τ₀ (line_guess)."""
    planner_config = dataclasses.replace(planner_config or PlannerConfig(), initial_guess="line")
    if name == "bomp":
        return BompMethod(planner_config, store)
    if name == "mjac":
        return MjacMethod(config, planner_config, store)
    if name == "ac":
        return AcMethod(config, store)
    if name in ("obca15", "obca30"):
        return SingleStageMethod(name, Obca(), int(name[4:]), config, store)
    if name == "circles":
        cfg = config or MethodConfig()
        return SingleStageMethod(name, Circles(), cfg.final_nodes, config, store)
    raise ValueError(f"unknown method {name!r}; known: {', '.join(METHOD_NAMES)}")


__all__ = [
    "AC_RATIO", "METHOD_NAMES", "AcMethod", "AreaCriterion", "BompMethod", "Circles", "CollocationMethod", "Method",
    "MethodConfig", "MjacMethod", "Obca", "SingleStageMethod", "VehicleGeometry", "disc_cover", "expand_method_names",
    "line_guess", "make_method", "metric_margin_m", "obca_dual_seed", "obca_terms", "triangle_fan_ratio",
]
