"""The planner node as a user meets it: N goals on a TurtleBot3 scene with a robot that does not
drive exactly as commanded.

    AMENT_PREFIX_PATH=.venv .venv/bin/python -m sim.bench_node --goals 10

Runs the real `bomp_planner` node in-process over DDS (localhost only, its own ROS domain) with a
`sim.kinematic_robot.KinematicRobot` whose wheels are slow by `--speed-error` (its odometry is the
truth, so the robot drifts from the open-loop plan and the node replans); with `--odom-errors` its
odometry is wheel odometry with the sim demo's errors, and drifts from the truth. The node starts with its
defaults (NLPs built at start); goals alternate between the scene's start and goal poses, each
sent once the previous one ended. Per goal: goal → first moving command (wall clock, the node's
own clock here), replans, stops (state `stopping`), the least clearance of the robot's true
footprint (0: contact), and drive time (first moving command →
succeeded) ÷ the drive the first optimised plan planned (with quick_start: the search's path until
that plan took over, then its duration). The very first goal is sent as soon as the node reports
its NLPs built. Not a test: it prints a table and exits 0.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
from dataclasses import dataclass

import numpy as np

from bomp_core.model.problem import PlanningProblem
from bomp_core.model.scenario import SCENARIO_DIR, load_scenario
from bomp_ros.status import TERMINAL, State
from sim.bench_replan import running_scene, spin_until
from sim.episode import DEMO_ODOMETRY_ERRORS, parameter_override
from sim.kinematic_robot import KinematicRobot
from sim.odometry import OdometryErrors

GOAL_TIMEOUT_S = 120.0
READY_TIMEOUT_S = 300.0


@dataclass(frozen=True)
class GoalRun:
    outcome: str
    first_command_s: float  # goal sent → first moving command
    replans: int
    stops: int
    drive_ratio: float  # drive time ÷ the drive the first optimised plan planned (`_planned_drive_s`)
    arrival_s: float  # goal sent → succeeded: what the user waits for
    clearance_m: float  # the least distance of the robot's true footprint to an obstacle (0: contact)


def _goal_run(robot: KinematicRobot, scene: PlanningProblem, sent_s: float, n_commands: int, n_statuses: int,
              goal_count: str) -> GoalRun:
    moving = [c for c in robot.commands[n_commands:] if c[1] != 0.0 or c[2] != 0.0]
    # This goal's statuses only: the first ones after sending it may still be of the previous goal.
    mine = [(t, s) for t, s in zip(robot.status_times[n_statuses:], robot.statuses[n_statuses:])
            if s.get("goal_count") == goal_count]
    times, statuses = [t for t, _ in mine], [s for _, s in mine]
    last = statuses[-1] if statuses else {}
    stops = sum(1 for a, b in zip(statuses, statuses[1:])
                if b.get("state") == State.STOPPING and a.get("state") != State.STOPPING)
    end_s = next((s_t for s_t, s in zip(times, statuses) if s.get("state") in TERMINAL), math.nan)
    first_s = moving[0][0] - sent_s if moving else float("nan")
    drive = (end_s - moving[0][0]) / _planned_drive_s(statuses, times, moving[0][0]) if moving else float("nan")
    truth = np.array([q[1:] for q in robot.truth if sent_s <= q[0] <= end_s]).reshape(-1, 3)
    clearance = float(scene.obstacle_set().distances(truth).min()) if len(truth) and scene.obstacles else math.inf
    return GoalRun(f"{last.get('state')}: {last.get('reason')}", first_s, int(last.get("replan_count", "0")),
                   stops, drive, end_s - sent_s, clearance)


def _planned_drive_s(statuses: list[dict[str, str]], times: list[float], first_move_s: float) -> float:
    """First moving command → where the first optimised plan ends: its duration, plus, with
    quick_start, the time the search's path was driven before that plan took over in motion."""
    executing = [(t, s) for t, s in zip(times, statuses) if s.get("state") == State.EXECUTING and s.get("plan_duration_s")]
    optimised = [(t, s) for t, s in executing if s.get("last_plan_status") == "success"] or executing
    if not optimised:
        return math.nan
    taken_s, status = optimised[0]
    return max(taken_s - first_move_s, 0.0) + float(status["plan_duration_s"])


