"""A small NLP assembler over CasADi SX: named variable, parameter and constraint blocks.

Blocks are named so that one built solver can be reused: bounds, initial guesses and parameter
values are filled by name at every call, while the symbolic graph and IPOPT's sparsity analysis
are done once.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from bomp_core.ocp.blas import single_threaded_blas


# IPOPT return statuses with a usable solution (IPOPT itself does not count the acceptable level
# as success).
CONVERGED_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
# The status of a solve stopped as lost by the caller's `FeasibleBy` rule (`NlpCall.run`).
FAR_FROM_FEASIBLE = "Stopped_Far_From_Feasible"


def never() -> bool:
    """The `cancelled` of a call that nobody cancels."""
    return False


@dataclass(frozen=True)
class FeasibleBy:
    """A solve is lost when none of its iterates `first` to `last` (IPOPT's iteration callbacks
    counted from 0, the initial point's) meets every constraint's bounds to within `violation`
    (the largest amount by which a row is outside its bounds). Only those iterates are checked:
    a solve that ends sooner pays nothing for the rule."""

    first: int
    last: int
    violation: float


class Deadline(ca.Callback):
    """IPOPT iteration callback that asks the solver to stop once a wall-clock deadline passes,
    once the caller cancels the call, or once the call's `FeasibleBy` rule finds it far from
    feasible.

    A built solver keeps its options for life, so a per-call time budget cannot be an IPOPT
    option; the callback reads the deadline, `cancelled` and the rule set for the current call
    (`start`) instead.
    """

    def __init__(self, nx: int, ng: int, np_: int) -> None:
        ca.Callback.__init__(self)
        self._sizes = {"f": 1, "x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "p": np_, "lam_p": np_}
        self.at_s = math.inf
        self.cancelled: Callable[[], bool] = never
        self.feasible_by: FeasibleBy | None = None
        self.g_bounds = (np.zeros(ng), np.zeros(ng))
        self._g_bounds_dm: tuple[ca.DM, ca.DM] | None = None
        self.iteration, self.least_violation = -1, math.inf
        self.far = False  # whether the last call stopped by its FeasibleBy rule
        self.construct("deadline", {})

    def start(self, deadline_s: float, cancelled: Callable[[], bool], feasible_by: FeasibleBy | None,
              g_bounds: tuple[np.ndarray, np.ndarray]) -> None:
        """The rules of the next call."""
        self.at_s, self.cancelled, self.feasible_by, self.g_bounds = deadline_s, cancelled, feasible_by, g_bounds
        self.far, self.iteration, self.least_violation, self._g_bounds_dm = False, -1, math.inf, None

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
        self.far = self.far or self._far_from_feasible(arg[2])  # arg[2]: the iterate's constraint values g
        stop = self.far or time.perf_counter() > self.at_s or self.cancelled()
        return [1 if stop else 0]

    def _far_from_feasible(self, g: ca.DM) -> bool:
        """Whether this is the `FeasibleBy` rule's last iteration and no iterate of its window has
        met the rule's violation (the first call is iteration 0, at the initial point)."""
        self.iteration += 1
        rule = self.feasible_by
        if rule is None or not rule.first <= self.iteration <= rule.last or g.numel() == 0:
            return False
        if self._g_bounds_dm is None:
            # In CasADi's arithmetic: g's conversion to numpy alone takes 160–390 µs on 6 000 rows,
            # this whole test 40 µs.
            self._g_bounds_dm = (ca.DM(self.g_bounds[0]), ca.DM(self.g_bounds[1]))
        lbg, ubg = self._g_bounds_dm
        self.least_violation = min(self.least_violation, float(ca.mmax(ca.fmax(lbg - g, g - ubg))))
        return self.iteration == rule.last and self.least_violation > rule.violation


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
        deadline = Deadline(self._nx, self._ng, self._np)
        return BuiltNlp(
            solver=nlpsol("bomp", solver, nlp, with_deadline(solver, options, deadline)),
            deadline=deadline,
            var_blocks=dict(self.var_blocks),
            par_blocks=dict(self.par_blocks),
            con_blocks=dict(self.con_blocks),
            nx=self._nx,
            np_=self._np,
            ng=self._ng,
            solver_name=solver,
            options=dict(options),
        )


# The solver's derivative functions beside its NLP (x, p) -> (f, g): given to nlpsol, they spare
# it the automatic differentiation, which is most of a build's CasADi time.
DERIVATIVES = (("grad_f", "nlp_grad_f"), ("jac_g", "nlp_jac_g"), ("hess_lag", "nlp_hess_l"))


def nlpsol(name: str, solver: str, problem: Any, options: dict[str, Any]) -> ca.Function:
    """CasADi's nlpsol, and its OpenBLAS then on one thread (`bomp_core.ocp.blas`), so that each
    solve of this project's solvers runs on one core."""
    fn = ca.nlpsol(name, solver, problem, options)
    single_threaded_blas()
    return fn


def with_deadline(solver: str, options: dict[str, Any], deadline: Deadline) -> dict[str, Any]:
    return dict(options, iteration_callback=deadline) if solver == "ipopt" else dict(options)


def solver_over(solver: str, functions: tuple[ca.Function, ...], options: dict[str, Any],
                deadline: Deadline) -> ca.Function:
    """nlpsol over an NLP's functions as `BuiltNlp.functions` gives them (a stored entry's, or a
    built solver's): nothing is differentiated again."""
    given = {option: fn for (option, _), fn in zip(DERIVATIVES, functions[1:], strict=True)}
    return nlpsol("bomp", solver, functions[0], with_deadline(solver, options, deadline) | given)


@dataclass
class BuiltNlp:
    solver: ca.Function
    deadline: Deadline
    var_blocks: dict[str, Block]
    par_blocks: dict[str, Block]
    con_blocks: dict[str, Block]
    nx: int
    np_: int
    ng: int
    solver_name: str = "ipopt"
    options: dict[str, Any] = field(default_factory=dict)  # as given to nlpsol, without the deadline
    _variants: dict[tuple[tuple[str, Any], ...], BuiltNlp] = field(default_factory=dict, repr=False, compare=False)

    def with_options(self, extra: tuple[tuple[str, Any], ...]) -> BuiltNlp:
        """The same NLP on an IPOPT solver with extra options, made once: it shares this one's
        functions, so it costs only nlpsol's set-up (a few milliseconds). Other solvers take no
        options (`finish_ocp`), and keep this one."""
        if not extra or self.solver_name != "ipopt":
            return self
        if extra not in self._variants:
            options = self.options | dict(extra)
            deadline = Deadline(self.nx, self.ng, self.np_)
            solver = solver_over(self.solver_name, self.functions(), options, deadline)
            self._variants[extra] = BuiltNlp(solver, deadline, self.var_blocks, self.par_blocks, self.con_blocks,
                                             self.nx, self.np_, self.ng, self.solver_name, options)
        return self._variants[extra]

    def functions(self) -> tuple[ca.Function, ...]:
        """The NLP (x, p) -> (f, g), then its `DERIVATIVES`, as the solver holds them."""
        return (self.solver.oracle(), *(self.solver.get_function(name) for _, name in DERIVATIVES))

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

    def run(self, deadline_s: float = math.inf, cancelled: Callable[[], bool] = never,
            feasible_by: FeasibleBy | None = None) -> NlpOutcome:
        """Solve; IPOPT stops with User_Requested_Stop once time.perf_counter() passes deadline_s
        or cancelled() says so (checked at every iteration); with feasible_by, once that rule finds
        the solve far from feasible, status `FAR_FROM_FEASIBLE`."""
        fn = self.nlp.solver
        deadline = self.nlp.deadline
        deadline.start(deadline_s, cancelled, feasible_by, (self.lbg, self.ubg))
        sol = fn(x0=self.x0, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg, p=self.p)
        stats = fn.stats()
        return NlpOutcome(
            x=np.asarray(sol["x"]).ravel(),
            lam_g=np.asarray(sol["lam_g"]).ravel(),
            lam_x=np.asarray(sol["lam_x"]).ravel(),
            f=float(sol["f"]),
            status=FAR_FROM_FEASIBLE if deadline.far else str(stats.get("return_status", "unknown")),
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
