"""Scenario files (YAML) → PlanningProblem, with errors that name the offending field."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from bomp_core.geometry.decompose import obstacle_pieces
from bomp_core.geometry.polygons import PolygonError, convex_polygon
from bomp_core.geometry.gridmap import GridConversion, grid_to_polygons, load_map_yaml
from bomp_core.model.problem import Goal, PlanningProblem, Pose, Start, endpoint_collision
from bomp_core.model.vehicles import BicycleModel, UnicycleModel, VehicleModel, preset

SCENARIO_DIR = Path(__file__).resolve().parents[1] / "scenarios"  # bomp_core/scenarios

_BICYCLE_LIMITS = ("v_max_mps", "steer_max_rad", "steer_rate_max_radps")
_UNICYCLE_LIMITS = ("v_max_mps", "omega_max_radps")


class ScenarioError(ValueError):
    """A scenario that cannot be planned; the message names the field."""


def load_scenario(path: str | Path) -> PlanningProblem:
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ScenarioError(f"{path}: cannot read scenario ({exc})") from None
    try:
        return parse_scenario(data, default_name=path.stem, base_dir=path.parent)
    except ScenarioError as exc:
        raise ScenarioError(f"{path}: {exc}") from None


def parse_scenario(data: Any, default_name: str = "scenario", base_dir: Path | None = None) -> PlanningProblem:
    if not isinstance(data, dict):
        raise ScenarioError("scenario must be a mapping")
    vehicle = _vehicle(data.get("vehicle"), data.get("limits"))
    start = _start(_mapping(data, "start"))
    goal = _goal(_mapping(data, "goal"))
    raw_obstacles = data.get("obstacles") or []
    if not isinstance(raw_obstacles, list):
        raise ScenarioError("obstacles: must be a list of polygons")
    obstacles = []
    for i, poly in enumerate(raw_obstacles):
        try:
            obstacles.extend(obstacle_pieces(poly, f"obstacles[{i}]"))
        except PolygonError as exc:
            raise ScenarioError(str(exc)) from None
    if data.get("map") is not None:
        obstacles.extend(_map_obstacles(data, base_dir or Path.cwd()))
    margin = _number(data, "safety_margin", 0.05)
    beta = _number(data, "beta", 0.5)
    try:
        problem = PlanningProblem(
            vehicle, start, goal, tuple(obstacles), margin, beta, str(data.get("name", default_name))
        )
    except ValueError as exc:
        raise ScenarioError(str(exc)) from None
    blocked = endpoint_collision(problem)
    if blocked:
        raise ScenarioError(f"{blocked.end}: {blocked}")
    return problem


def _map_obstacles(data: dict, base_dir: Path) -> list[np.ndarray]:
    """Convex pieces of an occupancy map in the map_server format (path relative to the scenario)."""
    path = base_dir / str(data["map"])
    options = data.get("map_conversion") or {}
    if not isinstance(options, dict):
        raise ScenarioError("map_conversion: must be a mapping")
    try:
        conv = GridConversion(**options)
    except TypeError as exc:
        raise ScenarioError(f"map_conversion: {exc}") from None
    try:
        return grid_to_polygons(load_map_yaml(path), conv)
    except (OSError, ValueError, yaml.YAMLError) as exc:
        raise ScenarioError(f"map: cannot use {path} ({exc})") from None


def _mapping(data: dict, key: str) -> dict:
    value = data.get(key)
    if not isinstance(value, dict):
        raise ScenarioError(f"{key}: missing or not a mapping")
    return value


def _number(data: dict, key: str, default: float | None = None, where: str = "", finite: bool = True) -> float:
    label = f"{where}.{key}" if where else key
    if key not in data or data[key] is None:
        if default is None:
            raise ScenarioError(f"{label}: missing")
        return default
    value = data[key]
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f"{label}: must be a number, got {value!r}")
    if math.isnan(value) or (finite and not math.isfinite(value)):
        raise ScenarioError(f"{label}: must be finite, got {value}")
    return float(value)


def _pose(data: dict, where: str) -> Pose:
    return Pose(_number(data, "x", where=where), _number(data, "y", where=where), _number(data, "theta", where=where))


def _start(data: dict) -> Start:
    steer = _number(data, "steer", where="start") if "steer" in data else None
    return Start(_pose(data, "start"), steer)


def _goal(data: dict) -> Goal:
    pos_tol = _number(data, "position_tolerance_m", 0.1, "goal")
    head_tol = _number(data, "heading_tolerance_rad", 0.17, "goal")
    if pos_tol <= 0 or head_tol <= 0:
        raise ScenarioError("goal: tolerances must be positive")
    return Goal(_pose(data, "goal"), pos_tol, head_tol)


def _vehicle(spec: Any, limits: Any) -> VehicleModel:
    if not isinstance(spec, dict):
        raise ScenarioError("vehicle: missing or not a mapping")
    model = spec.get("model")
    if model not in ("bicycle", "unicycle"):
        raise ScenarioError(f"vehicle.model: unknown model {model!r} (bicycle or unicycle)")
    limits = limits or {}
    if not isinstance(limits, dict):
        raise ScenarioError("limits: must be a mapping")
    names = _BICYCLE_LIMITS if model == "bicycle" else _UNICYCLE_LIMITS
    unknown = set(limits) - set(names)
    if unknown:
        raise ScenarioError(f"limits: unknown keys {sorted(unknown)} for a {model} (known: {list(names)})")
    overrides = {k: _number(limits, k, where="limits") for k in names if k in limits}
    try:
        if "preset" in spec:
            base = preset(str(spec["preset"]))
            if base.kind != model:
                raise ScenarioError(f"vehicle.preset: {spec['preset']!r} is a {base.kind}, not a {model}")
            return base.with_limits(**overrides)
        footprint = spec.get("footprint")
        if footprint is None:
            raise ScenarioError("vehicle: give either preset or footprint")
        try:
            convex_polygon(footprint, "vehicle.footprint")
        except PolygonError as exc:
            raise ScenarioError(str(exc)) from None
        missing = [k for k in names if k not in overrides]
        if missing:
            raise ScenarioError(f"limits: missing {missing} for an explicit {model} footprint")
        name = str(spec.get("name", model))
        if model == "bicycle":
            wheelbase = _number(spec, "wheelbase_m", where="vehicle")
            return BicycleModel(wheelbase_m=wheelbase, footprint=footprint, name=name, **overrides)
        wheel_keys = ("wheel_radius_m", "wheel_separation_m", "wheel_speed_max_radps", "wheel_accel_max_radps2")
        extra = {k: _number(spec, k, where="vehicle", finite=False) for k in wheel_keys if k in spec}
        return UnicycleModel(footprint=footprint, name=name, **overrides, **extra)
    except ValueError as exc:
        if isinstance(exc, ScenarioError):
            raise
        raise ScenarioError(f"vehicle: {exc}") from None


def scenario_to_dict(problem: PlanningProblem) -> dict[str, Any]:
    """The inverse of parse_scenario, for writing generated scenes."""
    v = problem.vehicle
    vehicle: dict[str, Any] = {"model": v.kind.value, "name": v.name, "footprint": [list(p) for p in v.footprint]}
    if v.is_car:
        vehicle["wheelbase_m"] = v.wheelbase_m
        limits = {k: getattr(v, k) for k in _BICYCLE_LIMITS}
    else:
        vehicle.update(wheel_radius_m=v.wheel_radius_m, wheel_separation_m=v.wheel_separation_m,
                       wheel_speed_max_radps=v.wheel_speed_max_radps, wheel_accel_max_radps2=v.wheel_accel_max_radps2)
        limits = {k: getattr(v, k) for k in _UNICYCLE_LIMITS}
    s, g = problem.start.pose, problem.goal
    start = {"x": s.x, "y": s.y, "theta": s.theta}
    if problem.start.steer_rad is not None:
        start["steer"] = problem.start.steer_rad
    return {
        "name": problem.name,
        "vehicle": vehicle,
        "limits": limits,
        "start": start,
        "goal": {"x": g.pose.x, "y": g.pose.y, "theta": g.pose.theta,
                 "position_tolerance_m": g.position_tolerance_m, "heading_tolerance_rad": g.heading_tolerance_rad},
        "obstacles": [np.round(o, 6).tolist() for o in problem.obstacles],
        "safety_margin": problem.safety_margin,
        "beta": problem.beta,
    }


def bundled_scenarios(prefix: str = "") -> list[Path]:
    return sorted(p for p in SCENARIO_DIR.glob(f"{prefix}*.yaml"))
