"""Parameters of the planner node: one typed frozen config whose fields are the parameter table.

Every `NodeConfig` field declared with `_param` is a ROS parameter: its default, description, range
and read-only flag are written once, there. `SPECS` is read from those fields; the node declares
each with a ROS `ParameterDescriptor` built from it (`bomp_ros.ros.conversions.descriptor`), and
`config_from_values` checks the same ranges plus the cross-field rules a descriptor cannot express
(a footprint that parses and is convex, a known robot model, positive limits for an explicit
footprint). The node runs it on start and on every parameter change, so both paths reject the same
things. `ExecutionConfig` is the part the supervisor uses, with the same defaults.

ROS-free.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, Mapping

import yaml

from bomp_core.geometry.gridmap import GridConversion
from bomp_core.geometry.polygons import PolygonError, convex_polygon, simple_polygon
from bomp_core.model.vehicles import PRESETS, UnicycleModel, VehicleModel, preset
from bomp_core.planner import ConfigError as PlannerConfigError
from bomp_core.planner import PlannerConfig, config_from_mapping

CUSTOM_UNICYCLE = "unicycle"
ROBOT_MODELS = tuple(sorted(PRESETS)) + (CUSTOM_UNICYCLE,)
_SPEC = "bomp_ros.param"  # the metadata key of a field that is a parameter


class ConfigError(ValueError):
    """A parameter set the node cannot run with; the message names the parameter."""


@dataclass(frozen=True)
class ParamSpec:
    name: str
    default: bool | int | float | str
    description: str
    min_value: float | None = None
    max_value: float | None = None
    read_only: bool = False


@dataclass(frozen=True)
class _Info:
    description: str
    min_value: float | None
    max_value: float | None
    read_only: bool


def parameter(default: bool | int | float | str, description: str, min_value: float | None = None,
              max_value: float | None = None, read_only: bool = False) -> Any:
    """A config field that is a ROS parameter (of this node's or another's: the same table form,
    `specs_of`); its default's type is the parameter's type."""
    return field(default=default, metadata={_SPEC: _Info(description, min_value, max_value, read_only)})


_param = parameter


def specs_of(config_class: type) -> tuple[ParamSpec, ...]:
    """The parameter table of a config dataclass: one spec per `parameter` field."""
    return tuple(ParamSpec(f.name, f.default, info.description, info.min_value, info.max_value, info.read_only)
                 for f in fields(config_class) if (info := f.metadata.get(_SPEC)) is not None)


def checked_values(specs: Mapping[str, ParamSpec], values: Mapping[str, Any]) -> dict[str, Any]:
    """values by name, each checked against its spec (type and range); an unknown name is refused."""
    unknown = set(values) - set(specs)
    if unknown:
        raise ConfigError(f"unknown parameters: {sorted(unknown)}")
    return {name: _checked(specs[name], value) for name, value in values.items()}


@dataclass(frozen=True)
class NodeConfig:
    frame_id: str = _param("odom", "Planning frame: goals, odometry and obstacles must be stamped in it "
                           "(REP 105; tf2 is not used, other frames are rejected).", read_only=True)
    base_frame_id: str = _param("base_footprint", "Robot body frame, written into TwistStamped cmd_vel "
                                "headers and expected as odometry child_frame_id (warned once if different).",
                                read_only=True)
    robot_model: str = _param("burger", f"Vehicle preset or '{CUSTOM_UNICYCLE}' for an explicit footprint; "
                              f"one of: {', '.join(ROBOT_MODELS)}.")
    footprint: str = _param("", "Body-frame footprint polygon (REP 103, metres) as a Nav2-style string "
                            "'[[x, y], [x, y], ...]', convex; empty keeps the preset's.")
    v_max_mps: float = _param(0.0, "Speed limit |v| in m/s; 0 uses the preset's.", 0.0, 20.0)
    omega_max_radps: float = _param(0.0, "Yaw-rate limit |omega| in rad/s (unicycle); 0 uses the preset's.",
                                    0.0, 20.0)
    control_rate_hz: float = _param(20.0, "Rate of cmd_vel publication and drift checks.", 1.0, 200.0,
                                    read_only=True)
    cmd_vel_stamped: bool = _param(True, "Publish geometry_msgs/TwistStamped (TurtleBot3 on Jazzy); "
                                   "false publishes plain Twist.", read_only=True)
    goal_position_tolerance_m: float = _param(0.05, "Goal region radius for the planner and for success.",
                                              0.001, 5.0)
    goal_heading_tolerance_rad: float = _param(0.1, "Goal heading tolerance for the planner and for success.",
                                               0.001, math.pi)
    # The burger's (docs/sim.md, "Drift tolerances"): the largest that keep the footprint's drift
    # within the clearance the safety margin gives (p + h·R < 22.4 mm at δ = 0.2).
    replan_position_tolerance_m: float = _param(0.015, "Replan when odometry is farther than this from the "
                                                "planned position at the same time.", 0.001, 5.0)
    replan_heading_tolerance_rad: float = _param(0.05, "Replan when the heading differs more than this from "
                                                 "the planned heading at the same time.", 0.001, math.pi)
    replan_time_tolerance_s: float = _param(0.1, "Open-loop commands arrive with latency: odometry is compared "
                                            "with the plan over the last this many seconds and the closest "
                                            "match counts.", 0.0, 2.0)
    max_replans: int = _param(3, "Planning failures in a row after which the goal fails.", 1, 100)
    odom_timeout_s: float = _param(0.5, "Odometry older than this stops the robot and fails the goal.", 0.01, 60.0)
    obstacle_timeout_s: float = _param(0.0, "Drop obstacles not refreshed within this time; 0 keeps them.",
                                       0.0, 3600.0)
    obstacle_velocity_window_s: float = _param(1.5, "Each obstacle id's velocity is estimated from its polygons "
                                               "stamped within this many seconds (a constant-velocity filter "
                                               "on the polygon's centroid); slower than 0.02 m/s it counts "
                                               "as still.", 0.2, 10.0)
    obstacle_max_speed_mps: float = _param(3.0, "Largest believable obstacle speed: a faster estimate is a jump "
                                           "(a new object under an old id), and its track starts again.",
                                           0.1, 20.0)
    obstacle_prediction_horizon_s: float = _param(5.0, "A moving obstacle is predicted at constant velocity this "
                                                  "far ahead; the plan check ignores its contacts beyond.",
                                                  0.5, 60.0)
    obstacle_deviation_tolerance_m: float = _param(0.1, "A moving obstacle seen farther than this from where it "
                                                   "was predicted renews the prediction, and the plan is "
                                                   "checked (and replanned in motion) against it.", 0.01, 2.0)
    obstacles_transient_local: bool = _param(False, "Subscribe to obstacles with transient-local durability "
                                             "(for latched publishers; then volatile publishers do not match).",
                                             read_only=True)
    # About 2 cm of clearance for a TurtleBot3, the order of the replan tolerance, so odometry that
    # drifted within tolerance rarely places the robot inside an obstacle when it replans.
    safety_margin: float = _param(0.2, "Planner MJ safety margin delta (dimensionless, see bomp_core).", 0.0, 0.99)
    beta: float = _param(0.5, "Objective weight: beta t_f + (1 - beta) integral of v^2.", 0.0, 1.0)
    max_goal_distance_m: float = _param(10.0, "Goals farther than this from the robot are rejected.", 0.01, 1000.0)
    status_rate_hz: float = _param(2.0, "Rate of bomp/status publication (also published on every change).",
                                   0.1, 50.0, read_only=True)
    stop_publish_s: float = _param(1.0, "After stopping (idle, succeeded, failed) zero velocity is published "
                                   "for this long, then cmd_vel goes quiet so other sources (teleop) can drive.",
                                   0.0, 60.0)
    planning_timeout_s: float = _param(10.0, "Time budget of one planner call in seconds of the node clock (sim time under "
                                       "use_sim_time); 0 = none. When it "
                                       "runs out the planner returns its validated stage-1 trajectory (status "
                                       "partial, executed) or fails (retried, then the goal fails after "
                                       "max_replans).", 0.0, 600.0)
    # On by default: the robot moves within the search's time (0.1–0.2 s) instead of the
    # optimiser's (0.5–0.8 s); when it arrives then depends on the search's path, earlier or later
    # (docs/decisions.md, "Quick start").
    quick_start: bool = _param(True, "From rest, drive the search's path (validated, not optimised) as soon as "
                               "it is found, and let the optimised plan, computed meanwhile from its rest, "
                               "take over in motion; false waits for the optimised plan.")
    prebuild_nlps: bool = _param(True, "Build the planner's NLPs for the robot at start, on the planning thread "
                                 "(seconds), so that goals are planned without building them; a goal sent "
                                 "meanwhile waits for it.", read_only=True)
    nlp_cache_dir: str = _param("", "Directory of the on-disk cache of built NLPs, so that a restart loads "
                                "them instead of building them (about 3x faster); \"\" = $BOMP_NLP_CACHE_DIR, "
                                "else ~/.cache/bomp/nlp (shared with the bomp CLI); \"none\" = no disk cache.",
                                read_only=True)
    planner_config: str = _param("", "The planner's settings as a YAML mapping, the same keys as a scenario file's "
                                 "'planner:' section (bomp_core.PlannerConfig, e.g. '{stage2: {slots: 3}}'); "
                                 "\"\" = the defaults. The time budget is planning_timeout_s.", read_only=True)
    plan_library: str = _param("", "Plan library file (SQLite, shared with `bomp plan --library`): a goal from rest "
                               "starts from the closest solved plan of the same scene, and optima planned from rest "
                               "are kept; \"\" = off; \"default\" = $BOMP_PLAN_LIBRARY, else "
                               "~/.cache/bomp/plans.sqlite.", read_only=True)
    map_occupied_threshold: int = _param(65, "Map cells with occupancy >= this (0..100) are obstacles.", 1, 100)
    map_include_unknown: bool = _param(False, "Treat unknown map cells (-1) as obstacles too.")
    map_simplify_m: float = _param(0.03, "Map outline simplification tolerance in metres; the simplified "
                                   "outline is grown by the same amount, so it still covers every occupied "
                                   "cell.", 0.0, 1.0)
    map_inflation_m: float = _param(0.0, "Extra margin in metres grown around the map's obstacles.", 0.0, 1.0)
    localization_pose_topic: str = _param("", "geometry_msgs/PoseWithCovarianceStamped topic of the robot's pose in "
                                          "frame_id from a localiser (e.g. amcl_pose, with frame_id map); odometry is "
                                          "then in odom_frame_id, map -> odom is composed from both at the pose's "
                                          "stamp, goals and obstacles may be in either frame, and a correction beyond "
                                          "the replan tolerances replans. Empty: everything in frame_id.",
                                          read_only=True)
    odom_frame_id: str = _param("odom", "Odometry's frame when localization_pose_topic is set (REP 105).",
                                read_only=True)
    # Built from the fields above by config_from_values; not parameters.
    vehicle: VehicleModel | None = None
    planner: PlannerConfig = field(default_factory=PlannerConfig)

    @property
    def control_period_s(self) -> float:
        return 1.0 / self.control_rate_hz

    @property
    def grid_conversion(self) -> GridConversion:
        """How `map` messages become convex obstacles (bomp_core.geometry.gridmap)."""
        return GridConversion(occupied_threshold=self.map_occupied_threshold,
                              include_unknown=self.map_include_unknown, simplify_m=self.map_simplify_m,
                              inflation_m=self.map_inflation_m)


SPECS: tuple[ParamSpec, ...] = specs_of(NodeConfig)

SPEC_BY_NAME: dict[str, ParamSpec] = {s.name: s for s in SPECS}
_DEFAULT = NodeConfig()


@dataclass(frozen=True)
class ExecutionConfig:
    """What the supervisor uses of the node config (`execution_config`); unset fields take the
    node's defaults."""

    vehicle: VehicleModel
    control_period_s: float = _DEFAULT.control_period_s
    goal_position_tolerance_m: float = _DEFAULT.goal_position_tolerance_m
    goal_heading_tolerance_rad: float = _DEFAULT.goal_heading_tolerance_rad
    replan_position_tolerance_m: float = _DEFAULT.replan_position_tolerance_m
    replan_heading_tolerance_rad: float = _DEFAULT.replan_heading_tolerance_rad
    replan_time_tolerance_s: float = _DEFAULT.replan_time_tolerance_s
    max_replans: int = _DEFAULT.max_replans
    odom_timeout_s: float = _DEFAULT.odom_timeout_s
    safety_margin: float = _DEFAULT.safety_margin
    beta: float = _DEFAULT.beta
    max_goal_distance_m: float = _DEFAULT.max_goal_distance_m
    stop_publish_s: float = _DEFAULT.stop_publish_s
    quick_start: bool = _DEFAULT.quick_start


