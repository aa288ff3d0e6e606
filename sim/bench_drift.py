"""How far an accurately driven plan drifts, as the planner node measures it: the basis of the
replan tolerances (docs/sim.md, "Drift tolerances").

    AMENT_PREFIX_PATH=.venv .venv/bin/python -m sim.bench_drift [--robots burger,waffle_pi] [--seeds 16]

Per robot, the node's own problems (config/<robot>.yaml: safety margin, β, goal tolerances) on a
few TurtleBot3 scenes are planned once and driven open loop in the pybullet sim (`sim.turtlebot`)
with seeded, realistic wheel-odometry errors, never replanned. The node is not run over DDS; what
it does with a plan is: a `bomp_ros.execution.follower.Follower` commands every control period, the sim
steps at 200 Hz and reports odometry at 50 Hz, and at every control tick the latest odometry is
compared with the plan as the node compares it (`Supervisor._check_odometry`: the plan's poses
over the last replan_time_tolerance_s before the odometry's stamp, the closest counting). Printed
per robot: that deviation over time, per run and by distance driven, the true pose's deviation and
the true footprint's clearance, and for candidate tolerances the fraction of runs that would
replan, nominal and with the left wheel 8 % slow. Not a test: it prints tables and exits 0.
"""

from __future__ import annotations

import argparse
import math
import tempfile
from collections import deque
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np
import yaml

from bomp_core.geometry.footprint import ObstacleSet, sweep
from bomp_core.geometry.polygons import wrap_angle
from bomp_core.model.problem import Goal, PlanningProblem, Start
from bomp_core.model.scenario import SCENARIO_DIR, load_scenario
from bomp_core.model.vehicles import UnicycleModel, footprint_array, footprint_radius
from bomp_core.ocp.rollout import Motion
from bomp_core.planner import BompPlanner
from bomp_ros.execution.follower import TRACKING_WINDOW_SAMPLES, Follower
from bomp_ros.world.odometry import Odometry
from bomp_ros.params import ExecutionConfig, NodeConfig, config_from_values, execution_config
from sim.episode import experiment_scenario
from sim.odometry import OdometryErrors
from sim.turtlebot import SimConfig, TurtleBotSim

CONFIG_DIR = Path(__file__).resolve().parent.parent / "config"
ROBOTS = ("burger", "waffle_pi")
SCENES = ("experiment", "experiment_back", "room", "room_back")
ODOM_RATE_HZ = 50.0  # the sim node's default
SETTLE_S = 0.5  # at rest after loading, before the first command: the wheels settle on the floor
# Realistic odometry errors, drawn per seed (the true values are the robot's nominal ones): the
# tyre's effective rolling radius off by up to ±1.5 % (load, wear, pressure of the rubber), the
# effective wheel separation by up to ±2 % (the contact patch's width), a heading random walk for
# slip and floor of 0.005 rad/√m, and the encoders' own quantisation (4096 ticks per turn).
RADIUS_ERROR_FRACTION = 0.015
SEPARATION_ERROR_FRACTION = 0.02
HEADING_WALK_RAD_PER_SQRT_M = 0.005
SLOW_WHEEL_SCALE = 0.92
CANDIDATE_POSITION_M = (0.01, 0.015, 0.02, 0.025, 0.03, 0.04, 0.05, 0.06, 0.08)
CANDIDATE_HEADING_RAD = (0.05, 0.1)
# What-if time windows (before, after the odometry's stamp, s): the node's, a longer lag, and
# symmetric ones that also forgive odometry running ahead of the plan along its path.
WHAT_IF_WINDOWS_S = ((0.1, 0.0), (0.3, 0.0), (0.2, 0.2), (0.5, 0.5), (1.0, 1.0))
WHAT_IF_TOLERANCES = ((0.015, 0.05), (0.02, 0.05), (0.03, 0.05), (0.06, 0.1))
WINDOW_STEP_S = 0.02  # pose spacing of a wider what-if window, as in the node's window (±0.1 s over 11 poses)
DISTANCE_BINS_M = (0.0, 0.5, 1.0, 2.0, 3.0, math.inf)


