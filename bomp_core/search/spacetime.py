"""The warm start in space-time: a path among the static obstacles, timed to yield to the moving ones.

A path–velocity decomposition. The geometric search (`hybrid_astar`) plans among the static
obstacles; the path's own speed profile (`TimedPath`) is then warped in time, t_nom = w(t) with
0 ≤ w' ≤ 1, so that the footprint is never where a moving obstacle is at the same instant: the
robot may slow down or wait, anywhere along the path, for a crossing obstacle to pass, and it
arrives at a goal only once nothing will run into it there for `REST_HORIZON_S`. The warp is the
earliest arrival over a grid of (nominal time, real time) cells, a breadth-first sweep in real
time. Where no warp exists (an obstacle coming head-on along the path), the path is searched
again around that obstacle's place at the first meeting, so that the robot steps aside, and
timed again.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np
import shapely

from bomp_core.geometry.footprint import ObstacleSet, inflate_convex
from bomp_core.geometry.motion import polygons_at, to_obstacle_frame
from bomp_core.geometry.spacetime import REST_HORIZON_S
from bomp_core.model.problem import PlanningProblem
from bomp_core.model.vehicles import footprint_array, footprint_radius
from bomp_core.ocp.collocation import lgl_nodes
from bomp_core.ocp.rollout import SAMPLE_STEP_S, Motion, rollout
from bomp_core.ocp.trajectory import Trajectory
from bomp_core.search.config import SearchConfig
from bomp_core.search.warmstart import SearchResult, TimedPath, TimingConfig, assemble_guess, search_guess


@dataclass(frozen=True)
class YieldConfig:
    """How a path is timed against moving obstacles."""

    step_s: float = 0.1  # grid step in nominal and in real time
    max_cells: int = 400  # nominal cells at most (the step grows for long paths)
    wait_factor: float = 3.0  # real time searched: this many times the nominal duration, plus extra_s
    extra_s: float = 20.0
    buffer_fraction: float = 0.2  # clearance kept from moving obstacles, in footprint radii
    smoothing_s: float = 1.0  # the warp's slope averaged over this window
    detours: int = 3  # re-searches around a meeting before giving up on yielding
    detour_spread_s: float = 0.5  # a meeting's obstacle is avoided where it is within ± this


@dataclass(frozen=True)
class Warp:
    """Real times (r,) and the nominal times they are at (monotone, slope in [0, 1])."""

    real_s: np.ndarray
    nominal_s: np.ndarray

    @property
    def t_final_s(self) -> float:
        return float(self.real_s[-1])

    def slope(self, t: np.ndarray) -> np.ndarray:
        rate = np.diff(self.nominal_s) / np.diff(self.real_s)
        k = np.clip(np.searchsorted(self.real_s, t, side="right") - 1, 0, len(rate) - 1)
        return rate[k]


@dataclass(frozen=True)
class Meeting:
    """Where the nominal timing first meets a moving obstacle."""

    time_s: float
    obstacle: int


def spacetime_guess(problem: PlanningProblem, n_nodes: int, config: SearchConfig = SearchConfig(),
                    timing: TimingConfig = TimingConfig(), yielding: YieldConfig = YieldConfig(),
                    stop: Callable[[], bool] | None = None) -> tuple[Trajectory, SearchResult] | None:
    """A path among the static obstacles timed to yield to the moving ones, on n_nodes LGL nodes;
    the nominal timing of the last path when no yielding timing is found; None without a path
    (stop: as for `search_guess`)."""

    def timed(found: tuple[Trajectory, SearchResult]) -> TimedPath:
        return TimedPath.of(found[1], problem.vehicle, problem.beta, timing)

    found, path, warp = yielding_search(problem, n_nodes, config, timing, yielding,
                                        lambda f: (lambda t, p=timed(f): p.at(t)[0], timed(f)), stop)
    if found is None or warp is None:
        return found
    return warped_guess(problem, path, warp, n_nodes), found[1]


def yielding_search(problem: PlanningProblem, n_nodes: int, config: SearchConfig, timing: TimingConfig,
                    yielding: YieldConfig, timed: Callable[[tuple[Trajectory, SearchResult]], tuple],
                    stop: Callable[[], bool] | None = None):
    """The search, and its path timed (timed(found) → (poses at nominal times, the timed path
    with its t_final_s)) and warped to yield; searched again around a meeting no warp avoids,
    until stop() (`search_guess`). (found, timed path, warp): the warp None when none was found
    (found the last path), found None without a path."""
    searched = problem.static_part()
    last = (None, None, None)
    for _ in range(yielding.detours + 1):
        if stop is not None and stop() and last[0] is not None:
            break
        found = search_guess(searched, n_nodes, config, timing, stop)
        if found is None:
            break
        poses_at, path = timed(found)
        if path is None:
            return found, None, None
        warp, meeting = yield_timing(problem, poses_at, path.t_final_s, yielding)
        if warp is not None:
            return found, path, warp
        last = (found, path, None)
        detour = _around(problem, searched, meeting, yielding)
        if detour is None:
            break
        searched = detour
    return last


def yield_timing(problem: PlanningProblem, poses_at: Callable[[np.ndarray], np.ndarray], t_final_s: float,
                 cfg: YieldConfig = YieldConfig()) -> tuple[Warp | None, Meeting | None]:
    """The earliest-arriving warp of a timed path (poses_at: nominal times → (m, 3) poses, over
    [0, t_final_s]) that keeps clear of every moving obstacle, or None and the first meeting of
    the nominal timing."""
    step = max(cfg.step_s, t_final_s / cfg.max_cells)
    nominal = np.append(np.arange(0.0, t_final_s, step), t_final_s)
    n_real = int(math.ceil((cfg.wait_factor * t_final_s + cfg.extra_s) / step)) + 1
    n_rest = int(math.ceil(REST_HORIZON_S / step)) + 1
    real = step * np.arange(n_real + n_rest)
    poses = poses_at(nominal)
    blocked, which = _occupancy(problem, poses, real, cfg)
    free_from = _free_until_end(blocked[-1])
    reach = np.zeros(len(nominal), dtype=bool)
    reach[0] = True
    history = [reach]
    for j in range(1, n_real):
        moved = np.zeros_like(reach)
        moved[1:] = reach[:-1]
        reach = (reach | moved) & ~blocked[:, j]
        history.append(reach)
        if reach[-1] and free_from[j] >= n_rest:
            raw = _backtrack(history, nominal, step)
            smooth = _smoothed(raw, cfg.smoothing_s)
            return (raw if _meets(smooth, blocked, step) else smooth), None
    diagonal = np.arange(min(len(nominal), n_real))
    hits = np.flatnonzero(blocked[diagonal, diagonal])
    first = int(hits[0]) if len(hits) else int(diagonal[-1])
    return None, Meeting(float(real[first]), int(which[first, first]))


def warped_guess(problem: PlanningProblem, timed: TimedPath, warp: Warp, n_nodes: int) -> Trajectory:
    """The timed path under the warp, at the n_nodes LGL nodes of [0, warp's t_f]."""
    t = 0.5 * warp.t_final_s * (lgl_nodes(n_nodes) + 1.0)
    at = np.interp(t, warp.real_s, warp.nominal_s)
    poses, speed, curvature, direction = timed.at(at)
    speed = speed * warp.slope(t)
    return assemble_guess(problem.vehicle, poses, speed, curvature, direction, t, warp.t_final_s,
                          problem.start.steer_rad)


def warped_motion(motion: Motion, warp: Warp, step_s: float = SAMPLE_STEP_S) -> Motion:
    """The motion driven under the warp: each command where the nominal motion then is, its
    speeds (v, and ω of a differential drive) scaled by the warp's slope, integrated again."""
    n = max(2, int(math.ceil(warp.t_final_s / step_s)) + 1)
    real = np.linspace(0.0, warp.t_final_s, n)
    nominal = np.interp(real, warp.real_s, warp.nominal_s)
    slope = np.interp(real, 0.5 * (warp.real_s[1:] + warp.real_s[:-1]), np.diff(warp.nominal_s) / np.diff(warp.real_s))
    slope[[0, -1]] = 0.0  # from rest, to rest
    signals = np.array([np.interp(nominal, motion.times_s, row) for row in motion.commanded])
    signals[0] *= slope
    if not motion.vehicle.is_car:
        signals[1] *= slope
    return rollout(motion.vehicle, real, motion.states[:3, 0], signals)




def _occupancy(problem: PlanningProblem, poses: np.ndarray, real: np.ndarray,
               cfg: YieldConfig) -> tuple[np.ndarray, np.ndarray]:
    """(nominal, real) cells where the footprint, grown by the buffer, meets a moving obstacle;
    and which obstacle (−1: none)."""
    grown = inflate_convex(footprint_array(problem.vehicle), cfg.buffer_fraction * footprint_radius(problem.vehicle))
    blocked = np.zeros((len(poses), len(real)), dtype=bool)
    which = np.full(blocked.shape, -1)
    pi = np.repeat(np.arange(len(poses)), len(real))
    tj = np.tile(real, len(poses))
    for j in problem.moving_indices:
        one = ObstacleSet(grown, [problem.obstacles[j]])
        hit, _ = one.overlap_pairs(to_obstacle_frame(poses[pi], problem.motion(j), tj))
        rows, cols = np.divmod(hit, len(real))
        first = ~blocked[rows, cols]
        which[rows[first], cols[first]] = j
        blocked[rows, cols] = True
    return blocked, which


def _free_until_end(row: np.ndarray) -> np.ndarray:
    """For each real cell, how many consecutive cells from it are free."""
    out = np.zeros(len(row), dtype=int)
    run = 0
    for j in range(len(row) - 1, -1, -1):
        run = 0 if row[j] else run + 1
        out[j] = run
    return out


def _backtrack(history: list[np.ndarray], nominal: np.ndarray, step: float) -> Warp:
    """The warp that reaches the end at the last real cell: advancing wherever it could have,
    so that its waits come as early as they may."""
    i = len(nominal) - 1
    cells = [i]
    for j in range(len(history) - 1, 0, -1):
        if i > 0 and history[j - 1][i - 1]:
            i -= 1
        cells.append(i)
    cells.reverse()
    return Warp(step * np.arange(len(cells)), nominal[np.array(cells)])


def _smoothed(warp: Warp, window_s: float) -> Warp:
    """The warp with its slope averaged over window_s (a mean of slopes in [0, 1] stays in it),
    run until it reaches the end."""
    dt = float(warp.real_s[1] - warp.real_s[0]) if len(warp.real_s) > 1 else 1.0
    width = max(1, int(round(window_s / dt)))
    if len(warp.real_s) <= width + 1:
        return warp
    slope = np.diff(warp.nominal_s) / dt
    kernel = np.ones(width) / width
    smooth = np.convolve(np.pad(slope, (width // 2, width - 1 - width // 2), mode="edge"), kernel, mode="valid")
    end = float(warp.nominal_s[-1])
    nominal = np.concatenate([[0.0], np.cumsum(smooth) * dt])
    short = end - nominal[-1]
    if short > 0.0:  # the rest at full nominal pace
        nominal = np.concatenate([nominal, nominal[-1] + dt * np.arange(1, int(math.ceil(short / dt)) + 1)])
    nominal = np.minimum(nominal, end)
    last = int(np.argmax(nominal >= end - 1e-12))
    return Warp(dt * np.arange(last + 1), nominal[: last + 1])


def _meets(warp: Warp, blocked: np.ndarray, step: float) -> bool:
    """Whether the warp passes through a blocked (nominal, real) cell, or the goal is blocked
    within the rest horizon after its arrival."""
    rows = np.clip(np.rint(warp.nominal_s / step).astype(int), 0, blocked.shape[0] - 1)
    cols = np.clip(np.rint(warp.real_s / step).astype(int), 0, blocked.shape[1] - 1)
    rest = blocked[-1, cols[-1]: cols[-1] + int(math.ceil(REST_HORIZON_S / step)) + 1]
    return bool(blocked[rows, cols].any() or rest.any() or len(rest) == 0)


def _around(problem: PlanningProblem, searched: PlanningProblem, meeting: Meeting | None,
            cfg: YieldConfig) -> PlanningProblem | None:
    """The searched problem with the meeting's obstacle added where it is around the meeting (a
    static obstacle the next path goes around); None when that would cover an end."""
    if meeting is None or meeting.obstacle < 0:
        return None
    j = meeting.obstacle
    spread = meeting.time_s + np.array([-cfg.detour_spread_s, 0.0, cfg.detour_spread_s])
    places = polygons_at(problem.obstacles[j], problem.motion(j), np.maximum(spread, 0.0))
    hull = np.asarray(shapely.MultiPoint(places.reshape(-1, 2)).convex_hull.exterior.coords)[:-1]
    grown = replace(searched, obstacles=searched.obstacles + (hull,), motions=())
    ends = np.vstack([problem.start.pose.as_array(), problem.goal.pose.as_array()])
    if ObstacleSet(footprint_array(problem.vehicle), [grown.obstacles[-1]]).overlaps(ends).any():
        return None
    return grown
