"""End-to-end planning: every paper case and the TurtleBot3 scene come back validated."""

import dataclasses
import json
import math

import numpy as np
from plan_checks import assert_at_rest_at_both_ends, assert_limits_hold
from replay import replay_drift_m
import pytest

from bomp_core.cli.main import main as bomp_main
from bomp_core.geometry.polygons import wrap_angle
from bomp_core.ocp.mesh import Scheme
from bomp_core.planner.result import PlanStatus, StageKind
from bomp_core.planner import BompPlanner, PlannerConfig, Stage1Config, Stage2Config
from bomp_core.model.problem import Goal, PlanningProblem, Pose, Start
from bomp_core.model.scenario import SCENARIO_DIR, bundled_scenarios, load_scenario
from bomp_core.validation import BOUND_REL_TOL, validate
from bomp_core.model.vehicles import BURGER
from bomp_core.bench.scenes import tb3_room

CASES = [p.stem for p in bundled_scenarios("S")] + ["tb3_experiment"]


@pytest.fixture(scope="module")
def planner():
    return BompPlanner()  # shared so the NLPs are built once per structure


@pytest.mark.parametrize("case", CASES)
def test_case_is_planned_and_validated(planner, case):
    problem = load_scenario(bundled_scenarios(case)[0])
    result = planner.plan(problem)
    assert result.ok, result.reason
    traj = result.trajectory
    # Independent, finer check than the planner's own: no footprint vertex moves more than 5 mm.
    report = validate(problem, traj, max_step_m=0.005, max_heading_step_rad=0.005)
    assert report.ok, report.reasons
    assert not report.collisions and report.min_clearance_m > 0.0
    lo_u, hi_u = problem.vehicle.control_bounds()
    assert np.all(traj.controls >= lo_u[:, None] - 1e-6) and np.all(traj.controls <= hi_u[:, None] + 1e-6)
    lo_x, hi_x = problem.vehicle.state_bounds()
    assert np.all(traj.states >= lo_x[:, None] - 1e-6) and np.all(traj.states <= hi_x[:, None] + 1e-6)
    final = traj.states[:, -1]
    goal = problem.goal
    assert np.hypot(final[0] - goal.pose.x, final[1] - goal.pose.y) <= goal.position_tolerance_m + 1e-6
    assert abs(wrap_angle(final[2] - goal.pose.theta)) <= goal.heading_tolerance_rad + 1e-6
    assert np.allclose(traj.states[:3, 0], problem.start.pose.as_array(), atol=1e-6)
    assert_at_rest_at_both_ends(traj)
    assert_limits_hold(traj, rel_tol=BOUND_REL_TOL)
    names = [s.name for s in result.stages]
    assert names[0] == "search" and names[1] == "stage1" and result.stages[1].nodes == 15
    assert any(s.name == "stage2" for s in result.stages)
    assert result.collocated.mesh.scheme is Scheme.LGR
    assert replay_drift_m(traj, problem.vehicle) < 0.01  # the samples are what their commands drive


def test_walled_in_goal_fails_without_a_trajectory(planner):
    walls = [
        [[0.6, 0.3], [1.4, 0.3], [1.4, 0.4], [0.6, 0.4]],
        [[0.6, -0.4], [1.4, -0.4], [1.4, -0.3], [0.6, -0.3]],
        [[0.6, -0.3], [0.7, -0.3], [0.7, 0.3], [0.6, 0.3]],
        [[1.3, -0.3], [1.4, -0.3], [1.4, 0.3], [1.3, 0.3]],
    ]
    problem = PlanningProblem(
        BURGER, Start(Pose(0.0, 0.0, 0.0)), Goal(Pose(1.0, 0.0, 0.0), 0.02, 0.1), tuple(np.array(w) for w in walls)
    )
    result = planner.plan(problem)
    assert not result.ok and result.status == "failed"
    assert result.trajectory is None and "goal unreachable" in result.reason
    # Proved by the search's grid: no NLP was tried.
    assert result.infeasible and [s.kind for s in result.stages] == [StageKind.SEARCH]


