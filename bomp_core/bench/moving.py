"""`bomp bench --cases moving`: BOMP among moving obstacles, beside what a replanning peer does.

Methods, each judged by the one validation against the obstacles' true motion:
- `bomp`: the planner with the motions (vertices in t_f, the space-time warm start);
- `frozen`: the same planner on the snapshot at t = 0 (every obstacle frozen where it was last
  seen, as a planner without predictions plans), then validated against the true motion;
- `search`: the search's path among the static obstacles, driven exactly, started after the
  shortest wait (0.25 s steps) that the true motion lets it drive through: the search alone.
"""

from __future__ import annotations

import math
import statistics
import time
from dataclasses import dataclass

import numpy as np

from bomp_core.bench.moving_scenes import family_of, moving_set
from bomp_core.model.problem import PlanningProblem
from bomp_core.ocp.rollout import Motion, joined, rollout
from bomp_core.planner.core import BompPlanner
from bomp_core.planner.quick import search_plan
from bomp_core.planner.result import PlanStatus
from bomp_core.validation import validate

METHODS = ("bomp", "frozen", "search")
WAIT_STEP_S = 0.25
MAX_WAIT_S = 30.0


@dataclass(frozen=True)
class MovingRow:
    case: str
    family: str
    method: str
    ok: bool
    t_final_s: float
    clearance_moving_m: float
    plan_s: float
    reason: str


def _row(problem: PlanningProblem, method: str, motion: Motion | None, plan_s: float, why: str) -> MovingRow:
    if motion is None:
        return MovingRow(problem.name, family_of(problem.name), method, False, math.nan, math.nan, plan_s, why)
    report = validate(problem, motion)
    reason = "; ".join(report.reasons)
    return MovingRow(problem.name, family_of(problem.name), method, report.ok, motion.t_final_s,
                     report.min_clearance_moving_m, plan_s, reason)


def run_bomp(planner: BompPlanner, problem: PlanningProblem, time_limit_s: float) -> MovingRow:
    t = time.perf_counter()
    result = planner.plan(problem, time_limit_s=time_limit_s)
    return _row(problem, "bomp", result.trajectory if result.ok else None, time.perf_counter() - t, result.reason)


def run_frozen(planner: BompPlanner, problem: PlanningProblem, time_limit_s: float) -> MovingRow:
    t = time.perf_counter()
    result = planner.plan(problem.frozen_at(0.0), time_limit_s=time_limit_s)
    return _row(problem, "frozen", result.trajectory if result.ok else None, time.perf_counter() - t, result.reason)


def waited(motion: Motion, wait_s: float) -> Motion:
    """The motion started after wait_s at rest."""
    if wait_s <= 0.0:
        return motion
    hold = np.repeat(motion.commanded[:, :1], 2, axis=1)  # at rest, the steering (or ω = 0) as it starts
    hold[0] = 0.0
    rest = rollout(motion.vehicle, np.array([0.0, wait_s]), motion.states[:3, 0], hold)
    return joined(rest, motion)


def run_search(problem: PlanningProblem) -> MovingRow:
    t = time.perf_counter()
    quick = search_plan(problem.static_part())
    if quick.status is not PlanStatus.SUCCESS:
        return _row(problem, "search", None, time.perf_counter() - t, quick.reason)
    motion = quick.trajectory
    timed = problem.timed_obstacles()
    times = motion.times_s
    states, _ = motion.at(times)
    for wait in np.arange(0.0, MAX_WAIT_S + 1e-9, WAIT_STEP_S):
        if timed.overlaps(states[:3].T, times + wait).any():
            continue  # a cheap test at the samples first; the full validation below decides
        candidate = waited(motion, float(wait))
        if validate(problem, candidate, clearance=False).ok:
            return _row(problem, "search", candidate, time.perf_counter() - t, "")
    return _row(problem, "search", None, time.perf_counter() - t, f"no wait up to {MAX_WAIT_S:g} s lets it through")


def run_moving(methods: tuple[str, ...] = METHODS, time_limit_s: float = 30.0, seeds: int = 5,
               car_seeds: int = 20, planner: BompPlanner | None = None) -> list[MovingRow]:
    planner = planner or BompPlanner()
    rows = []
    for problem in moving_set(seeds, car_seeds):
        for method in methods:
            if method == "bomp":
                row = run_bomp(planner, problem, time_limit_s)
            elif method == "frozen":
                row = run_frozen(planner, problem, time_limit_s)
            else:
                row = run_search(problem)
            rows.append(row)
            status = "valid" if row.ok else f"✗ {row.reason[:90]}"
            print(f"  {row.case:<16} {row.method:<7} T {row.plan_s:6.2f} s  t_f {row.t_final_s:6.2f} s  "
                  f"clear {row.clearance_moving_m:6.3f} m  {status}", flush=True)
    return rows


def _median(values: list[float]) -> float:
    return statistics.median(values) if values else math.nan


def print_moving_table(rows: list[MovingRow]) -> None:
    """Per family and method: valid against the true motion, t_f, clearance to moving obstacles
    and plan time (medians over the valid plans; T over all)."""
    print("\nmoving obstacles (valid: against the true motion; t_f, clearance: over valid plans; T: all plans)")
    print(f"{'family':<7}{'method':<8}{'valid':>8}{'med t_f':>9}{'min clr':>9}{'med clr':>9}{'med T':>8}{'max T':>8}")
    for family in sorted({r.family for r in rows}, reverse=True):
        for method in dict.fromkeys(r.method for r in rows):
            mine = [r for r in rows if r.family == family and r.method == method]
            good = [r for r in mine if r.ok]
            clear = [r.clearance_moving_m for r in good]
            times = [r.plan_s for r in mine]
            print(f"{family:<7}{method:<8}{len(good):>4}/{len(mine):<3}{_median([r.t_final_s for r in good]):>9.2f}"
                  f"{min(clear, default=math.nan):>9.3f}{_median(clear):>9.3f}{_median(times):>8.2f}{max(times):>8.2f}")
