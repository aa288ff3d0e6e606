"""What the planner is asked to do: its configuration (no algorithm here).

`PlannerConfig`'s own fields are what a user tunes: the mesh, the initial guess, the time limit,
the horizon, the solver. Its nested groups (`stage1`, `stage2`, `constraints`, `hp`, `moving`,
`search`) hold what an expert tunes. A scenario file's `planner:` section and the node's
`planner_config` parameter are mappings of the same shape, read by `config_from_mapping`. The
objective weight β and the safety margin δ belong to the problem (`PlanningProblem`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, is_dataclass, replace
from enum import StrEnum
from typing import Any

from bomp_core.search.config import SearchConfig


class MeshChoice(StrEnum):
    """Stage 2's transcription: HP, Radau segments with the controls linear across each (what a
    robot executes), sized to t_f and refined by the integration error (bomp_core.ocp.refinement);
    PAPER, one LGL segment of `hp.paper_nodes` nodes, for the reproduction of the paper's table."""

    HP = "hp"
    PAPER = "paper"


class InitialGuess(StrEnum):
    """τ₀ of Algorithm 1. SEARCH: a Hybrid A* path, timed (bomp_core.search.warmstart), falling
    back to LINE when the search finds nothing; LINE: start to goal along a straight line;
    CONSTANT: the paper's τ₀, the start state held for the whole horizon."""

    SEARCH = "search"
    LINE = "line"
    CONSTANT = "constant"


SolverOptions = tuple[tuple[str, Any], ...]  # (name, value) pairs, as nlpsol takes them

DEFAULT_IPOPT: SolverOptions = (
    ("ipopt.print_level", 0),
    ("ipopt.sb", "yes"),
    ("print_time", False),
    ("ipopt.tol", 1e-8),
    ("ipopt.acceptable_tol", 1e-6),
    ("ipopt.acceptable_iter", 10),
    ("ipopt.max_iter", 3000),
    ("ipopt.linear_solver", "mumps"),
    # No Lagrangian gradient: it serves only the parameters' multipliers, which nothing reads, and
    # its construction is most of nlpsol's set-up of a stored NLP.
    ("no_nlp_grad", True),
    ("calc_lam_p", False),
)


@dataclass(frozen=True)
class Stage1Config:
    """Stage 1 (the MAKKT problems over ε) and the points it constrains."""

    nodes: int = 15
    epsilons: tuple[float, ...] = (0.1, 0.01, 0.001)
    between: int = 0  # extra MAKKT constraint points inside each node interval
    # When the quick path fails and its stage-1 result cuts an obstacle between nodes, stage 1 is
    # solved once more from the initial guess with this many points inside every node interval.
    dense_between: int = 1
    # When Algorithm 1 fails from the search's path, it runs once more with this many nodes
    # (0: never): the paper's 15 cannot follow a long path through clutter, and their motion cuts
    # obstacles between the nodes.
    retry_nodes: int = 30
    # A search path longer than this many footprint widths per interval of `nodes` goes to
    # `retry_nodes` first, with `dense_between` points between them, and `nodes` become the
    # retry: a body-sized obstacle fits between two nodes. Of the scene sets only the 40- and
    # 50-box rooms and TPCAP Case19 (on its fine search path) have paths that long, and there the
    # paths on 15 nodes failed or took 21–31 s (docs/decisions.md).
    long_path_widths: float = 2.5
    # Each constraint point gets only the obstacles within `slot_horizon` footprint radii of the
    # guess's footprints within ±`slot_window` (fraction of t_f) of the point's time, recomputed
    # from a result (up to `slot_repairs` times per ε) when it comes near another.
    slot_horizon: float = 1.0
    slot_window: float = 0.1
    slot_repairs: int = 2
    # Stage 1 only seeds stage 2 and picks its active points, so it need not be solved tightly
    # (feasible to 1e-4, scaled optimality 1e-2): its MAKKT problems are degenerate, and a tight
    # solve spends most of its iterations creeping along a flat objective. The adaptive barrier
    # update without the monotone fallback avoids the stalls of the monotone rule (heavy Hessian
    # regularisation at ε = 0.01) on crowded scenes (docs/decisions.md, "Stage 1's solver options").
    solver_options: SolverOptions = (
        ("ipopt.tol", 1e-2), ("ipopt.constr_viol_tol", 1e-4), ("ipopt.compl_inf_tol", 1e-4),
        ("ipopt.mu_strategy", "adaptive"), ("ipopt.adaptive_mu_globalization", "never-monotone-mode"),
    )


