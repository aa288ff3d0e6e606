"""The third-party peers of `bomp bench`: OMPL's planners and the search alone, their
paths driven under the vehicle's limits (bomp_core.search.drive) and validated."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from bomp_core.bench.lineup import split_method_names
from bomp_core.bench.methods.ompl import Budget, OmplMethod, OmplPlanner, solve_fresh, turning_radius_m
from bomp_core.bench.methods.search import SearchMethod
from bomp_core.bench.peers import PEER_NAMES
from bomp_core.bench.scenes import narrow_passage
from bomp_core.bench.suite import BenchOptions, run_suite
from bomp_core.model.scenario import bundled_scenarios, load_scenario
from bomp_core.model.vehicles import BURGER, PAPER_CAR, WAFFLE_PI
from bomp_core.ocp.rollout import Motion
from bomp_core.search.drive import UndrivablePath, drive
from bomp_core.search.pieces import Piece
from bomp_core.search.reeds_shepp import end_pose, reeds_shepp_paths
from bomp_core.validation import validate
from plan_checks import assert_at_rest_at_both_ends, assert_limits_hold

# A budget in validity checks, not seconds: what a planner does between checks does not depend on
# the clock, so a seed reproduces its path exactly on a loaded machine too.
CHECKS = Budget(seconds=None, checks=1500)


def _cases():
    return [load_scenario(p) for p in bundled_scenarios("S")[:3]] + [load_scenario(p) for p in bundled_scenarios("tb3")]


def _checked(motion: Motion) -> None:
    """At rest at both ends, and every commanded signal within its limit at every sample."""
    assert_at_rest_at_both_ends(motion)
    assert_limits_hold(motion)


@pytest.mark.parametrize("vehicle", [PAPER_CAR, BURGER, WAFFLE_PI], ids=lambda v: v.name)
def test_driven_reeds_shepp_paths_keep_every_limit_and_follow_the_path(vehicle):
    rng = np.random.default_rng(4)
    radius = turning_radius_m(vehicle, 0.5)
    scale = 4.0 * radius + 0.5
    for _ in range(12):
        start = (0.0, 0.0, float(rng.uniform(-math.pi, math.pi)))
        goal = (float(rng.uniform(-scale, scale)), float(rng.uniform(-scale, scale)), float(rng.uniform(-math.pi, math.pi)))
        path = reeds_shepp_paths(start, goal, radius)[0]
        motion = drive(vehicle, np.array(start), [Piece(k, s) for k, s in path.pieces()])
        _checked(motion)
        assert np.allclose(motion.states[:3, -1], end_pose(start, path), atol=1e-6)


def test_turns_in_place_keep_the_wheel_limits():
    motion = drive(BURGER, np.zeros(3), [Piece(0.0, 0.0, 2.5), Piece(0.0, 0.4), Piece(0.0, 0.0, -1.0)])
    _checked(motion)
    assert np.allclose(motion.states[:3, -1], [0.4 * math.cos(2.5), 0.4 * math.sin(2.5), 1.5], atol=1e-6)


def test_a_path_the_car_cannot_drive_is_reported():
    with pytest.raises(UndrivablePath, match="turn in place"):
        drive(PAPER_CAR, np.zeros(3), [Piece(0.0, 0.0, 1.0)])
    with pytest.raises(UndrivablePath, match="beyond"):
        drive(PAPER_CAR, np.zeros(3), [Piece(2.0, 1.0)])


@pytest.mark.parametrize("planner", [OmplPlanner.BITSTAR, OmplPlanner.RRTCONNECT])
def test_every_ompl_success_is_a_validated_motion(planner):
    problems = _cases() + [narrow_passage(np.random.default_rng(3), vehicle=BURGER)]
    results = [OmplMethod(planner, CHECKS, 1).plan(p) for p in problems]
    assert sum(r.ok for r in results) >= 4
    for r in results:
        if r.ok:
            assert isinstance(r.trajectory, Motion)
            assert validate(r.problem, r.trajectory).ok
            _checked(r.trajectory)
        else:
            assert r.trajectory is None and r.reason


@pytest.mark.parametrize("planner", [OmplPlanner.BITSTAR, OmplPlanner.RRTCONNECT])
def test_a_fixed_seed_reproduces_the_same_path(planner):
    problem = load_scenario(bundled_scenarios("tb3")[0])
    first, again = (solve_fresh(problem, planner, CHECKS, 7) for _ in range(2))
    assert first.exact and len(first.poses) >= 2
    assert np.array_equal(first.poses, again.poses)
    a, b = (OmplMethod(planner, CHECKS, 7).plan(problem) for _ in range(2))
    assert a.ok and b.ok
    assert np.array_equal(a.trajectory.states, b.trajectory.states)


def test_the_search_alone_validates_its_successes():
    results = [SearchMethod().plan(p) for p in _cases()]
    assert len(results) == 5 and all(r.ok for r in results)
    for r in results:
        assert validate(r.problem, r.trajectory).ok
        _checked(r.trajectory)


def test_bench_rows_of_the_peers(tmp_path):
    out = tmp_path / "peers.csv"
    case = str(bundled_scenarios("S")[1])
    names, peers = split_method_names("search,ompl-rrtconnect", PEER_NAMES)
    assert names == () and peers == ("search", "ompl-rrtconnect")
    run_suite(BenchOptions((case,), names, csv_path=out, peers=peers, ompl_budgets_s=(1.0,), ompl_seeds=(1, 2)))
    rows = list(csv.DictReader(out.open()))
    assert [r["method"] for r in rows] == ["search", "ompl-rrtconnect@1s", "ompl-rrtconnect@1s"]
    for r in rows:
        assert {"case", "method", "ok", "T_s", "t_final_s", "v_star", "seed", "budget_s", "smooth"} <= set(r)
        assert r["ok"] != "True" or float(r["t_final_s"]) > 0


def test_unknown_method_names_are_refused():
    with pytest.raises(ValueError, match="ompl-bitstar"):
        split_method_names("bomp,ompl-nope", PEER_NAMES)
