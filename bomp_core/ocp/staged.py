"""The planner's NLP on an hp mesh, reordered stage by stage for fatrop (a structure-exploiting
interior-point solver that CasADi ships): the same NLP, solved by a Riccati recursion over the
mesh segments instead of a general sparse factorization.

fatrop's structure detection (`structure_detection: auto`) needs the variables ordered
[x_0, u_0, x_1, u_1, …, x_K, u_K] and the rows ordered [gap_0, path_0, gap_1, path_1, …, path_K],
where gap_k is exactly x_{k+1} − F_k(x_k, u_k) and path_k touches only x_k and u_k. On a mesh of
K segments the stages are the segments, and K is the terminal stage (the final node):

- x_k = (t_f copy of stage k, the state and the controls at break k);
- u_k = the interior nodes of segment k, every auxiliary variable whose rows belong to segment k
  (interpolated points, collision variables), and a copy of the node at break k + 1;
- gap_k: x_{k+1} − (t_f,k, copy) = 0, so F_k is a selection;
- path_k: the original rows of segment k, verbatim, with break k + 1 read from the copy (the
  collocation, control-hold and between-node rows of a segment all touch its end node) and t_f
  from stage k's copy.

So the staged NLP is the original one with each break node and t_f duplicated and the copies tied
by equalities: its solutions map one to one onto the original's (`StagedNlp.check` proves the
mapping on a random point). Rows are assigned to segments from the Jacobian's sparsity; an
auxiliary variable takes the segment of the rows that touch it, and a variable or row that would
couple two segments (a global polynomial) raises `StructureError`: that NLP has no stage
structure.

The objective is split the same way: f = f(t_f, nothing else) + Σ_k [f(t_f,k, stage k's own
variables) − f(t_f,k, nothing else)], exact for β t_f + t_f Σ_k (quadrature of segment k).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from bomp_core.ocp.mesh import Mesh
from bomp_core.ocp.nlp import BuiltNlp, NlpCall, NlpOutcome

# fatrop's return flags as IPOPT's statuses: 0 converged; 2 stopped after `acceptable_iter`
# iterations at its acceptable level (the stop moves with that option, one for one).
FATROP_STATUS = {0: "Solve_Succeeded", 2: "Solved_To_Acceptable_Level"}


# Relative mismatch between the staged NLP and the original at a random point above which the
# staging is wrong (an objective that is not a sum over segments, say); round-off is ~1e-16.
CHECK_TOLERANCE = 1e-9


class StructureError(ValueError):
    """The NLP does not decompose into mesh-segment stages."""


@dataclass(frozen=True)
class StageLayout:
    """Where every staged variable and row comes from.

    var_src[i]: the original variable staged variable i carries (a copy repeats it);
    primary[v]: the staged index of original variable v's own place (not a copy);
    row_src[r]: the original row of staged row r, −1 for a gap row;
    copy: staged variables that are copies (their bounds stay free: the gap rows fix them).
    """

    var_src: np.ndarray
    primary: np.ndarray
    row_src: np.ndarray
    copy: np.ndarray
    nx: tuple[int, ...]
    nu: tuple[int, ...]
    ng: tuple[int, ...]

    @property
    def n_stages(self) -> int:
        return len(self.nx)


def _node_of_variables(nlp: BuiltNlp) -> tuple[np.ndarray, int]:
    """Per original variable the mesh node it belongs to (X and U columns), −1 otherwise; and
    the index of t_f."""
    node = np.full(nlp.nx, -1)
    for name in ("X", "U"):
        block = nlp.var_blocks[name]
        node[block.slice()] = np.repeat(np.arange(block.cols), block.rows)
    return node, nlp.var_blocks["tf"].start


def _rows_of(sparsity: ca.Sparsity) -> list[np.ndarray]:
    """The columns each row of a Jacobian touches."""
    t = sparsity.T
    colind, row = np.asarray(t.colind()), np.asarray(t.row())
    return [row[colind[i]:colind[i + 1]] for i in range(sparsity.size1())]


class _Assigner:
    """Segments of rows and auxiliary variables, from the Jacobian's sparsity."""

    def __init__(self, mesh: Mesh, node: np.ndarray, tf: int, cols_of_row: list[np.ndarray]) -> None:
        self.first = mesh.first_node.astype(int)
        self.k_final = mesh.n_segments
        self.home = np.searchsorted(self.first, np.arange(mesh.n_nodes), side="right") - 1
        self.node, self.tf, self.cols = node, tf, cols_of_row

    def node_stage(self, lo: int, hi: int, row: int) -> int:
        """The segment holding nodes lo…hi (break k's own stage is k, the final node's K)."""
        k = int(self.home[lo])
        if hi == lo or (k < self.k_final and hi <= self.first[k + 1]):
            return k
        raise StructureError(f"row {row} couples nodes {lo} and {hi} of different segments")

    def assign(self, n_vars: int) -> tuple[np.ndarray, np.ndarray]:
        """Stage of every row and of every auxiliary variable (−1 for node variables and t_f,
        and for variables no row touches)."""
        row_stage = np.full(len(self.cols), -1)
        var_stage = np.full(n_vars, -1)
        aux_rows: dict[int, list[int]] = {}
        pending = []
        for r, cols in enumerate(self.cols):
            nodes = self.node[cols]
            nodes = nodes[nodes >= 0]
            for c in cols:
                if self.node[c] < 0 and c != self.tf:
                    aux_rows.setdefault(int(c), []).append(r)
            if len(nodes):
                row_stage[r] = self.node_stage(int(nodes.min()), int(nodes.max()), r)
                pending.append(r)
        while pending:  # spread stages through the auxiliary variables
            r = pending.pop()
            for c in self.cols[r]:
                c = int(c)
                if c not in aux_rows:
                    continue
                if var_stage[c] < 0:
                    var_stage[c] = row_stage[r]
                    for other in aux_rows[c]:
                        if row_stage[other] < 0:
                            row_stage[other] = row_stage[r]
                            pending.append(other)
                if var_stage[c] != row_stage[r] or any(row_stage[o] not in (-1, row_stage[r]) for o in aux_rows[c]):
                    raise StructureError(f"variable {c} is shared by segments {sorted(set(row_stage[aux_rows[c]]))}")
        row_stage[row_stage < 0] = 0  # rows on t_f or constants only
        for c in aux_rows:
            if var_stage[c] < 0:
                var_stage[c] = 0
        return row_stage, var_stage