def execution_config(cfg: NodeConfig) -> ExecutionConfig:
    """Every ExecutionConfig field, read from the NodeConfig attribute of the same name (so the
    two cannot drift apart)."""
    return ExecutionConfig(**{f.name: getattr(cfg, f.name) for f in fields(ExecutionConfig)})


def defaults() -> dict[str, Any]:
    return {s.name: s.default for s in SPECS}


def config_from_values(values: Mapping[str, Any]) -> NodeConfig:
    """Validate parameter values (missing names take their defaults) and build the config."""
    checked = checked_values(SPEC_BY_NAME, defaults() | dict(values))
    for name in ("frame_id", "base_frame_id", "odom_frame_id"):
        if not checked[name] or checked[name].startswith("/"):
            raise ConfigError(f"{name}: must be a non-empty frame name without a leading '/' (REP 105), "
                              f"got {checked[name]!r}")
    if checked["localization_pose_topic"] and checked["odom_frame_id"] == checked["frame_id"]:
        raise ConfigError(f"odom_frame_id: must differ from frame_id ({checked['frame_id']!r}) when "
                          "localization_pose_topic is set (odometry in odom, the plan in map)")
    vehicle = build_vehicle(checked["robot_model"], checked["footprint"], checked["v_max_mps"],
                            checked["omega_max_radps"])
    return NodeConfig(**checked, vehicle=vehicle, planner=parse_planner_config(checked["planner_config"]))