@dataclass(frozen=True)
class Wheels:
    """True wheel speeds as fractions of the commanded ones (a motor that runs slow)."""

    left: float = 1.0
    right: float = 1.0

    def command(self, v_mps: float, omega_radps: float, model: UnicycleModel) -> tuple[float, float]:
        """The (v, ω) whose firmware split gives these fractions of the commanded wheel speeds."""
        half = omega_radps * model.wheel_separation_m / 2
        left, right = self.left * (v_mps - half), self.right * (v_mps + half)
        return (left + right) / 2, (right - left) / model.wheel_separation_m


@dataclass(frozen=True, eq=False)
class DriftRun:
    """One plan driven once. Rows are the node's drift checks (control ticks with odometry stamped
    inside the plan): the odometry's plan time and pose and the true pose then."""

    robot: str
    scene: str
    seed: int
    wheels: Wheels
    plan: Motion
    plan_clearance_m: float  # the planned footprint's smallest distance to an obstacle
    times_s: np.ndarray
    odom: np.ndarray  # (checks, 3)
    truth: np.ndarray  # (checks, 3)
    truth_clearance_m: float  # the true footprint's smallest, over every odometry sample of the plan
    contacts: int
    time_tolerance_s: float  # the node's replan_time_tolerance_s

    @cached_property
    def window_errors(self) -> np.ndarray:
        """(checks, samples, 2) position m, heading rad: what the node compares."""
        return self.errors(self.time_tolerance_s, self.time_tolerance_s)

    def errors(self, before_s: float, after_s: float = 0.0, truth: bool = False) -> np.ndarray:
        """Odometry (or the true pose) against the plan's poses from before_s before to after_s
        after its stamp; the node's (Follower.tracking) is before_s = after_s =
        replan_time_tolerance_s."""
        samples = max(TRACKING_WINDOW_SAMPLES, math.ceil((before_s + after_s) / WINDOW_STEP_S - 1e-9) + 1)
        t = self.times_s
        window = np.linspace(np.maximum(0.0, t - before_s), np.minimum(self.plan.t_final_s, t + after_s), samples,
                             axis=1)
        planned, _ = self.plan.at(window.ravel())
        poses = self.truth if truth else self.odom
        return _pose_errors(planned[:3].T.reshape(len(t), samples, 3), poses[:, None, :])

    @property
    def position_m(self) -> np.ndarray:
        """The node's position deviation when heading is not what binds: closest in its window."""
        return self.window_errors[:, :, 0].min(axis=1)

    @property
    def heading_rad(self) -> np.ndarray:
        return self.window_errors[:, :, 1].min(axis=1)

    @property
    def truth_errors(self) -> np.ndarray:
        """(checks, 2): the true pose against the plan, each closest in the node's window."""
        return self.errors(self.time_tolerance_s, self.time_tolerance_s, truth=True).min(axis=1)

    @property
    def distance_m(self) -> np.ndarray:
        return distance_driven_m(self.plan, self.times_s)

    def triggers(self, position_tolerance_m: float, heading_tolerance_rad: float,
                 errors: np.ndarray | None = None) -> np.ndarray:
        """(checks,) bool: where the node with these tolerances replans: every pose of its window
        off by more than a tolerance (Follower.tracking)."""
        errors = self.window_errors if errors is None else errors
        ratio = np.maximum(errors[:, :, 0] / position_tolerance_m, errors[:, :, 1] / heading_tolerance_rad)
        return ratio.min(axis=1) > 1.0

    def replans(self, position_tolerance_m: float, heading_tolerance_rad: float,
                errors: np.ndarray | None = None) -> bool:
        """Whether the node with these tolerances would have replanned on this run."""
        return bool(np.any(self.triggers(position_tolerance_m, heading_tolerance_rad, errors)))

    def first_trigger_m(self, position_tolerance_m: float, heading_tolerance_rad: float) -> float:
        """Planned distance driven at the first replan with these tolerances (nan: none)."""
        hits = np.nonzero(self.triggers(position_tolerance_m, heading_tolerance_rad))[0]
        return float(self.distance_m[hits[0]]) if len(hits) else math.nan


