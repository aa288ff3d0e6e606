"""BOMP among moving obstacles: plans that yield to a crossing, step aside from one coming head-on,
reach a goal after an obstacle has crossed it, hold far from the origin, and static scenes that
plan exactly as they did before obstacles could move."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest
import shapely

from bomp_core.bench.moving_scenes import (
    corridor_crossing, corridor_goal_crossing, corridor_head_on, corridor_slow_ahead, parking_pedestrian,
)
from bomp_core.collision.j2 import mj_eval
from bomp_core.geometry.motion import polygons_at
from bomp_core.geometry.polygons import footprints_at, halfplanes
from bomp_core.model.vehicles import footprint_array
from bomp_core.model.problem import Pose, Start
from bomp_core.model.scenario import load_scenario, SCENARIO_DIR
from bomp_core.ocp.nlp import FAR_FROM_FEASIBLE
from bomp_core.ocp.nlp_store import NlpStore, default_directory
from bomp_core.planner import core
from bomp_core.ocp.mesh import Mesh
from bomp_core.ocp.transcription import Pseudospectral
from bomp_core.planner.context import Budget, Context
from bomp_core.planner.config import PlannerConfig
from bomp_core.planner.core import BompPlanner
from bomp_core.planner.guesses import as_trajectory, default_guess
from bomp_core.planner.quick import search_plan
from bomp_core.validation import validate
from test_moving import shapely_hits

TIME_LIMIT_S = 60.0


@pytest.fixture(scope="module")
def planner() -> BompPlanner:
    return BompPlanner(store=NlpStore(default_directory()))


def planned(planner: BompPlanner, problem):
    return checked(problem, planner.plan(problem, time_limit_s=TIME_LIMIT_S))


def checked(problem, result):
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


def test_a_lost_stage_2_is_stopped_early_and_the_next_path_validates(planner):
    """corr_slow_3: stage 2 from the yielding drive takes t_f to 17 times its seed's, and on its
    own runs to its 150 iterations (1.6–1.9 s). None of its 40th to 50th iterates comes within
    5e-3 of the constraints (`LOST_FEASIBILITY`), so it stops at the 50th, and stage 1's path
    validates."""
    from bomp_core.planner.stage2 import LOST_FEASIBILITY

    problem = corridor_slow_ahead(3)
    result = planner.plan(problem, time_limit_s=TIME_LIMIT_S)
    direct = next(s for s in result.stages if s.name == "stage2-direct")
    assert direct.status == FAR_FROM_FEASIBLE and direct.iterations <= LOST_FEASIBILITY.last
    checked(problem, result)
    assert result.stages[-1].name == "stage2" and result.stages[-1].converged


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


@pytest.mark.parametrize("seed", [0, 3])
def test_the_search_plan_from_a_start_in_motion_brakes_then_yields(seed):
    # A replan that takes over from a running plan starts at its commands: the search's plan,
    # the fallback when the optimum does not come in time, brakes to rest first, then yields.
    problem = corridor_crossing(seed)
    moving = dataclasses.replace(problem, start=Start(Pose(0.6, 0.0, 0.0), v_mps=0.22, omega_radps=0.1))
    result = search_plan(moving)
    assert result.ok, result.reason
    motion = result.trajectory
    assert np.allclose(motion.commanded[:, 0], [0.22, 0.1])
    assert validate(moving, motion).ok and shapely_hits(moving, motion) == 0
    v = motion.commanded[0]
    stop = int(np.argmax(np.abs(v) < 1e-12))
    assert 0 < stop and np.all(np.diff(v[:stop + 1]) < 0), "it brakes to rest first"
    assert search_plan(dataclasses.replace(moving, start=Start(moving.start.pose))).ok


def test_a_car_in_motion_brakes_with_its_steering_held_before_the_search_plan():
    problem = parking_pedestrian(0)
    start = problem.start
    moving = dataclasses.replace(problem, start=Start(start.pose, 0.1, v_mps=0.8))
    result = search_plan(moving)
    assert result.ok, result.reason
    motion = result.trajectory
    assert motion.commanded[0, 0] == pytest.approx(0.8) and motion.states[3, 0] == pytest.approx(0.1)
    assert validate(moving, motion).ok and shapely_hits(moving, motion) == 0


def test_a_replan_in_motion_out_of_time_among_moving_obstacles_answers_with_the_braking_search_plan(
        planner, monkeypatch):
    # Given the rest of a running plan, with no time for stage 2 (the caller gives up right
    # after the search): what it hands over is the search's plan, braking first, validated.
    problem = corridor_crossing(3)
    moving = dataclasses.replace(problem, start=Start(Pose(0.7, 0.0, 0.0), v_mps=0.22))
    guess = search_plan(dataclasses.replace(moving, start=Start(moving.start.pose))).trajectory
    searched = []

    def search_then_give_up(*args, **kwargs):
        result = search_plan(*args, **kwargs)
        searched.append(result)
        return result

    monkeypatch.setattr(core, "search_plan", search_then_give_up)
    result = planner.plan(moving, guess, cancelled=lambda: bool(searched))
    assert len(searched) == 1
    assert result.status.value == "partial", result.reason
    motion = result.trajectory
    assert motion.commanded[0, 0] == pytest.approx(0.22)
    assert validate(moving, motion).ok and shapely_hits(moving, motion) == 0


def test_a_replan_with_no_time_to_load_its_nlps_hands_over_the_braking_search_plan(tmp_path):
    # A fresh planner (nothing in memory, nothing stored) with 2 s: building a moving NLP would
    # take longer, so none is built; what is handed over in time is the search's plan, braking
    # first, and the NLPs it wanted are there for the caller's idle time.
    fresh = BompPlanner(store=NlpStore(tmp_path))
    problem = corridor_crossing(2)
    moving = dataclasses.replace(problem, start=Start(Pose(0.7, 0.0, 0.0), v_mps=0.22))
    result = fresh.plan(moving, time_limit_s=2.0)
    assert result.status.value == "partial", result.reason
    assert fresh.cache.built == 0 and fresh.cache.wanted
    assert validate(moving, result.trajectory).ok and shapely_hits(moving, result.trajectory) == 0


def test_stage1_with_no_time_for_its_slot_count_pads_a_wider_nlp_in_memory(monkeypatch):
    # Only the widest prebuilt moving stage-1 NLP in memory, and no time to make the one of the
    # scene's own slot count ready: stage 1 solves on the wider one, its extra slots empty, and
    # finds the optimum the exact NLP finds.
    problem = corridor_crossing(2)
    planner = BompPlanner(store=NlpStore(default_directory()))
    stage1 = planner._stage1
    guess = as_trajectory(default_guess(planner.config, problem, []))
    between = planner.config.stage1.between
    exact = stage1.run(Context(problem), guess, between, "stage1")
    needed = exact.out.nlp.nx
    assert len(planner.cache) == 1

    wide = BompPlanner(store=NlpStore(default_directory()))
    wide.prebuild_steps(problem.vehicle, problem.beta, slot_counts=(8,))[-6]()  # the moving stage 1
    (key,) = wide.cache.keys()
    assert key[5].slots == 8 and key[-1] == "moving"
    monkeypatch.setattr(wide.cache, "cost_s", lambda k: 0.0 if k == key else 99.0)
    padded = wide._stage1.run(Context(problem, budget=Budget(time.perf_counter() + 60.0)), guess, between, "stage1")
    assert wide.cache.keys() == [key] and padded.out.nlp.nx > needed
    assert padded.traj.t_final_s == pytest.approx(exact.traj.t_final_s, rel=1e-4)
    times = 0.5 * padded.traj.t_final_s * (Pseudospectral(Mesh.single(planner.config.stage1.nodes))
                                           .constraint_taus(between) + 1.0)
    states, _ = padded.traj.at(times)
    assert problem.timed_obstacles().first_overlap(states[:3].T, times) is None


def test_the_margin_from_moving_obstacles_keeps_its_clearance_in_metres():
    # δ for 5 cm: a box 5 cm beyond the footprint's nearest side has exactly that MJ.
    problem = corridor_head_on(1)
    ctx = Context(problem)
    delta = ctx.clearance_delta(0.05)
    normals, h = halfplanes(ctx.footprint_c)
    k = int(np.argmin(h))
    side = normals[k] * (h[k] + 0.05)
    along = np.array([-normals[k][1], normals[k][0]]) * 0.01
    box = np.array([side - along, side + normals[k] * 0.2 - along, side + normals[k] * 0.2 + along, side + along])
    box = box[np.argsort(np.arctan2(*(box - box.mean(axis=0)).T[::-1]))]  # counter-clockwise
    assert mj_eval(ctx.footprint_c, box).value == pytest.approx(delta, abs=1e-9)
    assert delta > PlannerConfig().moving.margin  # for a burger, 0.2 alone would be 2 cm


def test_a_plan_keeps_its_berth_from_a_box_coming_head_on(planner):
    problem = corridor_head_on(1)
    motion = planned(planner, problem)
    times = np.linspace(0.0, motion.t_final_s, 4000)
    states, _ = motion.at(times)
    feet = shapely.polygons(footprints_at(footprint_array(problem.vehicle), states[:3].T))
    mover = problem.moving_indices[0]
    places = shapely.polygons(polygons_at(problem.obstacles[mover], problem.motion(mover), times))
    # 5 cm at the constraint points; between them the gap closes at the relative speed.
    assert shapely.distance(feet, places).min() >= 0.04