def stage_layout(nlp: BuiltNlp, mesh: Mesh, jac_g: ca.Sparsity) -> tuple[StageLayout, dict[str, Any]]:
    """The staged order of nlp's variables and rows on mesh (see the module docstring), and the
    pieces `StagedNlp` substitutes with: per stage the rows, its owned variables, its copy."""
    node, tf = _node_of_variables(nlp)
    cols = _rows_of(jac_g)
    assigner = _Assigner(mesh, node, tf, cols)
    row_stage, aux_stage = assigner.assign(nlp.nx)
    first, k_final = assigner.first, assigner.k_final
    node_vars = [np.flatnonzero(node == j) for j in range(mesh.n_nodes)]  # X entries, then U entries
    var_src: list[int] = []
    copy: list[bool] = []
    x_of, u_of, copy_of = [], [], []
    for k in range(k_final + 1):
        x_k = [tf, *node_vars[first[k]]]
        interior = [v for j in range(first[k] + 1, first[k + 1]) for v in node_vars[j]] if k < k_final else []
        aux = list(np.flatnonzero(aux_stage == k))
        end = list(node_vars[first[k + 1]]) if k < k_final else []
        start = len(var_src)
        var_src += x_k + interior + aux + end
        copy += [k > 0] + [False] * (len(x_k) - 1 + len(interior) + len(aux)) + [True] * len(end)
        x_of.append(np.arange(start, start + len(x_k)))
        u_of.append(np.arange(start + len(x_k), len(var_src)))
        copy_of.append(np.arange(len(var_src) - len(end), len(var_src)))
    var_src_a = np.asarray(var_src)
    copy_a = np.asarray(copy)
    primary = np.full(nlp.nx, -1)
    primary[var_src_a[~copy_a]] = np.flatnonzero(~copy_a)
    unplaced = np.flatnonzero(primary < 0)
    if len(unplaced):
        raise StructureError(f"variables {unplaced[:5].tolist()} have no stage")
    row_src: list[int] = []
    rows_of = [np.flatnonzero(row_stage == k) for k in range(k_final + 1)]
    for k in range(k_final + 1):
        if k < k_final:
            row_src += [-1] * len(x_of[k + 1])
        row_src += rows_of[k].tolist()
    layout = StageLayout(
        var_src_a, primary, np.asarray(row_src), copy_a,
        tuple(len(x) for x in x_of), tuple(len(u) for u in u_of), tuple(len(r) for r in rows_of),
    )
    return layout, {"x_of": x_of, "copy_of": copy_of, "rows_of": rows_of, "first": first, "node_vars": node_vars}


