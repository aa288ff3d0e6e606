"""Transcriptions of the optimal control problem into an NLP (the method object of the split
problem ↔ transcription ↔ solver). One is implemented: global LGL pseudospectral collocation."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from bomp_core.collocation import differentiation_matrix, interpolation_matrix, lgl_nodes, lgl_weights
from bomp_core.nlp import NlpBuilder
from bomp_core.vehicles import VehicleModel


@dataclass(frozen=True)
class OcpSymbols:
    states: ca.SX  # n_states × N
    controls: ca.SX  # n_controls × N
    t_final: ca.SX  # 1 × 1


@dataclass(frozen=True)
class Pseudospectral:
    """Global LGL collocation on n_nodes nodes: X Dᵀ = (t_f / 2) F at every node (eq. 26a)."""

    n_nodes: int

    @cached_property
    def tau(self) -> np.ndarray:
        return lgl_nodes(self.n_nodes)

    def declare(self, builder: NlpBuilder, vehicle: VehicleModel) -> OcpSymbols:
        n = self.n_nodes
        x = builder.var("X", len(vehicle.state_names), n)
        u = builder.var("U", len(vehicle.control_names), n)
        tf = builder.var("tf", 1)
        rhs = [ca.vertcat(*vehicle.rhs(ca.vertsplit(x[:, k]), ca.vertsplit(u[:, k]), ca)) for k in range(n)]
        d = differentiation_matrix(self.tau)
        builder.con("dynamics", ca.mtimes(x, ca.DM(d.T)) - 0.5 * tf * ca.horzcat(*rhs))
        return OcpSymbols(x, u, tf)

    def objective(self, syms: OcpSymbols, beta: float) -> ca.SX:
        """β t_f + (1 − β) (t_f / 2) Σ_k w_k v_k² (eq. 26, the LGL quadrature of ∫ v² dt)."""
        w = ca.DM(lgl_weights(self.tau))
        v = syms.controls[0, :]
        return beta * syms.t_final + (1.0 - beta) * 0.5 * syms.t_final * ca.mtimes(v**2, w)

    def states_at(self, syms: OcpSymbols, tau_eval: np.ndarray, builder: NlpBuilder | None = None) -> ca.SX:
        """States of the interpolant at tau_eval, affine in the node values: n_states × len(tau_eval).

        With a builder, points that are not nodes get variables of their own tied to the nodes by
        linear equalities ("interp", bounds 0). Nonlinear constraints on them then touch three
        variables instead of all N, which keeps the Lagrangian Hessian sparse.
        """
        tau_eval = np.asarray(tau_eval, dtype=float)
        if builder is None:
            return ca.mtimes(syms.states, ca.DM(interpolation_matrix(self.tau, tau_eval).T))
        node_of = {round(float(t), 12): k for k, t in enumerate(self.tau)}
        inner = self.inner_taus(tau_eval)
        inner_of = {round(float(t), 12): c for c, t in enumerate(inner)}
        if len(inner):
            z = builder.var("Z", syms.states.shape[0], len(inner))
            mat = interpolation_matrix(self.tau, inner)
            builder.con("interp", z - ca.mtimes(syms.states, ca.DM(mat.T)))
        cols = []
        for t in tau_eval:
            key = round(float(t), 12)
            cols.append(syms.states[:, node_of[key]] if key in node_of else z[:, inner_of[key]])
        return ca.horzcat(*cols)

    def states_at_free(self, syms: OcpSymbols, builder: NlpBuilder, n_points: int) -> ca.SX:
        """States at n_points points placed anew at every solve: variables ZF tied to the nodes by
        ZF = X W, with W_kj = L_k(τ_j) (the Lagrange basis at the points) the parameter "free_w"
        (N × n_points). One build then serves any placement of the points (`free_weights`)."""
        zf = builder.var("ZF", syms.states.shape[0], n_points)
        w = builder.par("free_w", self.n_nodes, n_points)
        builder.con("free_interp", zf - ca.mtimes(syms.states, w))
        return zf

    def free_weights(self, tau_eval: np.ndarray) -> np.ndarray:
        """W of `states_at_free` for points at tau_eval: N × len(tau_eval)."""
        return interpolation_matrix(self.tau, np.asarray(tau_eval, dtype=float)).T

    def inner_taus(self, tau_eval: np.ndarray) -> np.ndarray:
        """The distinct points of tau_eval that are not nodes, ascending (the columns of Z)."""
        nodes = set(np.round(self.tau, 12))
        return np.array(sorted({round(float(t), 12) for t in tau_eval} - nodes))

    def constraint_taus(self, between: int) -> np.ndarray:
        """The nodes plus `between` equally spaced points inside every node interval."""
        tau = self.tau
        if between <= 0:
            return tau
        frac = np.arange(1, between + 1) / (between + 1)
        inner = (tau[:-1, None] + frac[None, :] * np.diff(tau)[:, None]).ravel()
        return np.sort(np.concatenate([tau, inner]))
