"""The hp mesh and its Radau segments against analytic answers."""

import numpy as np
import pytest

from bomp_core.ocp.collocation import lgr_nodes, lgr_weights
from bomp_core.ocp.mesh import Mesh, Scheme, breaks_at


@pytest.mark.parametrize("n", [1, 2, 3, 6])
def test_lgr_nodes_and_weights(n):
    tau = lgr_nodes(n)
    assert tau[0] == -1.0 and np.all(np.diff(tau) > 0) and tau[-1] < 1.0
    w = lgr_weights(tau)
    for deg in range(2 * n - 1):  # exact to degree 2n − 2
        exact = 0.0 if deg % 2 else 2.0 / (deg + 1)
        assert abs(np.dot(w, tau**deg) - exact) < 1e-12, (n, deg)
    if n == 3:
        assert np.allclose(tau, [-1.0, (1 - np.sqrt(6)) / 5, (1 + np.sqrt(6)) / 5], atol=1e-14)


def test_mesh_layout_shares_segment_ends():
    mesh = Mesh((0.0, 0.3, 1.0), (4, 3), Scheme.LGR)
    assert mesh.n_nodes == 1 + 3 + 2
    assert mesh.segment_nodes(0) == slice(0, 4) and mesh.segment_nodes(1) == slice(3, 6)
    assert mesh.node_s[3] == pytest.approx(0.3) and mesh.node_s[-1] == pytest.approx(1.0)
    assert np.all(np.diff(mesh.node_s) > 0)
    assert list(mesh.control_knots()) == [0.0, 0.3, 1.0]
    with pytest.raises(ValueError):
        Mesh((0.0, 0.5, 0.4, 1.0), (3, 3, 3))


@pytest.mark.parametrize("scheme", [Scheme.LGL, Scheme.LGR])
def test_piecewise_interpolation_quadrature_and_derivative_are_exact(scheme):
    """A piecewise polynomial of the segments' degree is reproduced exactly: values, d/ds, ∫."""
    mesh = Mesh((0.0, 0.25, 0.6, 1.0), (4, 5, 3), scheme)
    rng = np.random.default_rng(2)
    pieces = [np.polynomial.Polynomial(rng.normal(size=n)) for n in mesh.nodes_per_segment]
    # make it continuous at the breaks by shifting each piece
    for k in range(1, len(pieces)):
        b = mesh.breaks[k]
        pieces[k] = pieces[k] + (pieces[k - 1](b) - pieces[k](b))

    def f(s):
        seg = mesh.segment_of(s)
        return np.array([pieces[k](x) for k, x in zip(seg, s, strict=True)])

    def df(s):
        seg = mesh.segment_of(s)
        return np.array([pieces[k].deriv()(x) for k, x in zip(seg, s, strict=True)])

    values = f(mesh.node_s)
    s = np.linspace(0.0, 1.0, 97)
    assert np.max(np.abs(mesh.interpolation_matrix(s) @ values - f(s))) < 1e-11
    assert np.max(np.abs(mesh.derivative_matrix(s) @ values - df(s))) < 1e-9
    exact = sum(p.integ()(b) - p.integ()(a) for p, a, b in zip(pieces, mesh.breaks[:-1], mesh.breaks[1:], strict=True))
    assert np.dot(mesh.quadrature_weights(), values) == pytest.approx(exact, abs=1e-12)


def test_radau_collocation_of_an_ode_converges_with_the_mesh():
    """x' = −2x, x(0) = 1 on [0, 3] by LGR collocation on K segments: the error at t_f falls at
    the method's order (2 n − 3 = 5 for 4 support points) as K doubles."""
    t_f = 3.0
    errors = []
    for k in (2, 4, 8):
        mesh = Mesh.uniform(k, 4, Scheme.LGR)
        n = mesh.n_nodes
        a = np.zeros((n, n))
        rhs = np.zeros(n)
        a[0, 0], rhs[0], row = 1.0, 1.0, 1
        for seg in range(k):
            cols = mesh.segment_nodes(seg)
            d = mesh.reference_differentiation(seg)
            for i in mesh.collocated(seg):
                a[row, cols] = d[i]
                a[row, cols.start + i] += 0.5 * t_f * mesh.widths[seg] * 2.0
                row += 1
        x = np.linalg.solve(a, rhs)
        errors.append(abs(x[-1] - np.exp(-2.0 * t_f)))
    assert errors[1] < errors[0] / 20 and errors[2] < errors[1] / 20, errors
    assert errors[-1] < 1e-6


def test_lgr_holds_the_controls_linear_across_each_segment():
    mesh = Mesh((0.0, 0.4, 1.0), (4, 4), Scheme.LGR)
    held = mesh.held_controls()
    assert [h[0] for h in held] == [1, 2, 4, 5]
    for node, left, right, w in held:
        s = mesh.node_s
        assert s[node] == pytest.approx((1 - w) * s[left] + w * s[right])
    assert Mesh.single(10).held_controls() == []


def test_breaks_sit_at_gear_changes():
    breaks = breaks_at(np.array([0.37, 0.8]), 10)
    assert len(breaks) == 11 and breaks[0] == 0.0 and breaks[-1] == 1.0
    assert np.min(np.abs(breaks - 0.37)) < 1e-12 and np.min(np.abs(breaks - 0.8)) < 1e-12
    assert np.all(np.diff(breaks) > 0.05)


def test_points_between_nodes_are_told_from_the_nodes_on_every_mesh():
    """One point inside every node interval gives n_nodes − 1 inner points (the columns of Z)
    whatever the breaks. Matching by rounding to 12 decimals failed on about one mesh in a few
    hundred, where np.round and round disagreed on a node: the plan then raised (a 37-column
    guess for a 36-column block)."""
    from bomp_core.ocp.transcription import Pseudospectral

    rng = np.random.default_rng(3)
    disagreed = 0
    for _ in range(2000):
        widths = 0.02 + 0.76 * rng.dirichlet(np.ones(12))  # segments at least 2 % of the horizon
        breaks = np.concatenate([[0.0], np.cumsum(widths)])
        breaks[-1] = 1.0
        mesh = Mesh(tuple(breaks), (4,) * 12, Scheme.LGR)
        ps = Pseudospectral(mesh)
        disagreed += set(np.round(ps.tau, 12)) != {round(float(t), 12) for t in ps.tau}
        inner = ps.inner_taus(ps.constraint_taus(1))
        assert len(inner) == mesh.n_nodes - 1
        assert np.all(np.abs(inner[:, None] - ps.tau[None, :]).min(axis=1) > 1e-6)
    assert disagreed > 0  # the case the old matching got wrong was met
