"""What the planner is asked to do: its configuration (no algorithm here)."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from typing import Any

from bomp_core.search.config import SearchConfig


class MeshChoice(StrEnum):
    """Stage 2's transcription: HP, Radau segments with the controls linear across each (what a
    robot executes), sized to t_f and refined by the integration error (bomp_core.ocp.refinement);
    PAPER, one LGL segment of `paper_nodes` nodes, for the reproduction of the paper's table."""

    HP = "hp"
    PAPER = "paper"


class InitialGuess(StrEnum):
    """τ₀ of Algorithm 1. SEARCH: a Hybrid A* path, timed (bomp_core.search.warmstart), falling
    back to LINE when the search finds nothing; LINE: start to goal along a straight line;
    CONSTANT: the paper's τ₀, the start state held for the whole horizon."""

    SEARCH = "search"
    LINE = "line"
    CONSTANT = "constant"


DEFAULT_IPOPT: tuple[tuple[str, Any], ...] = (
    ("ipopt.print_level", 0),
    ("ipopt.sb", "yes"),
    ("print_time", False),
    ("ipopt.tol", 1e-8),
    ("ipopt.acceptable_tol", 1e-6),
    ("ipopt.acceptable_iter", 10),
    ("ipopt.max_iter", 3000),
    ("ipopt.linear_solver", "mumps"),
)


@dataclass(frozen=True)
class PlannerConfig:
    """Algorithm 1's settings; every default is what `bomp plan` and the node use."""

    stage1_nodes: int = 15
    mesh: MeshChoice = MeshChoice.HP
    paper_nodes: int = 30
    hp_nodes_per_segment: int = 4  # support points: 3 Radau points and the segment's end
    hp_segment_s: float = 0.5  # the longest segment the first mesh aims for
    hp_sizes: tuple[int, ...] = (12, 20, 32, 40, 48)  # segment counts (one built NLP each)
    # When the executed motion strays more than integration_tolerance_m from the collocated one,
    # the mesh is refined (up to mesh_rounds times) where the segment error e_k exceeds
    # segment_tolerance_m (bomp_core.ocp.refinement).
    integration_tolerance_m: float = 0.01
    segment_tolerance_m: float = 0.0025
    mesh_rounds: int = 2
    epsilons: tuple[float, ...] = (0.1, 0.01, 0.001)
    active_threshold: float = 0.3  # J_a of Algorithm 1, step 9
    stage1_between: int = 0  # extra MAKKT constraint points inside each stage-1 node interval
    # When the quick path fails and its stage-1 result cuts an obstacle between nodes, stage 1 is
    # solved once more from the initial guess with this many points inside every node interval.
    stage1_dense_between: int = 1
    # When Algorithm 1 fails from the search's path, it runs once more with this many stage-1 nodes
    # (0: never): the paper's 15 cannot follow a long path through clutter, and their motion cuts
    # obstacles between the nodes.
    stage1_retry_nodes: int = 30
    # Candidate APMJ points inside each stage-2 node interval, one entry per round: the first
    # round puts them in every interval; each refinement round raises the node intervals where
    # validation found contact (and, one level lower, their neighbours) to the next entry, with
    # up to `refine_pool` points in all (`local_refinement`). Contact too widespread for that means
    # the quick path's stage 2 is in the wrong place (the thorough path follows); on the thorough
    # path it falls back to the next entries up to `global_between_max` in every interval.
    stage2_between: tuple[int, ...] = (1, 3, 7, 15)
    refine_pool: int = 48
    global_between_max: int = 7
    stage2_slots: int = 2  # APMJ constraints per point (the nearest obstacles)
    # Where obstacles move, a point may meet a wall and a passer-by at once, and the solution
    # shifts in time as well as in space, so more of them are kept, from farther away.
    moving_stage2_slots: int = 4
    moving_obstacle_horizon: float = 6.0
    # The MJ margin δ kept from moving obstacles (at least the problem's): a wider berth, since
    # between two constraint points the gap closes at the relative speed, not the robot's own.
    moving_margin: float = 0.2
    # J_a for moving obstacles: a solution shifts in time too, so a point meets one that was far
    # from the seed's point at the seed's time.
    moving_active_threshold: float = 0.7
    # A caller's initial guess (e.g. the rest of the plan being driven, when replanning) goes
    # straight to stage 2; stage 1 runs only if that does not validate.
    direct_stage2: bool = True
    bound_between: int = 4  # points per node interval where state bounds are imposed too
    end_ramp: float = 0.15  # fraction of t_f over which the margin may ramp up near tight ends
    # Obstacles farther than this many footprint radii from the guessed path stay out of the NLP
    # until a result touches them.
    obstacle_horizon: float = 3.0
    # Stage 1 gives each constraint point only the obstacles within `slot_horizon` footprint radii
    # of the guess's footprints within ±`slot_window` (fraction of t_f) of the point's time, and
    # recomputes them from a result (up to `slot_repairs` times per ε) when it comes near another.
    slot_horizon: float = 1.0
    slot_window: float = 0.1
    slot_repairs: int = 2
    # A start that overlaps obstacles (at rest) is first driven out of them, to a pose clear by
    # this fraction of √(footprint area) (bomp_core.planner.escape); escape=False refuses it.
    escape: bool = True
    escape_clearance_fraction: float = 0.06
    t_final_bounds_s: tuple[float, float] = (0.1, 600.0)
    t_final_guess_s: float | None = None
    initial_guess: InitialGuess = InitialGuess.SEARCH
    search: SearchConfig = SearchConfig()
    solver: str = "ipopt"
    solver_options: tuple[tuple[str, Any], ...] = DEFAULT_IPOPT
    # Stage 1 only seeds stage 2 and picks its active points, so it need not be solved tightly
    # (feasible to 1e-4, scaled optimality 1e-2): its MAKKT problems are degenerate, and a tight
    # solve spends most of its iterations creeping along a flat objective. The adaptive barrier
    # update without the monotone fallback avoids the stalls of the monotone rule (heavy Hessian
    # regularisation at ε = 0.01) on crowded scenes (docs/decisions.md, "Stage 1's solver options").
    stage1_solver_options: tuple[tuple[str, Any], ...] = (
        ("ipopt.tol", 1e-2), ("ipopt.constr_viol_tol", 1e-4), ("ipopt.compl_inf_tol", 1e-4),
        ("ipopt.mu_strategy", "adaptive"), ("ipopt.adaptive_mu_globalization", "never-monotone-mode"),
    )
    # Stage 2 starts next to its solution and mostly converges in 15–65 iterations, but the same
    # solve can take twice that on another CPU (docs/decisions.md, "Stage 2's iteration cap"); far beyond
    # that it is lost, and the thorough path (or the fallback) does better than more of the same.
    stage2_solver_options: tuple[tuple[str, Any], ...] = (
        ("ipopt.max_iter", 150), ("ipopt.mu_strategy", "adaptive"), ("ipopt.adaptive_mu_globalization", "never-monotone-mode"),
    )

    def __post_init__(self) -> None:
        # Plain strings (a YAML file, a ROS parameter) are accepted, and a wrong one is named.
        object.__setattr__(self, "mesh", _member(MeshChoice, self.mesh, "mesh"))
        object.__setattr__(self, "initial_guess", _member(InitialGuess, self.initial_guess, "initial_guess"))


def _member(enum: type[StrEnum], value: object, field: str) -> Any:
    try:
        return enum(value)
    except ValueError:
        known = ", ".join(repr(m.value) for m in enum)
        raise ValueError(f"{field} must be one of {known}, got {value!r}") from None
