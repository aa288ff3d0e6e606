"""`bomp bench --cases moving`: BOMP among moving obstacles, beside what a replanning peer does.

Methods, each judged by the one validation against the obstacles' true motion:
- `bomp`: the planner with the motions (vertices in t_f, the space-time warm start);
- `frozen`: the same planner on the snapshot at t = 0 (every obstacle frozen where it was last
  seen, as a planner without predictions plans), then validated against the true motion;
- `search`: the search alone: its path among the static obstacles, driven exactly and timed to
  yield (slowing and waiting anywhere, stepping aside from a head-on meeting), what BOMP's stage 2
  starts from (`bomp_core.search.spacetime`);
- `ompl-st`: a third-party space-time peer, OMPL's RRTConnect with time as a dimension
  (`bomp_core.bench.methods.ompl_spacetime`; the `bench` extra), once per budget and seed, its
  rows named by budget (`ompl-st@2s`); on the TurtleBot3 scenes only (the module says why).
"""

from __future__ import annotations

import json
import math
import statistics
import time
from dataclasses import dataclass
from pathlib import Path

from bomp_core.bench.methods.ompl import Budget
from bomp_core.bench.methods.ompl_spacetime import METHOD_NAME as OMPL_ST, SpaceTimeMethod, fits
from bomp_core.bench.moving_scenes import family_of, moving_set
from bomp_core.model.problem import PlanningProblem
from bomp_core.model.scenario import save_scenario
from bomp_core.ocp.rollout import Motion
from bomp_core.planner.core import BompPlanner
from bomp_core.planner.quick import search_plan
from bomp_core.planner.result import PlanResult, PlanStatus
from bomp_core.report import result_to_dict
from bomp_core.validation import validate

METHODS = ("bomp", "frozen", "search", OMPL_ST)
DEFAULT_METHODS = ("bomp", "frozen", "search")  # ompl-st needs the `bench` extra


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


@dataclass(frozen=True)
class Judged:
    """A method's row and the motion it would drive (None: no plan)."""

    row: MovingRow
    motion: Motion | None


def _row(problem: PlanningProblem, method: str, motion: Motion | None, plan_s: float, why: str) -> Judged:
    if motion is None:
        return Judged(MovingRow(problem.name, family_of(problem.name), method, False, math.nan, math.nan, plan_s, why),
                      None)
    report = validate(problem, motion)
    reason = "; ".join(report.reasons)
    return Judged(MovingRow(problem.name, family_of(problem.name), method, report.ok, motion.t_final_s,
                            report.min_clearance_moving_m, plan_s, reason), motion)


def _plan_s(result: PlanResult) -> float:
    """The planner's own time, NLP builds excluded (as in every `bomp bench` table)."""
    return result.total_s - sum(s.build_s for s in result.stages)


def run_bomp(planner: BompPlanner, problem: PlanningProblem, time_limit_s: float) -> Judged:
    result = planner.plan(problem, time_limit_s=time_limit_s)
    return _row(problem, "bomp", result.trajectory if result.ok else None, _plan_s(result), result.reason)


def run_frozen(planner: BompPlanner, problem: PlanningProblem, time_limit_s: float) -> Judged:
    result = planner.plan(problem.frozen_at(0.0), time_limit_s=time_limit_s)
    return _row(problem, "frozen", result.trajectory if result.ok else None, _plan_s(result), result.reason)


def run_search(problem: PlanningProblem) -> Judged:
    """The search alone: its path among the static obstacles driven exactly and timed to yield
    (`bomp_core.planner.quick.search_plan`), what BOMP starts from."""
    t = time.perf_counter()
    quick = search_plan(problem)
    motion = quick.trajectory if quick.status is PlanStatus.SUCCESS else None
    return _row(problem, "search", motion, time.perf_counter() - t, quick.reason)


def run_ompl_st(method: SpaceTimeMethod, problem: PlanningProblem) -> Judged:
    """OMPL in space-time; T without the fresh process's start (`build_s`, as the static OMPL
    peers report it)."""
    result = method.plan(problem)
    return _row(problem, method.name, result.trajectory if result.ok else None, _plan_s(result), result.reason)


