"""Warm start: Reeds–Shepp paths, the footprint collision checker, Hybrid A* on the bundled scenes
(checked by an independent shapely test along a densely re-sampled path) and the timed guess."""

import dataclasses
import math

import numpy as np
import pytest
import shapely

from bomp_core.geometry.polygons import footprints_at, wrap_angle
from bomp_core.model.problem import Goal, PlanningProblem, Pose, Start
from bomp_core.search.pieces import Piece, sample_pieces, sample_pieces_every
from bomp_core.search.reeds_shepp import end_pose, reeds_shepp_length, reeds_shepp_paths
from bomp_core.model.scenario import SCENARIO_DIR, load_scenario
from bomp_core.geometry.footprint import ObstacleSet, inflate_convex
from bomp_core.bench.scenes import tb3_room
from bomp_core.search.config import SearchConfig
from bomp_core.search.grid import HeuristicGrid
from bomp_core.search.hybrid_astar import hybrid_astar
from bomp_core.search.tree import Context as SearchContext
from bomp_core.model.vehicles import BURGER, PAPER_CAR, footprint_array
from bomp_core.search.warmstart import cruise_speed_mps, search_guess, timed_guess
from plan_checks import assert_footprint_clear, shapely_hits

PAPER_CASES = [f"S{s}C{c}" for s in range(1, 5) for c in range(1, 4)]
SCENES = [*PAPER_CASES, "tb3_experiment"]


def _load(name: str) -> PlanningProblem:
    return load_scenario(SCENARIO_DIR / f"{name}.yaml")


@pytest.fixture(scope="module")
def guesses():
    """One search per scene, shared by the tests below."""
    return {name: search_guess(_load(name)) for name in SCENES}


# ---------------------------------------------------------------------------- Reeds–Shepp
def _pose_error(a, b):
    return max(abs(a[0] - b[0]), abs(a[1] - b[1]), abs(float(wrap_angle(a[2] - b[2]))))


def test_every_reeds_shepp_candidate_ends_at_the_goal():
    rng = np.random.default_rng(3)
    words = set()
    for _ in range(600):
        start, goal = tuple(rng.uniform(-6, 6, 3)), tuple(rng.uniform(-6, 6, 3))
        radius = float(rng.uniform(0.5, 3.5))
        paths = reeds_shepp_paths(start, goal, radius)
        assert paths, (start, goal)
        for path in paths:
            assert _pose_error(end_pose(start, path), goal) < 1e-7, path
            words.add(path.kinds)
    assert len(words) == 18  # LSL, LSR, LRL, LRLR, LRSL, LSRL, LRSR, RSRL, LRSLR and mirror images


def test_reeds_shepp_length_is_the_shortest_candidate():
    rng = np.random.default_rng(5)
    for _ in range(300):
        start, goal = tuple(rng.uniform(-6, 6, 3)), tuple(rng.uniform(-6, 6, 3))
        radius = float(rng.uniform(0.5, 3.5))
        assert reeds_shepp_length(start, goal, radius) == pytest.approx(reeds_shepp_paths(start, goal, radius)[0].length_m,
                                                                        rel=1e-12)


def test_coarse_samples_of_pieces_are_the_full_sampling_thinned():
    rng = np.random.default_rng(6)
    footprint = footprint_array(PAPER_CAR)
    for _ in range(300):
        pieces = tuple(Piece(float(rng.choice([0.0, rng.uniform(-0.3, 0.3)])), float(rng.uniform(-6, 6)),
                             float(rng.choice([0.0, 0.0, rng.uniform(-3, 3)]))) for _ in range(rng.integers(1, 6)))
        pose, step, every = rng.uniform(-10, 10, 3), float(rng.uniform(0.01, 0.5)), int(rng.integers(1, 12))
        full = sample_pieces(pose, pieces, footprint, step).poses
        assert np.array_equal(sample_pieces_every(pose, pieces, footprint, step, every), full[::every])


@pytest.mark.parametrize("r", [1.0, 3.2])
def test_reeds_shepp_known_lengths(r):
    assert reeds_shepp_length((0, 0, 0), (5.0, 0, 0), r) == pytest.approx(5.0)
    assert reeds_shepp_length((0, 0, 0), (-5.0, 0, 0), r) == pytest.approx(5.0)
    for phi in (0.3, 1.0, math.pi / 2, 3.0):  # a single forward or reverse arc
        assert reeds_shepp_length((0, 0, 0), (r * math.sin(phi), r * (1 - math.cos(phi)), phi), r) == pytest.approx(r * phi)
        assert reeds_shepp_length((0, 0, 0), (-r * math.sin(phi), r * (1 - math.cos(phi)), -phi), r) == pytest.approx(r * phi)


