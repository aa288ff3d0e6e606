"""Legendre–Gauss–Lobatto (LGL) pseudospectral collocation in small numpy functions.

BOMP discretizes on LGL nodes: the N nodes are τ = ±1 and the N − 2 roots of P'_{N−1}, the
derivative of the Legendre polynomial of degree N − 1. Both end points are nodes, so the initial
and terminal conditions act on decision variables directly. A state trajectory is the degree
N − 1 polynomial through its node values; everything below is exact for such polynomials.

Time maps to τ by t = t_f (τ + 1) / 2, so d/dt = (2 / t_f) d/dτ and ∫ dt = (t_f / 2) ∫ dτ.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.polynomial import legendre as npleg

FloatArray = np.ndarray


def lgl_nodes(n: int) -> FloatArray:
    """LGL nodes on [−1, 1], ascending (see `_lgl_nodes`)."""
    return np.array(_lgl_nodes(n))


@lru_cache(maxsize=None)
def _lgl_nodes(n: int) -> tuple[float, ...]:
    """LGL nodes on [−1, 1], ascending: {−1, roots of P'_{n−1}, +1}.

    The interior roots come from numpy's Legendre-series root finder and are polished by two
    Newton steps on P'_{n−1}, which makes them accurate to machine precision for n ≤ 100.
    """
    if n < 2:
        raise ValueError(f"LGL needs at least 2 nodes, got {n}")
    coeffs = np.zeros(n)
    coeffs[-1] = 1.0  # P_{n-1} as a Legendre series
    dp = npleg.legder(coeffs)
    ddp = npleg.legder(dp)
    interior = np.sort(np.real(npleg.legroots(dp))) if n > 2 else np.empty(0)
    for _ in range(2):
        interior = interior - npleg.legval(interior, dp) / npleg.legval(interior, ddp)
    return tuple(np.concatenate(([-1.0], interior, [1.0])))


def lgl_weights(tau: FloatArray) -> FloatArray:
    """LGL quadrature weights w_k = 2 / (n (n − 1) P_{n−1}(τ_k)²).

    Σ w_k f(τ_k) = ∫_{−1}^{1} f dτ exactly for polynomials f of degree ≤ 2n − 3.
    """
    n = len(tau)
    coeffs = np.zeros(n)
    coeffs[-1] = 1.0
    p = npleg.legval(tau, coeffs)
    return 2.0 / (n * (n - 1) * p**2)


def barycentric_weights(tau: FloatArray) -> FloatArray:
    """Barycentric weights b_j = 1 / Π_{k≠j} (τ_j − τ_k), scaled to max |b_j| = 1."""
    diff = tau[:, None] - tau[None, :]
    np.fill_diagonal(diff, 1.0)
    b = 1.0 / np.prod(diff, axis=1)
    return b / np.max(np.abs(b))


def differentiation_matrix(tau: FloatArray) -> FloatArray:
    """D with (D f)_i = p'(τ_i) for the interpolating polynomial p of the node values f.

    D_ij = (b_j / b_i) / (τ_i − τ_j) for i ≠ j and D_ii = −Σ_{j≠i} D_ij (rows of D annihilate
    constants), the numerically stable form of the Lagrange-basis derivative.
    """
    b = barycentric_weights(tau)
    diff = tau[:, None] - tau[None, :]
    np.fill_diagonal(diff, 1.0)
    d = (b[None, :] / b[:, None]) / diff
    np.fill_diagonal(d, 0.0)
    np.fill_diagonal(d, -np.sum(d, axis=1))
    return d


def interpolation_matrix(tau: FloatArray, tau_eval: FloatArray) -> FloatArray:
    """L with (L f)_i = p(τ_eval_i) for the polynomial p through (τ_k, f_k).

    Barycentric form of the second kind, p(τ) = Σ_j (b_j f_j / (τ − τ_j)) / Σ_j (b_j / (τ − τ_j)),
    with the exact row e_k where τ_eval coincides with a node τ_k. Each row sums to one, so
    the interpolated state is an affine combination of the node states: linear in the decision
    variables, which lets constraints between nodes enter the NLP cheaply.
    """
    tau_eval = np.atleast_1d(np.asarray(tau_eval, dtype=float))
    b = barycentric_weights(tau)
    diff = tau_eval[:, None] - tau[None, :]
    exact = np.abs(diff) <= 1e-14  # np.isclose(diff, 0, atol=1e-14, rtol=0), without its overhead
    diff[exact] = 1.0
    terms = b[None, :] / diff
    mat = terms / np.sum(terms, axis=1, keepdims=True)
    rows = np.any(exact, axis=1)
    mat[rows] = exact[rows].astype(float)
    return mat


def tau_to_time(tau: FloatArray, t_final: float) -> FloatArray:
    """t = t_f (τ + 1) / 2."""
    return 0.5 * t_final * (np.asarray(tau) + 1.0)


def time_to_tau(t: FloatArray, t_final: float) -> FloatArray:
    """τ = 2 t / t_f − 1."""
    return 2.0 * np.asarray(t) / t_final - 1.0


def lgr_nodes(n: int) -> FloatArray:
    """LGR nodes on [−1, 1), ascending (see `_lgr_nodes`)."""
    return np.array(_lgr_nodes(n))


@lru_cache(maxsize=None)
def _lgr_nodes(n: int) -> tuple[float, ...]:
    """Legendre–Gauss–Radau nodes on [−1, 1), ascending: −1 and the n − 1 roots of
    (P_{n−1} + P_n)(τ) / (1 + τ). The segments of an hp mesh collocate at these (GPOPS-II); the
    right end +1 is a support point of the state polynomial but not a collocation point."""
    if n < 1:
        raise ValueError(f"LGR needs at least 1 node, got {n}")
    coeffs = np.zeros(n + 1)
    coeffs[n - 1] = coeffs[n] = 1.0  # P_{n-1} + P_n
    roots = np.sort(np.real(npleg.legroots(coeffs)))
    roots[0] = -1.0
    d = npleg.legder(coeffs)
    for _ in range(2):  # Newton polish of the interior roots
        roots[1:] = roots[1:] - npleg.legval(roots[1:], coeffs) / npleg.legval(roots[1:], d)
    return tuple(roots)


def lgr_weights(tau: FloatArray) -> FloatArray:
    """LGR quadrature weights: w_0 = 2 / n², w_i = (1 − τ_i) / (n² P_{n−1}(τ_i)²).

    Σ w_k f(τ_k) = ∫_{−1}^{1} f dτ exactly for polynomials f of degree ≤ 2n − 2.
    """
    n = len(tau)
    coeffs = np.zeros(n)
    coeffs[-1] = 1.0  # P_{n-1}
    w = (1.0 - tau) / (n**2 * npleg.legval(tau, coeffs) ** 2)
    w[0] = 2.0 / n**2
    return w
