"""LGL collocation against analytic answers and spectral convergence."""

import numpy as np
import pytest
from numpy.polynomial import legendre as npleg

from bomp_core.ocp.collocation import (
    differentiation_matrix,
    interpolation_matrix,
    lgl_nodes,
    lgl_weights,
    tau_to_time,
    time_to_tau,
)


@pytest.mark.parametrize("n", [2, 3, 5, 15, 30])
def test_nodes_are_endpoints_and_roots_of_legendre_derivative(n):
    tau = lgl_nodes(n)
    assert tau[0] == -1.0 and tau[-1] == 1.0
    assert np.all(np.diff(tau) > 0)
    coeffs = np.zeros(n)
    coeffs[-1] = 1.0
    if n > 2:
        assert np.max(np.abs(npleg.legval(tau[1:-1], npleg.legder(coeffs)))) < 1e-9
    assert np.allclose(tau, -tau[::-1], atol=1e-14)  # symmetric


def test_known_five_node_values():
    tau = lgl_nodes(5)
    assert np.allclose(tau, [-1, -np.sqrt(3 / 7), 0, np.sqrt(3 / 7), 1], atol=1e-15)
    assert np.allclose(lgl_weights(tau), [1 / 10, 49 / 90, 32 / 45, 49 / 90, 1 / 10], atol=1e-15)


@pytest.mark.parametrize("n", [5, 15, 30])
def test_quadrature_exact_to_degree_2n_minus_3(n):
    tau, w = lgl_nodes(n), lgl_weights(lgl_nodes(n))
    for deg in range(2 * n - 2):
        exact = 0.0 if deg % 2 else 2.0 / (deg + 1)
        assert abs(np.dot(w, tau**deg) - exact) < 1e-12, deg
    # degree 2n − 2 is not exact: for P_{n−1}², ∫ = 2/(2n − 1) but the rule gives 2/(n − 1)
    coeffs = np.zeros(n)
    coeffs[-1] = 1.0
    assert np.isclose(np.dot(w, npleg.legval(tau, coeffs) ** 2), 2.0 / (n - 1), rtol=1e-10)


@pytest.mark.parametrize("n", [4, 15, 30])
def test_differentiation_exact_for_polynomials_of_degree_n_minus_1(n):
    tau = lgl_nodes(n)
    d = differentiation_matrix(tau)
    rng = np.random.default_rng(n)
    c = rng.normal(size=n)  # degree n-1
    p = np.polynomial.Polynomial(c)
    assert np.max(np.abs(d @ p(tau) - p.deriv()(tau))) < 1e-9 * max(1.0, np.max(np.abs(p.deriv()(tau))))
    assert np.max(np.abs(d @ np.ones(n))) < 1e-12


def test_differentiation_spectral_convergence_on_smooth_function():
    errors = []
    for n in (4, 8, 12, 16):
        tau = lgl_nodes(n)
        errors.append(np.max(np.abs(differentiation_matrix(tau) @ np.exp(tau) - np.exp(tau))))
    # error falls faster than any power: each +4 nodes gains > 2 orders of magnitude
    assert all(b < a * 1e-2 for a, b in zip(errors, errors[1:-1])), errors
    assert errors[-1] < 1e-11


def test_interpolation_exact_and_affine():
    tau = lgl_nodes(15)
    p = np.polynomial.Polynomial(np.random.default_rng(1).normal(size=15))
    x = np.linspace(-1, 1, 101)
    mat = interpolation_matrix(tau, x)
    assert np.allclose(mat.sum(axis=1), 1.0)
    assert np.max(np.abs(mat @ p(tau) - p(x))) < 1e-10
    assert np.allclose(interpolation_matrix(tau, tau), np.eye(15))


def test_collocation_solves_ode_spectrally():
    """x' = -2 x on t in [0, 3], x(0) = 1 solved by LGL collocation: X Dᵀ = (t_f/2)(-2 X)."""
    t_f = 3.0
    errs = []
    for n in (6, 10, 14):
        tau = lgl_nodes(n)
        d = differentiation_matrix(tau)
        a = d + t_f * np.eye(n)  # d x/dτ = (t_f/2)(-2x)
        a[0] = 0.0
        a[0, 0] = 1.0
        rhs = np.zeros(n)
        rhs[0] = 1.0
        x = np.linalg.solve(a, rhs)
        errs.append(np.max(np.abs(x - np.exp(-2.0 * tau_to_time(tau, t_f)))))
    assert errs[1] < errs[0] * 1e-2 and errs[2] < errs[1] * 1e-2 and errs[2] < 1e-8, errs


def test_time_mapping_round_trip():
    t = np.linspace(0, 7.5, 11)
    assert np.allclose(tau_to_time(time_to_tau(t, 7.5), 7.5), t)


def test_free_points_take_the_interpolant_of_their_own_segment_at_weights_given_per_solve():
    """ZF_s = X_k W_s with W a parameter: one NLP evaluates the node polynomial wherever the
    slots put the points, each point from its own segment's nodes only. With X pinned to a
    cubic (exact on every 4-node segment), ZF is that cubic at the points."""
    import casadi as ca

    from bomp_core.ocp.nlp import NlpBuilder
    from bomp_core.ocp.transcription import OcpSymbols, Pseudospectral

    from bomp_core.ocp.mesh import Mesh

    mesh = Mesh.uniform(3, 4)
    ps, n, per_segment = Pseudospectral(mesh), mesh.n_nodes, 2
    b = NlpBuilder()
    x = b.var("X", 2, n)
    zf = ps.states_at_free(OcpSymbols(x, ca.SX(0, n), ca.SX(0, 1), ca.SX(3, 1)), b, per_segment)
    target = b.par("target", 2, n)
    nlp = b.build(ca.sumsqr(x - target) + 1e-3 * ca.sumsqr(zf), "ipopt", {"ipopt.print_level": 0, "print_time": False})
    jac = nlp.solver.oracle().jac_sparsity(1, 0)  # every free point's row: its segment's 4 nodes
    rows, xs = nlp.con_blocks["free_interp"], nlp.var_blocks["X"]
    touched = np.asarray(ca.DM(jac, 1))[rows.slice(), xs.slice()].reshape(rows.size, 2, n, order="F").sum(axis=1)
    assert np.all(touched.sum(axis=1) == 4) and np.all(np.ptp([np.flatnonzero(r) for r in touched], axis=1) == 3)
    poly = [np.polynomial.Polynomial(c) for c in np.random.default_rng(3).normal(size=(2, 4))]
    pinned = np.vstack([p(ps.tau) for p in poly])
    for points in (np.array([-0.9, 0.1, 0.7]), np.array([-0.2, -0.15, 0.95, 0.9])):
        slot_taus, used = ps.free_slots(points, per_segment)
        assert np.allclose(np.sort(slot_taus[used]), np.sort(points))
        call = nlp.new_call()
        call.set_par("target", pinned)
        call.set_par("free_w", ps.free_slot_weights(slot_taus, per_segment))
        call.set_var_bounds("X", pinned, pinned)
        call.set_con_bounds("free_interp", 0.0, 0.0)
        out = call.run()
        assert out.success
        assert np.allclose(out.value("ZF"), np.vstack([p(slot_taus) for p in poly]), atol=1e-8)
    assert ps.free_slots(np.array([0.5, 0.6, 0.7]), per_segment) is None  # three in the last segment