def test_reeds_shepp_is_a_metric_invariant_under_rigid_motion():
    rng = np.random.default_rng(7)
    r = 1.7
    for _ in range(200):
        a, b, c = (tuple(rng.uniform(-4, 4, 3)) for _ in range(3))
        ab = reeds_shepp_length(a, b, r)
        # symmetric (the reverse drive of a path is a path) and above the Euclidean distance
        assert ab == pytest.approx(reeds_shepp_length(b, a, r), abs=1e-9)
        assert ab >= math.hypot(b[0] - a[0], b[1] - a[1]) - 1e-9
        # the triangle inequality fails if the solver misses a shorter word
        assert ab <= reeds_shepp_length(a, c, r) + reeds_shepp_length(c, b, r) + 1e-9
        # mirror image and rigid motion
        assert ab == pytest.approx(reeds_shepp_length((a[0], -a[1], -a[2]), (b[0], -b[1], -b[2]), r), abs=1e-9)
        th, dx, dy = rng.uniform(-3, 3, 3)
        ct, st = math.cos(th), math.sin(th)

        def move(p):
            return (ct * p[0] - st * p[1] + dx, st * p[0] + ct * p[1] + dy, p[2] + th)

        assert ab == pytest.approx(reeds_shepp_length(move(a), move(b), r), abs=1e-9)


# ---------------------------------------------------------------------------- collision checking
@pytest.mark.parametrize("name", ["S3C1", "tb3_experiment"])
def test_checker_agrees_with_shapely(name):
    problem = _load(name)
    checker = ObstacleSet(footprint_array(problem.vehicle), problem.obstacles)
    rng = np.random.default_rng(11)
    corners = np.vstack(problem.obstacles)
    lo, hi = corners.min(axis=0) - 2 * checker.radius, corners.max(axis=0) + 2 * checker.radius
    poses = np.column_stack([rng.uniform(lo[0], hi[0], 3000), rng.uniform(lo[1], hi[1], 3000), rng.uniform(-4, 4, 3000)])
    reference = shapely_hits(footprints_at(footprint_array(problem.vehicle), poses), problem)
    assert 0 < reference.sum() < len(poses)
    assert np.array_equal(checker.overlaps(poses), reference)


@pytest.mark.parametrize("name", ["S3C1", "tb3_experiment"])
def test_a_centre_in_an_occupied_grid_cell_always_overlaps(name):
    """The search rejects a shot on the heuristic grid alone when a footprint centre lies in a
    blocked cell; that is only exact if every such pose does overlap an obstacle."""
    problem = _load(name)
    ctx = SearchContext(problem, SearchConfig())
    grid = HeuristicGrid(ctx.lo, ctx.grid_cell, ctx.blocked, ctx.goal[:2])
    rng = np.random.default_rng(5)
    poses = np.column_stack([rng.uniform(ctx.lo[0], ctx.hi[0], 20000), rng.uniform(ctx.lo[1], ctx.hi[1], 20000),
                             rng.uniform(-4, 4, 20000)])
    occupied = grid.occupied(ctx.obstacles.centers(poses))
    assert occupied.sum() > 100  # the test says something
    assert ctx.obstacles.overlaps(poses[occupied]).all()


def test_inflated_footprint_is_offset_by_the_clearance():
    grown = shapely.Polygon(inflate_convex(footprint_array(PAPER_CAR), 0.1))
    assert grown.area == pytest.approx((4.689 + 0.2) * (1.942 + 0.2))


@pytest.mark.parametrize("name", SCENES)
def test_search_finds_a_collision_free_drivable_path(name, guesses):
    problem = _load(name)
    assert guesses[name] is not None
    _, res = guesses[name]
    poses = res.poses
    assert np.allclose(poses[0], problem.start.pose.as_array(), atol=1e-9)
    goal = problem.goal
    assert math.hypot(*(poses[-1, :2] - goal.pose.as_array()[:2])) <= goal.position_tolerance_m
    assert abs(float(wrap_angle(poses[-1, 2] - goal.pose.theta))) <= goal.heading_tolerance_rad
    # independent check: the true footprint at ≤ 1 cm vertex steps misses every obstacle
    assert_footprint_clear(problem, poses)
    _assert_drivable(res, problem.vehicle)


