"""BOMP among moving obstacles: plans that yield to a crossing, step aside from one coming head-on,
reach a goal after an obstacle has crossed it, hold far from the origin, and static scenes that
plan exactly as they did before obstacles could move."""

from __future__ import annotations

import numpy as np
import pytest

from bomp_core.bench.moving_scenes import corridor_crossing, corridor_goal_crossing, corridor_head_on
from bomp_core.geometry.motion import polygons_at
from bomp_core.model.scenario import load_scenario, SCENARIO_DIR
from bomp_core.ocp.nlp_store import NlpStore, default_directory
from bomp_core.planner.core import BompPlanner
from bomp_core.validation import validate
from test_moving import shapely_hits

TIME_LIMIT_S = 60.0


@pytest.fixture(scope="module")
def planner() -> BompPlanner:
    return BompPlanner(store=NlpStore(default_directory()))


def planned(planner: BompPlanner, problem):
    result = planner.plan(problem, time_limit_s=TIME_LIMIT_S)
    assert result.ok, result.reason
    motion = result.trajectory
    assert validate(problem, motion).ok
    assert shapely_hits(problem, motion) == 0  # an independent replay at the same instants
    return motion


def test_a_crossing_person_is_waited_for_or_passed_behind(planner):
    problem = corridor_crossing(0)
    motion = planned(planner, problem)
    # Frozen where it stood at t = 0, the same planner drives into it.
    frozen = planner.plan(problem.frozen_at(0.0), time_limit_s=TIME_LIMIT_S)
    assert frozen.ok and not validate(problem, frozen.trajectory).ok


def test_a_box_coming_head_on_in_the_corridor_is_stepped_aside_from(planner):
    problem = corridor_head_on(1)
    motion = planned(planner, problem)
    mover = problem.moving_indices[0]
    box_y = float(problem.obstacles[mover][:, 1].mean())
    # Where they pass, the robot's centre is off the box's line by more than their half-widths.
    times = np.linspace(0.0, motion.t_final_s, 400)
    states, _ = motion.at(times)
    box_x = polygons_at(problem.obstacles[mover], problem.motion(mover), times)[:, :, 0].mean(axis=1)
    meet = int(np.argmin(np.abs(box_x - states[0])))
    assert abs(states[1, meet] - box_y) > 0.15 + 0.09


def test_a_goal_a_person_crosses_is_reached_after_the_person_has_passed(planner):
    problem = corridor_goal_crossing(1)
    motion = planned(planner, problem)
    mover = problem.moving_indices[0]
    goal = problem.footprint_at(problem.goal.pose)
    times = np.linspace(0.0, 60.0, 1201)
    places = polygons_at(problem.obstacles[mover], problem.motion(mover), times)
    over = [t for t, p in zip(times, places) if p[:, 1].min() < goal[:, 1].max() and p[:, 1].max() > goal[:, 1].min()
            and p[:, 0].min() < goal[:, 0].max() and p[:, 0].max() > goal[:, 0].min()]
    assert over, "the scene's person must cross the goal"
    assert motion.t_final_s > max(over)


def test_moving_obstacles_plan_the_same_far_from_the_origin(planner):
    near = corridor_head_on(1)
    far = near.translated(4.5e9, -4.5e9)
    a = planner.plan(near, time_limit_s=TIME_LIMIT_S)
    b = planner.plan(far, time_limit_s=TIME_LIMIT_S)
    assert a.ok and b.ok, (a.reason, b.reason)
    assert b.trajectory.t_final_s == pytest.approx(a.trajectory.t_final_s, abs=1e-3)
    assert validate(far, b.trajectory).ok


@pytest.mark.parametrize("name, t_final_s", [("tb3_experiment", 5.293682179010665), ("S2C3", 10.25749878489915)])
def test_static_scenes_keep_their_plans(planner, name, t_final_s):
    """The t_f these scenes had before obstacles could move (the same NLPs, the same iterates)."""
    result = planner.plan(load_scenario(SCENARIO_DIR / f"{name}.yaml"))
    assert result.ok and result.trajectory.t_final_s == pytest.approx(t_final_s, rel=1e-9)