def node_config(robot: str, config_dir: Path = CONFIG_DIR) -> NodeConfig:
    """The planner node's config from config/<robot>.yaml."""
    data = yaml.safe_load((config_dir / f"{robot}.yaml").read_text())
    return config_from_values(data["/**/bomp_planner"]["ros__parameters"])


def realistic_errors(seed: int, model: UnicycleModel, scale: float = 1.0) -> OdometryErrors:
    """One draw of the realistic odometry errors, all of them times scale."""
    rng = np.random.default_rng(seed)
    radius, separation = scale * rng.uniform(-1.0, 1.0, 2)
    return OdometryErrors(wheel_radius_error_m=radius * RADIUS_ERROR_FRACTION * model.wheel_radius_m,
                          wheel_separation_error_m=separation * SEPARATION_ERROR_FRACTION * model.wheel_separation_m,
                          heading_random_walk_rad_per_sqrt_m=scale * HEADING_WALK_RAD_PER_SQRT_M, seed=seed)


def scene_problem(robot: str, scene: str, cfg: NodeConfig, work_dir: Path) -> PlanningProblem:
    """The problem the node would plan for this scene's goal: its vehicle, margin, β, tolerances."""
    base, _, direction = scene.partition("_")
    if base == "experiment":
        scenario = load_scenario(experiment_scenario(robot, work_dir))
    elif base == "room":
        scenario = load_scenario(SCENARIO_DIR / "tb3_room.yaml")
    else:
        raise ValueError(f"unknown scene {scene!r}; known: {', '.join(SCENES)}")
    start, goal = scenario.start.pose, scenario.goal.pose
    if direction == "back":
        start, goal = goal, start
    return PlanningProblem(cfg.vehicle, Start(start), Goal(goal, cfg.goal_position_tolerance_m,
                                                           cfg.goal_heading_tolerance_rad),
                           scenario.obstacles, cfg.safety_margin, cfg.beta, name=f"{scene}_{robot}")


def plan_clearance_m(plan: Motion, obstacles: ObstacleSet) -> float:
    """The planned footprint's smallest gap, as validation measures it."""
    return obstacles.min_clearance(sweep(plan, obstacles.footprint))


def drive(problem: PlanningProblem, plan: Motion, cfg: ExecutionConfig, errors: OdometryErrors,
          wheels: Wheels = Wheels(), robot: str = "", scene: str = "", command_delay_s: float = 0.0) -> DriftRun:
    """Drive the plan open loop as the node does and record every drift check it would make; each
    command reaches the robot command_delay_s after its control tick (transport latency)."""
    model = cfg.vehicle
    sim_config = SimConfig()
    steps_per_odom = round(sim_config.physics_rate_hz / ODOM_RATE_HZ)
    steps_per_tick = round(sim_config.physics_rate_hz * cfg.control_period_s)
    obstacles = ObstacleSet(footprint_array(model), problem.obstacles)
    follower = Follower(plan)
    delay_steps = round(command_delay_s * sim_config.physics_rate_hz)
    in_transit: deque[tuple[int, tuple[float, float]]] = deque()  # (step it arrives, command)
    checks: list[tuple[float, np.ndarray, np.ndarray]] = []  # (plan time, odometry pose, true pose)
    truth_in_plan: list[np.ndarray] = []
    with TurtleBotSim(model, problem.obstacles, problem.start.pose, sim_config, errors) as sim:
        sim.step(round(SETTLE_S * sim_config.physics_rate_hz))
        odom, truth = _read(sim), sim.ground_truth().pose.as_array()
        step = 0
        while True:
            now_s = sim.time_s
            if step % steps_per_tick == 0:
                follower.start(now_s)
                t_odom = odom.stamp_s - follower.start_s
                if 0.0 <= t_odom < plan.t_final_s:
                    checks.append((t_odom, odom.pose.as_array(), truth))
                elapsed = now_s - follower.start_s
                if elapsed >= plan.t_final_s + SETTLE_S:
                    break
                command = follower.command(elapsed, cfg) if elapsed < plan.t_final_s else (0.0, 0.0)
                in_transit.append((step + delay_steps, wheels.command(*command, model)))
            while in_transit and in_transit[0][0] <= step:
                sim.command(*in_transit.popleft()[1])
            sim.step()
            step += 1
            if step % steps_per_odom == 0:
                odom, truth = _read(sim), sim.ground_truth().pose.as_array()
                if odom.stamp_s - follower.start_s <= plan.t_final_s:
                    truth_in_plan.append(truth)
        contacts = sim.contact_count
    times, odom_poses, truth_poses = (np.array(column) for column in zip(*checks))
    clearance = float(obstacles.distances(np.array(truth_in_plan)).min()) if obstacles.n_obstacles else math.inf
    return DriftRun(robot, scene, errors.seed, wheels, plan, plan_clearance_m(plan, obstacles), times, odom_poses,
                    truth_poses, clearance, contacts, cfg.replan_time_tolerance_s)


