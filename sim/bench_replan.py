"""Replanning latency of the planner node on the TurtleBot3 scene: drift detected → new plan published.

    AMENT_PREFIX_PATH=.venv .venv/bin/python -m sim.bench_replan --replans 20

Runs the real `bomp_planner` node in-process over DDS (localhost only, its own ROS domain) with a
`sim.kinematic_robot.KinematicRobot`. Goals are repeated from the scene's start; on each, once the
optimum has taken over, the robot is pushed `--push-m` sideways (odometry reports the truth), and
the node replans in motion from the rest of its plan. A robot whose wheels are slow by
`--speed-error` drifts too, until the node has learned its speed ratio. The latency is the node's
own measurement (`last_replan_latency_s` of bomp/status: from the control tick that saw the drift
to the publication of the new plan, node clock), split into the planner call
(`last_plan_time_s`) and the rest: a replan in motion is published when it takes over, at a
handover the node sets ahead of the robot (`bomp_ros.execution.handover`), and one at rest
waits for the robot to report rest. Not a test: it prints a table and exits 0.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np
import rclpy
from rclpy.parameter import Parameter
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

from bomp_core.model.problem import PlanningProblem
from bomp_core.model.scenario import SCENARIO_DIR, load_scenario
from bomp_ros.ros.planner_node import PlannerNode
from bomp_ros.planning.requests import PlanCause
from bomp_ros.status import TERMINAL
from sim.kinematic_robot import KinematicRobot, RobotThread
from sim.odometry import OdometryErrors


@dataclass(frozen=True)
class Replan:
    cause: str
    latency_s: float
    planner_s: float


def replans_of(statuses: list[dict[str, str]]) -> list[Replan]:
    """The drift and obstacle replans in a bomp/status history: one per newly published plan."""
    replans, last_stamp = [], ""
    for status in statuses:
        stamp = status.get("last_plan_stamp_s", "")
        if stamp and stamp != last_stamp:
            last_stamp = stamp
            if status["last_plan_cause"] in (PlanCause.DRIFT, PlanCause.OBSTACLE):
                replans.append(Replan(status["last_plan_cause"], float(status["last_replan_latency_s"]),
                                      float(status["last_plan_time_s"])))
    return replans


def spin_until(executor: SingleThreadedExecutor, predicate, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            return False
        executor.spin_once(timeout_sec=0.005)
    return True


@contextmanager
def running_scene(scene: PlanningProblem, speed_error: float, domain_id: int, ready_timeout_s: float = 5.0,
                  parameters: tuple[tuple[str, object], ...] = (), odometry_errors: OdometryErrors | None = None,
                  ) -> Iterator[tuple[SingleThreadedExecutor, KinematicRobot]]:
    """The planner node (its defaults, but for `parameters`) and a kinematic robot at the scene's
    start, in-process on their own ROS domain (the planner on the returned executor, the robot on
    its own thread), with the scene's obstacles sent and held; torn down on exit."""
    start = scene.start.pose
    context = Context()
    rclpy.init(context=context, domain_id=domain_id)
    planner = PlannerNode(context=context, parameter_overrides=[Parameter(k, value=v) for k, v in parameters])
    robot = KinematicRobot(context, (start.x, start.y, start.theta), speed_error=speed_error, name="bench_robot",
                           odometry_errors=odometry_errors)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(planner)
    robot_thread = RobotThread(context, robot)
    try:
        spin_until(executor, lambda: robot.goal_pub.get_subscription_count() > 0 and robot.statuses, 10.0)
        for i, obstacle in enumerate(scene.obstacles):
            robot.send_obstacle(i + 1, obstacle)
        spin_until(executor, lambda: robot.status().get("obstacle_count") == str(len(scene.obstacles)),
                   ready_timeout_s)
        yield executor, robot
    finally:
        planner.stop()
        robot_thread.close()
        executor.shutdown()
        planner.destroy_node()
        robot.destroy_node()
        rclpy.shutdown(context=context)


def run(replans: int, speed_error: float, push_m: float, domain_id: int,
        max_goals: int) -> tuple[list[Replan], list[str]]:
    scene = load_scenario(SCENARIO_DIR / "tb3_experiment.yaml")
    start, goal = scene.start.pose, scene.goal.pose
    outcomes: list[str] = []
    with running_scene(scene, speed_error, domain_id) as (executor, robot):
        while len(replans_of(robot.statuses)) < replans and len(outcomes) < max_goals:
            robot.place((start.x, start.y, start.theta))  # back to the start, at rest
            spin_until(executor, lambda: False, 0.3)
            robot.send_goal(goal.x, goal.y, goal.theta)
            count = str(len(outcomes) + 1)
            if push_m and spin_until(executor, lambda: robot.status().get("goal_count") == count
                                     and robot.status().get("last_plan_cause") == PlanCause.OPTIMISE
                                     and robot.status().get("state") == "executing", 10.0):
                spin_until(executor, lambda: False, 0.5)  # on the optimum, in motion
                robot.inject(0.0, push_m, 0.0)
            spin_until(executor, lambda: robot.status().get("goal_count") == count
                       and robot.status().get("state") in TERMINAL, 90.0)
            outcomes.append(f"{robot.status().get('state')}: {robot.status().get('reason')}")
    return replans_of(robot.statuses), outcomes


def table(replans: list[Replan]) -> str:
    rows = [("replan latency (drift seen → plan published)", [r.latency_s for r in replans]),
            ("  of which planner call", [r.planner_s for r in replans]),
            ("  of which waiting for rest + queueing", [r.latency_s - r.planner_s for r in replans])]
    lines = [f"{'quantity (ms)':<46} {'n':>4} {'median':>8} {'p90':>8} {'max':>8}"]
    for name, values in rows:
        ms = np.array(values) * 1e3
        lines.append(f"{name:<46} {len(ms):>4} {statistics.median(ms):>8.0f} {np.percentile(ms, 90):>8.0f} "
                     f"{ms.max():>8.0f}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--replans", type=int, default=20, help="replans to collect (at least)")
    parser.add_argument("--speed-error", type=float, default=0.0, help="wheel speed shortfall (fraction)")
    parser.add_argument("--push-m", type=float, default=0.04, help="sideways push on each goal's optimum (0: none)")
    parser.add_argument("--domain-id", type=int, default=78, help="ROS domain for this run (localhost only)")
    parser.add_argument("--max-goals", type=int, default=30, help="give up after this many goals")
    args = parser.parse_args(argv)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # read by rmw at init: keep the bench private
    replans, outcomes = run(args.replans, args.speed_error, args.push_m, args.domain_id, args.max_goals)
    print(f"\nTurtleBot3 scene (tb3_experiment, burger), wheel speed error {args.speed_error:.0%}, "
          f"a {100 * args.push_m:.0f} cm push a goal, {len(outcomes)} goals:")
    for i, outcome in enumerate(outcomes, 1):
        print(f"  goal {i}: {outcome}")
    if not replans:
        print("no replans observed")
        return 1
    print(table(replans))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
