"""The comparison methods of `bomp bench`: their collision formulations, a reduced bench, and the
appendix's stage-1 variable count."""

from __future__ import annotations

import csv
import json
import math

import casadi as ca
import numpy as np
import pytest
import shapely

from bomp_core.bench.suite import result_row
from bomp_core.bench.table import summary_stats
from bomp_core.cli.main import main
from bomp_core.geometry.polygons import halfplanes, transform
from bomp_core.bench.methods import (
    METHOD_NAMES,
    disc_cover,
    expand_method_names,
    make_method,
    metric_margin_m,
    obca_dual_seed,
    obca_terms,
    triangle_fan_ratio,
)
from bomp_core.ocp.nlp import NlpBuilder
from bomp_core.planner import BompPlanner, PlannerConfig, Stage1Config
from bomp_core.bench.scaling import COUNTS, appendix_stage1_variables, corridor_scene, growth_exponent, lane_clearance_m
from bomp_core.model.scenario import SCENARIO_DIR, load_scenario
from bomp_core.validation import validate
from bomp_core.model.vehicles import PAPER_CAR, footprint_array

CASE = SCENARIO_DIR / "S1C2.yaml"
RECT = np.array([[0.0, 0.0], [4.0, 0.0], [4.0, 2.0], [0.0, 2.0]])


@pytest.fixture(scope="module")
def case_results():
    problem = load_scenario(CASE)
    return problem, {name: make_method(name).plan(problem) for name in METHOD_NAMES}


def test_reduced_bench_every_success_validates(case_results):
    problem, results = case_results
    assert results["bomp"].ok, results["bomp"].reason
    for name, result in results.items():
        row = result_row(problem.name, name, result)
        assert row["ok"] == result.ok
        if result.ok:
            # Re-check in the caller's frame, independently of the method's own report.
            assert result.validation is not None and result.validation.ok, name
            assert validate(problem, result.trajectory).ok, name
            assert math.isfinite(row["v_star"]) and row["T_s"] > 0
        else:
            assert result.trajectory is None and result.reason, name
    rows = [result_row(problem.name, n, r) for n, r in results.items()]
    stats = summary_stats(rows, METHOD_NAMES)
    assert stats["bomp"]["ratio_to_bomp"] == pytest.approx(1.0)
    assert all(s["validated"] <= s["cases"] for s in stats.values())


def test_bench_cli_writes_csv_and_plot(tmp_path):
    out, png = tmp_path / "b.csv", tmp_path / "b.png"
    assert main(["bench", "--cases", str(CASE), "--methods", "obca15,circles", "--csv", str(out), "--plot", str(png)]) == 0
    rows = list(csv.DictReader(out.open()))
    assert [r["method"] for r in rows] == ["obca15", "circles"]
    assert png.stat().st_size > 1000


def test_bench_warm_start_plans_the_scenario_cases_from_the_search(tmp_path):
    """--warm-start: BOMP as `bomp plan` runs it (the search's guess); by default the straight line."""
    for flag, first_stage in (([], "stage1"), (["--warm-start"], "search")):
        plans = tmp_path / (flag[0].strip("-") if flag else "line")
        assert main(["bench", "--cases", str(CASE), "--methods", "bomp", "--plans", str(plans), *flag]) == 0
        doc = json.loads((plans / f"{CASE.stem}.bomp.json").read_text())
        assert doc["status"] == "success" and doc["stats"]["stages"][0]["name"] == first_stage


def test_method_names_expand():
    assert expand_method_names("bomp,obca") == ("bomp", "obca15", "obca30")
    with pytest.raises(ValueError):
        expand_method_names("bomp,rrt")


def _ratio(point: np.ndarray, polygon: np.ndarray) -> float:
    p = ca.SX.sym("p", 2)
    area = float(shapely.Polygon(polygon).area)
    fn = ca.Function("r", [p], [triangle_fan_ratio(p, ca.DM(polygon.T), area)])
    return float(fn(point))


def test_area_criterion_ratio_is_one_inside_and_grows_outside():
    for inside in ([2.0, 1.0], [0.5, 1.9], [4.0, 1.0]):  # the last on an edge
        assert _ratio(np.array(inside), RECT) == pytest.approx(1.0, abs=1e-3)
    # Beyond a long edge by d the fan exceeds the area by (edge length) d: ratio 1 + d / width.
    assert _ratio(np.array([2.0, 2.1]), RECT) == pytest.approx(1.0 + 0.1 / 2.0, abs=1e-3)
    assert _ratio(np.array([6.0, 3.0]), RECT) > 1.025