def test_start_in_obstacle_is_reported(planner):
    problem = PlanningProblem(
        BURGER, Start(Pose(0.0, 0.0, 0.0)), Goal(Pose(1.0, 0.0, 0.0)),
        (np.array([[-0.05, -0.05], [0.05, -0.05], [0.05, 0.05], [-0.05, 0.05]]),),
    )
    result = planner.plan(problem)  # a post under the robot: it drives off it first
    assert result.ok and result.escape is not None and result.escape.obstacles == (0,)
    refused = BompPlanner(PlannerConfig(escape=False)).plan(problem)
    assert refused.status == "failed" and "start footprint overlaps obstacle 0" in refused.reason


def test_far_from_origin_scene_plans_the_same(planner):
    problem = load_scenario(bundled_scenarios("S2C3")[0])
    near = planner.plan(problem)
    far = planner.plan(problem.translated(1.0e6, -2.0e6))
    assert near.ok and far.ok
    assert far.trajectory.t_final_s == pytest.approx(near.trajectory.t_final_s, rel=1e-6)
    assert np.allclose(far.trajectory.states[0] - 1.0e6, near.trajectory.states[0], atol=1e-6)


def test_cli_plan_writes_trajectory_json(tmp_path, capsys):
    out = tmp_path / "traj.json"
    scenario = str(bundled_scenarios("S2C3")[0])
    assert bomp_main(["plan", scenario, "-o", str(out), "--verbose"]) == 0
    doc = json.loads(out.read_text())
    assert doc["status"] == "success" and doc["model"] == "bicycle"
    for key in ("t", "x", "y", "theta", "v", "steer", "steer_rate"):
        assert key in doc["samples"] and key in doc["nodes"]
    assert np.max(np.diff(doc["samples"]["t"])) <= 0.05 + 1e-12
    assert doc["samples"]["t"][-1] == pytest.approx(doc["t_final_s"])
    stages = doc["stats"]["stages"]
    assert {"name", "epsilon", "nodes", "iterations", "status", "solve_s"} <= set(stages[0])
    assert doc["stats"]["total_s"] > 0
    assert "stage1" in capsys.readouterr().out
    png = tmp_path / "fig.png"
    assert bomp_main(["plot", str(out), "--scenario", scenario, "-o", str(png)]) == 0
    assert png.stat().st_size > 10_000


