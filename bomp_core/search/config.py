"""Hybrid A* settings (`bomp_core.search.hybrid_astar`).

`SearchConfig`'s own fields are what a user tunes (the budget, how greedy, one tree or two); its
groups hold the expert's details. Lengths given as None are derived from the footprint (see
`bomp_core.search.scales`), so one configuration serves a 4.7 m car and an 18 cm TurtleBot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace


@dataclass(frozen=True)
class ClearanceConfig:
    """The gap the search keeps from obstacles (the planner sets `m` from the safety margin)."""

    m: float | None = None  # None: fraction × sqrt(footprint area)
    fraction: float = 0.03
    # A start or goal closer to an obstacle than the clearance would make the search fail at once,
    # so the clearance shrinks to this fraction of the smaller end gap when needed.
    end_fraction: float = 0.5


@dataclass(frozen=True)
class GridConfig:
    """The lattice the search's closed set is kept on."""

    xy_cell_m: float | None = None  # None: footprint length / cells_per_length (below)
    # A car threads narrow passages only on a fine grid; a differential drive turns in place, so
    # half the resolution finds its paths with a quarter of the cells.
    cells_per_length: float = 10.0
    cells_per_length_unicycle: float = 5.0
    heading_bins: int = 72
    region_pad_m: float | None = None  # around start, goal and obstacles; None: derived


@dataclass(frozen=True)
class PrimitiveConfig:
    """The motion primitives the search expands with, and how finely they are checked."""

    step_m: float | None = None  # primitive length; None: 1.5 × cell diagonal (leaves the cell)
    # The search turns at most this fraction of the steering limit, which leaves the optimizer room
    # under the steer-rate limit (a path cannot switch curvature instantly) and off the bound.
    steer_fraction: float = 0.95
    steer_levels: tuple[float, ...] = (-1.0, -0.5, 0.0, 0.5, 1.0)  # × steer_fraction × steer_max
    unicycle_turn_step_rad: float = math.pi / 8  # in-place turn primitive, and arc heading change
    check_step_m: float = 0.05  # upper bound on vertex motion between checked poses


@dataclass(frozen=True)
class CostConfig:
    """The path cost the search minimises (metres of travel, plus penalties)."""

    reverse_cost_factor: float = 1.0  # the objective does not care which way the wheels turn
    gear_change_cost_m: float | None = None  # None: footprint length / 2 (a stop and restart)
    steer_change_cost_m: float | None = None  # per unit of steer level change; None: step / 10


@dataclass(frozen=True)
class GoalConfig:
    """How the search reaches the goal: Reeds–Shepp shots and the heuristic near it."""

    reeds_shepp_heuristic_range_m: float | None = None  # RS lower bound only this near the goal
    shot_candidates: int = 4  # Reeds–Shepp candidates tried per analytic expansion
    shot_every: int = 5  # far from the goal, try a shot only every n-th expansion
    internal_tolerance_fraction: float = 0.3  # of the goal tolerances, for a primitive's end
    # After the first solution, search this fraction longer (at least polish_min_expansions) for a
    # better one.
    polish_fraction: float = 0.25
    polish_min_expansions: int = 30


@dataclass(frozen=True)
class SearchConfig:
    """Hybrid A* settings; every default is what the planner uses."""

    time_limit_s: float = 3.0
    max_expansions: int = 20000
    # A search that spends its budget without a path (and without proving there is none) is run
    # once more on a lattice this much coarser, for at most coarse_time_limit_s: in a dense room it
    # finds a path in a tenth of the expansions, which the optimizer then shortens (0: no retry).
    # Of some 90 static scenes (docs/benchmarks.md) two come to it: TPCAP Case19 finds its path in
    # 1.4–1.6 s, and without one a plan from the straight line ran out of its 30 s.
    coarse_factor: float = 2.0
    coarse_time_limit_s: float = 3.0
    heuristic_weight: float = 2.5  # inflated A*: a first good path fast, not the optimal one
    bidirectional: bool = True  # also grow a tree from the goal (see hybrid_astar)
    clearance: ClearanceConfig = field(default_factory=ClearanceConfig)
    grid: GridConfig = field(default_factory=GridConfig)
    primitives: PrimitiveConfig = field(default_factory=PrimitiveConfig)
    costs: CostConfig = field(default_factory=CostConfig)
    goal: GoalConfig = field(default_factory=GoalConfig)

    def with_clearance(self, clearance_m: float) -> SearchConfig:
        return replace(self, clearance=replace(self.clearance, m=clearance_m))

    def within(self, time_limit_s: float | None) -> SearchConfig:
        """This search, its retry too, with at most time_limit_s of budget each (None: as it is)."""
        if time_limit_s is None:
            return self
        return replace(self, time_limit_s=min(self.time_limit_s, time_limit_s),
                       coarse_time_limit_s=min(self.coarse_time_limit_s, time_limit_s))

    def coarser(self) -> SearchConfig:
        """The retry's search: cells and heading bins coarse_factor times larger, its own budget."""
        k, grid = self.coarse_factor, self.grid
        coarse = replace(grid, xy_cell_m=grid.xy_cell_m * k if grid.xy_cell_m else None,
                         cells_per_length=grid.cells_per_length / k,
                         cells_per_length_unicycle=grid.cells_per_length_unicycle / k,
                         heading_bins=max(8, round(grid.heading_bins / k)))
        return replace(self, grid=coarse, time_limit_s=self.coarse_time_limit_s, coarse_factor=0.0)
