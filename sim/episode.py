"""What an end-to-end episode is asked to do and what it recorded: ROS-free values only.

`sim.episode_runner.run_episode` fills an `EpisodeResult` from the topics of the sim and the planner;
the demo's figures and the end-to-end tests read it without touching ROS. Times are sim seconds
(/clock) unless the name says wall. Frames: the sim's odometry starts at the scenario start, so
`odom` (the planning frame, in which the goal is given) coincides with the ground-truth frame
`map` at t = 0, and errors against the ground truth are taken directly between goal and truth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from bomp_core.geometry.polygons import wrap_angle
from bomp_core.model.problem import Pose
from bomp_core.model.scenario import SCENARIO_DIR
from bomp_ros.decisions.transitions import Phase
from bomp_ros.status import State
from sim.odometry import OdometryErrors

TB3_EXPERIMENT = SCENARIO_DIR / "tb3_experiment.yaml"
# The burger scene's gaps are 0.27-0.30 m, narrower than the waffle_pi (0.31 m wide), and the
# planner finds no path for it there. Scaled by the robots' width ratio (0.31 / 0.18 = 1.72,
# rounded up) the scene poses the waffle_pi the same threading problem.
WAFFLE_PI_SCENE_SCALE = 1.75
# Small but seeded, so a run shows odometry drifting from the truth and still arrives: the
# odometry believes a 2 % larger wheel and a 0.5 % wider axle, and its heading walks
# 0.003 rad/√m. The planner cannot see this drift, so it ends up in the final ground-truth error
# (about 1-2 cm and a few hundredths of a radian, on top of the node's own goal tolerance).
DEMO_ODOMETRY_ERRORS = OdometryErrors(wheel_radius_error_m=0.00066, wheel_separation_error_m=0.0008,
                                      heading_random_walk_rad_per_sqrt_m=0.003, seed=7)
# The demo's odometry drifts about 2 cm and 0.03 rad from the truth over the experiment's path,
# drift the planner cannot see: a 1 cm replan tolerance makes it show as replans, and goal
# tolerances of 3 cm and 0.05 rad keep the truth within the 5 cm / 0.1 rad bar. A safety margin
# of 0.3 (about 4 cm of clearance instead of 2) leaves room for open-loop drift the node does not
# command: with sim, node, planner and bag recorder in one process, late control ticks turned the
# robot 0.1 rad off its first plan and into a box in two fresh-clone runs at 0.2.
DEMO_PLANNER_PARAMETERS: tuple[tuple[str, object], ...] = (
    ("goal_position_tolerance_m", 0.03), ("goal_heading_tolerance_rad", 0.05), ("replan_position_tolerance_m", 0.01),
    ("safety_margin", 0.3))
# What counts as reaching the goal in an episode, judged on the ground truth.
GOAL_POSITION_TOLERANCE_M = 0.05
GOAL_HEADING_TOLERANCE_RAD = 0.1


@dataclass(frozen=True)
class EpisodeConfig:
    domain_id: int
    scenario_path: Path = TB3_EXPERIMENT
    robot_model: str = "burger"
    goal: Pose | None = None  # None: the scenario's goal
    real_time_factor: float = 4.0  # sim seconds per wall second; 0 = as fast as possible
    odometry_errors: OdometryErrors = OdometryErrors()
    sim_time_limit_s: float = 120.0  # from the goal to succeeded/failed
    wall_time_limit_s: float = 120.0
    settle_s: float = 1.5  # sim seconds recorded after the end, so the final pose is at rest
    # Extra bomp_planner parameters. The node judges arrival by odometry, which drifts from the
    # ground truth the episode is judged by; a 3 cm goal tolerance leaves room for that drift
    # inside the 5 cm ground-truth bound.
    planner_parameters: tuple[tuple[str, object], ...] = (("goal_position_tolerance_m", 0.03),)
    # Record the episode's topics as a ROS 2 bag in this new directory (sim.recorder); None: no bag.
    bag_path: Path | None = None
    # The planner sees the sim's lidar through scan_obstacles instead of the scenario's polygons.
    lidar_only: bool = False
    # Scenario obstacles (indices) drawn into a `map` for the planner and scan_obstacles; None: no map.
    map_obstacles: tuple[int, ...] | None = None
    lidar_seed: int = 0
    # What counts as reaching the goal, on ground truth (a car parks within its slot's tolerance).
    goal_position_tolerance_m: float = GOAL_POSITION_TOLERANCE_M
    goal_heading_tolerance_rad: float = GOAL_HEADING_TOLERANCE_RAD


@dataclass(frozen=True)
class PlanEvent:
    """A plan the node accepted: when (sim s), why, and how long the planner call took (wall s)."""

    stamp_s: float
    cause: str
    compute_s: float


@dataclass(frozen=True)
class StatusChange:
    """A new state or replan count on bomp/status, with the odometry-vs-plan error the node saw."""

    stamp_s: float
    state: str
    reason: str
    replan_count: int
    position_error_m: float = math.nan
    heading_error_rad: float = math.nan
    phase: str = ""  # bomp/status's phase (`bomp_ros.decisions.transitions.Phase`)


@dataclass(frozen=True, eq=False)
class PlanPath:
    """A published plan: rows (t, x, y, θ), t the sim time each pose is due."""

    poses: np.ndarray


@dataclass(frozen=True, eq=False)
class EpisodeResult:
    config: EpisodeConfig
    start: Pose
    goal: Pose
    final_state: str  # succeeded | failed | the last state seen when a limit was hit
    reason: str
    timed_out: str  # "" or which limit ended the episode
    goal_sent_s: float
    finished_s: float  # first terminal status (or when the limit hit)
    wall_s: float
    contacts: int
    replan_count: int
    plan_events: tuple[PlanEvent, ...]
    plans: tuple[PlanPath, ...]
    status_changes: tuple[StatusChange, ...]
    truth: np.ndarray  # rows (t, x, y, θ, v, ω): ground_truth/odom
    odom: np.ndarray  # rows (t, x, y, θ, v, ω): odom, what the planner sees
    commands: np.ndarray  # rows (t, v, ω): cmd_vel as the planner sent it
    obstacles: tuple[np.ndarray, ...]

    @property
    def final_truth(self) -> np.ndarray:
        return self.truth[-1]

    @property
    def position_error_m(self) -> float:
        x, y = self.final_truth[1:3]
        return math.hypot(x - self.goal.x, y - self.goal.y)

    @property
    def heading_error_rad(self) -> float:
        return abs(float(wrap_angle(self.final_truth[3] - self.goal.theta)))

    @property
    def final_speed_mps(self) -> float:
        return abs(float(self.final_truth[4]))

    @property
    def odometry_drift_m(self) -> float:
        """How far the odometry believes the robot is from where it really is, at the end."""
        row = self.odom[int(np.argmin(np.abs(self.odom[:, 0] - self.final_truth[0])))]
        return float(np.hypot(*(row[1:3] - self.final_truth[1:3])))

    @property
    def odometry_heading_drift_rad(self) -> float:
        """The odometry's heading error against the ground truth at the end."""
        row = self.odom[int(np.argmin(np.abs(self.odom[:, 0] - self.final_truth[0])))]
        return abs(float(wrap_angle(row[3] - self.final_truth[3])))

    @property
    def first_plan_compute_s(self) -> float:
        return self.plan_events[0].compute_s if self.plan_events else math.nan

    @property
    def first_moving_command_s(self) -> float:
        """Sim time of the first moving command (nan if none)."""
        moving = self.commands[(self.commands[:, 1] != 0.0) | (self.commands[:, 2] != 0.0)]
        return float(moving[0, 0]) if len(moving) else math.nan

    @property
    def travel_time_s(self) -> float:
        """Sim time from the first moving command to the end (stops to replan included)."""
        first = self.first_moving_command_s
        return self.finished_s - first if math.isfinite(first) else 0.0

    @property
    def replan_triggers(self) -> tuple[StatusChange, ...]:
        """The moments the node decided to replan (drift, obstacle, goal not reached, retry): it
        left executing for replanning (in motion) or stopping, and counted a replan (asking for
        the optimum of the search's path it drives, with quick start, is none)."""
        changes = self.status_changes
        return tuple(c for prev, c in zip(changes, changes[1:])
                     if prev.state == State.EXECUTING and c.state in (State.REPLANNING, State.STOPPING)
                     and c.replan_count > prev.replan_count)

    @property
    def stops(self) -> tuple[StatusChange, ...]:
        """The replans for which the robot stopped (state stopping)."""
        changes = self.status_changes
        return tuple(c for prev, c in zip(changes, changes[1:])
                     if c.state == State.STOPPING and prev.state != State.STOPPING)

    def at_rest_for_planning(self, change: StatusChange) -> bool:
        """Whether the robot is held at rest in this state: planning a first plan, stopping, or
        replanning after a stop (not while driving on)."""
        return change.state in (State.PLANNING, State.STOPPING) or change.phase == Phase.REPLANNING_AT_REST

    def truth_at(self, stamp_s: float) -> np.ndarray:
        """The ground-truth row nearest to a sim time."""
        return self.truth[int(np.argmin(np.abs(self.truth[:, 0] - stamp_s)))]

    def reached(self, position_tolerance_m: float | None = None, heading_tolerance_rad: float | None = None) -> bool:
        """Succeeded, within tolerance of the goal by ground truth (None: the config's), and never
        touched an obstacle."""
        cfg = self.config
        position_m = cfg.goal_position_tolerance_m if position_tolerance_m is None else position_tolerance_m
        heading_rad = cfg.goal_heading_tolerance_rad if heading_tolerance_rad is None else heading_tolerance_rad
        return (self.final_state == State.SUCCEEDED and self.contacts == 0
                and self.position_error_m <= position_m and self.heading_error_rad <= heading_rad)


