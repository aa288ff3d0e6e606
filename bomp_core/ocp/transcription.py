"""Transcriptions of the optimal control problem into an NLP (the method object of the split
problem ↔ transcription ↔ solver): LGL pseudospectral collocation on a mesh (`bomp_core.ocp.mesh`),
one segment (the paper's global scheme) or several (hp)."""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from bomp_core.ocp.mesh import Mesh
from bomp_core.ocp.nlp import NlpBuilder, NlpCall
from bomp_core.model.vehicles import VehicleModel

# The parameter holding the segment widths h_k of the mesh of a call.
MESH_WIDTHS = "mesh_h"
# Points of τ this close are the same point. (Matching by rounding to 12 decimals put a node on
# either side of a rounding boundary now and then, np.round and round disagreeing on it: one
# call's mesh then had a point more than the NLP built on another mesh, and the plan raised.)
SAME_TAU = 1e-9


@dataclass(frozen=True)
class OcpSymbols:
    states: ca.SX  # n_states × N
    controls: ca.SX  # n_controls × N
    t_final: ca.SX  # 1 × 1
    widths: ca.SX  # K × 1, the mesh's segment widths (a parameter)


@dataclass(frozen=True)
class Pseudospectral:
    """Collocation on every segment k of the mesh: X_k D_kᵀ = (t_f h_k / 2) F(X_k, U_k) at the
    segment's collocation points (eq. 26a on each segment; neighbours share their end node).
    Built for `mesh.structure`; the breaks of a call are the parameter `mesh_h` (`set_mesh`)."""

    mesh: Mesh

    @property
    def tau(self) -> np.ndarray:
        return self.mesh.tau

    @property
    def n_nodes(self) -> int:
        return self.mesh.n_nodes

    def declare(self, builder: NlpBuilder, vehicle: VehicleModel) -> OcpSymbols:
        mesh = self.mesh
        x = builder.var("X", len(vehicle.state_names), mesh.n_nodes)
        u = builder.var("U", len(vehicle.control_names), mesh.n_nodes)
        tf = builder.var("tf", 1)
        h = builder.par(MESH_WIDTHS, mesh.n_segments)
        rhs = [ca.vertcat(*vehicle.rhs(ca.vertsplit(x[:, k]), ca.vertsplit(u[:, k]), ca)) for k in range(mesh.n_nodes)]
        rows = []
        for k in range(mesh.n_segments):
            cols = mesh.segment_nodes(k)
            rows_k = mesh.collocated(k)
            d = ca.DM(mesh.reference_differentiation(k)[rows_k].T)
            f = ca.horzcat(*[rhs[cols.start + i] for i in rows_k])
            rows.append(ca.mtimes(x[:, cols], d) - 0.5 * tf * h[k] * f)
        builder.con("dynamics", ca.horzcat(*rows))
        hold = [u[:, i] - ca.mtimes(u[:, [a, b]], ca.DM([1.0 - w, w])) for i, a, b, w in mesh.held_controls()]
        if hold:
            builder.con("control_hold", ca.horzcat(*hold))
        return OcpSymbols(x, u, tf, h)

    def node_spacing(self, syms: OcpSymbols) -> ca.SX:
        """Δs between consecutive nodes (1 × N − 1), affine in the widths."""
        parts = [syms.widths[k] * ca.DM(0.5 * np.diff(self.mesh.support(k))).T for k in range(self.mesh.n_segments)]
        return ca.horzcat(*parts)

    def objective(self, syms: OcpSymbols, beta: float) -> ca.SX:
        """β t_f + (1 − β) t_f Σ_k (h_k / 2) Σ_j w_j v_kj² (eq. 26, the LGL quadrature of ∫ v² dt)."""
        v = syms.controls[0, :]
        integral = 0
        for k in range(self.mesh.n_segments):
            cols = self.mesh.segment_nodes(k)
            integral += 0.5 * syms.widths[k] * ca.mtimes(v[cols] ** 2, ca.DM(self.mesh.reference_weights(k)))
        return beta * syms.t_final + (1.0 - beta) * syms.t_final * integral

    def states_at(self, syms: OcpSymbols, tau_eval: np.ndarray, builder: NlpBuilder | None = None) -> ca.SX:
        """States of the interpolant at tau_eval (points at fixed fractions of their node
        intervals, e.g. `constraint_taus`), affine in the node values: n_states × len(tau_eval).

        With a builder, points that are not nodes get variables of their own tied to the nodes by
        linear equalities ("interp", bounds 0). Nonlinear constraints on them then touch three
        variables instead of all N, which keeps the Lagrangian Hessian sparse.
        """
        tau_eval = np.asarray(tau_eval, dtype=float)
        if builder is None:
            return ca.mtimes(syms.states, _sparse(self._interpolation(tau_eval).T))
        inner = self.inner_taus(tau_eval)
        if len(inner):
            z = builder.var("Z", syms.states.shape[0], len(inner))
            builder.con("interp", z - ca.mtimes(syms.states, _sparse(self._interpolation(inner).T)))
        cols = []
        for t in tau_eval:
            k = _nearest(self.tau, t)
            cols.append(syms.states[:, k] if abs(self.tau[k] - t) <= SAME_TAU else z[:, _nearest(inner, t)])
        return ca.horzcat(*cols)

    def states_at_free(self, syms: OcpSymbols, builder: NlpBuilder, per_segment: int) -> ca.SX:
        """States at per_segment points in every segment, placed anew at every solve: variables
        ZF (segment-major columns) tied to their own segment's nodes by ZF_s = X_k W_s, with W_s
        (a column of the parameter "free_w") the segment's basis at the point. One build then
        serves any placement of the points (`free_slots`, `free_slot_weights`), and a point
        touches only its segment's nodes: the Jacobian and the Hessian stay banded, as for the
        fixed points (a point tied to every node made each iteration several times slower)."""
        mesh = self.mesh
        n_max = max(mesh.nodes_per_segment)
        zf = builder.var("ZF", syms.states.shape[0], per_segment * mesh.n_segments)
        w = builder.par("free_w", n_max, per_segment * mesh.n_segments)
        rows = []
        for k in range(mesh.n_segments):
            first, n = int(mesh.first_node[k]), mesh.nodes_per_segment[k]
            cols = slice(k * per_segment, (k + 1) * per_segment)
            rows.append(zf[:, cols] - ca.mtimes(syms.states[:, first:first + n], w[:n, cols]))
        builder.con("free_interp", ca.horzcat(*rows))
        return zf

    def free_slots(self, tau_eval: np.ndarray, per_segment: int) -> tuple[np.ndarray, np.ndarray] | None:
        """The free points tau_eval in the slots of `states_at_free`: (τ of every slot, whether it
        holds one of them). An empty slot sits at its segment's first node. None when a segment
        holds more than per_segment of the points."""
        mesh = self.mesh
        tau_eval = np.sort(np.asarray(tau_eval, dtype=float))
        seg = mesh.segment_of(0.5 * (tau_eval + 1.0))
        slots = np.repeat(2.0 * np.asarray(mesh.breaks[:-1]) - 1.0, per_segment)
        used = np.zeros(len(slots), dtype=bool)
        for k in np.unique(seg):
            points = tau_eval[seg == k]
            if len(points) > per_segment:
                return None
            slots[k * per_segment:k * per_segment + len(points)] = points
            used[k * per_segment:k * per_segment + len(points)] = True
        return slots, used

    def free_slot_weights(self, slot_taus: np.ndarray, per_segment: int) -> np.ndarray:
        """The parameter "free_w" of `states_at_free` for points at slot_taus (one per slot, each
        inside its slot's segment): per slot its segment's basis at the point."""
        mesh = self.mesh
        full = self._interpolation(slot_taus)
        w = np.zeros((max(mesh.nodes_per_segment), len(slot_taus)))
        for s in range(len(slot_taus)):
            k = s // per_segment
            first, n = int(mesh.first_node[k]), mesh.nodes_per_segment[k]
            w[:n, s] = full[s, first:first + n]
        return w

    def free_weights(self, tau_eval: np.ndarray) -> np.ndarray:
        """The nodes' interpolation weights at tau_eval: N × len(tau_eval) (column j gives the
        interpolant at tau_eval[j] as X W_j)."""
        return self._interpolation(np.asarray(tau_eval, dtype=float)).T

    def inner_taus(self, tau_eval: np.ndarray) -> np.ndarray:
        """The distinct points of tau_eval that are not nodes, ascending (the columns of Z);
        points within SAME_TAU of a node or of each other are one point."""
        t = np.unique(np.asarray(tau_eval, dtype=float))
        if not len(t):
            return t
        t = t[np.min(np.abs(t[:, None] - self.tau[None, :]), axis=1) > SAME_TAU]
        return t[np.concatenate([[True], np.diff(t) > SAME_TAU])] if len(t) else t

    def constraint_taus(self, between: int) -> np.ndarray:
        """The nodes plus `between` equally spaced points inside every node interval."""
        return 2.0 * self.mesh.between_nodes(between) - 1.0

    def _interpolation(self, tau_eval: np.ndarray) -> np.ndarray:
        return self.mesh.interpolation_matrix(0.5 * (np.asarray(tau_eval, dtype=float) + 1.0))


def _nearest(points: np.ndarray, t: float) -> int:
    return int(np.argmin(np.abs(points - t)))


def _sparse(mat: np.ndarray) -> ca.DM:
    """The matrix with its zeros left out of the sparsity: on an hp mesh a point depends only on
    its own segment's nodes, and a dense matrix would make every constraint touch every node
    (dense Jacobian and Hessian patterns: slower to build and to factorize)."""
    return ca.sparsify(ca.DM(mat))


def set_mesh(call: NlpCall, mesh: Mesh) -> None:
    """The breaks of this call (the built NLP fixes only the structure)."""
    segments = call.nlp.par_blocks[MESH_WIDTHS].rows
    if segments != mesh.n_segments:
        raise ValueError(f"an NLP built for {segments} mesh segments cannot solve on {mesh.n_segments}")
    call.set_par(MESH_WIDTHS, mesh.widths)
