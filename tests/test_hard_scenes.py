"""Hard scenes: seeded scene families (reproducible, free ends, non-convex walls decomposed),
gear-change segments in TRAJ.json, far-coordinate equivalence, and a 50-obstacle scene planned
and validated. (Time-limit behaviour is tested in test_planner.py.)"""

import json
import math

import numpy as np
import pytest
import shapely

from bomp_core.cli.main import main as bomp_main
from bomp_core.ocp.collocation import lgl_nodes
from bomp_core.geometry.decompose import obstacle_pieces
from bomp_core.planner import BompPlanner, PlannerConfig
from bomp_core.planner.config import InitialGuess
from bomp_core.planner.context import Context
from bomp_core.planner.guesses import simple_guess
from bomp_core.planner.stage1 import Stage1, Stage1Pass
from bomp_core.planner.stage2 import Stage2
from bomp_core.search.config import SearchConfig
from bomp_core.model.problem import Goal, PlanningProblem, Pose, Start, endpoint_collision
from bomp_core.model.scenario import bundled_scenarios
from bomp_core.bench.scenes import (
    FAR_OFFSET_M,
    far_copy,
    hard_set,
    l_corner,
    l_wall,
    narrow_passage,
    parallel_parking,
    perpendicular_parking,
    tb3_room,
    u_bay,
    u_wall,
)
from bomp_core.segments import trajectory_segments
from bomp_core.ocp.trajectory import Trajectory
from bomp_core.validation import validate
from bomp_core.model.vehicles import BURGER, PAPER_CAR


@pytest.fixture(scope="module")
def planner():
    return BompPlanner()


@pytest.fixture(scope="module")
def scenes():
    return hard_set(seed=0)


def _same(a, b) -> bool:
    return (
        a.name == b.name and a.vehicle == b.vehicle and a.start == b.start and a.goal == b.goal
        and len(a.obstacles) == len(b.obstacles)
        and all(np.array_equal(x, y) for x, y in zip(a.obstacles, b.obstacles, strict=True))
    )


def _end_clearance(problem) -> float:
    gaps = [
        shapely.Polygon(problem.footprint_at(pose)).distance(shapely.Polygon(o))
        for pose in (problem.start.pose, problem.goal.pose)
        for o in problem.obstacles
    ]
    return min(gaps)


# ---------------------------------------------------------------------------- generators
def test_hard_set_is_fixed_and_seeded(scenes):
    again = hard_set(seed=0)
    assert len(scenes) >= 30
    assert all(_same(a, b) for a, b in zip(scenes, again, strict=True))
    assert len({p.name for p in scenes}) == len(scenes)
    other = hard_set(seed=1)
    assert not all(_same(a, b) for a, b in zip(scenes, other, strict=True))
    families = ("perp", "para", "passage_paper_car", "passage_burger", "ubay", "lcorner", "tb3room", "_turn", "_far")
    for family in families:
        assert any(family in p.name for p in scenes), family


def test_hard_set_starts_and_goals_are_free(scenes):
    for p in scenes:
        assert endpoint_collision(p) is None, p.name
        assert _end_clearance(p) >= p.safety_margin, p.name


@pytest.mark.parametrize("seed", range(4))
def test_every_family_gives_free_ends_for_other_seeds(seed):
    problems = [
        perpendicular_parking(2 + 19 * seed, seed), perpendicular_parking(5, seed, turn_round=True),
        parallel_parking(2 + 19 * seed, seed), parallel_parking(30, seed, turn_round=True),
        narrow_passage(seed), narrow_passage(seed, BURGER), u_bay(seed), u_bay(seed, BURGER, turn_round=True),
        l_corner(seed), tb3_room(10 + 10 * seed, seed),
    ]
    for p in problems:
        assert _end_clearance(p) >= p.safety_margin, p.name
        assert _same(p, _regenerate(p, seed)), p.name


def _regenerate(p, seed):
    """The same generator call again, picked by name."""
    n = len(p.obstacles)
    if p.name.startswith("perp"):
        return perpendicular_parking(n, seed, turn_round="_turn" in p.name)
    if p.name.startswith("para"):
        return parallel_parking(n, seed, turn_round="_turn" in p.name)
    vehicle = BURGER if "burger" in p.name else PAPER_CAR
    if p.name.startswith("passage"):
        return narrow_passage(seed, vehicle)
    if p.name.startswith("ubay"):
        return u_bay(seed, vehicle, turn_round="_turn" in p.name)
    if p.name.startswith("lcorner"):
        return l_corner(seed)
    return tb3_room(10 + 10 * seed, seed)


