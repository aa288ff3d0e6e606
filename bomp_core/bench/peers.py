"""The third-party peers of `bomp bench`: the search alone and OMPL's planners, run
beside BOMP on the same cases, and the table a user reads: per method and scene family, how many
runs validate, how long they take, and how the trajectories they return compare with BOMP's.

Rows are `bomp_core.bench.suite.result_row` dicts plus `family`, `t_final_s`, `smooth` (max
|d steer/dt| for a car, max |dω/dt| for a differential drive), `seed` and `budget_s`.
"""

from __future__ import annotations

import math
import statistics
from dataclasses import dataclass

import numpy as np

from bomp_core.bench.methods import Method
from bomp_core.bench.methods.ompl import OMPL_NAMES, Budget, OmplMethod, planner_of
from bomp_core.bench.methods.search import SEARCH_NAME, SearchMethod
from bomp_core.bench.table import num
from bomp_core.planner import PlanResult
from bomp_core.search.drive import max_turn_accel

PEER_NAMES = (SEARCH_NAME, *OMPL_NAMES)
FAMILIES = ("paper", "tb3", "hard")
BOMP = "bomp"
TF_TARGET = 0.8  # BOMP's t_f at least 20 % shorter than OMPL's best
TIME_TARGET = 2.0  # BOMP's median T within 2 × the search alone's


@dataclass(frozen=True)
class PeerRun:
    """One peer method with its seed and budget (None for the deterministic search)."""

    label: str
    method: Method
    seed: int | None = None
    budget_s: float | None = None


def make_peers(names: tuple[str, ...], budgets_s: tuple[float, ...], seeds: tuple[int, ...]) -> list[PeerRun]:
    runs: list[PeerRun] = []
    for name in names:
        if name == SEARCH_NAME:
            runs.append(PeerRun(SEARCH_NAME, SearchMethod()))
            continue
        for budget in budgets_s:
            for seed in seeds:
                method = OmplMethod(planner_of(name), Budget(budget), seed)
                runs.append(PeerRun(method.name, method, seed, budget))
    return runs


def family_of(problem_name: str, hard: bool) -> str:
    if hard:
        return "hard"
    return "tb3" if problem_name.startswith("tb3") else "paper"


def quality(result: PlanResult) -> dict:
    """t_f and smoothness of a validated result (nan otherwise)."""
    if not result.ok:
        return {"t_final_s": math.nan, "smooth": math.nan}
    return {"t_final_s": result.trajectory.t_final_s, "smooth": max_turn_accel(result.trajectory)}


# ---------------------------------------------------------------------------- the table
def _p90(values: list[float]) -> float:
    return float(np.percentile(values, 90)) if values else math.nan


def _median(values: list[float]) -> float:
    return statistics.median(values) if values else math.nan


def _labels(rows: list[dict]) -> list[str]:
    return list(dict.fromkeys(r["method"] for r in rows))


def method_stats(rows: list[dict], label: str) -> dict:
    """A method's runs among rows: validated count, T median and p90 over validated runs, and the
    median ratios of t_f and v* to BOMP's on the (case, seed) runs where both validated."""
    mine = [r for r in rows if r["method"] == label]
    ok = [r for r in mine if r["ok"]]
    bomp = {r["case"]: r for r in rows if r["method"] == BOMP and r["ok"]}
    both = [r for r in ok if r["case"] in bomp]
    seeds = {r.get("seed") for r in mine}
    best_seed = max((sum(r["ok"] for r in mine if r.get("seed") == s) for s in seeds), default=0)
    return {
        "runs": len(mine), "validated": len(ok), "cases": len({r["case"] for r in mine}), "best_seed": best_seed,
        "median_s": _median([r["T_s"] for r in ok]), "p90_s": _p90([r["T_s"] for r in ok]),
        "tf_ratio": _median([r["t_final_s"] / bomp[r["case"]]["t_final_s"] for r in both]),
        "v_ratio": _median([r["v_star"] / bomp[r["case"]]["v_star"] for r in both]),
        "n_both": len(both), "smooth": _median([r["smooth"] for r in ok]),
        "median_tf": _median([r["t_final_s"] for r in ok]),
    }


def print_peer_table(rows: list[dict]) -> None:
    print("\nthird-party peers, per scene family (runs = cases x seeds; T over validated runs; x BOMP = median"
          " ratio on the runs where both validated; smooth = median of max |d steer/dt| (car) or |d omega/dt|)")
    print(f"{'family':<7}{'method':<24}{'valid':>9}{'med T':>8}{'p90 T':>8}{'t_f':>8}{'t_f xB':>8}{'v* xB':>8}"
          f"{'on':>5}{'smooth':>8}")
    for fam in FAMILIES:
        mine = [r for r in rows if r["family"] == fam]
        for label in _labels(mine):
            s = method_stats(mine, label)
            print(f"{fam:<7}{label:<24}{s['validated']:>4}/{s['runs']:<4}{num(s['median_s'], 8)}{num(s['p90_s'], 8)}"
                  f"{num(s['median_tf'], 8)}{num(s['tf_ratio'], 8)}{num(s['v_ratio'], 8)}{s['n_both']:>5}"
                  f"{num(s['smooth'], 8)}")


def print_peer_targets(rows: list[dict]) -> None:
    """The peer comparison's targets on this run, each marked met or missed."""
    labels = _labels(rows)
    if BOMP not in labels:
        return
    b = method_stats(rows, BOMP)
    for label in labels:
        if label == BOMP or not (label == SEARCH_NAME or label.startswith("ompl-")):
            continue
        s = method_stats(rows, label)
        print(f"target: BOMP validates at least as many cases as {label} (its best seed): {b['validated']} vs"
              f" {s['best_seed']}: {'met' if b['validated'] >= s['best_seed'] else 'MISSED'}")
    budgets = sorted({r["budget_s"] for r in rows if str(r["method"]).startswith("ompl-")})
    for budget in budgets:
        ratio, n = best_ompl_tf_ratio(rows, budget)
        print(f"target: BOMP t_f <= {TF_TARGET:g} x OMPL's best t_f at {budget:g} s (median over {n} cases both"
              f" solve: {ratio:.2f} x): {'met' if ratio <= TF_TARGET else 'MISSED'}")
    if SEARCH_NAME in labels:
        s = method_stats(rows, SEARCH_NAME)
        ratio = b["median_s"] / s["median_s"]
        print(f"target: BOMP median T <= {TIME_TARGET:g} x the search alone's ({b['median_s']:.2f} vs"
              f" {s['median_s']:.2f} s, {ratio:.2f} x): {'met' if ratio <= TIME_TARGET else 'MISSED'}")


def best_ompl_tf_ratio(rows: list[dict], budget_s: float) -> tuple[float, int]:
    """Median over the cases that BOMP and some OMPL run at this budget validate of BOMP's t_f over
    the shortest validated OMPL t_f (any planner, any seed), and the number of such cases."""
    bomp = {r["case"]: r["t_final_s"] for r in rows if r["method"] == BOMP and r["ok"]}
    best: dict[str, float] = {}
    for r in rows:
        if str(r["method"]).startswith("ompl-") and r["budget_s"] == budget_s and r["ok"] and r["case"] in bomp:
            best[r["case"]] = min(best.get(r["case"], math.inf), r["t_final_s"])
    ratios = [bomp[c] / t for c, t in best.items()]
    return _median(ratios), len(ratios)