class StagedNlp:
    """The staged NLP of a built (IPOPT) NLP on an hp mesh, solved by fatrop; calls and outcomes
    in the original NLP's layout, so a caller fills an `NlpCall` as for IPOPT."""

    def __init__(self, nlp: BuiltNlp, mesh: Mesh, fatrop_options: dict[str, Any]) -> None:
        oracle = nlp.solver.oracle()
        x = ca.SX.sym("x", nlp.nx)
        p = ca.SX.sym("p", nlp.np_)
        f, g = oracle(x, p)
        self.nlp, self.mesh = nlp, mesh
        self.layout, parts = stage_layout(nlp, mesh, oracle.jac_sparsity(1, 0))
        z = ca.SX.sym("z", len(self.layout.var_src))
        self._problem = self._staged(x, p, f, g, z, parts)
        equality = [bool(s < 0) for s in self.layout.row_src]
        opts = {"structure_detection": "auto", "equality": equality, "expand": True, "print_time": False,
                "fatrop": dict({"print_level": 0}, **fatrop_options)}
        self._original = ca.Function("original", [x, p], [f, g])
        f_err, g_err = self.check(np.random.default_rng(0))
        if not (f_err < CHECK_TOLERANCE and g_err < CHECK_TOLERANCE):
            raise StructureError(f"the staged NLP differs from the original (objective {f_err:.1e}, rows {g_err:.1e})")
        self.solver = ca.nlpsol("bomp_fatrop", "fatrop", self._problem, opts)

    def _staged(self, x: ca.SX, p: ca.SX, f: ca.SX, g: ca.SX, z: ca.SX, parts: dict[str, Any]) -> dict[str, ca.SX]:
        x_of, copy_of, rows_of, first, node_vars = (parts[k] for k in ("x_of", "copy_of", "rows_of", "first", "node_vars"))
        home = z[self.layout.primary.tolist()]
        tf = self.nlp.var_blocks["tf"].start
        rows = []
        for k in range(len(x_of)):
            tf_k = z[int(x_of[k][0])]
            sub = ca.vertcat(*ca.vertsplit(home))
            sub[tf] = tf_k
            if k + 1 < len(x_of):  # break k + 1 as segment k sees it: the copy
                sub[node_vars[first[k + 1]].tolist()] = z[copy_of[k].tolist()]
                rows.append(z[x_of[k + 1].tolist()] - ca.vertcat(tf_k, z[copy_of[k].tolist()]))
            if len(rows_of[k]):
                # a function of this segment's rows only: the whole g per segment would cost K times
                rows.append(ca.Function("g_k", [x, p], [g[rows_of[k].tolist()]])(sub, p))
        return {"x": z, "p": p, "f": self._split_objective(x, p, f, z, x_of), "g": ca.vertcat(*rows)}

    def _split_objective(self, x: ca.SX, p: ca.SX, f: ca.SX, z: ca.SX, x_of: list[np.ndarray]) -> ca.SX:
        """f(t_f,0 alone) + Σ_k [f(t_f,k, stage k's own variables) − f(t_f,k alone)]: f's
        Hessian then lies in the stages' blocks, as fatrop needs."""
        lay = self.layout
        tf = self.nlp.var_blocks["tf"].start
        f_func = ca.Function("f", [x, p], [f])
        owner = np.zeros(len(lay.var_src), dtype=int)
        for k, xs in enumerate(x_of):
            owner[xs[0]:] = k
        objective = 0
        for k in range(len(x_of)):
            alone = ca.SX.zeros(x.shape[0])
            alone[tf] = z[int(x_of[k][0])]
            own = ca.SX(alone)
            mine = np.flatnonzero((owner == k) & ~lay.copy & (lay.var_src != tf))
            own[lay.var_src[mine].tolist()] = z[mine.tolist()]
            objective += f_func(own, p) - (f_func(alone, p) if k else 0)
        return objective

    # ------------------------------------------------------------------ numbers
    def staged_numbers(self, call: NlpCall) -> dict[str, np.ndarray]:
        """The call's numbers in the staged layout."""
        lay = self.layout
        src = lay.var_src
        lbx, ubx = call.lbx[src].copy(), call.ubx[src].copy()
        lbx[lay.copy], ubx[lay.copy] = -np.inf, np.inf
        gap = lay.row_src < 0
        lbg = np.where(gap, 0.0, call.lbg[np.maximum(lay.row_src, 0)])
        ubg = np.where(gap, 0.0, call.ubg[np.maximum(lay.row_src, 0)])
        return {"x0": call.x0[src], "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg, "p": call.p}

    def run(self, call: NlpCall) -> NlpOutcome:
        """Solve call's problem with fatrop; the outcome in the original layout."""
        sol = self.solver(**self.staged_numbers(call))
        stats = self.solver.stats()
        lay = self.layout
        z, lam_z, lam_gz = (np.asarray(sol[k]).ravel() for k in ("x", "lam_x", "lam_g"))
        x = z[lay.primary]
        lam_g = np.zeros(self.nlp.ng)
        path = lay.row_src >= 0
        lam_g[lay.row_src[path]] = lam_gz[path]
        f, g = self._original(x, call.p)
        flag = int(stats.get("fatrop", {}).get("return_flag", -1))
        return NlpOutcome(
            x=x, lam_g=lam_g, lam_x=lam_z[lay.primary], f=float(f),
            status=FATROP_STATUS.get(flag, f"fatrop_flag_{flag}"), success=bool(stats.get("success", False)), iterations=int(stats.get("iter_count", -1)), nlp=self.nlp, g=np.asarray(g).ravel(),
        )

    def check(self, rng: np.random.Generator) -> tuple[float, float]:
        """The largest mismatch of objective (relative) and rows between the staged NLP at the
        image of a random point and the original there; both ≈ 0 (round-off) when the staged
        NLP is the original one reordered."""
        x = rng.standard_normal(self.nlp.nx)
        p = rng.standard_normal(self.nlp.np_)
        f0, g0 = (np.asarray(v).ravel() for v in self._original(x, p))
        staged = ca.Function("staged", [self._problem["x"], self._problem["p"]], [self._problem["f"], self._problem["g"]])
        f1, g1 = (np.asarray(v).ravel() for v in staged(x[self.layout.var_src], p))
        lay = self.layout
        expected = np.where(lay.row_src < 0, 0.0, g0[np.maximum(lay.row_src, 0)])
        scale = max(1.0, float(np.max(np.abs(g0)))) if len(g0) else 1.0
        row_err = float(np.max(np.abs(g1 - expected))) / scale if len(g1) else 0.0
        return abs(float(f1[0]) - float(f0[0])) / max(1.0, abs(float(f0[0]))), row_err


def fatrop_options(ipopt_options: dict[str, Any]) -> dict[str, Any]:
    """The fatrop counterparts of the planner's IPOPT tolerances and iteration cap (fatrop has
    no acceptable_tol, and a monotone barrier rule only)."""
    names = ("tol", "acceptable_iter", "max_iter", "constr_viol_tol", "compl_inf_tol", "mu_init", "bound_push")
    out = {}
    for key, value in ipopt_options.items():
        name = key.removeprefix("ipopt.")
        if name in names:
            out[name] = int(value) if name in ("max_iter", "acceptable_iter") else float(value)
    if "max_iter" in out and not math.isfinite(out["max_iter"]):
        del out["max_iter"]
    return out
