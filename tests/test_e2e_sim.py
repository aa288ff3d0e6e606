"""End to end: the real `bomp_planner` drives the real pybullet sim, over DDS on localhost.

Each test runs one episode (`sim.episode_runner.run_episode`) in this process: sim node, planner node
on use_sim_time and a recorder, on a private ROS domain from 80-99 with discovery limited to
localhost. Success is judged on the sim's ground truth, not on the odometry the planner sees.
The sim runs at REAL_TIME_FACTOR; each episode is bounded in wall and sim time.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from sim.episode import (DEMO_ODOMETRY_ERRORS, DEMO_PLANNER_PARAMETERS, GOAL_HEADING_TOLERANCE_RAD, GOAL_POSITION_TOLERANCE_M,
                         EpisodeConfig, EpisodeResult, experiment_scenario)
from sim.episode_runner import run_episode

DOMAIN_IDS = range(80, 100)
# Real time: the sim, the node and the planner share one process and two cores, and faster than
# real time the sim's Python work delays the node's control ticks (GIL) so much that the
# open-loop commands drift into obstacles (contacts in about a third of the runs at 2x).
REAL_TIME_FACTOR = 1.0
WALL_LIMIT_S = 100.0
REST_SPEED_MPS = 0.005
REST_YAW_RATE_RADPS = 0.02




def summary(r: EpisodeResult) -> str:
    return (f"{r.config.robot_model}: {r.final_state} {r.timed_out} ({r.reason}); ground truth "
            f"{r.position_error_m:.3f} m / {r.heading_error_rad:.3f} rad from the goal, {r.contacts} contacts, "
            f"{r.replan_count} replans, plans {[(e.cause, round(e.compute_s, 2)) for e in r.plan_events]}, "
            f"odometry off the truth by {r.odometry_drift_m:.3f} m, {r.wall_s:.1f} s wall")


def assert_arrived(r: EpisodeResult) -> None:
    why = summary(r)
    assert not r.timed_out, why
    assert r.final_state == "succeeded", why
    assert r.contacts == 0, why
    assert r.position_error_m <= GOAL_POSITION_TOLERANCE_M, why
    assert r.heading_error_rad <= GOAL_HEADING_TOLERANCE_RAD, why
    assert r.final_speed_mps < REST_SPEED_MPS, why
    # It really drove there: the goal is not near the start.
    assert math.hypot(r.goal.x - r.start.x, r.goal.y - r.start.y) > 0.5
    assert r.reached(), why


# Episodes that plan once: building every NLP the planner may need would only add minutes.
NO_PREBUILD = (("prebuild_nlps", False),)


def episode(ros_domain: int, **overrides) -> EpisodeResult:
    config = EpisodeConfig(domain_id=ros_domain, real_time_factor=REAL_TIME_FACTOR, wall_time_limit_s=WALL_LIMIT_S,
                           **overrides)
    return run_episode(config)


def test_burger_reaches_the_experiment_goal(ros_domain: int) -> None:
    r = episode(ros_domain, planner_parameters=NO_PREBUILD)
    assert_arrived(r)
    # Error-free encoders: the odometry the planner used agrees with the truth to a few millimetres.
    assert r.odometry_drift_m < 0.01, summary(r)
    # With exact odometry the plan's own commands drive the robot along it: no replan.
    assert r.replan_count == 0, summary(r)
    # A plan was published and driven at speed, open loop on cmd_vel.
    assert r.plans and np.abs(r.commands[:, 1]).max() > 0.1, summary(r)


def test_with_odometry_errors_the_robot_still_arrives(ros_domain: int) -> None:
    """The demo's odometry errors: the robot arrives (judged on the ground truth), and whatever
    replans it needs come from what the errors do, drift off the plan or arriving off the goal.
    (The errors scale travel by about 2 %, which the drift check's time window mostly absorbs as
    being early on the plan; whether a replan follows depends on the run.)"""
    r = episode(ros_domain, odometry_errors=DEMO_ODOMETRY_ERRORS, planner_parameters=DEMO_PLANNER_PARAMETERS)
    assert_arrived(r)
    assert all("(drift)" in c.reason or "(goal not reached)" in c.reason for c in r.replan_triggers), summary(r)
    # The errors were in effect: on the way the odometry wandered measurably off the ground truth
    # (at the end the errors of different legs may happen to cancel).
    idx = np.searchsorted(r.truth[:, 0], r.odom[:, 0]).clip(0, len(r.truth) - 1)
    wander_m = float(np.max(np.hypot(*(r.odom[:, 1:3] - r.truth[idx, 1:3]).T)))
    assert wander_m > 0.005, summary(r)


def boxed_goal_scenario(path: Path) -> Path:
    """The experiment's start; the goal inside a closed 0.5 m box of 5 cm walls, free inside."""
    x0, y0, x1, y1, wall = 0.6, 0.6, 1.2, 1.2, 0.05
    walls = [[[x0, y0], [x1, y0], [x1, y0 + wall], [x0, y0 + wall]],
             [[x0, y1 - wall], [x1, y1 - wall], [x1, y1], [x0, y1]],
             [[x0, y0 + wall], [x0 + wall, y0 + wall], [x0 + wall, y1 - wall], [x0, y1 - wall]],
             [[x1 - wall, y0 + wall], [x1, y0 + wall], [x1, y1 - wall], [x1 - wall, y1 - wall]]]
    scenario = {"name": "boxed_goal", "vehicle": {"model": "unicycle", "preset": "burger"},
                "start": {"x": 0.15, "y": 0.15, "theta": 0.0}, "goal": {"x": 0.9, "y": 0.9, "theta": 0.0},
                "obstacles": walls}
    path.write_text(yaml.safe_dump(scenario))
    return path


