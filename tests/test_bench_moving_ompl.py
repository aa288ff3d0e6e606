"""The OMPL space-time peer of `bomp bench --cases moving` (`ompl-st`): space-time edges timed as
they are driven, and RRTConnect's plans judged by the one validation against the true motion."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bomp_core.bench.methods.ompl import Budget
from bomp_core.bench.methods.ompl_spacetime import SpaceTimeMethod, solve_fresh
from bomp_core.bench.methods.spacetime_edges import Checker, edge_pieces, space_time, timed_motion
from bomp_core.bench.moving import MovingRow, OmplRuns, print_moving_table, run_moving
from bomp_core.bench.moving_scenes import corridor_crossing
from bomp_core.cli.main import main
from bomp_core.model.problem import PlanningProblem
from bomp_core.planner import PlanStatus
from bomp_core.search.drive import drive
from bomp_core.validation import validate
from plan_checks import assert_at_rest_at_both_ends, assert_limits_hold

# A budget in validity checks, not seconds: a seed then reproduces the plan on a loaded machine.
CHECKS = Budget(seconds=None, checks=4000)
# A crossing whose person walks through the straight drive at full speed.
CROSSING_SEED = 1


def _straight_drive(problem: PlanningProblem):
    a, b = problem.start.pose.as_array(), problem.goal.pose.as_array()
    return drive(problem.vehicle, a, edge_pieces(a, b, space_time(problem).static.radius_m), problem.beta)


def _moving_hits(problem: PlanningProblem, report) -> list:
    return [c for c in report.collisions if c.obstacle in problem.moving_indices]


def test_the_straight_drive_of_the_crossing_scene_is_hit_by_the_person():
    problem = corridor_crossing(CROSSING_SEED)
    report = validate(problem, _straight_drive(problem))
    assert not report.ok
    assert _moving_hits(problem, report)


def test_an_edge_must_go_forward_in_time_and_leave_time_for_its_drive():
    problem = corridor_crossing(CROSSING_SEED)
    checker = Checker(problem, space_time(problem))
    a, b = problem.start.pose.as_array(), problem.start.pose.as_array() + np.array([0.3, 0.0, 0.0])
    duration = checker.leg(a, b).duration_s
    assert checker.edge_free(a, 0.0, b, duration + 0.01)
    assert not checker.edge_free(a, 0.0, b, 0.9 * duration)  # faster than the drive
    assert not checker.edge_free(b, duration + 0.01, a, 0.0)  # back in time


def test_an_edge_is_checked_where_the_person_is_when_the_robot_gets_there():
    problem = corridor_crossing(CROSSING_SEED)
    checker = Checker(problem, space_time(problem))
    a, b = problem.start.pose.as_array(), problem.goal.pose.as_array()
    duration = checker.leg(a, b).duration_s
    assert not checker.edge_free(a, 0.0, b, duration + 0.01)  # the straight drive at once: the person crosses it
    waits = [t for t in np.arange(1.0, 30.0, 1.0) if checker.edge_free(a, 0.0, b, duration + t)]
    assert waits  # standing at the start first lets the person pass


def test_the_driven_motion_keeps_to_the_times_that_were_checked():
    problem = corridor_crossing(CROSSING_SEED)
    checker = Checker(problem, space_time(problem))
    a, b = problem.start.pose.as_array(), problem.goal.pose.as_array()
    mid = np.array([2.0, 0.25, 0.3])
    t_mid = checker.leg(a, mid).duration_s + 2.0
    states = np.array([[*a, 0.0], [*mid, t_mid], [*b, t_mid + checker.leg(mid, b).duration_s + 1.5]])
    motion = timed_motion(checker, states)
    assert_at_rest_at_both_ends(motion)
    assert_limits_hold(motion)
    assert motion.t_final_s == pytest.approx(states[-1, 3])
    poses = motion.at(states[:, 3])[0][:3].T
    assert np.allclose(poses[:, :2], states[:, :2], atol=1e-6)
    assert np.allclose(np.cos(poses[:, 2] - states[:, 2]), 1.0, atol=1e-9)


def test_the_space_time_plan_validates_against_the_true_motion_of_a_crossing_person():
    problem = corridor_crossing(CROSSING_SEED)
    result = SpaceTimeMethod(CHECKS, seed=1).plan(problem)
    assert result.status is PlanStatus.SUCCESS, result.reason
    report = validate(problem, result.trajectory)
    assert report.ok, report.reasons
    assert 0.0 < report.min_clearance_moving_m < math.inf
    # It does not drive straight through: it arrives later than the straight drive would.
    assert result.trajectory.t_final_s > _straight_drive(problem).t_final_s


def test_a_seed_reproduces_the_space_time_path():
    problem = corridor_crossing(CROSSING_SEED)
    first, second = (solve_fresh(problem, CHECKS, 3) for _ in range(2))
    assert first.exact and second.exact
    assert np.array_equal(first.poses, second.poses)


def test_the_moving_bench_prints_the_space_time_rows(capsys):
    rows = run_moving(("ompl-st",), seeds=1, car_seeds=0, ompl=OmplRuns((2.0,), (1,)))
    assert [r.method for r in rows] == ["ompl-st@2s"] * 4
    assert {r.family for r in rows} == {"tb3"}
    print_moving_table(rows)
    assert "ompl-st@2s" in capsys.readouterr().out.split("moving obstacles")[-1]


def test_the_moving_bench_names_an_unknown_method():
    assert main(["bench", "--cases", "moving", "--methods", "frozen,ompl-bogus"]) == 2
    assert main(["bench", "--cases", "moving", "--methods", "ompl-st", "--ompl-seeds", "one"]) == 2


def test_the_moving_table_leaves_out_a_family_a_method_does_not_run_on(capsys):
    tb3 = MovingRow("corr_cross_0", "tb3", "ompl-st@2s", True, 20.0, 0.3, 1.0, "")
    car = MovingRow("park_ped_0", "car", "search", True, 25.0, 1.0, 0.3, "")
    print_moving_table([tb3, car])
    table = capsys.readouterr().out.split("\n")
    assert [line.split()[:2] for line in table[3:] if line.strip()] == [["tb3", "ompl-st@2s"], ["car", "search"]]