def parse_planner_config(text: str) -> PlannerConfig:
    """The planner_config parameter: a YAML mapping read as a scenario's `planner:` section."""
    try:
        data = yaml.safe_load(text) if text.strip() else None
    except yaml.YAMLError as exc:
        raise ConfigError(f"planner_config: not YAML ({exc})") from None
    try:
        return config_from_mapping(data, "planner_config")
    except PlannerConfigError as exc:
        raise ConfigError(str(exc)) from None


def _checked(spec: ParamSpec, value: Any) -> Any:
    kind = type(spec.default)
    # Strict like rclpy: an integer for a double parameter is refused there too, so a YAML file
    # with "1" for 1.0 fails here (in tests) rather than on a robot.
    if type(value) is not kind:
        raise ConfigError(f"{spec.name}: expected {kind.__name__}, got {type(value).__name__} {value!r}")
    if kind in (int, float):
        if not math.isfinite(value):
            raise ConfigError(f"{spec.name}: must be finite, got {value}")
        if spec.min_value is not None and not spec.min_value <= value <= spec.max_value:
            raise ConfigError(f"{spec.name}: {value} outside [{spec.min_value}, {spec.max_value}]")
    return value


def parse_footprint(text: str) -> tuple[tuple[float, float], ...] | None:
    """'[[x, y], ...]' → CCW convex vertices; '' or '[]' → None (keep the preset's)."""
    if not text.strip():
        return None
    try:
        points = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"footprint: not a list of [x, y] pairs ({exc})") from None
    if points == []:
        return None
    try:
        # Ordered like a Nav2 footprint: a self-intersecting order is refused, not re-ordered.
        ccw = convex_polygon(simple_polygon(points, "footprint"), "footprint")
    except PolygonError as exc:
        raise ConfigError(str(exc)) from None
    return tuple((float(x), float(y)) for x, y in ccw)


