"""`bomp library bench`: a repeated scene with its start and goal moved, planned with and without
the plan library (one entry: the scene's own plan from its original ends)."""

from __future__ import annotations

import math
import statistics
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from bomp_core.library import PlanLibrary, plan_with_library
from bomp_core.model.problem import PlanningProblem, Pose
from bomp_core.model.scenario import bundled_scenarios, load_scenario
from bomp_core.planner import BompPlanner, PlanResult
from bomp_core.planner.result import blocked_result
from bomp_core.validation import validate


@dataclass(frozen=True)
class LibraryRow:
    case: str
    variant: int
    without_s: float
    with_s: float
    t_final_without_s: float
    t_final_with_s: float
    valid_without: bool
    valid_with: bool
    hit: bool


def moved(problem: PlanningProblem, rng: np.random.Generator, fraction: float, tries: int = 100) -> PlanningProblem:
    """The problem with its start and goal each moved by up to `fraction` of their distance, to
    places where the footprint is clear of the obstacles (a draw that is not is drawn again)."""
    span = math.hypot(problem.goal.pose.x - problem.start.pose.x, problem.goal.pose.y - problem.start.pose.y)

    def shifted(pose: Pose) -> Pose:
        r, a = fraction * span * math.sqrt(rng.uniform()), rng.uniform(0.0, 2.0 * math.pi)
        return Pose(pose.x + r * math.cos(a), pose.y + r * math.sin(a), pose.theta)

    for _ in range(tries):
        candidate = replace(problem, start=replace(problem.start, pose=shifted(problem.start.pose)),
                            goal=replace(problem.goal, pose=shifted(problem.goal.pose)))
        if blocked_result(candidate) is None:
            return candidate
    raise ValueError(f"{problem.name}: no clear start and goal within {fraction:.0%} of the originals")


def _valid(problem: PlanningProblem, result: PlanResult) -> bool:
    return result.trajectory is not None and validate(problem, result.trajectory).ok


def run_library(names: tuple[str, ...], variants: int = 3, fraction: float = 0.1, seed: int = 0,
                time_limit_s: float = 30.0, planner: BompPlanner | None = None) -> list[LibraryRow]:
    planner = planner or BompPlanner()
    rng, warm_rng = np.random.default_rng(seed), np.random.default_rng(seed + 1)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            base = load_scenario(bundled_scenarios(name)[0])
            _warm_up(planner, base, moved(base, warm_rng, fraction), Path(tmp) / f"{name}-warm.sqlite", time_limit_s)
            for k in range(variants):
                problem = moved(base, rng, fraction)
                library = PlanLibrary(Path(tmp) / f"{name}-{k}.sqlite")
                plan_with_library(planner, library, base, time_limit_s)  # the scene's own plan, kept
                t = time.perf_counter()
                without = planner.plan(problem, time_limit_s=time_limit_s)
                t_without = time.perf_counter() - t
                t = time.perf_counter()
                with_library, hit = plan_with_library(planner, library, problem, time_limit_s)
                t_with = time.perf_counter() - t
                library.close()
                rows.append(LibraryRow(name, k, t_without, t_with, _t_final(without), _t_final(with_library),
                                       _valid(problem, without), _valid(problem, with_library), hit is not None))
    return rows


def _warm_up(planner: BompPlanner, base: PlanningProblem, copy: PlanningProblem, path: Path,
             time_limit_s: float) -> None:
    """The NLPs of both ways built, as in a warm process: the scene and a moved copy (drawn
    apart from the measured ones) planned without and with the library."""
    library = PlanLibrary(path)
    plan_with_library(planner, library, base, time_limit_s)
    planner.plan(copy, time_limit_s=time_limit_s)
    plan_with_library(planner, library, copy, time_limit_s)
    library.close()


def _t_final(result: PlanResult) -> float:
    return result.trajectory.t_final_s if result.trajectory is not None else math.nan


def print_library_table(rows: list[LibraryRow]) -> None:
    print(f"{'case':<16}{'#':>3}{'T without':>11}{'T with':>9}{'speed-up':>10}{'t_f without':>13}{'t_f with':>10}"
          f"{'t_f ratio':>11}  valid  entry")
    for r in rows:
        print(f"{r.case:<16}{r.variant:>3}{r.without_s:>10.2f}s{r.with_s:>8.2f}s{r.without_s / r.with_s:>9.1f}x"
              f"{r.t_final_without_s:>12.2f}s{r.t_final_with_s:>9.2f}s{r.t_final_with_s / r.t_final_without_s:>11.3f}"
              f"  {'yes' if r.valid_without else 'no'}/{'yes' if r.valid_with else 'no'}  {'used' if r.hit else 'none'}")
    ratios = [r.t_final_with_s / r.t_final_without_s for r in rows if r.valid_with and r.valid_without]
    print(f"{len(rows)} plans: median T {statistics.median(r.without_s for r in rows):.2f} s without, "
          f"{statistics.median(r.with_s for r in rows):.2f} s with the library "
          f"(median speed-up {statistics.median(r.without_s / r.with_s for r in rows):.1f}x); "
          f"t_f with / without: median {statistics.median(ratios):.3f}, max {max(ratios):.3f}; "
          f"valid {sum(r.valid_without for r in rows)} without, {sum(r.valid_with for r in rows)} with")