def test_goal_behind_walls_fails_with_the_robot_stopped_and_no_contact(ros_domain: int, tmp_path: Path) -> None:
    # The planner cannot prove the box closed; it fails after max_replans (3) calls that each use
    # up the time budget. A 3 s budget keeps that at about 10 s of wall time.
    r = episode(ros_domain, scenario_path=boxed_goal_scenario(tmp_path / "boxed_goal.yaml"),
                planner_parameters=(("planning_timeout_s", 3.0),) + NO_PREBUILD)
    why = summary(r)
    assert not r.timed_out, why
    assert r.final_state == "failed", why
    assert r.contacts == 0, why
    assert r.final_speed_mps < REST_SPEED_MPS and abs(r.final_truth[5]) < REST_YAW_RATE_RADPS, why
    # Nothing that did not validate was executed, and the last commands are zero.
    assert not r.plan_events and not r.plans, why
    after = r.commands[r.commands[:, 0] >= r.finished_s]
    assert len(after) > 0 and not after[:, 1:].any(), why


def test_waffle_pi_reaches_the_experiment_goal(ros_domain: int, tmp_path: Path) -> None:
    # The waffle_pi does not fit the burger scene's gaps; experiment_scenario scales the scene for it.
    # Quick start: the search's path spins the wheels up at 0.7 of their limit, and the exact
    # odometry agrees with the truth (it did not while the sim's contact solver crept: 5.5–12.8 mm).
    # NLPs prebuilt, as the node does by default: built at the goal, the optimum came too late to
    # take over in motion in about one run in five.
    r = episode(ros_domain, robot_model="waffle_pi", scenario_path=experiment_scenario("waffle_pi", tmp_path),
                planner_parameters=())
    assert_arrived(r)
    assert r.odometry_drift_m < 0.01, summary(r)
    # It started on the search's path, and a replan took over: the path's optimum, or on a loaded
    # machine a drift replan that came first (in motion itself an optimum, from rest followed by one).
    causes = [e.cause for e in r.plan_events]
    assert causes[0] == "goal" and len(causes) > 1 and set(causes[1:]) <= {"drift", "optimise"}, summary(r)


SPINNER_STOP_SCRIPT = """
import threading, time, rclpy
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.context import Context
from rclpy.node import Node
from sim.episode_runner import _Spinner

context = Context()
rclpy.init(context=context)
nodes = tuple(Node(f"busy{k}", context=context) for k in range(2))
group = ReentrantCallbackGroup()  # callbacks that may run side by side, and queue
for node in nodes:
    for _ in range(4):
        node.create_timer(0.001, lambda: time.sleep(0.4), callback_group=group)
spinner = _Spinner(nodes, context)
time.sleep(0.3)
spinner.stop()
for node in nodes:
    node.destroy_node()
spinner.check()
rclpy.try_shutdown(context=context)
print("stopped")
"""


def test_no_node_callback_runs_after_the_episode_spinner_stops(ros_domain: int):
    """The episode destroys its nodes right after `_Spinner.stop`. On one MultiThreadedExecutor
    (whose shutdown does not wait for the callbacks its pool has queued), queued callbacks then
    ran on destroyed nodes and raised; "The following exception was never retrieved: cannot use
    Destroyable" came out at the demo's exit, in one of four runs (here, with slow callbacks, in
    every run)."""
    import subprocess
    import sys

    run = subprocess.run([sys.executable, "-c", SPINNER_STOP_SCRIPT], capture_output=True, text=True, timeout=60,
                         cwd=Path(__file__).resolve().parents[1])
    assert run.returncode == 0 and "stopped" in run.stdout, run.stderr
    assert "never retrieved" not in run.stderr and "Destroyable" not in run.stderr, run.stderr
