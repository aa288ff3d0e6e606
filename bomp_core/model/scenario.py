"""Scenario files (YAML) → PlanningProblem, with errors that name the offending field."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from bomp_core.geometry.decompose import obstacle_pieces
from bomp_core.geometry.motion import STATIC, ConstantVelocity, ObstacleMotion, PoseTrack
from bomp_core.geometry.polygons import PolygonError, convex_polygon
from bomp_core.geometry.gridmap import GridConversion, grid_to_polygons, load_map_yaml
from bomp_core.model.problem import Goal, PlanningProblem, Pose, Start, endpoint_collision
from bomp_core.model.tpcap import tpcap_mapping
from bomp_core.model.vehicles import BicycleModel, UnicycleModel, VehicleModel, preset

SCENARIO_DIR = Path(__file__).resolve().parents[1] / "scenarios"  # bomp_core/scenarios

_BICYCLE_LIMITS = ("v_max_mps", "steer_max_rad", "steer_rate_max_radps")
_UNICYCLE_LIMITS = ("v_max_mps", "omega_max_radps")
_WHEEL_KEYS = ("wheel_radius_m", "wheel_separation_m", "wheel_speed_max_radps", "wheel_accel_max_radps2")
_TOP_KEYS = ("name", "vehicle", "limits", "start", "goal", "obstacles", "map", "map_conversion", "safety_margin",
             "beta", "planner")  # planner: the planner's settings (bomp_core.planner.config_from_mapping)
_VEHICLE_KEYS = ("model", "preset", "footprint", "name", "wheelbase_m", *_WHEEL_KEYS)
_START_KEYS = ("x", "y", "theta", "steer")
_GOAL_KEYS = ("x", "y", "theta", "position_tolerance_m", "heading_tolerance_rad")
_MOVING_KEYS = ("vertices", "velocity_mps", "poses")
# Coordinates beyond this are no place on Earth, and squares of them overflow.
MAX_COORDINATE_M = 1.0e12


class ScenarioError(ValueError):
    """A scenario that cannot be planned; the message names the field."""


def scenario_mapping(path: str | Path) -> Any:
    """A scenario file's contents: YAML, or a ``.csv`` case of the TPCAP parking benchmark
    (bomp_core.model.tpcap) as the mapping a YAML file would hold."""
    path = Path(path)
    try:
        return tpcap_mapping(path) if path.suffix.lower() == ".csv" else yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise ScenarioError(f"{path}: cannot read scenario ({exc})") from None
    except ValueError as exc:
        raise ScenarioError(f"{path}: not a TPCAP case: {exc}") from None


def load_scenario(path: str | Path) -> PlanningProblem:
    path = Path(path)
    data = scenario_mapping(path)
    try:
        return parse_scenario(data, default_name=path.stem, base_dir=path.parent)
    except ScenarioError as exc:
        raise ScenarioError(f"{path}: {exc}") from None


def parse_scenario(data: Any, default_name: str = "scenario", base_dir: Path | None = None) -> PlanningProblem:
    if not isinstance(data, dict):
        raise ScenarioError("scenario must be a mapping")
    _known(data, _TOP_KEYS, "scenario")
    vehicle = _vehicle(data.get("vehicle"), data.get("limits"))
    start = _start(_mapping(data, "start"))
    goal = _goal(_mapping(data, "goal"))
    raw_obstacles = data.get("obstacles") or []
    if not isinstance(raw_obstacles, list):
        raise ScenarioError("obstacles: must be a list of polygons")
    obstacles: list[np.ndarray] = []
    motions: list[ObstacleMotion] = []
    for i, raw in enumerate(raw_obstacles):
        pieces, motion = _obstacle(raw, f"obstacles[{i}]")
        obstacles.extend(pieces)
        motions.extend([motion] * len(pieces))
    if data.get("map") is not None:
        pieces = _map_obstacles(data, base_dir or Path.cwd())
        obstacles.extend(pieces)
        motions.extend([STATIC] * len(pieces))
    margin = _number(data, "safety_margin", 0.05)
    if not 0.0 <= margin < 1.0:
        raise ScenarioError(f"safety_margin: must lie in [0, 1), got {margin}")
    beta = _number(data, "beta", 0.5)
    if not 0.0 <= beta <= 1.0:
        raise ScenarioError(f"beta: must lie in [0, 1], got {beta}")
    try:
        problem = PlanningProblem(
            vehicle, start, goal, tuple(obstacles), margin, beta, str(data.get("name", default_name)), tuple(motions)
        )
    except ValueError as exc:
        raise ScenarioError(f"scenario: {exc}") from None
    blocked = endpoint_collision(problem)
    if blocked:
        raise ScenarioError(f"{blocked.end}: {blocked}")
    return problem


def _known(data: dict, known: tuple[str, ...], where: str) -> None:
    unknown = sorted(str(k) for k in set(data) - set(known))
    if unknown:
        raise ScenarioError(f"{where}: unknown key(s) {unknown} (known: {list(known)})")


def _obstacle(raw: Any, where: str) -> tuple[list[np.ndarray], ObstacleMotion]:
    """An obstacle as given: a vertex list (static), or a mapping with its vertices at t = 0 and
    velocity_mps [vx, vy], or its vertices at the first of poses [[t, x, y, theta], ...]."""
    motion: ObstacleMotion = STATIC
    vertices = raw
    if isinstance(raw, dict):
        _known(raw, _MOVING_KEYS, where)
        if "vertices" not in raw:
            raise ScenarioError(f"{where}.vertices: missing")
        if "velocity_mps" in raw and "poses" in raw:
            raise ScenarioError(f"{where}: give velocity_mps or poses, not both")
        vertices = raw["vertices"]
        if "velocity_mps" in raw:
            vx, vy = _numbers(raw["velocity_mps"], 2, f"{where}.velocity_mps", bound=1.0e3)
            motion = ConstantVelocity((vx, vy))
        elif "poses" in raw:
            motion = _track(raw["poses"], f"{where}.poses")
        where = f"{where}.vertices"
    _vertex_list(vertices, where)
    try:
        return obstacle_pieces(vertices, where), motion
    except PolygonError as exc:
        raise ScenarioError(str(exc)) from None


def _vertex_list(raw: Any, where: str) -> None:
    if not isinstance(raw, list) or len(raw) < 3:
        raise ScenarioError(f"{where}: must be a list of at least 3 [x, y] vertices, got {_short(raw)}")
    for k, vertex in enumerate(raw):
        _numbers(vertex, 2, f"{where}[{k}]")


def _track(raw: Any, where: str) -> PoseTrack:
    if not isinstance(raw, list) or not raw:
        raise ScenarioError(f"{where}: must be a non-empty list of [t, x, y, theta] rows, got {_short(raw)}")
    rows = [_numbers(row, 4, f"{where}[{k}]") for k, row in enumerate(raw)]
    times = [r[0] for r in rows]
    for k in range(1, len(times)):
        if times[k] <= times[k - 1]:
            raise ScenarioError(f"{where}[{k}]: times must increase strictly ({times[k - 1]} then {times[k]})")
    return PoseTrack(np.array(rows))


def _numbers(raw: Any, n: int, where: str, bound: float = MAX_COORDINATE_M) -> list[float]:
    """A list of n finite real numbers of magnitude at most bound."""
    if not isinstance(raw, (list, tuple)) or len(raw) != n:
        raise ScenarioError(f"{where}: must be a list of {n} numbers, got {_short(raw)}")
    for value in raw:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ScenarioError(f"{where}: must be numbers, got {_short(value)}")
        if not math.isfinite(value) or abs(value) > bound:
            raise ScenarioError(f"{where}: must be finite and within ±{bound:g}, got {value}")
    return [float(v) for v in raw]


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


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
        raise ScenarioError(f"{label}: must be a number, got {_short(value)}")
    if math.isnan(value) or (finite and not math.isfinite(value)):
        raise ScenarioError(f"{label}: must be finite, got {value}")
    return float(value)


def _pose(data: dict, where: str) -> Pose:
    x, y = (_number(data, k, where=where) for k in ("x", "y"))
    for key, value in (("x", x), ("y", y)):
        if abs(value) > MAX_COORDINATE_M:
            raise ScenarioError(f"{where}.{key}: must lie within ±{MAX_COORDINATE_M:g} m, got {value}")
    return Pose(x, y, _number(data, "theta", where=where))


def _start(data: dict) -> Start:
    _known(data, _START_KEYS, "start")
    steer = _number(data, "steer", where="start") if "steer" in data else None
    return Start(_pose(data, "start"), steer)


def _goal(data: dict) -> Goal:
    _known(data, _GOAL_KEYS, "goal")
    pos_tol = _number(data, "position_tolerance_m", 0.1, "goal")
    head_tol = _number(data, "heading_tolerance_rad", 0.17, "goal")
    if pos_tol <= 0 or head_tol <= 0:
        raise ScenarioError("goal: tolerances must be positive")
    return Goal(_pose(data, "goal"), pos_tol, head_tol)


def _vehicle(spec: Any, limits: Any) -> VehicleModel:
    if not isinstance(spec, dict):
        raise ScenarioError("vehicle: missing or not a mapping")
    _known(spec, _VEHICLE_KEYS, "vehicle")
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
        extra = {k: _number(spec, k, where="vehicle", finite=False) for k in _WHEEL_KEYS if k in spec}
        return UnicycleModel(footprint=footprint, name=name, **overrides, **extra)
    except ValueError as exc:
        if isinstance(exc, ScenarioError):
            raise
        raise ScenarioError(f"vehicle: {exc}") from None


def save_scenario(problem: PlanningProblem, path: Path) -> Path:
    """The problem as a scenario YAML file at path (`scenario_to_dict`, numbers as plain floats)."""
    data = json.loads(json.dumps(scenario_to_dict(problem), default=float))
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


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
        "obstacles": [_obstacle_dict(o, problem.motion(j)) for j, o in enumerate(problem.obstacles)],
        "safety_margin": problem.safety_margin,
        "beta": problem.beta,
    }


def _obstacle_dict(vertices: np.ndarray, motion: ObstacleMotion) -> Any:
    polygon = np.round(vertices, 6).tolist()
    if motion.is_static:
        return polygon
    if isinstance(motion, ConstantVelocity):
        return {"vertices": polygon, "velocity_mps": list(motion.velocity_mps)}
    if isinstance(motion, PoseTrack):
        return {"vertices": polygon, "poses": motion.poses.tolist()}
    raise ScenarioError(f"a {type(motion).__name__} motion has no scenario form")


def bundled_scenarios(prefix: str = "") -> list[Path]:
    return sorted(p for p in SCENARIO_DIR.glob(f"{prefix}*.yaml"))
