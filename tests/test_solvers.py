"""The stage-wise reordering for fatrop (bomp_core.ocp.staged) is the planner's NLP, and fatrop
and IPOPT+MUMPS reach the same optimum on it."""

from __future__ import annotations

import numpy as np
import pytest

from bomp_core.bench.solvers import RecordingCache
from bomp_core.model.problem import Goal, PlanningProblem, Pose, Start
from bomp_core.model.vehicles import BURGER, PAPER_CAR
from bomp_core.ocp.mesh import Mesh
from bomp_core.ocp.shared import trajectory_of
from bomp_core.ocp.staged import StagedNlp, fatrop_options
from bomp_core.planner.config import InitialGuess, PlannerConfig
from bomp_core.planner.context import Context
from bomp_core.planner.guesses import simple_guess
from bomp_core.planner.stage2 import Stage2

# beside the straight line from the start to the goal: the optimum touches its margin
BOX = np.array([[0.45, 0.42], [0.65, 0.42], [0.65, 0.62], [0.45, 0.62]])


def _stage2_call(vehicle, goal: Pose, segments: int, free_taus: np.ndarray | None = None):
    """The planner's first stage-2 solve (IPOPT+MUMPS) from a straight-line guess past a box,
    with the NLP call it made."""
    problem = PlanningProblem(vehicle, Start(Pose(0.0, 0.0, 0.0)), Goal(goal), obstacles=(BOX,))
    cfg = PlannerConfig()
    cache = RecordingCache()
    ctx = Context(problem)
    seed = simple_guess(problem, InitialGuess.LINE, cfg.stage1.nodes).on_mesh(Mesh.uniform(segments, cfg.hp.nodes_per_segment))
    traj, out = Stage2(cfg, cache).solve(ctx, seed, cfg.stage2.between[0], "stage2", free_taus)
    nlp, call = cache.calls[-1]
    options = dict(cfg.solver_options) | dict(cfg.stage2.solver_options)
    return ctx, seed.mesh, nlp, call, out, fatrop_options(options)


@pytest.fixture(scope="module")
def burger_case():
    return _stage2_call(BURGER, Pose(1.1, 0.6, 0.0), 6)


def test_the_staged_nlp_is_the_planners_nlp_reordered(burger_case):
    _, mesh, nlp, _, _, options = burger_case
    staged = StagedNlp(nlp, mesh, options)
    lay = staged.layout
    # every original variable has exactly one own place; the rest are copies of break nodes and t_f
    assert np.array_equal(np.sort(lay.var_src[~lay.copy]), np.arange(nlp.nx))
    assert np.array_equal(lay.var_src[lay.primary], np.arange(nlp.nx))
    # every original row appears once; the added rows are the gap rows x_{k+1} − (t_f,k, copy)
    assert np.array_equal(np.sort(lay.row_src[lay.row_src >= 0]), np.arange(nlp.ng))
    assert np.sum(lay.row_src < 0) == sum(lay.nx[1:]) == np.sum(lay.copy)
    assert lay.n_stages == mesh.n_segments + 1
    # at the image of any point, objective and rows equal the original's and the gaps are closed
    f_err, g_err = staged.check(np.random.default_rng(3))
    assert f_err < 1e-12 and g_err < 1e-12


def test_fatrop_and_ipopt_reach_the_same_optimum(burger_case):
    ctx, mesh, nlp, call, ipopt, options = burger_case
    assert ipopt.converged
    ap_val = nlp.con_blocks["ap_val"].slice()
    assert np.min(ipopt.g[ap_val] - call.lbg[ap_val]) < 1e-6  # a collision constraint is active
    out = StagedNlp(nlp, mesh, options | {"mu_init": 0.01}).run(call)
    # Whether fatrop's own termination test passes at this optimum depends on the CPU (on some it
    # stops at the iteration cap there); what it returns must be IPOPT's optimum either way.
    assert out.converged or out.iterations > options["max_iter"], out.status
    assert np.max(np.abs(out.g - np.clip(out.g, call.lbg, call.ubg))) < 1e-8
    assert out.f == pytest.approx(ipopt.f, rel=1e-6)
    a, b = trajectory_of(BURGER, ipopt, mesh), trajectory_of(BURGER, out, mesh)
    assert np.max(np.abs(a.states - b.states)) < 1e-4
    assert a.t_final_s == pytest.approx(b.t_final_s, rel=1e-6)
    # and fatrop's result passes the planner's validation of the driven motion, as IPOPT's does
    assert ctx.check(a).ok and ctx.check(b).ok


def test_a_car_on_a_mesh_reorders_too():
    _, mesh, nlp, _, _, options = _stage2_call(PAPER_CAR, Pose(6.0, 1.0, 0.0), 4)
    staged = StagedNlp(nlp, mesh, options)
    assert staged.layout.nx == (len(PAPER_CAR.state_names) + len(PAPER_CAR.control_names) + 1,) * 5
    f_err, g_err = staged.check(np.random.default_rng(5))
    assert f_err < 1e-12 and g_err < 1e-12


def test_free_constraint_points_keep_the_stage_structure():
    # each free point touches its own segment's nodes only, so it belongs to that stage
    _, mesh, nlp, _, _, options = _stage2_call(BURGER, Pose(1.1, 0.6, 0.0), 3, free_taus=np.array([-0.3, 0.2]))
    staged = StagedNlp(nlp, mesh, options)
    f_err, g_err = staged.check(np.random.default_rng(6))
    assert f_err < 1e-12 and g_err < 1e-12