def _read(sim: TurtleBotSim) -> Odometry:
    state = sim.read_odometry()
    return Odometry(state.pose, sim.time_s, sim.time_s, state.v_mps, state.omega_radps)


def _pose_errors(planned: np.ndarray, actual: np.ndarray) -> np.ndarray:
    """pose_error, vectorised: (..., 2) position m and absolute wrapped heading rad."""
    position = np.hypot(actual[..., 0] - planned[..., 0], actual[..., 1] - planned[..., 1])
    heading = np.abs(wrap_angle(actual[..., 2] - planned[..., 2]))
    return np.stack(np.broadcast_arrays(position, heading), axis=-1)


def distance_driven_m(plan: Motion, times_s: np.ndarray) -> np.ndarray:
    """The planned path length (|v| integrated) up to each time."""
    grid = plan.uniform_times(0.01)
    _, controls = plan.at(grid)
    speed = np.abs(controls[0])
    length = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(grid))])
    return np.interp(times_s, grid, length)


def robot_runs(robot: str, scenes: tuple[str, ...], seeds: range, slow_seeds: range, error_scale: float = 1.0,
               command_delay_s: float = 0.0) -> tuple[list[DriftRun], list[DriftRun]]:
    """Every scene planned once and driven once per seed: nominal wheels with realistic
    odometry errors, and (slow_seeds) the same with the left wheel 8 % slow."""
    node = node_config(robot)
    cfg = execution_config(node)
    planner = BompPlanner()
    nominal, slow = [], []
    with tempfile.TemporaryDirectory(prefix="bomp_drift_") as work:
        for scene in scenes:
            problem = scene_problem(robot, scene, node, Path(work))
            result = planner.plan(problem)
            if not (result.status.executable and result.trajectory is not None):
                print(f"  {robot} {scene}: no plan ({result.status.value}: {result.reason}); skipped")
                continue
            plan = result.trajectory
            for wheels, wheel_seeds, runs in ((Wheels(), seeds, nominal), (Wheels(SLOW_WHEEL_SCALE), slow_seeds, slow)):
                for seed in wheel_seeds:
                    errors = realistic_errors(seed, node.vehicle, error_scale)
                    runs.append(drive(problem, plan, cfg, errors, wheels, robot, scene, command_delay_s))
    return nominal, slow


# ---------------------------------------------------------------------------- tables
def _quantiles(values: np.ndarray) -> str:
    p = np.percentile(values, (50, 95, 99))
    return f"{len(values):>6} " + " ".join(f"{x:>7.1f}" for x in (*p, values.max()))


