"""A small NLP assembler over CasADi SX: named variable, parameter and constraint blocks.

Blocks are named so that one built solver can be reused: bounds, initial guesses and parameter
values are filled by name at every call, while the symbolic graph and IPOPT's sparsity analysis
are done once.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np


# IPOPT return statuses with a usable solution (IPOPT itself does not count the acceptable level
# as success).
CONVERGED_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")


class _Deadline(ca.Callback):
    """IPOPT iteration callback that asks the solver to stop once a wall-clock deadline passes.

    A built solver keeps its options for life, so a per-call time budget cannot be an IPOPT
    option; the callback reads the deadline set for the current call instead.
    """

    def __init__(self, nx: int, ng: int, np_: int) -> None:
        ca.Callback.__init__(self)
        self._sizes = {"f": 1, "x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "p": np_, "lam_p": np_}
        self.at_s = math.inf
        self.construct("deadline", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "stop"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self._sizes[ca.nlpsol_out(i)], 1)

    def eval(self, arg: list) -> list:
        return [1 if time.perf_counter() > self.at_s else 0]


@dataclass(frozen=True)
class Block:
    start: int
    rows: int
    cols: int

    @property
    def size(self) -> int:
        return self.rows * self.cols

    def slice(self) -> slice:
        return slice(self.start, self.start + self.size)


class NlpBuilder:
    def __init__(self) -> None:
        self._x: list[ca.SX] = []
        self._p: list[ca.SX] = []
        self._g: list[ca.SX] = []
        self.var_blocks: dict[str, Block] = {}
        self.par_blocks: dict[str, Block] = {}
        self.con_blocks: dict[str, Block] = {}
        self._nx = self._np = self._ng = 0

    def var(self, name: str, rows: int, cols: int = 1) -> ca.SX:
        sym = ca.SX.sym(name, rows, cols)
        self.var_blocks[name] = Block(self._nx, rows, cols)
        self._x.append(ca.vec(sym))
        self._nx += rows * cols
        return sym

    def par(self, name: str, rows: int, cols: int = 1) -> ca.SX:
        sym = ca.SX.sym(name, rows, cols)
        self.par_blocks[name] = Block(self._np, rows, cols)
        self._p.append(ca.vec(sym))
        self._np += rows * cols
        return sym

    def con(self, name: str, expr: ca.SX) -> None:
        """Constraint group lb ≤ expr ≤ ub; the bounds are given by name when solving."""
        flat = ca.vec(expr)
        self.con_blocks[name] = Block(self._ng, flat.numel(), 1)
        self._g.append(flat)
        self._ng += flat.numel()

    def build(self, objective: ca.SX, solver: str, options: dict[str, Any]) -> BuiltNlp:
        nlp = {
            "x": ca.vertcat(*self._x),
            "p": ca.vertcat(*self._p) if self._p else ca.SX(0, 1),
            "f": objective,
            "g": ca.vertcat(*self._g) if self._g else ca.SX(0, 1),
        }
        deadline = _Deadline(self._nx, self._ng, self._np)
        if solver == "ipopt":
            options = dict(options, iteration_callback=deadline)
        return BuiltNlp(
            solver=ca.nlpsol("bomp", solver, nlp, options),
            deadline=deadline,
            var_blocks=dict(self.var_blocks),
            par_blocks=dict(self.par_blocks),
            con_blocks=dict(self.con_blocks),
            nx=self._nx,
            np_=self._np,
            ng=self._ng,
        )


@dataclass
class BuiltNlp:
    solver: ca.Function
    deadline: _Deadline
    var_blocks: dict[str, Block]
    par_blocks: dict[str, Block]
    con_blocks: dict[str, Block]
    nx: int
    np_: int
    ng: int

    def new_call(self) -> NlpCall:
        inf = np.inf
        return NlpCall(
            self,
            x0=np.zeros(self.nx),
            lbx=np.full(self.nx, -inf),
            ubx=np.full(self.nx, inf),
            lbg=np.zeros(self.ng),
            ubg=np.zeros(self.ng),
            p=np.zeros(self.np_),
        )


@dataclass
class NlpCall:
    """The numbers of one solve: fill them by block name, then `run`."""

    nlp: BuiltNlp
    x0: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    p: np.ndarray

    def set_x0(self, name: str, value: Any) -> None:
        self._fill(self.x0, self.nlp.var_blocks[name], value)

    def set_var_bounds(self, name: str, lb: Any, ub: Any) -> None:
        block = self.nlp.var_blocks[name]
        self._fill(self.lbx, block, lb)
        self._fill(self.ubx, block, ub)

    def set_con_bounds(self, name: str, lb: Any, ub: Any) -> None:
        block = self.nlp.con_blocks[name]
        self._fill(self.lbg, block, lb)
        self._fill(self.ubg, block, ub)

    def set_par(self, name: str, value: Any) -> None:
        self._fill(self.p, self.nlp.par_blocks[name], value)

    @staticmethod
    def _fill(target: np.ndarray, block: Block, value: Any) -> None:
        arr = np.asarray(value, dtype=float)
        if arr.size != block.size:
            arr = np.broadcast_to(arr, (block.rows, block.cols))
        target[block.slice()] = arr.reshape(-1, order="F")

    def run(self, deadline_s: float = math.inf) -> NlpOutcome:
        """Solve; IPOPT stops with User_Requested_Stop once time.perf_counter() passes deadline_s."""
        fn = self.nlp.solver
        self.nlp.deadline.at_s = deadline_s
        sol = fn(x0=self.x0, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg, p=self.p)
        stats = fn.stats()
        return NlpOutcome(
            x=np.asarray(sol["x"]).ravel(),
            lam_g=np.asarray(sol["lam_g"]).ravel(),
            lam_x=np.asarray(sol["lam_x"]).ravel(),
            f=float(sol["f"]),
            status=str(stats.get("return_status", "unknown")),
            success=bool(stats.get("success", False)),
            iterations=int(stats.get("iter_count", -1)),
            nlp=self.nlp,
            g=np.asarray(sol["g"]).ravel(),
        )


@dataclass(frozen=True)
class NlpOutcome:
    x: np.ndarray
    lam_g: np.ndarray
    lam_x: np.ndarray
    f: float
    status: str
    success: bool
    iterations: int
    nlp: BuiltNlp
    g: np.ndarray

    @property
    def converged(self) -> bool:
        """A usable solution (`CONVERGED_STATUSES`)."""
        return self.success or self.status in CONVERGED_STATUSES

    def value(self, name: str) -> np.ndarray:
        block = self.nlp.var_blocks[name]
        return self.x[block.slice()].reshape((block.rows, block.cols), order="F")


@dataclass
class NlpCache:
    """Built NLPs by problem structure: a CasADi build (symbolic graph, IPOPT's sparsity analysis)
    costs a second, a call on a built one only its solve. Not thread-safe."""

    _built: dict[Hashable, BuiltNlp] = field(default_factory=dict)

    def get(self, key: Hashable, build: Callable[[], BuiltNlp]) -> tuple[BuiltNlp, float]:
        """The NLP for key and the seconds spent building it now (0 when it was cached)."""
        if key in self._built:
            return self._built[key], 0.0
        t = time.perf_counter()
        self._built[key] = build()
        return self._built[key], time.perf_counter() - t

    def __len__(self) -> int:
        return len(self._built)
