"""A small NLP assembler over CasADi SX: named variable, parameter and constraint blocks.

Blocks are named so that one built solver can be reused: bounds, initial guesses and parameter
values are filled by name at every call, while the symbolic graph and IPOPT's sparsity analysis
are done once.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from bomp_core.ocp.nlp_store import NlpStore


# IPOPT return statuses with a usable solution (IPOPT itself does not count the acceptable level
# as success).
CONVERGED_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
# The status of a solve stopped where a variable passed the caller's limit (`NlpCall.run`).
PASSED_LIMIT = "Stopped_Past_Limit"


def never() -> bool:
    """The `cancelled` of a call that nobody cancels."""
    return False


class _Deadline(ca.Callback):
    """IPOPT iteration callback that asks the solver to stop once a wall-clock deadline passes,
    once the caller cancels the call, or once the variable `x_index` passes `x_limit`.

    A built solver keeps its options for life, so a per-call time budget cannot be an IPOPT
    option; the callback reads the deadline, `cancelled` and the limit set for the current call
    instead.
    """

    def __init__(self, nx: int, ng: int, np_: int) -> None:
        ca.Callback.__init__(self)
        self._sizes = {"f": 1, "x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "p": np_, "lam_p": np_}
        self.at_s = math.inf
        self.cancelled: Callable[[], bool] = never
        self.x_index, self.x_limit = 0, math.inf
        self.passed = False  # whether the last call stopped at x_limit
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
        self.passed = self.passed or float(arg[0][self.x_index]) > self.x_limit  # arg[0]: the iterate x
        return [1 if self.passed or time.perf_counter() > self.at_s or self.cancelled() else 0]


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
        return BuiltNlp(
            solver=ca.nlpsol("bomp", solver, nlp, _with_deadline(solver, options, deadline)),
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


def _with_deadline(solver: str, options: dict[str, Any], deadline: _Deadline) -> dict[str, Any]:
    return dict(options, iteration_callback=deadline) if solver == "ipopt" else dict(options)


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
    solver_name: str = "ipopt"
    options: dict[str, Any] = field(default_factory=dict)  # as given to nlpsol, without the deadline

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
            stop_above: tuple[str, float] | None = None) -> NlpOutcome:
        """Solve; IPOPT stops with User_Requested_Stop once time.perf_counter() passes deadline_s
        or cancelled() says so (checked at every iteration). stop_above (a scalar variable's
        name, a value): stop too once an iterate of it passes the value, status `PASSED_LIMIT`."""
        fn = self.nlp.solver
        deadline = self.nlp.deadline
        deadline.at_s, deadline.cancelled, deadline.passed = deadline_s, cancelled, False
        deadline.x_index, deadline.x_limit = (0, math.inf) if stop_above is None else (
            self.nlp.var_blocks[stop_above[0]].start, stop_above[1])
        sol = fn(x0=self.x0, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg, p=self.p)
        stats = fn.stats()
        return NlpOutcome(
            x=np.asarray(sol["x"]).ravel(),
            lam_g=np.asarray(sol["lam_g"]).ravel(),
            lam_x=np.asarray(sol["lam_x"]).ravel(),
            f=float(sol["f"]),
            status=PASSED_LIMIT if deadline.passed else str(stats.get("return_status", "unknown")),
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


# The solver's derivative functions saved beside its NLP (x, p) -> (f, g): given to nlpsol, they
# spare it the automatic differentiation, which is most of a build's CasADi time.
_DERIVATIVES = (("grad_f", "nlp_grad_f"), ("jac_g", "nlp_jac_g"), ("hess_lag", "nlp_hess_l"))


def _blocks_json(blocks: dict[str, Block]) -> dict[str, list[int]]:
    return {name: [b.start, b.rows, b.cols] for name, b in blocks.items()}


def _blocks_of(doc: dict[str, list[int]]) -> dict[str, Block]:
    return {name: Block(int(a), int(b), int(c)) for name, (a, b, c) in doc.items()}


def save_nlp(store: NlpStore, key_text: str, nlp: BuiltNlp) -> bool:
    """Put a built NLP in the store (False when its options or the directory do not allow it)."""
    try:
        functions = (nlp.solver.oracle(),) + tuple(nlp.solver.get_function(name) for _, name in _DERIVATIVES)
        header = {
            "solver": nlp.solver_name, "options": json.loads(json.dumps(nlp.options)),
            "var_blocks": _blocks_json(nlp.var_blocks), "par_blocks": _blocks_json(nlp.par_blocks),
            "con_blocks": _blocks_json(nlp.con_blocks), "nx": nlp.nx, "np": nlp.np_, "ng": nlp.ng,
        }
        return store.save(key_text, header, functions)
    except (RuntimeError, TypeError, ValueError):  # e.g. an option JSON cannot hold
        return False


def load_nlp(store: NlpStore, key_text: str) -> BuiltNlp | None:
    """The stored NLP for key_text as a ready solver, or None (missing, unreadable, or refused by nlpsol)."""
    entry = store.load(key_text)
    if entry is None or len(entry.functions) != 1 + len(_DERIVATIVES):
        return None
    h = entry.header
    try:
        oracle, derivatives = entry.functions[0], entry.functions[1:]
        nx, np_, ng = int(h["nx"]), int(h["np"]), int(h["ng"])
        deadline = _Deadline(nx, ng, np_)
        given = {option: fn for (option, _), fn in zip(_DERIVATIVES, derivatives)}
        options = dict(h["options"])
        solver = ca.nlpsol("bomp", h["solver"], oracle, _with_deadline(h["solver"], options, deadline) | given)
        return BuiltNlp(solver, deadline, _blocks_of(h["var_blocks"]), _blocks_of(h["par_blocks"]),
                        _blocks_of(h["con_blocks"]), nx, np_, ng, h["solver"], options)
    except (RuntimeError, KeyError, TypeError, ValueError):
        return None


# What making an NLP ready costs before this process has measured it: loading a stored entry
# (CasADi's deserialization and IPOPT's set-up: about 115 MB/s here, and a sixth of that assumed,
# since a slower or busier computer must not overrun a plan's deadline), or its compiled library,
# or building one.
LOAD_BYTES_PER_S = 20e6
BUILD_GUESS_S = 3.0
COMPILED_LOAD_S = 0.05  # a compiled entry's library (`bomp_core.ocp.nlp_compiled`), with nlpsol's set-up


class NlpUnaffordable(RuntimeError):
    """An NLP that is not in memory, and would take longer to load or build than the time left."""


@dataclass
class NlpCache:
    """Built NLPs by problem structure: a CasADi build (symbolic graph, IPOPT's sparsity analysis)
    costs a second, a call on a built one only its solve. Not thread-safe.

    With a store, an NLP not yet in memory is loaded from disk when an earlier process built it,
    and saved there when built. Its entry is named by `context` (what the owner's builds depend on
    besides the key: its configuration) and the key, by their reprs: every key component must
    have a repr that is stable across processes and says everything the build depends on."""

    store: NlpStore | None = None
    context: str = ""
    _built: dict[Hashable, BuiltNlp] = field(default_factory=dict)
    loaded: int = 0  # NLPs this cache took from its store, and the seconds that took
    loaded_s: float = 0.0
    compiled: int = 0  # those of them from their compiled library; the others' unpacking took:
    unpacked_s: float = 0.0
    built: int = 0  # NLPs this cache built, and the seconds that took (with saving them)
    built_s: float = 0.0
    unpacked_bytes: int = 0
    # Keys a call could not afford, and their builds: what `wanted_steps` makes ready later.
    wanted: dict[Hashable, Callable[[], BuiltNlp]] = field(default_factory=dict)

    def get(self, key: Hashable, build: Callable[[], BuiltNlp],
            affordable_s: float | None = None) -> tuple[BuiltNlp, float]:
        """The NLP for key and the seconds spent building or loading it now (0 when it was in
        memory). affordable_s: the time there is for that (None: any); an NLP whose estimated
        cost (`cost_s`) exceeds it raises `NlpUnaffordable` and is kept in `wanted`."""
        if key in self._built:
            return self._built[key], 0.0
        cost_s = self.cost_s(key) if affordable_s is not None else 0.0
        if affordable_s is not None and cost_s > affordable_s:
            self.wanted[key] = build
            raise NlpUnaffordable(f"making an NLP ready would take about {cost_s:.1f} s, {affordable_s:.2f} s were left")
        t = time.perf_counter()
        key_text = self._key_text(key)
        compiled = self.store is not None and self.store.compiled(key_text)
        nlp = load_nlp(self.store, key_text) if self.store is not None else None
        self.wanted.pop(key, None)
        if nlp is not None:
            self.loaded += 1
            self.loaded_s += time.perf_counter() - t
            self.compiled += compiled
            if not compiled:  # the load rate of `cost_s` is the unpacking's
                self.unpacked_s += time.perf_counter() - t
                self.unpacked_bytes += self._stored_bytes(key_text) or 0
        else:
            nlp = build()
            if self.store is not None:
                save_nlp(self.store, key_text, nlp)
            self.built += 1
            self.built_s += time.perf_counter() - t
        self._built[key] = nlp
        return nlp, time.perf_counter() - t

    def cost_s(self, key: Hashable) -> float:
        """Estimated seconds to make key's NLP ready: 0 in memory; a stored entry's size at this
        process's measured load rate; else the mean of its builds so far."""
        if key in self._built:
            return 0.0
        key_text = self._key_text(key)
        size = self._stored_bytes(key_text) if self.store is not None else None
        if size is not None and self.store.compiled(key_text):
            return COMPILED_LOAD_S
        if size is not None:
            rate = self.unpacked_bytes / self.unpacked_s if self.unpacked_s > 0 else LOAD_BYTES_PER_S
            return size / rate
        return self.built_s / self.built if self.built else BUILD_GUESS_S

    def keys(self) -> list[Hashable]:
        """The keys of the NLPs in memory."""
        return list(self._built)

    def wanted_steps(self) -> list[Callable[[], object]]:
        """One call each that makes a wanted NLP ready (for a caller's idle time)."""
        return [lambda key=key, build=build: self.get(key, build) for key, build in list(self.wanted.items())]

    def _key_text(self, key: Hashable) -> str:
        return f"{self.context!r}|{key!r}"

    def _stored_bytes(self, key_text: str) -> int | None:
        try:
            return self.store.path_for(key_text).stat().st_size
        except OSError:
            return None

    def __len__(self) -> int:
        return len(self._built)
