"""Executable plans: the motion the commands produce is the motion that was validated.

Every plan here is replayed open loop from its own samples by tests/replay.py (an RK4 written
apart from bomp_core.ocp.rollout) and checked against its bounds at every sample without allowance.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from bomp_core.planner import BompPlanner, HpMeshConfig, PlannerConfig
from bomp_core.model.problem import Goal, PlanningProblem, Pose, Start
from bomp_core.model.scenario import load_scenario
from bomp_core.segments import trajectory_segments
from bomp_core.model.vehicles import BURGER
from plan_checks import assert_limits_hold
from replay import replay_drift_m

SCENARIOS = Path(__file__).resolve().parents[1] / "bomp_core" / "scenarios"


@pytest.fixture(scope="module")
def planner() -> BompPlanner:
    return BompPlanner()


def test_a_gear_change_parking_replays_within_a_centimetre(planner):
    problem = load_scenario(SCENARIOS / "S1C2.yaml")  # reverse, forward, reverse
    result = planner.plan(problem)
    assert result.ok, result.reason
    motion = result.trajectory
    directions = [s.direction for s in trajectory_segments(motion, problem.vehicle)]
    assert directions.count("reverse") >= 1 and directions.count("forward") >= 1 and len(directions) >= 3
    assert replay_drift_m(motion, problem.vehicle) < 0.01
    assert result.validation.integration_error_m < 0.01
    assert_limits_hold(motion, problem.vehicle)
    assert np.max(np.diff(motion.times_s)) <= 0.05 + 1e-12


def test_the_steering_angle_never_exceeds_its_limit(planner):
    """The paper's cases drive the steering to its limit; no sample may pass it."""
    for case in ("S3C1", "S4C3"):
        problem = load_scenario(SCENARIOS / f"{case}.yaml")
        result = planner.plan(problem)
        assert result.ok, (case, result.reason)
        steer = result.trajectory.states[3]
        assert np.max(np.abs(steer)) >= 0.95 * problem.vehicle.steer_max_rad  # it does use the limit
        assert_limits_hold(result.trajectory, problem.vehicle)
        assert replay_drift_m(result.trajectory, problem.vehicle) < 0.01


def test_a_bang_bang_turtlebot_turn_is_driven_as_planned(planner):
    """Half a turn and a step aside: time-optimal means the wheels at their speed limit most of
    the way (bang-bang), and the commands replay onto the plan."""
    problem = PlanningProblem(BURGER, Start(Pose(0.0, 0.0, 0.0)), Goal(Pose(0.25, 0.25, math.pi), 0.02, 0.05), beta=0.9)
    result = planner.plan(problem)
    assert result.ok, result.reason
    motion = result.trajectory
    rims = np.abs(motion.controls[0]) + 0.5 * BURGER.wheel_separation_m * np.abs(motion.controls[1])
    saturated = np.mean(rims >= 0.99 * BURGER.wheel_rim_speed_max_mps)
    assert saturated > 0.5, saturated
    assert replay_drift_m(motion, BURGER) < 0.005
    assert_limits_hold(motion, BURGER)


def test_a_scene_far_from_the_origin_plans_exactly_like_the_same_scene_at_it(planner):
    """Geometry runs in the problem's local frame: 4.5e9 m away nothing changes (not even the
    area of an obstacle, which in world coordinates would lose every digit). The coordinates are
    multiples of 2⁻⁴, exact at 4.5e9 m too (float64 spacing there: 2⁻²⁰ m), so that the far scene is
    the same scene: 0.8 m would move the goal by 0.2 µm there, and this nonconvex problem may then
    end in another local optimum."""
    box = np.array([[0.3125, -0.3125], [0.5, -0.3125], [0.5, 0.125], [0.3125, 0.125]])  # the way round is above it
    near = PlanningProblem(BURGER, Start(Pose(0.0, 0.0, 0.0)), Goal(Pose(0.8125, 0.0, 0.0), 0.02, 0.05), (box,))
    shift = 4.5e9
    far = near.translated(shift, -shift)
    a, b = planner.plan(near), planner.plan(far)
    assert a.ok and b.ok, (a.reason, b.reason)
    assert b.trajectory.t_final_s == pytest.approx(a.trajectory.t_final_s, rel=1e-6)


def test_mesh_refinement_brings_the_integration_error_under_the_tolerance():
    """From a mesh far too coarse (6 segments of two Radau points for an 8.5 s parking), the
    segment errors refine the mesh until the commanded motion stays within 1 cm of the
    collocated one."""
    coarse = PlannerConfig(hp=HpMeshConfig(sizes=(6, 20, 32), segment_s=100.0, nodes_per_segment=3))
    result = BompPlanner(coarse).plan(load_scenario(SCENARIOS / "S2C1.yaml"))
    names = [s.name for s in result.stages]
    assert any(n.startswith("stage2-mesh") for n in names), names
    first = next(s for s in result.stages if s.name == "stage2")
    assert first.nodes == 6 * 2 + 1
    assert result.ok, result.reason
    assert result.validation.integration_error_m <= coarse.hp.integration_tolerance_m
    assert replay_drift_m(result.trajectory, result.problem.vehicle) < 0.01
    assert result.collocated.mesh.n_nodes > first.nodes


def test_the_plan_document_carries_the_hold_and_samples_that_replay(planner, tmp_path):
    from bomp_core.report import result_to_dict

    problem = load_scenario(SCENARIOS / "tb3_experiment.yaml")
    doc = result_to_dict(planner.plan(problem))
    assert doc["status"] == "success" and doc["control_hold"] == "linear"
    assert doc["sample_step_s"] <= 0.05
    samples = doc["samples"]
    motion = dataclasses.make_dataclass("M", ["times_s", "controls", "states"])(
        np.array(samples["t"]), np.array([samples["v"], samples["omega"]]),
        np.array([samples["x"], samples["y"], samples["theta"]]))
    assert replay_drift_m(motion, problem.vehicle) < 0.005
    assert doc["validation"]["integration_error_m"] < 0.01