def run(scene_name: str, goals: int, speed_error: float, domain_id: int, quick_start: bool = True,
        odometry_errors: OdometryErrors | None = None,
        parameters: tuple[tuple[str, object], ...] = ()) -> list[GoalRun]:
    scene = load_scenario(SCENARIO_DIR / f"{scene_name}.yaml")
    ends = (scene.goal.pose, scene.start.pose)
    runs: list[GoalRun] = []
    with running_scene(scene, speed_error, domain_id, parameters=(("quick_start", quick_start), *parameters),
                       odometry_errors=odometry_errors) as (executor, robot):
        spin_until(executor, lambda: robot.status().get("planner_nlps") in ("built", "off"), READY_TIMEOUT_S)
        for k in range(goals):
            goal = ends[k % 2]
            n_commands, n_statuses = len(robot.commands), len(robot.statuses)
            sent_s = robot.get_clock().now().nanoseconds * 1e-9
            robot.send_goal(goal.x, goal.y, goal.theta)
            count = str(k + 1)
            spin_until(executor, lambda: robot.status().get("goal_count") == count
                       and robot.status().get("state") in TERMINAL, GOAL_TIMEOUT_S)
            runs.append(_goal_run(robot, scene, sent_s, n_commands, n_statuses, count))
            spin_until(executor, lambda: False, 0.5)
    return runs


def table(runs: list[GoalRun]) -> str:
    def stats(values: list[float]) -> str:
        v = np.array([x for x in values if np.isfinite(x)])
        if not len(v):
            return f"{0:>4} {'':>8} {'':>8} {'':>8}"
        return f"{len(v):>4} {statistics.median(v):>8.3f} {np.percentile(v, 90):>8.3f} {v.max():>8.3f}"

    lines = [f"{'quantity':<44} {'n':>4} {'median':>8} {'p90':>8} {'max':>8}",
             f"{'goal → first command, very first goal (s)':<44} {stats([runs[0].first_command_s])}",
             f"{'goal → first command, later goals (s)':<44} {stats([r.first_command_s for r in runs[1:]])}",
             f"{'drive time ÷ planned (first optimised plan)':<44} {stats([r.drive_ratio for r in runs])}",
             f"{'goal → arrival (s)':<44} {stats([r.arrival_s for r in runs])}",
             f"{'least clearance of the true footprint (m)':<44} {stats([r.clearance_m for r in runs])}",
             f"replans {sum(r.replans for r in runs)}, stops {sum(r.stops for r in runs)}, "
             f"succeeded {sum(r.outcome.startswith('succeeded') for r in runs)} of {len(runs)}, "
             f"goals with contact {sum(r.clearance_m <= 0.0 for r in runs)}"]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="tb3_experiment", help="bundled TurtleBot3 scenario")
    parser.add_argument("--goals", type=int, default=10)
    parser.add_argument("--speed-error", type=float, default=0.08, help="wheel speed shortfall (fraction)")
    parser.add_argument("--domain-id", type=int, default=77, help="ROS domain for this run (localhost only)")
    parser.add_argument("--quick-start", action=argparse.BooleanOptionalAction, default=True,
                        help="the node's quick_start (its default: on): drive the search's path at once, its optimum "
                        "taking over in motion; --no-quick-start waits for the optimum")
    parser.add_argument("--odom-errors", action="store_true", help="the robot reports wheel odometry with the "
                        "sim demo's errors (wheel radius and separation off, a heading random walk) instead of the truth")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                        help="a planner parameter over its default, e.g. replan_position_tolerance_m=0.02")
    args = parser.parse_args(argv)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # read by rmw at init: keep the bench private
    errors = DEMO_ODOMETRY_ERRORS if args.odom_errors else None
    overrides = tuple(parameter_override(text) for text in args.param)
    runs = run(args.scene, args.goals, args.speed_error, args.domain_id, args.quick_start, errors, overrides)
    print(f"\n{args.scene} (burger), wheel speed error {args.speed_error:.0%}, odometry errors "
          f"{'on' if errors else 'off'}, quick_start {args.quick_start}{''.join(f', {t}' for t in args.param)}, "
          f"{len(runs)} goals:")
    for i, r in enumerate(runs, 1):
        print(f"  goal {i}: {r.outcome} | first command {r.first_command_s:.3f} s, replans {r.replans}, "
              f"stops {r.stops}, drive/plan {r.drive_ratio:.3f}, clearance {1000 * r.clearance_m:.1f} mm")
    print(table(runs))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
