"""Hybrid A* settings (`bomp_core.search.hybrid_astar`)."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True)
class SearchConfig:
    """Hybrid A* settings. Lengths given as None are derived from the footprint (see `bomp_core.search.scales`),
    so one configuration serves a 4.7 m car and an 18 cm TurtleBot."""

    clearance_m: float | None = None  # None: clearance_fraction × sqrt(footprint area)
    clearance_fraction: float = 0.03
    # A start or goal closer to an obstacle than the clearance would make the search fail at once,
    # so the clearance shrinks to this fraction of the smaller end gap when needed.
    end_clearance_fraction: float = 0.5
    check_step_m: float = 0.05  # upper bound on vertex motion between checked poses
    xy_cell_m: float | None = None  # None: footprint length / cells_per_length (below)
    # A car threads narrow passages only on a fine grid; a differential drive turns in place, so
    # half the resolution finds its paths with a quarter of the cells.
    cells_per_length: float = 10.0
    cells_per_length_unicycle: float = 5.0
    heading_bins: int = 72
    step_m: float | None = None  # primitive length; None: 1.5 × cell diagonal (leaves the cell)
    # The search turns at most this fraction of the steering limit, which leaves the optimizer room
    # under the steer-rate limit (a path cannot switch curvature instantly) and off the bound.
    steer_fraction: float = 0.95
    steer_levels: tuple[float, ...] = (-1.0, -0.5, 0.0, 0.5, 1.0)  # × steer_fraction × steer_max
    unicycle_turn_step_rad: float = math.pi / 8  # in-place turn primitive, and arc heading change
    reverse_cost_factor: float = 1.0  # the objective does not care which way the wheels turn
    gear_change_cost_m: float | None = None  # None: footprint length / 2 (a stop and restart)
    steer_change_cost_m: float | None = None  # per unit of steer level change; None: step / 10
    heuristic_weight: float = 2.5  # inflated A*: a first good path fast, not the optimal one
    reeds_shepp_heuristic_range_m: float | None = None  # RS lower bound only this near the goal
    shot_candidates: int = 4  # Reeds–Shepp candidates tried per analytic expansion
    shot_every: int = 5  # far from the goal, try a shot only every n-th expansion
    internal_tolerance_fraction: float = 0.3  # of the goal tolerances, for a primitive's end
    region_pad_m: float | None = None  # around start, goal and obstacles; None: derived
    bidirectional: bool = True  # also grow a tree from the goal (see hybrid_astar)
    polish_fraction: float = 0.25  # after the first solution, search this fraction longer for a better one
    polish_min_expansions: int = 30
    max_expansions: int = 20000
    time_limit_s: float = 3.0