def _assert_drivable(res, vehicle):
    """Each step moves along the heading (forward or back) with dθ = κ ds (ds signed), or turns in place."""
    d_xy = np.diff(res.poses[:, :2], axis=0)
    ds = np.hypot(*d_xy.T)
    d_th = np.diff(res.poses[:, 2])
    dirs, kappa = res.directions[1:], res.curvatures_per_m[1:]
    turn = dirs == 0
    assert np.all(ds[turn] < 1e-9)
    move = ~turn
    half = 0.5 * d_th[move]
    arc = ds[move] * np.divide(half, np.sin(half), out=np.ones_like(half), where=np.abs(half) > 1e-12)
    assert np.allclose(d_th[move], kappa[move] * dirs[move] * arc, atol=1e-9)
    mid = res.poses[:-1, 2][move] + 0.5 * d_th[move]
    chord = d_xy[move] / ds[move, None] * dirs[move, None]
    assert np.allclose(chord, np.column_stack([np.cos(mid), np.sin(mid)]), atol=1e-6)
    if vehicle.is_car:
        assert not turn.any()
        assert np.all(np.abs(kappa) <= math.tan(vehicle.steer_max_rad) / vehicle.wheelbase_m + 1e-9)


def test_start_facing_away_needs_a_gear_change_or_a_turn_round(guesses):
    _, res = guesses["S1C3"]
    heading_travel = float(np.sum(np.abs(np.diff(res.poses[:, 2]))))
    assert res.gear_changes >= 1 or heading_travel >= math.pi - 0.17


def test_the_search_finds_every_bundled_scene_well_within_its_expansion_budget(guesses):
    """Found by the heuristic's guidance, not by exhausting the search (how long it takes is the
    benchmarks' business: `bomp bench --methods search`)."""
    expansions = {name: g[1].expansions for name, g in guesses.items()}
    assert len(expansions) == len(SCENES)
    assert max(expansions.values()) <= SearchConfig().max_expansions // 100, expansions


def _walled(problem: PlanningProblem, gap_m: float) -> PlanningProblem:
    """The goal boxed in by four walls, one of which keeps an opening of gap_m (0: closed)."""
    gx, gy = problem.goal.pose.x + 1.4, problem.goal.pose.y
    half_x, half_y, t = 3.6, 2.1, 0.2

    def box(x0, y0, x1, y1):
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])

    walls = [box(gx - half_x - t, gy - half_y - t, gx + half_x + t, gy - half_y),
             box(gx - half_x - t, gy + half_y, gx + half_x + t, gy + half_y + t),
             box(gx + half_x, gy - half_y, gx + half_x + t, gy + half_y)]
    if gap_m > 0:
        walls += [box(gx - half_x - t, gy - half_y, gx - half_x, gy - 0.5 * gap_m),
                  box(gx - half_x - t, gy + 0.5 * gap_m, gx - half_x, gy + half_y)]
    else:
        walls.append(box(gx - half_x - t, gy - half_y, gx - half_x, gy + half_y))
    return dataclasses.replace(problem, obstacles=tuple(walls))


@pytest.mark.parametrize("gap_m", [0.0, 2.05])
def test_walled_in_goal_returns_none_within_its_expansion_budget(gap_m):
    """Without a clock (no time limit) the search still ends: the closed box is proved
    unreachable by the heuristic grid, the too-narrow gap (2.05 m, narrower than the inflated car)
    when its expansion budget is spent."""
    problem = _walled(_load("S1C1"), gap_m)
    config = SearchConfig(time_limit_s=math.inf, max_expansions=500)
    assert search_guess(problem, config=config) is None


def test_open_gap_is_found():
    problem = _walled(_load("S1C1"), 4.0)
    out = search_guess(problem)
    assert out is not None
    assert_footprint_clear(problem, out[1].poses)


def test_start_at_the_goal_is_a_trivial_path():
    problem = PlanningProblem(BURGER, Start(Pose(0.0, 0.0, 0.0)), Goal(Pose(0.0, 0.0, 0.0)), ())
    traj, res = search_guess(problem, n_nodes=7)
    assert res.length_m == 0.0 and traj.t_final_s > 0
    assert np.allclose(traj.states, 0.0) and np.allclose(traj.controls, 0.0)