@pytest.mark.parametrize("n_cars", [2, 60])
def test_parking_lots_hold_the_requested_number_of_cars(n_cars):
    for make in (perpendicular_parking, parallel_parking):
        p = make(n_cars, 5)
        assert len(p.obstacles) == n_cars and p.vehicle == PAPER_CAR
        cars = shapely.union_all([shapely.Polygon(o) for o in p.obstacles])
        assert cars.area == pytest.approx(n_cars * 4.689 * 1.942, rel=1e-3)  # no two cars overlap


def test_non_convex_walls_are_decomposed_into_convex_pieces():
    for ring in (u_wall(3.0, 5.5, 0.4), l_wall(10.0, 8.0, 0.4)):
        poly = shapely.Polygon(ring)
        assert poly.is_valid and poly.convex_hull.area > 1.2 * poly.area  # truly non-convex
        pieces = obstacle_pieces(ring)
        assert len(pieces) >= 2
        union = shapely.union_all([shapely.Polygon(q) for q in pieces])
        assert union.symmetric_difference(poly).area < 1e-9
    assert len(u_bay(0).obstacles) >= 3 and len(l_corner(0, n_cars=0).obstacles) >= 2


def test_far_copy_shifts_every_coordinate():
    p = u_bay(3)
    far = far_copy(p)
    assert far.start.pose.x == p.start.pose.x + FAR_OFFSET_M and far.goal.pose.y == p.goal.pose.y + FAR_OFFSET_M
    assert all(np.allclose(b - FAR_OFFSET_M, a, atol=1e-6) for a, b in zip(p.obstacles, far.obstacles))


# ---------------------------------------------------------------------------- segments
def _trajectory(vehicle, v, omega_or_rate, t_final_s):
    n = len(v)
    states = np.zeros((len(vehicle.state_names), n))
    return Trajectory(vehicle.state_names, vehicle.control_names, states, np.vstack([v, omega_or_rate]), t_final_s)


def test_segments_follow_the_sign_of_v():
    t = 0.5 * (lgl_nodes(21) + 1.0)  # τ in [0, 1]
    v = 1.5 * np.sin(2 * np.pi * t)  # forward, then reverse
    segs = trajectory_segments(_trajectory(PAPER_CAR, v, np.zeros_like(v), 10.0), PAPER_CAR)
    assert [s.direction for s in segs] == ["forward", "reverse"]
    assert segs[0].start_s == 0.0 and segs[-1].end_s == 10.0 and segs[0].end_s == segs[1].start_s
    assert segs[0].end_s == pytest.approx(5.0, abs=0.1)


def test_segments_see_a_unicycle_turn_in_place_and_ignore_standing():
    t = 0.5 * (lgl_nodes(21) + 1.0)
    v = np.where(t < 0.4, 0.0, 0.2 * np.sin(np.pi * (t - 0.4) / 0.6))
    omega = np.where(t < 0.4, 2.0 * np.sin(np.pi * t / 0.4), 0.0)
    segs = trajectory_segments(_trajectory(BURGER, v, omega, 8.0), BURGER)
    assert [s.direction for s in segs] == ["turn_in_place", "forward"]
    standing = trajectory_segments(_trajectory(BURGER, np.zeros(9), np.zeros(9), 3.0), BURGER)
    assert standing == ()


def test_turn_round_case_has_gear_changes_in_traj_json(tmp_path):
    """S1C3 starts facing away from the goal: TRAJ.json has segments of both directions."""
    out = tmp_path / "traj.json"
    assert bomp_main(["plan", str(bundled_scenarios("S1C3")[0]), "-o", str(out)]) == 0
    doc = json.loads(out.read_text())
    segs = doc["segments"]
    assert len(segs) >= 2 and len({s["direction"] for s in segs}) >= 2
    assert {s["direction"] for s in segs} <= {"forward", "reverse"}
    assert segs[0]["start_s"] == 0.0 and segs[-1]["end_s"] == pytest.approx(doc["t_final_s"])
    assert all(a["end_s"] == b["start_s"] and a["direction"] != b["direction"] for a, b in zip(segs, segs[1:]))
    # each segment's speed has its own sign on the samples inside it (away from the stops)
    t, v = np.array(doc["samples"]["t"]), np.array(doc["samples"]["v"])
    for s in segs:
        inside = (t > s["start_s"] + 0.3) & (t < s["end_s"] - 0.3)
        sign = 1.0 if s["direction"] == "forward" else -1.0
        assert np.all(sign * v[inside] > -1e-6), s