def test_obca_dual_certifies_distance_at_separated_pose():
    problem = load_scenario(CASE)
    d_min = metric_margin_m(problem)
    foot = footprint_array(PAPER_CAR)
    obstacle = transform(RECT, 6.0, 0.5, 0.3)
    pose = np.array([0.0, 0.0, 0.2])
    dist = shapely.Polygon(transform(foot, *pose)).distance(shapely.Polygon(obstacle))
    assert dist > d_min
    a_mat, b_vec = halfplanes(obstacle)
    g_mat, g_vec = halfplanes(foot)
    # The closed-form seed is an optimal dual: feasible, and its value is the distance.
    lam, mu = obca_dual_seed(pose, foot, obstacle)
    value, eq, norm = (float(v) if v.numel() == 1 else np.asarray(v).ravel()
                       for v in obca_terms(ca.DM(pose), ca.DM(a_mat), ca.DM(b_vec), g_mat, g_vec, ca.DM(lam), ca.DM(mu)))
    assert np.all(lam >= 0) and np.all(mu >= 0)
    assert np.max(np.abs(eq)) < 1e-9 and norm <= 1.0 + 1e-9
    assert value == pytest.approx(dist, abs=1e-6)
    # The OBCA constraint as declared: the best certificate over all duals is the distance too.
    b = NlpBuilder()
    lam_s, mu_s = b.var("lam", len(b_vec)), b.var("mu", len(g_vec))
    val, eq_s, norm_s = obca_terms(ca.DM(pose), ca.DM(a_mat), ca.DM(b_vec), g_mat, g_vec, lam_s, mu_s)
    b.con("eq", eq_s)
    b.con("norm", norm_s)
    nlp = b.build(-val, "ipopt", {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes"})
    call = nlp.new_call()
    call.set_var_bounds("lam", 0.0, np.inf)
    call.set_var_bounds("mu", 0.0, np.inf)
    call.set_con_bounds("eq", 0.0, 0.0)
    call.set_con_bounds("norm", -np.inf, 1.0)
    out = call.run()
    assert out.success and -out.f == pytest.approx(dist, abs=1e-5) and -out.f >= d_min


def test_obca_plan_keeps_d_min_at_its_nodes(case_results):
    problem, results = case_results
    result = results["obca30"]
    assert result.ok, result.reason
    d_min = metric_margin_m(problem)
    for pose in result.collocated.states[:3].T:
        foot = shapely.Polygon(transform(footprint_array(problem.vehicle), *pose))
        assert min(foot.distance(shapely.Polygon(o)) for o in problem.obstacles) >= d_min - 1e-4


def _covered(polygon: np.ndarray, discs: np.ndarray) -> bool:
    poly = shapely.Polygon(polygon)
    lo, hi = polygon.min(axis=0), polygon.max(axis=0)
    xs, ys = np.meshgrid(np.linspace(lo[0], hi[0], 60), np.linspace(lo[1], hi[1], 60))
    pts = np.column_stack([xs.ravel(), ys.ravel()])
    inside = pts[shapely.contains_xy(poly, pts[:, 0], pts[:, 1])]
    pts = np.concatenate([inside, polygon])
    gap = np.linalg.norm(pts[:, None, :] - discs[None, :, :2], axis=2) - discs[None, :, 2]
    return bool(np.all(np.min(gap, axis=1) <= 1e-9))


def test_three_discs_cover_their_polygons():
    car = disc_cover(footprint_array(PAPER_CAR))
    assert len(car) == 3 and _covered(footprint_array(PAPER_CAR), car)
    # The paper's "three overlapping circles of radius 1.3 m" for this car: sqrt((L/6)² + (W/2)²).
    assert np.max(car[:, 2]) == pytest.approx(math.hypot(4.689 / 6, 1.942 / 2), abs=1e-6)
    tb3 = load_scenario(SCENARIO_DIR / "tb3_experiment.yaml")
    for obs in tb3.obstacles:  # boxes, a triangle, a pentagon
        assert _covered(obs, disc_cover(obs))


def test_corridor_scenes_are_feasible_by_construction():
    for n in COUNTS:
        problem = corridor_scene(n)
        assert len(problem.obstacles) == n and lane_clearance_m(problem) >= 0.5
        polys = [shapely.Polygon(o) for o in problem.obstacles]
        assert not any(a.intersects(b) for i, a in enumerate(polys) for b in polys[i + 1:])
        # The straight lane is also free for the three-disc covers of car and obstacles.
        car = disc_cover(footprint_array(problem.vehicle))
        need = np.max(car[:, 2] + np.abs(car[:, 1])) + metric_margin_m(problem)
        assert all(np.min(np.abs(disc_cover(o)[:, 1]) - disc_cover(o)[:, 2]) >= need for o in problem.obstacles)
    assert corridor_scene(8).obstacles[3].tolist() == corridor_scene(8).obstacles[3].tolist()  # seeded


def test_stage1_variables_match_the_appendix():
    """6K′ + 1 + 19nK′ with K′ = 15: X (4 × 15), U (2 × 15) and t_f, then per rectangle pair and
    node p, λ ∈ R⁸ and v ∈ R³. The planner adds no auxiliary states in stage 1 (stage1_between
    = 0: all constraint points are nodes). The paper's constraint count (10K′ + 9 + 22nK′) is not
    ours: it counts p, λ ≥ 0 (16 per pair and node) and the state/control bounds as constraints,
    which IPOPT takes here as variable bounds, and ours adds the state bounds between nodes.
    The count is the paper's when every point carries every obstacle (slot filter off); by
    default a point carries only the obstacles near it, which is never more."""
    everything = BompPlanner(PlannerConfig(stage1=Stage1Config(slot_horizon=math.inf, slot_window=1.0)))
    planner = BompPlanner()
    assert everything.config.stage1.between == 0 and everything.config.stage1.nodes == 15
    for problem in (load_scenario(SCENARIO_DIR / "S4C1.yaml"), corridor_scene(2)):
        n = len(problem.obstacles)
        stage1 = next(s for s in everything.plan(problem).stages if s.name == "stage1")
        assert stage1.n_variables == appendix_stage1_variables(n)
        filtered = next(s for s in planner.plan(problem).stages if s.name == "stage1")
        assert filtered.n_variables <= stage1.n_variables
        k = 15
        between_bounds = planner.config.constraints.bound_between * (k - 1)  # the steering angle only
        assert stage1.n_constraints == 4 * k + 2 + between_bounds + 6 * n * k
    assert appendix_stage1_variables(4) == 1231  # the paper's scenario-4 example


def test_growth_exponent_recovers_a_power_law():
    n = [1, 2, 4, 8, 16]
    assert growth_exponent(n, [3.0 * x**1.5 for x in n]) == pytest.approx(1.5)
    assert math.isnan(growth_exponent([4], [1.0]))