def test_cli_rejects_bad_scenario(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("vehicle: {model: tank}\nstart: {x: 0, y: 0, theta: 0}\ngoal: {x: 1, y: 0, theta: 0}\n")
    assert bomp_main(["plan", str(bad)]) == 2
    assert "vehicle.model" in capsys.readouterr().err


def test_time_limit_gives_up_quickly_without_an_unvalidated_trajectory(planner):
    problem = load_scenario(bundled_scenarios("S3C1")[0])
    planner.plan(problem)  # build the NLPs first, so the budget measures solving only
    result = planner.plan(problem, time_limit_s=0.05)
    solves = [s for s in result.stages if s.kind is not StageKind.SEARCH]
    # The budget stops the solve it runs out in, at once, and starts none after it.
    assert solves and solves[-1].status == "User_Requested_Stop" and solves[-1].iterations <= 3, solves
    assert result.status in ("failed", "partial")
    assert "time limit" in result.reason
    if result.status == "partial":
        assert validate(problem, result.trajectory).ok
    else:
        assert result.out_of_time  # a plan may exist: the caller can tell lateness from failure
    assert not planner.plan(problem).out_of_time


def test_a_cancelled_plan_stops_its_solve_and_says_it_ran_out_of_time(planner):
    """`cancelled` is polled at every IPOPT iteration: a caller that no longer wants the plan (the
    node, for a superseded request) gets it back at once, FAILED as out of time."""
    problem = load_scenario(bundled_scenarios("tb3_experiment")[0])
    planner.plan(problem)  # built, so that the solves are what runs
    polls = []

    def cancelled() -> bool:
        polls.append(1)
        return len(polls) > 5

    result = planner.plan(problem, cancelled=cancelled)
    solved = [s for s in result.stages if s.kind is not StageKind.SEARCH]
    assert result.status == "failed" and result.out_of_time and "time limit" in result.reason
    assert solved and solved[-1].status == "User_Requested_Stop" and sum(s.iterations for s in solved) <= 6
    assert planner.plan(problem).ok  # nothing of the cancelled call stays behind


def test_validated_stage1_is_returned_as_partial_when_stage2_cannot_run():
    """Stage 1's commands, integrated, validate on a plain drive (on the paper's scenes its
    15-node polynomial strays too far from what its commands drive: the next test)."""
    problem = PlanningProblem(BURGER, Start(Pose(0.0, 0.0, 0.0)), Goal(Pose(1.0, 0.0, 0.0), 0.1, 0.17))
    result = BompPlanner(PlannerConfig(stage2=Stage2Config(between=()))).plan(problem)
    assert result.status == "partial" and not result.ok
    assert result.trajectory is not None and result.collocated.n_nodes == 15
    assert validate(problem, result.trajectory).ok


def test_the_searchs_path_driven_exactly_is_returned_when_nothing_optimised_validates():
    """On S2C3 stage 1's 15-node polynomial strays too far from what its commands drive, and
    without stage 2 nothing optimised validates: the plan is then the search's path, driven
    exactly and validated (PARTIAL), and the reason says why; from another guess, nothing."""
    scene = load_scenario(bundled_scenarios("S2C3")[0])
    result = BompPlanner(PlannerConfig(stage1=Stage1Config(retry_nodes=0), stage2=Stage2Config(between=()))).plan(scene)
    assert result.status == "partial" and result.collocated is None
    assert "returning the search's path, driven exactly" in result.reason
    assert [s.name for s in result.stages][-2:] == ["search", "drive+validate"]
    assert validate(scene, result.trajectory).ok
    assert replay_drift_m(result.trajectory, scene.vehicle) < 1e-3
    line = BompPlanner(PlannerConfig(initial_guess="line", stage2=Stage2Config(between=()))).plan(scene)
    assert line.status == "failed" and line.trajectory is None


def test_a_stage_1_too_coarse_for_the_path_is_solved_again_on_more_nodes():
    """Where Algorithm 1 fails from the search's path, it runs once more on `stage1_retry_nodes`
    stage-1 nodes (a long path through clutter is more than the paper's 15 can follow; 4 nodes
    stand in for too few here): the plan validates and says how; without the retry it does not."""
    scene = load_scenario(bundled_scenarios("tb3_experiment")[0])
    coarse = PlannerConfig(stage1=Stage1Config(nodes=4, retry_nodes=15))
    result = BompPlanner(coarse).plan(scene)
    assert result.status == "success" and "with stage 1 on 15 nodes (on 4: " in result.reason
    assert {s.nodes for s in result.stages if s.kind is StageKind.STAGE1} == {4, 15}
    searches = [s for s in result.stages if s.kind is StageKind.SEARCH and s.nodes in (4, 15)]
    # the retry times the first search's path on its nodes instead of searching again
    assert [(s.nodes, s.status) for s in searches] == [(4, "found"), (15, "found earlier")]
    assert searches[0].iterations > 0 and searches[1].iterations == 0
    assert validate(scene, result.trajectory).ok
    assert replay_drift_m(result.trajectory, scene.vehicle) < 0.01
    without = BompPlanner(dataclasses.replace(coarse, stage1=Stage1Config(nodes=4, retry_nodes=0))).plan(scene)
    assert without.status != "success"


def test_a_search_path_too_long_for_the_stage_1_nodes_goes_to_more_nodes_first():
    """A search path longer than `stage1.long_path_widths` footprint widths per node interval goes
    straight to `stage1.retry_nodes`: on 4 nodes tb3_experiment's path is 1.8 widths an interval,
    so with a limit of 1 the plan validates on 15 at once, from the same path timed on them,
    and stage 1 never runs on 4; with the default limit it runs on 4 first."""
    scene = load_scenario(bundled_scenarios("tb3_experiment")[0])
    long = PlannerConfig(stage1=Stage1Config(nodes=4, retry_nodes=15, long_path_widths=1.0))
    result = BompPlanner(long).plan(scene)
    assert result.status == "success" and result.reason == "validated"
    assert {s.nodes for s in result.stages if s.kind is StageKind.STAGE1} == {15}
    searches = [(s.nodes, s.status) for s in result.stages if s.kind is StageKind.SEARCH]
    assert searches == [(4, "found"), (15, "found earlier")]
    assert validate(scene, result.trajectory).ok
    short = BompPlanner(dataclasses.replace(long, stage1=Stage1Config(nodes=4, retry_nodes=15))).plan(scene)
    assert [s.nodes for s in short.stages if s.kind is StageKind.STAGE1][0] == 4


def test_cli_time_limit_exit_code(tmp_path, capsys):
    out = tmp_path / "traj.json"
    code = bomp_main(["plan", str(bundled_scenarios("S3C1")[0]), "-o", str(out), "--time-limit", "0.01"])
    assert code in (1, 3)
    doc = json.loads(out.read_text())
    assert doc["status"] in ("failed", "partial") and "time limit" in doc["reason"]
    assert (doc["samples"] is None) == (doc["status"] == "failed")


def test_replan_at_the_end_of_a_plan_turns_the_short_way():
    """A drift replan just before the goal starts from the last 3 % of the plan with the heading
    off; the terminal heading is wrap-aware (1 − cos), so a whole extra turn in place would also
    satisfy it. The replan must not add one."""
    from dataclasses import replace as _replace

    base = load_scenario(SCENARIO_DIR / "tb3_experiment.yaml")
    base = _replace(base, goal=Goal(Pose(0.75, 0.75, math.pi / 2), 0.03, 0.05))
    planner = BompPlanner()
    traj = planner.plan(base).trajectory
    t = 0.97 * traj.t_final_s
    states, _ = traj.at(np.array([t]))
    for dth in (-0.3, -0.12, 0.12):
        start = Start(Pose(float(states[0, 0]) + 0.01, float(states[1, 0]), float(states[2, 0]) + dth))
        result = planner.plan(_replace(base, start=start), initial_guess=traj.remainder(t))
        assert result.ok, result.reason
        turned = abs(float(result.trajectory.states[2, -1] - start.pose.theta))
        assert turned < 1.0 and result.trajectory.t_final_s < 1.0, (dth, turned, result.trajectory.t_final_s)


def test_local_refinement_puts_points_only_around_the_contact():
    from bomp_core.ocp.collocation import lgl_nodes
    from bomp_core.planner.points import local_refinement

    tau = lgl_nodes(30)
    hit = 0.5 * (tau[12] + tau[13]) + 0.1 * (tau[13] - tau[12])  # inside interval 12, off its midpoint
    levels: dict[int, int] = {}
    first = local_refinement(tau, np.array([hit]), levels, density=3, previous=1, base=1, pool=48)
    assert levels == {11: 1, 12: 3, 13: 1}
    assert len(first) == 2 and np.all((first > tau[12]) & (first < tau[13]))  # 3 inside, less the midpoint
    second = local_refinement(tau, np.array([hit, hit]), levels, density=7, previous=3, base=1, pool=48)
    assert levels == {11: 3, 12: 7, 13: 3}
    assert np.all((second > tau[11]) & (second < tau[14])) and len(second) == 2 + 6 + 2
    assert set(np.round(first, 12)) <= set(np.round(second, 12))  # points are never taken away
    assert not np.any(np.isclose(second[:, None], tau[None, :]))  # nodes are in the base layout
    spread = np.array([0.5 * (tau[i] + tau[i + 1]) for i in range(0, 29, 4)])
    assert local_refinement(tau, spread, {}, density=15, previous=7, base=1, pool=48) is None


def test_contact_too_widespread_for_the_free_points_ends_the_refinement():
    """A refinement round puts free points around the contact; where contact is everywhere there
    is no round with denser points in every interval (twice the NLP): the next path follows."""
    from bomp_core.ocp.nlp_cache import NlpCache
    from bomp_core.planner.config import InitialGuess
    from bomp_core.planner.guesses import simple_guess
    from bomp_core.planner.stage2 import Stage2
    from bomp_core.validation import ValidationReport

    problem = load_scenario(SCENARIO_DIR / "tb3_experiment.yaml")
    stage2 = Stage2(PlannerConfig(), NlpCache())
    guess = simple_guess(problem, InitialGuess.LINE, 15, 20.0)
    seed = guess.on_mesh(stage2.first_mesh(guess))

    def layout(times_s):
        report = ValidationReport(False, ("bounds",), 1000, 0.01, 0.0, (), 0.5, 0.0, 0.0,
                                  bound_violation_times_s=tuple(times_s))
        return stage2._round_layout(seed, report, {}, density=3, attempt=1)

    between, free = layout([10.0])
    assert between == PlannerConfig().stage2.between[0] and 0 < len(free) <= 6
    everywhere = seed.t_final_s * 0.5 * (1.0 + 0.5 * (seed.tau[:-1] + seed.tau[1:]))
    assert layout(everywhere) is None


def test_a_seed_already_on_a_stage2_mesh_keeps_it():
    """A stage-2 solution (a library entry) starts stage 2 on the mesh its plan validated on, not
    on the next size up that its t_f asks for; other seeds get the mesh their t_f asks for."""
    from bomp_core.ocp.mesh import Mesh
    from bomp_core.ocp.nlp_cache import NlpCache
    from bomp_core.planner.config import InitialGuess
    from bomp_core.planner.guesses import simple_guess
    from bomp_core.planner.stage2 import Stage2

    problem = load_scenario(SCENARIO_DIR / "tb3_experiment.yaml")
    stage2 = Stage2(PlannerConfig(), NlpCache())
    line = simple_guess(problem, InitialGuess.LINE, 15, 11.2)  # 23 segments of 0.5 s: the 32-segment size
    assert stage2.first_mesh(line).n_segments == 32
    solved = line.on_mesh(Mesh.uniform(20, PlannerConfig().hp.nodes_per_segment))
    assert stage2.first_mesh(solved) == solved.mesh
    linear = line.on_mesh(Mesh.uniform(20, 2))  # a caller's Motion, on linear pieces (`as_trajectory`)
    assert stage2.first_mesh(linear).n_segments == 32


def test_an_overlap_covers_a_constraint_point_only_where_its_samples_do():
    """Stage 2 stops refining where a moving obstacle overlaps the motion at one of its own
    constraint points; a contact between two points is for denser points."""
    from bomp_core.planner.points import overlaps_at

    t_final, n_samples = 10.0, 10_001  # a sample every millisecond
    run = np.arange(4.000, 4.300, 0.001)  # one overlap from 4.0 s to 4.3 s
    at = lambda *times_s: 2.0 * np.array(times_s) / t_final - 1.0  # noqa: E731
    assert overlaps_at(at(3.0, 4.15, 6.0), t_final, run, n_samples)  # a point inside the run
    assert overlaps_at(at(3.9995), t_final, run, n_samples)  # a point at its edge
    assert not overlaps_at(at(3.9, 4.4), t_final, run, n_samples)  # the run between two points
    split = np.concatenate([np.arange(4.0, 4.1, 0.001), np.arange(4.2, 4.3, 0.001)])
    assert not overlaps_at(at(4.15), t_final, split, n_samples)  # a point in the gap of two runs
    assert not overlaps_at(at(4.15), t_final, np.empty(0), n_samples)


def test_contact_points_are_the_ends_and_middle_of_each_run_of_contact():
    from bomp_core.planner.points import contact_points

    n_samples = 2001  # sample spacing 0.001 in τ
    run_a = np.arange(-0.5, -0.49, 0.001)  # 10 samples in a row
    run_b = np.array([0.3])  # a single sample, well apart
    points = contact_points(np.concatenate([run_b, run_a]), n_samples)
    assert np.allclose(points, [run_a[0], run_a[5], run_a[-1], 0.3])
    assert len(contact_points(np.empty(0), n_samples)) == 0


def test_a_round_whose_points_do_not_fit_puts_them_at_a_graze():
    """The third refinement round's 7 points an interval do not fit the 6 free points of a
    segment: at a graze the round keeps the round before's free points and adds three at the
    contact; where the motion runs through an obstacle (contact at over 5 % of the samples),
    the rounds end."""
    from bomp_core.planner.points import contact_points
    from bomp_core.planner.stage2 import CONTACT_POINTS_MAX_SHARE
    from bomp_core.validation import Collision, ValidationReport

    scene = load_scenario(bundled_scenarios("tb3_experiment")[0])
    planner = BompPlanner()
    last = planner.plan(scene).collocated
    n_samples = 4000
    graze_s = last.t_final_s * (0.4 + 0.001 * np.arange(8))

    def report(times_s):
        return ValidationReport(False, ("contact",), n_samples, 0.001, 0.0,
                                tuple(Collision(float(t), 0) for t in times_s), 0.0, 0.0, 0.0)

    previous = np.array([-0.9])
    between, free = planner._stage2._round_layout(last, report(graze_s), {}, 7, 2, previous)
    hits = 2.0 * graze_s / last.t_final_s - 1.0
    assert between == PlannerConfig().stage2.between[0]
    assert np.allclose(free, np.union1d(previous, contact_points(hits, n_samples))) and len(free) == 4
    through_s = np.linspace(0.3, 0.5, int(0.1 * n_samples)) * last.t_final_s
    assert len(through_s) > CONTACT_POINTS_MAX_SHARE * n_samples
    assert planner._stage2._round_layout(last, report(through_s), {}, 7, 2, previous) is None


def test_refinement_rounds_are_local_and_validate_a_turn_round_parking():
    """The 4-car turn-round perpendicular parking needs refinement rounds; they run on the small
    free-point NLP (not points in every interval) and the result validates."""
    from bomp_core.bench.scenes import hard_set

    problem = next(p for p in hard_set() if p.name == "perp04_turn_06")
    result = BompPlanner().plan(problem)
    assert result.ok, result.reason
    assert validate(problem, result.trajectory, max_step_m=0.005, max_heading_step_rad=0.005).ok
    first = next(s for s in result.stages if s.name == "stage2")
    refine = [s for s in result.stages if "refine" in s.name]
    assert refine, [s.name for s in result.stages]
    # The base round's NLP plus the free points of every segment: per point its states and 4
    # APMJ weights per slot.
    cfg = PlannerConfig()
    per_point = len(problem.vehicle.state_names) + 4 * cfg.stage2.slots
    pools = {cfg.stage2.refine_per_segment * size * per_point for size in cfg.hp.sizes}
    assert all(s.n_variables - first.n_variables in pools for s in refine), [s.n_variables for s in refine]


def test_a_refinement_round_has_its_own_iteration_cap():
    """`stage2.refine_max_iter` caps the refinement rounds only: the first round of the turn-round
    parking takes more iterations than the cap of 3 and converges; its refinement round stops."""
    from bomp_core.bench.scenes import hard_set

    problem = next(p for p in hard_set() if p.name == "perp04_turn_06")
    result = BompPlanner(PlannerConfig(stage2=Stage2Config(refine_max_iter=3))).plan(problem)
    first = next(s for s in result.stages if s.name == "stage2")
    refine = next(s for s in result.stages if s.name == "stage2-refine1")
    assert first.status == "Solve_Succeeded" and first.iterations > 3
    assert (refine.status, refine.iterations) == ("Maximum_Iterations_Exceeded", 3)


def test_a_solve_far_from_feasible_is_stopped_by_the_callers_rule():
    """`NlpCall.run(feasible_by=...)`: min x² subject to x² + 1 = 0 (no iterate can come within
    1 of it) stops at the rule's iteration, with its own status, where IPOPT on its own takes
    longer to call it infeasible; x² = 4, met within the rule's iterations, solves as without it."""
    from bomp_core.ocp.nlp import FAR_FROM_FEASIBLE, FeasibleBy, NlpBuilder

    def solve(constraint, objective, x0: float, rule: FeasibleBy | None):
        b = NlpBuilder()
        x = b.var("x", 1)
        b.con("c", constraint(x))
        options = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes"}
        call = b.build(objective(x), "ipopt", options).new_call()
        call.set_x0("x", x0)
        call.set_con_bounds("c", 0.0, 0.0)
        return call.run(feasible_by=rule)

    never_feasible = (lambda x: x ** 2 + 1.0, lambda x: x ** 2, 3.0)
    stopped = solve(*never_feasible, FeasibleBy(0, 4, 0.5))
    assert stopped.status == FAR_FROM_FEASIBLE and not stopped.converged and stopped.iterations <= 4
    unstopped = solve(*never_feasible, None)
    assert unstopped.status == "Infeasible_Problem_Detected" and unstopped.iterations > 4
    feasible = solve(lambda x: x ** 2 - 4.0, lambda x: (x - 3.0) ** 2, 0.5, FeasibleBy(0, 20, 1e-3))
    assert feasible.converged and abs(feasible.value("x")[0, 0] - 2.0) < 1e-6


def test_a_lost_stage_2_is_stopped_and_a_later_path_validates(monkeypatch):
    """tb3room30_1: stage 2 from the 15-node stage 1 ran t_f off towards its bound, to the
    iteration cap (150); it stops at its 50th iterate, none of the 40th to 50th having come near
    feasibility (`LOST_FEASIBILITY`), and the plan validates on the paths that follow. That stage 1
    crosses a box, from which the planner no longer tries stage 2 (`Stage1Pass.crosses`): the
    test turns that off to get the solve."""
    from bomp_core.ocp.nlp import FAR_FROM_FEASIBLE
    from bomp_core.planner.stage1 import Stage1Pass
    from bomp_core.planner.stage2 import LOST_FEASIBILITY

    monkeypatch.setattr(Stage1Pass, "crosses", lambda self, ctx: False)
    scene = dataclasses.replace(tb3_room(30, seed=[1, 30]), name="tb3room30_1")
    result = BompPlanner().plan(scene, time_limit_s=60.0)
    first = next(s for s in result.stages if s.name == "stage2")
    assert first.status == FAR_FROM_FEASIBLE and first.iterations <= LOST_FEASIBILITY.last
    assert result.status == "success" and validate(scene, result.trajectory).ok


def test_prebuilt_nlps_serve_the_first_plan_without_a_build():
    problem = load_scenario(SCENARIO_DIR / "tb3_experiment.yaml")
    planner = BompPlanner()
    planner.prebuild(problem.vehicle, problem.beta)
    built = len(planner.cache)
    result = planner.plan(problem)
    assert result.ok
    assert [s.name for s in result.stages if s.build_s > 0] == []
    assert len(planner.cache) == built


def test_a_misspelt_initial_guess_is_named():
    with pytest.raises(ValueError, match="initial_guess must be one of 'search', 'line', 'constant'"):
        PlannerConfig(initial_guess="serach")


def test_a_fresh_planner_loads_the_next_stages_nlps_while_stage_1_solves_and_plans_the_same():
    """A 20-box room whose first stage-1 solve crosses a box, so the thorough path follows at
    once: a second planner on the store the first filled has the stage-2 NLP loading on the
    prefetch thread before it asks for it (the thorough stage 1's, wanted at once, loads beside
    it on the planner's own thread), and makes the same plan."""
    from bomp_core.ocp.nlp_store import NlpStore, default_directory

    problem = tb3_room(20, seed=[2, 20])
    first = BompPlanner(store=NlpStore(default_directory()))  # the test run's store
    before = first.plan(problem, time_limit_s=120.0)
    assert "stage2-thorough" in [s.name for s in before.stages]
    second = BompPlanner(store=NlpStore(default_directory()))
    loaded = second.plan(problem, time_limit_s=120.0)
    assert second.cache.built == 0 and second.cache.prefetched >= 1
    assert loaded.status is before.status is PlanStatus.SUCCESS
    assert [(s.name, s.iterations, s.status) for s in loaded.stages] == [(s.name, s.iterations, s.status)
                                                                          for s in before.stages]
    assert loaded.trajectory.t_final_s == before.trajectory.t_final_s


def test_a_fresh_planner_loads_a_refinement_rounds_nlp_while_the_first_round_solves(monkeypatch):
    """A 20-box room whose first stage 2 touches a box, so that a refinement round follows: a
    second planner on the store the first filled asks for that round's NLP to load after the
    thorough path's stage 1 and before the first round's solve, and makes the same plan."""
    from bomp_core.ocp.nlp_store import NlpStore, default_directory

    problem = tb3_room(20, seed=[3, 20])
    first = BompPlanner(store=NlpStore(default_directory()))  # the test run's store
    before = first.plan(problem, time_limit_s=120.0)
    assert "stage2-refine1" in [s.name for s in before.stages]
    second = BompPlanner(store=NlpStore(default_directory()))
    events = []
    for name in ("prefetch", "get"):
        method = getattr(second.cache, name)
        monkeypatch.setattr(second.cache, name,
                            lambda key, *rest, name=name, method=method: events.append((name, key)) or method(key, *rest))
    loaded = second.plan(problem, time_limit_s=120.0)
    cfg = second.config
    refine = ("prefetch", "stage2", cfg.stage2.refine_per_segment)
    order = [(name, key[0], key[5] if key[0] == "stage2" else key[4]) for name, key in events]
    assert order.index(("prefetch", "stage1", cfg.stage1.dense_between)) < order.index(refine)
    assert order.index(refine) < order.index(("get", "stage2", 0)) < order.index(("get", "stage2", refine[2]))
    assert second.cache.built == 0
    assert loaded.status is before.status is PlanStatus.SUCCESS
    assert [(s.name, s.iterations, s.status) for s in loaded.stages] == [(s.name, s.iterations, s.status)
                                                                          for s in before.stages]
    assert loaded.trajectory.t_final_s == before.trajectory.t_final_s