# ---------------------------------------------------------------------------- planning
def test_far_coordinates_plan_exactly_as_near_the_origin(planner):
    near_problem = parallel_parking(6, [0, 9])
    far_problem = far_copy(near_problem)
    near, far = planner.plan(near_problem), planner.plan(far_problem)
    assert near.ok and far.ok, (near.reason, far.reason)
    assert validate(near_problem, near.trajectory).ok and validate(far_problem, far.trajectory).ok
    assert far.trajectory.t_final_s == pytest.approx(near.trajectory.t_final_s, rel=1e-6)
    shifted = far.trajectory.states.copy()
    shifted[:2] -= FAR_OFFSET_M
    # positions near 1e9 m are only representable to 1.2e-7 m
    assert np.allclose(shifted, near.trajectory.states, rtol=0.0, atol=1e-6)
    assert np.allclose(far.trajectory.controls, near.trajectory.controls, rtol=0.0, atol=1e-6)


def test_fifty_car_parking_lot_is_planned_and_validated(planner):
    problem = parallel_parking(50, 11)
    assert len(problem.obstacles) == 50
    result = planner.plan(problem)
    assert result.ok, result.reason
    report = validate(problem, result.trajectory, max_step_m=0.005, max_heading_step_rad=0.005)
    assert report.ok and not report.collisions, report.reasons


def test_l_corner_that_needs_the_thorough_path_is_planned_and_validated(planner):
    """The quick path's stage 1 cuts the L wall between its nodes and stage 2 cannot leave that
    homotopy; stage 1 again from the search guess, with points between the nodes, gets round."""
    problem = next(p for p in hard_set() if p.name == "lcorner_paper_car_25")
    result = planner.plan(problem)
    assert result.ok, result.reason
    assert any(s.name == "stage1-dense" for s in result.stages)
    report = validate(problem, result.trajectory, max_step_m=0.005, max_heading_step_rad=0.005)
    assert report.ok and not report.collisions, report.reasons


@pytest.mark.parametrize("box_y, crosses", [((-0.2, 0.2), True), ((0.05, 0.4), False)])
def test_a_stage1_result_crosses_an_obstacle_when_the_footprint_centroid_enters_it(box_y, crosses):
    """Through a box (the centroid inside it), or along its side (only the footprint's edge in
    it): both overlap the box, only the first crosses it."""
    lo, hi = box_y
    box = np.array([[0.9, lo], [1.1, lo], [1.1, hi], [0.9, hi]])
    problem = PlanningProblem(BURGER, Start(Pose(0.0, 0.0, 0.0)), Goal(Pose(2.0, 0.0, 0.0)), (box,))
    line = Stage1Pass(simple_guess(problem, InitialGuess.LINE, 15), None)
    assert line.collides(Context(problem))
    assert line.crosses(Context(problem)) is crosses


def _pass_by_a_box(stop_crossing: bool) -> tuple[Stage1Pass, Context]:
    """The first stage-1 pass of a line past a box's side (from 0.05 m off it), and its context."""
    box = np.array([[0.9, 0.05], [1.1, 0.05], [1.1, 0.4], [0.9, 0.4]])
    problem = PlanningProblem(BURGER, Start(Pose(0.0, 0.0, 0.0)), Goal(Pose(2.0, 0.0, 0.0)), (box,))
    planner = BompPlanner()
    ctx = Context(problem)
    guess = simple_guess(problem, InitialGuess.LINE, planner.config.stage1.nodes)
    return planner._stage1.run(ctx, guess, planner.config.stage1.between, "stage1", stop_crossing=stop_crossing), ctx


@pytest.mark.parametrize("stop_crossing", [True, False])
def test_a_stage1_pass_with_a_thorough_path_after_it_stops_at_a_result_that_crosses(monkeypatch, stop_crossing):
    """Every result taken to cross: a pass that the thorough path would follow ends at its first
    result, marked; a pass without that option goes on down its ε sequence (two solves here)."""
    monkeypatch.setattr(Stage1Pass, "crosses", lambda self, ctx: True)
    result, ctx = _pass_by_a_box(stop_crossing)
    assert result.traj is not None and result.crossed is stop_crossing
    assert (len(ctx.stages) == 1) is stop_crossing, [s.epsilon for s in ctx.stages]