def deviation_table(runs: list[DriftRun]) -> str:
    over_time = lambda f: np.concatenate([f(r) for r in runs])  # noqa: E731
    per_run = lambda f: np.array([f(r).max() for r in runs])  # noqa: E731
    rows = [
        ("odometry vs plan, position (mm), over time", 1e3 * over_time(lambda r: r.position_m)),
        ("  the same, per run (largest along it)", 1e3 * per_run(lambda r: r.position_m)),
        ("odometry vs plan, heading (mrad), over time", 1e3 * over_time(lambda r: r.heading_rad)),
        ("  the same, per run", 1e3 * per_run(lambda r: r.heading_rad)),
        ("truth vs plan, position (mm), per run", 1e3 * per_run(lambda r: r.truth_errors[:, 0])),
        ("truth vs plan, heading (mrad), per run", 1e3 * per_run(lambda r: r.truth_errors[:, 1])),
        ("planned footprint clearance (mm), per plan",
         1e3 * np.array(list({r.scene: r.plan_clearance_m for r in runs}.values()))),
        ("true footprint clearance (mm), per run (smallest)", 1e3 * np.array([r.truth_clearance_m for r in runs])),
    ]
    lines = [f"{'quantity':<52} {'n':>6} {'p50':>7} {'p95':>7} {'p99':>7} {'max':>7}"]
    lines += [f"{name:<52} {_quantiles(values)}" for name, values in rows]
    return "\n".join(lines)


def distance_table(runs: list[DriftRun]) -> str:
    distance = np.concatenate([r.distance_m for r in runs])
    position = 1e3 * np.concatenate([r.position_m for r in runs])
    heading = 1e3 * np.concatenate([r.heading_rad for r in runs])
    lines = [f"{'planned distance driven':<24} {'n':>6} {'pos p50':>8} {'p95':>7} {'max':>7} "
             f"{'head p50':>9} {'p95':>7} {'max':>7}"]
    for low, high in zip(DISTANCE_BINS_M, DISTANCE_BINS_M[1:]):
        inside = (distance >= low) & (distance < high)
        if not inside.any():
            continue
        p, h = position[inside], heading[inside]
        lines.append(f"{f'{low:g}-{high:g} m':<24} {int(inside.sum()):>6} {np.median(p):>8.1f} "
                     f"{np.percentile(p, 95):>7.1f} {p.max():>7.1f} {np.median(h):>9.1f} "
                     f"{np.percentile(h, 95):>7.1f} {h.max():>7.1f}")
    return "\n".join(lines)


def replan_table(runs: list[DriftRun], slow: list[DriftRun], footprint_m: float) -> str:
    """Fraction of runs that replan for each candidate (position, heading) tolerance: all nominal
    runs, per scene, and with a slow wheel; beside it the footprint displacement the tolerance
    allows at most, p + h·R (R the footprint's radius about the body origin), and the median
    planned distance driven at the first replan of the nominal runs that replan."""
    scenes = sorted({r.scene for r in runs})
    columns = [("nominal", runs)] + [(s, [r for r in runs if r.scene == s]) for s in scenes]
    columns += [("slow", slow)] if slow else []
    width = max(9, *(len(name) for name, _ in columns))
    lines = [f"{'tolerance (m, rad)':<18} " + " ".join(f"{name:>{width}}" for name, _ in columns)
             + f" {'p+h·R mm':>9} {'1st at m':>9}"]
    for h in CANDIDATE_HEADING_RAD:
        for p in CANDIDATE_POSITION_M:
            cells = " ".join(f"{_fraction(group, p, h):>{width}.0%}" for _, group in columns)
            first = [d for d in (r.first_trigger_m(p, h) for r in runs) if not math.isnan(d)]
            median = f"{np.median(first):>9.2f}" if first else f"{'-':>9}"
            lines.append(f"{f'{p:g}, {h:g}':<18} {cells} {1e3 * (p + h * footprint_m):>9.0f} {median}")
    return "\n".join(lines)


