"""sim.bench_drift on one short plan (the burger on the TurtleBot3 experiment, one seed): what it
measures is what the node compares, an accurately driven plan stays inside its clearance, and a
slow wheel drifts far more and is caught by the shipped tolerances."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from bomp_core.model.problem import Pose
from bomp_core.planner import BompPlanner
from bomp_ros.execution.follower import Follower
from bomp_ros.world.odometry import Odometry
from bomp_ros.params import execution_config
from sim.bench_drift import SLOW_WHEEL_SCALE, DriftRun, Wheels, drive, node_config, realistic_errors, scene_problem

SEED = 1


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    node = node_config("burger")
    problem = scene_problem("burger", "experiment", node, tmp_path_factory.mktemp("drift"))
    result = BompPlanner().plan(problem)
    assert result.status.executable and result.trajectory is not None, result.reason
    return node, problem, result.trajectory


@pytest.fixture(scope="module")
def nominal(setup) -> DriftRun:
    node, problem, plan = setup
    return drive(problem, plan, execution_config(node), realistic_errors(SEED, node.vehicle))


def test_an_accurately_driven_plan_deviates_a_little_and_stays_clear(setup, nominal):
    node, _, plan = setup
    worst_m, worst_rad = nominal.position_m.max(), nominal.heading_rad.max()
    assert math.isfinite(worst_m) and math.isfinite(worst_rad)
    assert 0.0 < worst_m < nominal.plan_clearance_m
    assert 0.0 < worst_rad < node.replan_heading_tolerance_rad
    assert nominal.contacts == 0 and nominal.truth_clearance_m > 0.0
    # One drift check per control tick over the whole plan, in time order.
    assert abs(len(nominal.times_s) - plan.t_final_s * node.control_rate_hz) <= 2
    assert np.all(np.diff(nominal.times_s) > 0.0)
    assert not nominal.replans(node.replan_position_tolerance_m, node.replan_heading_tolerance_rad)


@pytest.mark.parametrize("tolerances", [(None, None), (0.004, 0.02)], ids=["shipped", "tight"])
def test_the_recorded_deviation_is_the_nodes_comparison(setup, nominal, tolerances):
    """Follower.tracking on every recorded odometry sample replans exactly where the bench
    says the node would (the tight tolerances make both answers occur)."""
    node, _, plan = setup
    cfg = execution_config(node)
    position_m = tolerances[0] or cfg.replan_position_tolerance_m
    heading_rad = tolerances[1] or cfg.replan_heading_tolerance_rad
    cfg = replace(cfg, replan_position_tolerance_m=position_m, replan_heading_tolerance_rad=heading_rad)
    follower = Follower(plan, start_s=0.0)
    node_says = []
    for t_s, (x, y, theta) in zip(nominal.times_s, nominal.odom, strict=True):
        _, pos_err, head_err = follower.tracking(Odometry(Pose(x, y, theta), t_s, t_s), t_s, cfg)
        node_says.append(pos_err > position_m or head_err > heading_rad)
    bench_says = nominal.triggers(position_m, heading_rad)
    assert list(bench_says) == node_says
    if tolerances[0] is not None:
        assert 0 < sum(node_says) < len(node_says)


def test_a_slow_wheel_drifts_farther_and_replans(setup, nominal):
    node, problem, plan = setup
    slow = drive(problem, plan, execution_config(node), realistic_errors(SEED, node.vehicle), Wheels(SLOW_WHEEL_SCALE))
    assert slow.position_m.max() > 3.0 * nominal.position_m.max()
    assert slow.heading_rad.max() > 3.0 * nominal.heading_rad.max()
    assert slow.truth_errors[:, 0].max() > 3.0 * nominal.truth_errors[:, 0].max()
    assert slow.replans(node.replan_position_tolerance_m, node.replan_heading_tolerance_rad)