@pytest.mark.parametrize("crosses", [True, False])
def test_a_crossing_result_ends_the_pass_before_its_slots_are_repaired(monkeypatch, crosses):
    """Every result asks for a slot repair here. One that crosses still ends a pass the thorough
    path follows at once; one that does not is solved again at its ε, with the wider slots."""
    real = Stage1.slot_layout
    monkeypatch.setattr(Stage1, "slot_layout", lambda self, ctx, traj, taus, previous=None, close_only=False:
                        real(self, ctx, traj, taus, previous))
    monkeypatch.setattr(Stage1Pass, "crosses", lambda self, ctx: crosses)
    result, ctx = _pass_by_a_box(stop_crossing=True)
    assert result.traj is not None and result.crossed is crosses
    epsilons = [s.epsilon for s in ctx.stages]
    assert (epsilons == epsilons[:1]) if crosses else (epsilons[:2] == [epsilons[0]] * 2), epsilons


def test_a_stage1_result_through_an_obstacle_goes_to_the_thorough_path_at_once():
    """A 30-box room whose first stage 1 drives the footprint's centroid through a box: stage 2
    from it would go astray, so the dense stage 1 comes next, and its plan validates."""
    problem = tb3_room(30, seed=[2, 30])
    result = BompPlanner().plan(problem, time_limit_s=60.0)
    assert result.ok, result.reason
    names = [s.name for s in result.stages]
    dense = names.index("stage1-dense")
    assert "stage1" in names[:dense] and not any(n.startswith("stage2") for n in names[:dense]), names
    report = validate(problem, result.trajectory, max_step_m=0.005, max_heading_step_rad=0.005)
    assert report.ok and not report.collisions, report.reasons


def test_a_long_path_starts_on_the_retry_nodes_with_points_between_them(monkeypatch):
    """A 50-box room's search path is too long for 15 stage-1 nodes: the first stage 1 is on 30,
    with the thorough path's points between them, and its plan validates."""
    calls, real = [], Stage1.run

    def run(self, ctx, guess, between, name, *rest):
        calls.append((self.config.stage1.nodes, between, name))
        return real(self, ctx, guess, between, name, *rest)

    monkeypatch.setattr(Stage1, "run", run)
    problem = tb3_room(50, seed=[2, 50])
    result = BompPlanner().plan(problem, time_limit_s=60.0)
    assert result.ok, result.reason
    cfg = PlannerConfig().stage1
    assert calls[0] == (cfg.retry_nodes, cfg.dense_between, "stage1"), calls
    report = validate(problem, result.trajectory, max_step_m=0.005, max_heading_step_rad=0.005)
    assert report.ok and not report.collisions, report.reasons


def test_a_path_only_the_coarser_search_found_starts_stage_1_with_points_between_its_nodes(monkeypatch):
    """A 20-box room whose fine search spends its budget (in expansions, not seconds): the path
    of the coarser retry goes through clutter, so the first stage 1 has the thorough path's points
    between its nodes, and its plan validates."""
    calls, real = [], Stage1.run

    def run(self, ctx, guess, between, name, *rest):
        calls.append((self.config.stage1.nodes, between, name))
        return real(self, ctx, guess, between, name, *rest)

    monkeypatch.setattr(Stage1, "run", run)
    problem = tb3_room(20, 0, turn_round=True)
    search = SearchConfig(time_limit_s=math.inf, coarse_time_limit_s=math.inf, max_expansions=2500)
    result = BompPlanner(PlannerConfig(search=search)).plan(problem, time_limit_s=60.0)
    assert result.ok, result.reason
    cfg = PlannerConfig().stage1
    assert calls[0] == (cfg.nodes, cfg.dense_between, "stage1"), calls
    report = validate(problem, result.trajectory, max_step_m=0.005, max_heading_step_rad=0.005)
    assert report.ok and not report.collisions, report.reasons


def test_a_failed_thorough_solve_is_not_retried_on_denser_points(planner, monkeypatch):
    """Denser constraint points after a solve that failed double the NLP and did not converge on
    any scene set: the planner goes on to its next path (more stage-1 nodes, the driven search)."""
    real_solve, labels = Stage2.solve, []

    def thorough_fails(self, ctx, seed, between, name, free_taus=None, options=()):
        traj, out = real_solve(self, ctx, seed, between, name, free_taus, options)
        labels.append(name)
        return (None, out) if name.startswith("stage2-thorough") else (traj, out)

    monkeypatch.setattr(Stage2, "solve", thorough_fails)
    problem = next(p for p in hard_set() if p.name == "lcorner_paper_car_25")
    result = planner.plan(problem)
    thorough = [name for name in labels if name.startswith("stage2-thorough")]
    assert thorough and set(thorough) == {"stage2-thorough"}, labels
    assert "validated with stage 1 on" in result.reason, result.reason  # the next path, in its time
    assert validate(problem, result.trajectory).ok