def window_table(runs: list[DriftRun]) -> str:
    """What the node would see with other time windows: the per-run largest position deviation
    and the fraction of runs that replan at a few tolerances."""
    head = " ".join(f"{f'{p:g} m,{h:g}':>11}" for p, h in WHAT_IF_TOLERANCES)
    lines = [f"{'window (s before, after)':<26} {'pos p50':>8} {'p95':>7} {'max':>7}  replans at: {head}"]
    for before, after in WHAT_IF_WINDOWS_S:
        errors = [r.errors(before, after) for r in runs]
        worst = 1e3 * np.array([e[:, :, 0].min(axis=1).max() for e in errors])
        fractions = " ".join(f"{np.mean([r.replans(p, h, e) for r, e in zip(runs, errors)]):>11.0%}"
                             for p, h in WHAT_IF_TOLERANCES)
        label = f"{before:g}, {after:g}" + (" (the node's)" if (before, after) == WHAT_IF_WINDOWS_S[0] else "")
        lines.append(f"{label:<26} {np.median(worst):>8.1f} {np.percentile(worst, 95):>7.1f} {worst.max():>7.1f}"
                     f"              {fractions}")
    return "\n".join(lines)


def _fraction(runs: list[DriftRun], p: float, h: float) -> float:
    return sum(r.replans(p, h) for r in runs) / len(runs) if runs else math.nan


def report(robot: str, runs: list[DriftRun], slow: list[DriftRun], error_scale: float = 1.0,
           command_delay_s: float = 0.0) -> str:
    node = node_config(robot)
    radius_m = footprint_radius(node.vehicle)
    scenes = sorted({r.scene for r in runs})
    contacts = sum(r.contacts for r in runs)
    out = [f"\n{robot}: {len(runs)} runs ({len(scenes)} plans: {', '.join(scenes)}; "
           f"{len(runs) // max(len(scenes), 1)} seeds), nominal wheels, odometry errors radius ±"
           f"{error_scale * RADIUS_ERROR_FRACTION:.2%}, separation ±{error_scale * SEPARATION_ERROR_FRACTION:.2%}, "
           f"heading walk {error_scale * HEADING_WALK_RAD_PER_SQRT_M:g} rad/√m; safety_margin {node.safety_margin}, "
           f"footprint radius R {1e3 * radius_m:.0f} mm, cmd_vel delay {command_delay_s:g} s, contacts {contacts}",
           deviation_table(runs), "", distance_table(runs), "",
           f"runs that replan (nominal; 'slow': {len(slow)} runs with the left wheel "
           f"{1 - SLOW_WHEEL_SCALE:.0%} slow):", replan_table(runs, slow, radius_m), "",
           "nominal runs with other time windows (what-if; the node compares the first):", window_table(runs)]
    if slow:
        out += ["", "left wheel slow, for comparison:", deviation_table(slow)]
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", default=",".join(ROBOTS), help="comma-separated: burger, waffle_pi")
    parser.add_argument("--scenes", default=",".join(SCENES), help=f"comma-separated of: {', '.join(SCENES)}")
    parser.add_argument("--seeds", type=int, default=16, help="odometry-error draws per plan (seeds 1..N)")
    parser.add_argument("--slow-seeds", type=int, default=2, help="runs per plan with the left wheel 8 %% slow")
    parser.add_argument("--error-scale", type=float, default=1.0, help="odometry errors times this (0: exact)")
    parser.add_argument("--command-delay-s", type=float, default=0.0, help="cmd_vel transport latency, s")
    args = parser.parse_args(argv)
    scenes = tuple(s for s in args.scenes.split(",") if s)
    for robot in (r for r in args.robots.split(",") if r):
        runs, slow = robot_runs(robot, scenes, range(1, args.seeds + 1), range(1, args.slow_seeds + 1),
                                args.error_scale, args.command_delay_s)
        print(report(robot, runs, slow, args.error_scale, args.command_delay_s), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