# ---------------------------------------------------------------------------- timed guess
@pytest.mark.parametrize("name", SCENES)
def test_timed_guess_respects_limits_and_ends(name, guesses):
    problem = _load(name)
    vehicle = problem.vehicle
    traj, res = guesses[name]
    assert traj.n_nodes == 15 and traj.t_final_s > 0
    assert traj.state_names == vehicle.state_names and traj.control_names == vehicle.control_names
    v = traj.controls[0]
    assert v[0] == 0.0 and v[-1] == 0.0  # exactly: the timed guess starts and ends at rest
    assert np.all(np.abs(v) <= vehicle.v_max_mps)
    assert np.allclose(traj.states[:3, 0], problem.start.pose.as_array())
    assert np.allclose(traj.states[:3, -1], res.poses[-1])
    lo, hi = vehicle.control_bounds()
    assert np.all(traj.controls >= lo[:, None] - 1e-12) and np.all(traj.controls <= hi[:, None] + 1e-12)
    if vehicle.is_car:
        assert np.all(np.abs(traj.states[3]) <= vehicle.steer_max_rad)
    # segments tile [0, t_f] and alternate direction
    seg = res.segments
    assert seg[0].t_start_s == 0.0 and seg[-1].t_end_s == pytest.approx(traj.t_final_s)
    assert all(a.t_end_s == pytest.approx(b.t_start_s) and a.direction != b.direction for a, b in zip(seg, seg[1:]))
    assert sum(s.length_m for s in seg) == pytest.approx(res.length_m)


def test_reverse_segments_drive_with_negative_speed(guesses):
    traj, res = guesses["S1C3"]
    t = traj.node_times
    for seg in res.segments:
        inside = (t > seg.t_start_s + 1e-9) & (t < seg.t_end_s - 1e-9)
        assert np.all(np.sign(traj.controls[0][inside]) == seg.direction)


def test_more_nodes_track_the_path():
    traj_coarse, res = search_guess(_load("S2C3"), n_nodes=15)
    fine = timed_guess(res, PAPER_CAR, 60)
    assert fine.t_final_s == pytest.approx(traj_coarse.t_final_s)
    # every node lies on the searched path
    d = np.min(np.hypot(fine.states[0][:, None] - res.poses[None, :, 0], fine.states[1][:, None] - res.poses[None, :, 1]), axis=1)
    assert np.all(d < 0.05)


def test_cruise_speed_minimizes_the_objective():
    assert cruise_speed_mps(PAPER_CAR, 0.5) == pytest.approx(1.0)  # optimum of t + ∫v²
    assert cruise_speed_mps(BURGER, 0.5) == pytest.approx(0.9 * BURGER.v_max_mps)  # capped
    beta, d = 0.3, 10.0
    v = cruise_speed_mps(PAPER_CAR, beta)
    cost = lambda s: beta * d / s + (1 - beta) * s * d  # noqa: E731
    assert cost(v) <= min(cost(v * 0.9), cost(v * 1.1))


def test_a_search_out_of_budget_in_a_dense_room_finds_its_path_on_a_coarser_lattice():
    """The burger turned away from its goal in a room of 20 boxes: the default lattice needs
    about 13 000 expansions, the coarser one about 1 600 (budgets in expansions, not seconds, so
    that the outcome does not depend on the machine)."""
    room = tb3_room(20, 0, turn_round=True)
    budget = SearchConfig(time_limit_s=math.inf, coarse_time_limit_s=math.inf, max_expansions=2500)
    assert search_guess(room, 15, dataclasses.replace(budget, coarse_factor=0.0)) is None
    found = search_guess(room, 15, budget)
    assert found is not None
    path = found[1]
    assert path.coarse and not search_guess(room, 15, dataclasses.replace(budget, max_expansions=20000))[1].coarse
    assert path.expansions <= budget.max_expansions
    assert np.allclose(path.poses[0], room.start.pose.as_array())
    end = path.poses[-1]
    assert np.hypot(*(end[:2] - room.goal.pose.as_array()[:2])) <= room.goal.position_tolerance_m
    assert_footprint_clear(room, path.poses)


def test_a_search_told_to_stop_ends_at_its_next_expansion_and_tries_no_coarser_retry():
    problem = load_scenario(SCENARIO_DIR / "tb3_experiment.yaml")
    full = hybrid_astar(problem)
    assert full is not None and full.expansions > 40
    polls = []

    def stop_after(n):
        def stop():
            polls.append(1)
            return len(polls) > n
        return stop

    early = hybrid_astar(problem, stop=stop_after(10))
    assert early is None or early.expansions <= 2 * 10  # both trees grow once a poll
    polls.clear()
    assert search_guess(problem, stop=stop_after(0)) is None
    assert len(polls) == 2  # the search's first poll, and the check before a coarser retry