@dataclass(frozen=True)
class Stage2Config:
    """Stage 2 (the APMJ problem at the active points) and its refinement rounds."""

    active_threshold: float = 0.3  # J_a of Algorithm 1, step 9
    slots: int = 2  # APMJ constraints per point (the nearest obstacles)
    # Candidate APMJ points inside each node interval, one entry per round: the first round puts
    # them in every interval; each refinement round raises the node intervals where validation
    # found contact (and, one level lower, their neighbours) to the next entry, with up to
    # `refine_pool` points in all and `refine_per_segment` in any one mesh segment
    # (`local_refinement`). Contact too widespread for that means stage 2 is in the wrong place:
    # the next path follows. Six a segment hold the first refinement round wherever contact is
    # (two points in each of a segment's three node intervals).
    between: tuple[int, ...] = (1, 3, 7, 15)
    refine_pool: int = 48
    refine_per_segment: int = 6
    # A caller's initial guess (e.g. the rest of the plan being driven, when replanning) goes
    # straight to stage 2; stage 1 runs only if that does not validate.
    direct: bool = True
    # IPOPT options of that direct solve on top of `solver_options`. Its seed is near the
    # optimum (a library entry, the plan being driven, the yielding drive among moving
    # obstacles), and there stage 2 is the whole plan: at tol 1e-4 instead of 1e-8 it took 23 %
    # fewer iterations on the library bench's 39 plans, with t_f within 0.32 % (docs/decisions.md,
    # "A direct solve's tolerance").
    direct_solver_options: SolverOptions = (("ipopt.tol", 1e-4),)
    # Stage 2 starts next to its solution and mostly converges in 15–65 iterations, but the same
    # solve can take twice that on another CPU (docs/decisions.md, "Stage 2's iteration cap"); far
    # beyond that it is lost, and the thorough path (or the fallback) does better than more of the same.
    solver_options: SolverOptions = (
        ("ipopt.max_iter", 150), ("ipopt.mu_strategy", "adaptive"),
        ("ipopt.adaptive_mu_globalization", "never-monotone-mode"),
    )
    # A refinement round starts from the round before, next to its solution: on the scene sets
    # those that converged took 20–71 iterations, and one that reached 150 was lost (each of its
    # iterations costs four of the first round's, on twice the variables).
    refine_max_iter: int = 100


@dataclass(frozen=True)
class ConstraintConfig:
    """What both stages' NLPs constrain besides the collision slots."""

    bound_between: int = 4  # points per node interval where state bounds are imposed too
    end_ramp: float = 0.15  # fraction of t_f over which the margin may ramp up near tight ends
    # Obstacles farther than this many footprint radii from the guessed path stay out of the NLP
    # until a result touches them.
    obstacle_horizon: float = 3.0


@dataclass(frozen=True)
class HpMeshConfig:
    """Stage 2's mesh (`MeshChoice`) and its refinement by the integration error."""

    nodes_per_segment: int = 4  # support points: 3 Radau points and the segment's end
    segment_s: float = 0.5  # the longest segment the first mesh aims for
    sizes: tuple[int, ...] = (12, 20, 32, 40, 48)  # segment counts (one built NLP each)
    # When the executed motion strays more than integration_tolerance_m from the collocated one,
    # the mesh is refined (up to `rounds` times) where the segment error e_k exceeds
    # segment_tolerance_m (bomp_core.ocp.refinement).
    integration_tolerance_m: float = 0.01
    segment_tolerance_m: float = 0.0025
    rounds: int = 2
    paper_nodes: int = 30  # MeshChoice.PAPER's single segment


@dataclass(frozen=True)
class MovingConfig:
    """What changes where obstacles move (static scenes never read these)."""

    # The solution shifts in time as well as in space, so obstacles are kept from farther away.
    obstacle_horizon: float = 6.0
    # The MJ margin δ kept from moving obstacles (at least the problem's): a wider berth, since
    # between two constraint points the gap closes at the relative speed, not the robot's own.
    margin: float = 0.2
    # And at least this many metres: δ in MJ is relative to the footprint's size (0.2 keeps a car
    # half a metre off, a TurtleBot3 2 cm), and a small robot needs a berth that covers what a
    # tracker's prediction and open-loop driving miss by.
    clearance_m: float = 0.05
    # J_a for moving obstacles: a solution shifts in time too, so a point meets one that was far
    # from the seed's point at the seed's time.
    active_threshold: float = 0.7
    # Stage 2's IPOPT options on top of `stage2.solver_options`. Its seed (the yielding drive, or
    # stage 1's result) is near the solution, and where a contact is at a vertex its APMJ weights
    # (x, y ≥ 0) sit on their bound 0; IPOPT's default push (1e-2) moves every such start off its
    # bound, and the solve then spends iterations coming back (docs/decisions.md, "Stage 2's bound
    # push among moving obstacles").
    stage2_solver_options: SolverOptions = (("ipopt.bound_push", 1e-4), ("ipopt.bound_frac", 1e-4))