@dataclass(frozen=True)
class OmplRuns:
    """The budgets and seeds of `ompl-st`: one run per budget and seed on every scene."""

    budgets_s: tuple[float, ...] = (2.0,)
    seeds: tuple[int, ...] = (1,)

    def methods(self) -> list[SpaceTimeMethod]:
        return [SpaceTimeMethod(Budget(b), s) for b in self.budgets_s for s in self.seeds]


def run_moving(methods: tuple[str, ...] = METHODS, time_limit_s: float = 30.0, seeds: int = 5,
               car_seeds: int = 20, planner: BompPlanner | None = None, plans: Path | None = None,
               ompl: OmplRuns = OmplRuns()) -> list[MovingRow]:
    """Every method on every scene; with plans, also DIR/CASE.yaml and DIR/CASE.METHOD.json (the
    TRAJ.json of the motion each method would drive, for an independent re-check; an `ompl-st`
    run's file is named by its budget and seed)."""
    planner = planner or BompPlanner()
    rows = []
    for problem in moving_set(seeds, car_seeds):
        for method in methods:
            if method == OMPL_ST:
                for peer in ompl.methods() if fits(problem) else []:
                    judged = run_ompl_st(peer, problem)
                    rows.append(_report(plans, problem, judged, f"{peer.name}.seed{peer.seed}"))
                continue
            if method == "bomp":
                judged = run_bomp(planner, problem, time_limit_s)
            elif method == "frozen":
                judged = run_frozen(planner, problem, time_limit_s)
            else:
                judged = run_search(problem)
            rows.append(_report(plans, problem, judged, judged.row.method))
    return rows


def _report(plans: Path | None, problem: PlanningProblem, judged: Judged, label: str) -> MovingRow:
    row = judged.row
    _write(plans, problem, judged, label)
    status = "valid" if row.ok else f"✗ {row.reason[:90]}"
    print(f"  {row.case:<16} {row.method:<10} T {row.plan_s:6.2f} s  t_f {row.t_final_s:6.2f} s  "
          f"clear {row.clearance_moving_m:6.3f} m  {status}", flush=True)
    return row


def _write(plans: Path | None, problem: PlanningProblem, judged: Judged, label: str) -> None:
    if plans is None:
        return
    plans.mkdir(parents=True, exist_ok=True)
    save_scenario(problem, plans / f"{problem.name}.yaml")
    status = PlanStatus.SUCCESS if judged.row.ok else PlanStatus.FAILED
    result = PlanResult(status, judged.row.reason or "validated", problem, judged.motion if judged.row.ok else None)
    (plans / f"{problem.name}.{label}.json").write_text(json.dumps(result_to_dict(result), indent=1))


def _median(values: list[float]) -> float:
    return statistics.median(values) if values else math.nan


def print_moving_table(rows: list[MovingRow]) -> None:
    """Per family and method: valid against the true motion, t_f, clearance to moving obstacles
    and plan time (medians over the valid plans; T over all, NLP builds excluded)."""
    print("\nmoving obstacles (valid: against the true motion; t_f, clearance: over valid plans; "
          "T: all plans, builds excluded)")
    print(f"{'family':<7}{'method':<11}{'valid':>8}{'med t_f':>9}{'min clr':>9}{'med clr':>9}{'med T':>8}{'max T':>8}")
    for family in sorted({r.family for r in rows}, reverse=True):
        for method in dict.fromkeys(r.method for r in rows):
            mine = [r for r in rows if r.family == family and r.method == method]
            if not mine:  # a method left out of this family
                continue
            good = [r for r in mine if r.ok]
            clear = [r.clearance_moving_m for r in good]
            times = [r.plan_s for r in mine]
            print(f"{family:<7}{method:<11}{len(good):>4}/{len(mine):<3}{_median([r.t_final_s for r in good]):>9.2f}"
                  f"{min(clear, default=math.nan):>9.3f}{_median(clear):>9.3f}{_median(times):>8.2f}{max(times):>8.2f}")