def build_vehicle(model: str, footprint: str, v_max_mps: float, omega_max_radps: float) -> VehicleModel:
    """The planner's vehicle: a preset with optional footprint and limit overrides, or an explicit unicycle."""
    if model not in ROBOT_MODELS:
        raise ConfigError(f"robot_model: unknown {model!r}; known: {', '.join(ROBOT_MODELS)}")
    polygon = parse_footprint(footprint)
    try:
        if model == CUSTOM_UNICYCLE:
            if polygon is None or v_max_mps <= 0 or omega_max_radps <= 0:
                raise ConfigError(f"robot_model '{CUSTOM_UNICYCLE}' needs footprint, v_max_mps > 0 and "
                                  "omega_max_radps > 0")
            return UnicycleModel(footprint=polygon, v_max_mps=v_max_mps, omega_max_radps=omega_max_radps,
                                 name=CUSTOM_UNICYCLE)
        vehicle = preset(model)
        overrides: dict[str, Any] = {"footprint": polygon} if polygon is not None else {}
        if v_max_mps > 0:
            overrides["v_max_mps"] = v_max_mps
        if omega_max_radps > 0:
            if vehicle.is_car:
                raise ConfigError(f"omega_max_radps: {model} is a {vehicle.kind}; its yaw rate follows from "
                                  "speed and steering, leave omega_max_radps at 0")
            overrides["omega_max_radps"] = omega_max_radps
        return vehicle.with_limits(**overrides) if overrides else vehicle
    except ConfigError:
        raise
    except ValueError as exc:
        raise ConfigError(f"robot_model {model!r}: {exc}") from None