@dataclass(frozen=True)
class PlannerConfig:
    """Algorithm 1's settings; every default is what `bomp plan` and the node use."""

    mesh: MeshChoice = MeshChoice.HP
    initial_guess: InitialGuess = InitialGuess.SEARCH
    # The budget of a plan whose caller gives none (`BompPlanner.plan`); None: no limit. When it
    # runs out the plan ends PARTIAL with the best validated trajectory found so far, if any.
    time_limit_s: float | None = None
    # A start that overlaps obstacles (at rest) is first driven out of them, to a pose clear by
    # `escape_clearance_fraction` of √(footprint area) (bomp_core.planner.escape); False refuses it.
    escape: bool = True
    escape_clearance_fraction: float = 0.06
    t_final_bounds_s: tuple[float, float] = (0.1, 600.0)
    t_final_guess_s: float | None = None
    solver: str = "ipopt"
    solver_options: SolverOptions = DEFAULT_IPOPT  # both stages; each adds its own
    stage1: Stage1Config = field(default_factory=Stage1Config)
    stage2: Stage2Config = field(default_factory=Stage2Config)
    constraints: ConstraintConfig = field(default_factory=ConstraintConfig)
    hp: HpMeshConfig = field(default_factory=HpMeshConfig)
    moving: MovingConfig = field(default_factory=MovingConfig)
    search: SearchConfig = field(default_factory=SearchConfig)

    def __post_init__(self) -> None:
        # Plain strings (a YAML file, a ROS parameter) are accepted, and a wrong one is named.
        object.__setattr__(self, "mesh", _member(MeshChoice, self.mesh, "mesh"))
        object.__setattr__(self, "initial_guess", _member(InitialGuess, self.initial_guess, "initial_guess"))
        if self.time_limit_s is not None and not self.time_limit_s > 0.0:
            raise ValueError(f"time_limit_s must be positive or None, got {self.time_limit_s!r}")

    def nlp_context(self) -> str:
        """What the NLP builds depend on besides their keys, for the names of stored entries: the
        configuration without the settings that build no NLP (the search, the budget)."""
        return repr(replace(self, search=SearchConfig(), time_limit_s=None))


def _member(enum: type[StrEnum], value: object, field_name: str) -> Any:
    try:
        return enum(value)
    except ValueError:
        known = ", ".join(repr(m.value) for m in enum)
        raise ValueError(f"{field_name} must be one of {known}, got {value!r}") from None


class ConfigError(ValueError):
    """A planner configuration mapping that does not fit `PlannerConfig`; the message names the
    field by its dotted path (e.g. `planner.stage2.slots`)."""


def config_from_mapping(data: Mapping[str, Any] | None, where: str = "planner") -> PlannerConfig:
    """The defaults with the mapping's entries in their place: a nested mapping per group, a list
    for a tuple, a mapping for solver options (set on top of the default ones); e.g.
    `{"time_limit_s": 5, "stage2": {"slots": 3}, "search": {"grid": {"heading_bins": 36}}}`."""
    return _dataclass_from(PlannerConfig(), {} if data is None else data, where)


def _dataclass_from(default: Any, data: Any, where: str) -> Any:
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a mapping, got {data!r}")
    names = [f.name for f in fields(default)]
    unknown = sorted(str(k) for k in set(data) - set(names))
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown} (known: {names})")
    values = {name: _value(getattr(default, name), raw, f"{where}.{name}") for name, raw in data.items()}
    try:
        return replace(default, **values)
    except ValueError as exc:
        raise ConfigError(f"{where}: {exc}") from None


def _value(default: Any, raw: Any, where: str) -> Any:
    if is_dataclass(default):
        return _dataclass_from(default, raw, where)
    if isinstance(default, StrEnum) or isinstance(default, str):
        if not isinstance(raw, str):
            raise ConfigError(f"{where}: expected a string, got {raw!r}")
        return raw
    if isinstance(default, tuple):
        return _tuple(default, raw, where)
    if default is None and raw is None:
        return None
    return _scalar(default, raw, where)


def _scalar(default: Any, raw: Any, where: str) -> Any:
    if isinstance(default, bool):
        if not isinstance(raw, bool):
            raise ConfigError(f"{where}: expected true or false, got {raw!r}")
        return raw
    integral = isinstance(default, int)
    kinds = (int,) if integral else (int, float)
    if isinstance(raw, bool) or not isinstance(raw, kinds) or not math.isfinite(raw) or raw < 0:
        kind = "a non-negative integer" if integral else "a non-negative finite number"
        raise ConfigError(f"{where}: expected {kind}, got {raw!r}")
    return raw if integral else float(raw)


def _tuple(default: tuple, raw: Any, where: str) -> tuple:
    if default and isinstance(default[0], tuple):  # solver options: set on top of the defaults
        pairs = raw.items() if isinstance(raw, Mapping) else raw
        try:
            return tuple((dict(default) | {str(name): value for name, value in pairs}).items())
        except (TypeError, ValueError):
            raise ConfigError(f"{where}: expected a mapping of option names to values, got {raw!r}") from None
    if not isinstance(raw, (list, tuple)):
        raise ConfigError(f"{where}: expected a list, got {raw!r}")
    integral = bool(default) and all(isinstance(x, int) for x in default)
    out = []
    for i, x in enumerate(raw):
        if isinstance(x, bool) or not isinstance(x, (int,) if integral else (int, float)) or not math.isfinite(x):
            raise ConfigError(f"{where}[{i}]: expected {'an integer' if integral else 'a finite number'}, got {x!r}")
        out.append(x if integral else float(x))
    return tuple(out)