def scaled_scenario(source: Path, factor: float, out_path: Path) -> Path:
    """A copy of an obstacle scenario with every position (start, goal, obstacles) times factor."""
    data = yaml.safe_load(Path(source).read_text())
    if data.get("map") is not None:
        raise ValueError(f"{source}: map-based scenarios cannot be scaled here")
    for key in ("start", "goal"):
        data[key]["x"] *= factor
        data[key]["y"] *= factor
    data["obstacles"] = [[[x * factor, y * factor] for x, y in polygon] for polygon in data["obstacles"]]
    data["name"] = f"{data.get('name', Path(source).stem)}_x{factor:g}"
    out_path.write_text(yaml.safe_dump(data, sort_keys=False))
    return out_path


def experiment_scenario(robot_model: str, out_dir: Path) -> Path:
    """The TurtleBot3 experiment for this robot: as bundled for the burger, scaled for the waffle_pi."""
    if robot_model == "burger":
        return TB3_EXPERIMENT
    if robot_model == "waffle_pi":
        out_dir.mkdir(parents=True, exist_ok=True)
        return scaled_scenario(TB3_EXPERIMENT, WAFFLE_PI_SCENE_SCALE, out_dir / "tb3_experiment_waffle_pi.yaml")
    raise ValueError(f"robot_model must be burger or waffle_pi, got {robot_model!r}")


def parameter_override(text: str) -> tuple[str, object]:
    """A bench's `--param NAME=VALUE`: the planner parameter and its YAML value."""
    name, sep, value = text.partition("=")
    if not sep or not name:
        raise SystemExit(f"--param wants NAME=VALUE, got {text!r}")
    return name, yaml.safe_load(value)
