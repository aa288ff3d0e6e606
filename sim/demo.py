"""`make demo`: the sim and the planner headless on the TurtleBot3 experiment, a report, two figures.

    python -m sim.demo --out out [--robot burger|waffle_pi] [--no-odom-errors] [--real-time-factor 1.0] [--no-bag]
    python -m sim.demo --scenario crossing[:SEED] --out out   # among moving obstacles

One process, its own ROS domain (80-99, from the PID) on localhost only: the pybullet sim and the
`bomp_planner` node run one episode (`sim.episode_runner.run_episode`): obstacles from the sim, the
experiment's goal on `goal_pose`, open-loop commands, drift, replans, until the planner reports
succeeded or failed. Odometry errors are on by default (small, seeded), so the odometry drifts
from the ground truth and the run shows replanning. The report judges the ground truth. Writes
`<out>/demo.png` (scene: obstacles, plans, driven ground-truth path with footprints, odometry,
replan points), `<out>/demo_states.png` (states and controls over time, planned vs driven) and
`<out>/demo_bag/` (the episode as a ROS 2 bag, rosbag2 with MCAP storage: odom, ground truth,
cmd_vel, plan, plan_markers, obstacles, bomp/status, goal_pose, sim/contacts; `sim.recorder`),
which `ros2 bag info`/`ros2 bag play` and Foxglove open. With `--scenario` (a family of
`sim.moving_episodes`, crossing, head_on, two_crossing, overtaking or parking (the car), with a
seed, or a scenario file) the episode is that scene, without odometry errors, and
`<out>/demo_moving.png` shows the planned footprints and the moving obstacles at the same
instants, coloured by time.
Exit status 0 only when the robot reached the goal (5 cm, 0.1 rad of ground truth; a car its slot's
tolerance) without contact.

The figures are drawn from the ROS-free `EpisodeResult`; nothing below `write_figures` uses ROS.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import shutil
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: no display on CI or a fresh machine
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from bomp_core.cli.plot import draw_scene  # noqa: E402
from bomp_core.model.problem import Goal, PlanningProblem  # noqa: E402
from bomp_core.model.scenario import load_scenario  # noqa: E402
from bomp_core.model.vehicles import preset  # noqa: E402
from sim.episode import (DEMO_ODOMETRY_ERRORS, DEMO_PLANNER_PARAMETERS, EpisodeConfig,  # noqa: E402
                         EpisodeResult, experiment_scenario)
from sim.episode_runner import run_episode  # noqa: E402
from sim.moving_episodes import FAMILIES  # noqa: E402
from sim.moving_episodes import episode_config as moving_episode  # noqa: E402
from sim.moving_figure import draw_moving_figure  # noqa: E402
from sim.odometry import OdometryErrors  # noqa: E402
from sim.recorder import BagTopicCount, bag_contents  # noqa: E402

DOMAIN_IDS = range(80, 100)
SIM_TIME_LIMIT_S = 180.0
WALL_TIME_LIMIT_S = 240.0
# Weight of turning against driving when spacing footprints: about the footprint's radius.
FOOTPRINT_TURN_M = 0.1
BAG_DIR = "demo_bag"
PLAN_COLOURS = ("#2e7d32", "#ef6c00", "#6a1b9a", "#00838f", "#ad1457", "#5d4037", "#283593", "#9e9d24")


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("out"), help="directory for the figures")
    parser.add_argument("--robot", choices=("burger", "waffle_pi"), default="burger")
    parser.add_argument("--odom-errors", action=argparse.BooleanOptionalAction, default=True,
                        help="small seeded odometry errors (radius, separation, heading walk); default on")
    # Real time: faster, the sim's Python work in the same process delays the node's control ticks
    # (GIL) enough for the open-loop commands to drift into obstacles now and then.
    parser.add_argument("--real-time-factor", type=float, default=1.0,
                        help="sim seconds per wall second; 0 = as fast as possible (default 1)")
    parser.add_argument("--bag", action=argparse.BooleanOptionalAction, default=True,
                        help=f"record the episode as a ROS 2 bag in <out>/{BAG_DIR} (replaced); default on")
    parser.add_argument("--scenario", default="", help="FAMILY[:SEED] of sim.moving_episodes, or a scenario "
                        "file: the episode among moving obstacles (default: the experiment)")
    parser.add_argument("--domain-id", type=int, default=DOMAIN_IDS.start + os.getpid() % len(DOMAIN_IDS),
                        help="ROS domain for this run (default: 80-99 from the PID)")
    return parser.parse_args(argv)


def episode_config(args: argparse.Namespace) -> EpisodeConfig:
    if args.scenario:
        fields = dict(domain_id=args.domain_id, real_time_factor=float(args.real_time_factor),
                      sim_time_limit_s=SIM_TIME_LIMIT_S, wall_time_limit_s=WALL_TIME_LIMIT_S,
                      bag_path=args.out / BAG_DIR if args.bag else None)
        family, _, seed = args.scenario.partition(":")
        if family in FAMILIES:  # the family's robot, whatever --robot says
            return moving_episode(family, int(seed or 0), args.out, **fields)
        path = Path(args.scenario)
        if not path.is_file():
            raise SystemExit(f"--scenario: {args.scenario!r} is neither a family ({', '.join(FAMILIES)}) nor a file")
        return EpisodeConfig(scenario_path=path, robot_model=args.robot, **fields)
    return EpisodeConfig(
        domain_id=args.domain_id, scenario_path=experiment_scenario(args.robot, args.out), robot_model=args.robot,
        real_time_factor=float(args.real_time_factor),
        odometry_errors=DEMO_ODOMETRY_ERRORS if args.odom_errors else OdometryErrors(),
        sim_time_limit_s=SIM_TIME_LIMIT_S, wall_time_limit_s=WALL_TIME_LIMIT_S,
        planner_parameters=DEMO_PLANNER_PARAMETERS if args.odom_errors else EpisodeConfig.planner_parameters,
        bag_path=args.out / BAG_DIR if args.bag else None)


def remove_previous_bag(path: Path) -> None:
    """A bag writer never overwrites: the previous run's bag goes, like its figures; anything
    there that is not a bag is left alone and refused."""
    if path.exists():
        if not (path / "metadata.yaml").is_file():
            raise SystemExit(f"{path} exists and is not a ROS 2 bag: not replacing it")
        shutil.rmtree(path)


# ---------------------------------------------------------------------------------- report
def describe_errors(errors: OdometryErrors) -> str:
    if errors == OdometryErrors():
        return "off"
    return (f"wheel radius {errors.wheel_radius_error_m * 1e3:+.2f} mm, separation "
            f"{errors.wheel_separation_error_m * 1e3:+.1f} mm, encoder noise {errors.encoder_noise_std_rad:g} rad, "
            f"heading walk {errors.heading_random_walk_rad_per_sqrt_m:g} rad/sqrt(m), seed {errors.seed}")


def describe_bag(path: Path | None, topics: tuple[BagTopicCount, ...]) -> str:
    if path is None:
        return "not recorded (--no-bag)"
    counts = ", ".join(f"{t.topic.lstrip('/')} {t.count}" for t in topics)
    return f"{path} (rosbag2, MCAP): {sum(t.count for t in topics)} messages on {len(topics)} topics: {counts}"


def report(result: EpisodeResult, figures: list[Path], bag: tuple[BagTopicCount, ...] = ()) -> str:
    cfg = result.config
    replans = result.plan_events[1:]
    replan_text = ", ".join(f"{e.cause} {e.compute_s:.2f} s" for e in replans) or "none"
    lines = [
        f"bomp_ros demo: {cfg.robot_model} on {cfg.scenario_path.name}, real_time_factor {cfg.real_time_factor:g}, "
        f"ROS domain {cfg.domain_id}",
        f"  odometry errors   {describe_errors(cfg.odometry_errors)}",
        f"  goal              ({result.goal.x:.3f}, {result.goal.y:.3f}, {result.goal.theta:.3f}) from "
        f"({result.start.x:.3f}, {result.start.y:.3f}, {result.start.theta:.3f})",
        f"  outcome           {result.final_state}{' (' + result.timed_out + ')' if result.timed_out else ''}: "
        f"{result.reason}",
        f"  plan time         {result.first_plan_compute_s:.2f} s (first plan, wall clock)",
        f"  replans           {result.replan_count} requested, {len(replans)} plans accepted: {replan_text}",
        f"  stops to replan   {len(result.stops)}"
        + (" (the other replans took over in motion)" if result.replan_count > len(result.stops) else ""),
        f"  travel time       {result.travel_time_s:.2f} s sim (first command to {result.final_state}, "
        "stops to replan included)",
        f"  final error       {result.position_error_m * 100:.1f} cm, {result.heading_error_rad:.3f} rad against "
        f"ground truth (limit {cfg.goal_position_tolerance_m * 100:.0f} cm, {cfg.goal_heading_tolerance_rad:g} rad)",
        f"  odometry vs truth {result.odometry_drift_m * 100:.1f} cm, {result.odometry_heading_drift_rad:.3f} rad "
        "at the end (the planner cannot see this part)",
        f"  final speed       {result.final_speed_mps * 100:.2f} cm/s (ground truth)",
        f"  contacts          {result.contacts}",
        f"  wall time         {result.wall_s:.1f} s for {result.final_truth[0]:.1f} s of sim time",
        f"  figures           {', '.join(str(f) for f in figures)}",
        f"  bag               {describe_bag(cfg.bag_path, bag)}",
        f"{'PASS' if result.reached() else 'FAIL'}: "
        f"{'reached the goal without contact' if result.reached() else 'did not reach the goal without contact'}",
    ]
    return "\n".join(lines)


# ---------------------------------------------------------------------------------- figures
def scene_problem(result: EpisodeResult) -> PlanningProblem:
    """The scenario as the robot of this episode sees it, for draw_scene."""
    problem = load_scenario(result.config.scenario_path)
    cfg = result.config
    goal = Goal(result.goal, cfg.goal_position_tolerance_m, cfg.goal_heading_tolerance_rad)
    return dataclasses.replace(problem, vehicle=preset(result.config.robot_model), goal=goal)


def plan_label(result: EpisodeResult, index: int) -> str:
    events = result.plan_events
    cause = events[index].cause if index < len(events) else "?"
    return f"plan {index + 1} ({cause})"


def motion_samples(truth: np.ndarray, n: int = 400) -> dict[str, np.ndarray]:
    """Ground truth resampled evenly in motion (metres plus turning), so footprints spread along
    the path instead of piling up where the robot stood still while planning."""
    steps = np.hypot(np.diff(truth[:, 1]), np.diff(truth[:, 2])) + FOOTPRINT_TURN_M * np.abs(np.diff(truth[:, 3]))
    motion = np.concatenate([[0.0], np.cumsum(steps)])
    rows = truth[np.searchsorted(motion, np.linspace(0.0, motion[-1], n)).clip(0, len(truth) - 1)]
    return {"x": rows[:, 1], "y": rows[:, 2], "theta": rows[:, 3]}


def draw_scene_figure(result: EpisodeResult, path: Path) -> None:
    fig, ax = plt.subplots(figsize=(11, 7))
    # draw_scene: obstacles, the driven path, footprints along it (ends orange), goal footprint dashed.
    draw_scene(ax, scene_problem(result), motion_samples(result.truth), n_footprints=16)
    ax.get_lines()[-1].set(label="driven (ground truth); footprints blue, first/last orange", lw=2.0)
    for i, plan in enumerate(result.plans):
        ax.plot(plan.poses[:, 1], plan.poses[:, 2], "--", lw=1.3, color=PLAN_COLOURS[i % len(PLAN_COLOURS)],
                label=plan_label(result, i))
    ax.plot(result.odom[:, 1], result.odom[:, 2], ":", color="0.35", lw=1.3, label="odometry (what the planner saw)")
    _mark_replans(ax, result)
    ax.plot(result.start.x, result.start.y, "o", color="k", ms=6, label="start")
    ax.plot(result.goal.x, result.goal.y, "*", color="k", ms=11, label="goal (footprint dashed)")
    ax.set_title(_title(result), fontsize=10)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120, bbox_inches="tight")  # keep the legend outside the axes
    plt.close(fig)


def _mark_replans(ax: plt.Axes, result: EpisodeResult) -> None:
    for k, change in enumerate(result.replan_triggers):
        row = result.truth_at(change.stamp_s)
        ax.plot(row[1], row[2], "X", color="#c62828", ms=9, mec="k", mew=0.6,
                label="replan triggered (ground truth)" if k == 0 else None)
        ax.annotate(str(k + 1), (row[1], row[2]), textcoords="offset points", xytext=(6, 6), fontsize=8,
                    color="#c62828")


def _title(result: EpisodeResult) -> str:
    verdict = "reached" if result.reached() else "NOT reached"
    return (f"{result.config.robot_model} on {result.config.scenario_path.stem}: {result.final_state}, goal {verdict}\n"
            f"ground truth {result.position_error_m * 100:.1f} cm / {result.heading_error_rad:.3f} rad from the goal, "
            f"{result.replan_count} replans, {result.contacts} contacts")


def in_effect(result: EpisodeResult, index: int) -> np.ndarray:
    """The rows of a plan up to the next replan trigger: the part the robot was asked to drive."""
    poses = result.plans[index].poses
    # Until the next plan takes over (in motion), or until the robot stopped to replan.
    later = [c.stamp_s for c in result.stops if c.stamp_s > poses[0, 0]]
    later += [p.poses[0, 0] for p in result.plans[index + 1:index + 2]]
    return poses[poses[:, 0] <= min(later)] if later else poses


def draw_states_figure(result: EpisodeResult, path: Path) -> None:
    fig, axes = plt.subplots(5, 1, figsize=(12, 11), sharex=True)
    t0 = result.goal_sent_s
    truth, odom, cmd = result.truth, result.odom, result.commands
    series = (("x [m]", 1), ("y [m]", 2), ("theta [rad]", 3))
    for ax, (name, col) in zip(axes[:3], series):
        _planned_states(ax, result, col, t0)
        ax.plot(truth[:, 0] - t0, _unwrap(truth[:, col], col), color="#c2185b", lw=1.6, label="driven (ground truth)")
        ax.plot(odom[:, 0] - t0, _unwrap(odom[:, col], col), ":", color="0.3", lw=1.3, label="odometry")
        ax.set_ylabel(name)
    for ax, (name, col) in zip(axes[3:], (("v [m/s]", 1), ("omega [rad/s]", 2))):
        ax.step(cmd[:, 0] - t0, cmd[:, col], where="post", color="#2e7d32", lw=1.2,
                label="commanded = planned controls (cmd_vel)")
        ax.plot(truth[:, 0] - t0, truth[:, col + 3], color="#c2185b", lw=1.2, label="driven (ground truth)")
        ax.set_ylabel(name)
    for ax in axes:
        _shade_planning(ax, result, t0)
        ax.grid(alpha=0.3)
    for ax in (axes[0], axes[3]):  # one legend for the states, one for the controls
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    axes[-1].set_xlabel("sim time since the goal was sent [s]")
    axes[0].set_title(f"{_title(result)}; shaded: stopped while (re)planning, red lines: replan triggered",
                      fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def _unwrap(values: np.ndarray, col: int) -> np.ndarray:
    return np.unwrap(values) if col == 3 else values


def _planned_states(ax: plt.Axes, result: EpisodeResult, col: int, t0: float) -> None:
    for i in range(len(result.plans)):
        rows = in_effect(result, i)
        ax.plot(rows[:, 0] - t0, _unwrap(rows[:, col], col), "--", lw=1.4, color=PLAN_COLOURS[i % len(PLAN_COLOURS)],
                label=plan_label(result, i))


def _shade_planning(ax: plt.Axes, result: EpisodeResult, t0: float) -> None:
    changes = result.status_changes
    for change, nxt in zip(changes, changes[1:]):
        if result.at_rest_for_planning(change):
            ax.axvspan(change.stamp_s - t0, nxt.stamp_s - t0, color="0.85", zorder=0)
    for change in result.replan_triggers:
        ax.axvline(change.stamp_s - t0, color="#c62828", lw=0.8, alpha=0.7)


def write_figures(result: EpisodeResult, out_dir: Path) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    scene, states = out_dir / "demo.png", out_dir / "demo_states.png"
    draw_scene_figure(result, scene)
    draw_states_figure(result, states)
    if load_scenario(result.config.scenario_path).is_dynamic:
        moving = out_dir / "demo_moving.png"
        draw_moving_figure(result, moving)
        return [scene, states, moving]
    return [scene, states]


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    # rmw reads this at init: the demo's DDS traffic stays on this machine.
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    config = episode_config(args)
    if config.bag_path is not None:
        remove_previous_bag(config.bag_path)
    result = run_episode(config)
    figures = write_figures(result, args.out)
    bag = bag_contents(result.config.bag_path) if result.config.bag_path is not None else ()
    print(report(result, figures, bag))
    return 0 if result.reached() else 1


if __name__ == "__main__":
    raise SystemExit(main())
