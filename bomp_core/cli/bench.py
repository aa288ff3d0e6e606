"""`bomp bench`: the paper's parking table, measured here beside the paper's own numbers.

Times are wall-clock seconds of the solves in one process. NLP construction (once per problem
structure, then cached) is reported apart as "build"; "T" is total planning time without it,
which is what a long-running planner pays per plan.
"""

from __future__ import annotations

import argparse
import csv
import platform
import statistics
from pathlib import Path

from bomp_core.planner import BompPlanner, PlanResult
from bomp_core.scenario import ScenarioError, bundled_scenarios, load_scenario

# Table "computation results comparison" of the paper: BOMP I, F, T (s) and v*.
PAPER_BOMP = {
    "S1C1": (2.82, 0.30, 3.12, 17.14), "S1C2": (2.45, 0.27, 2.72, 13.07), "S1C3": (2.41, 0.36, 2.77, 17.33),
    "S2C1": (3.85, 0.30, 4.15, 15.73), "S2C2": (3.55, 0.27, 3.82, 19.40), "S2C3": (1.56, 0.62, 2.18, 14.88),
    "S3C1": (4.25, 0.49, 4.74, 17.36), "S3C2": (4.36, 0.32, 4.68, 14.55), "S3C3": (3.82, 0.44, 4.26, 19.65),
    "S4C1": (5.05, 0.45, 5.50, 16.58), "S4C2": (6.03, 0.59, 6.62, 17.81), "S4C3": (6.95, 0.35, 7.30, 18.35),
}


def case_paths(selectors: list[str]) -> list[Path]:
    paths: list[Path] = []
    for sel in selectors:
        if sel == "paper":
            paths += bundled_scenarios("S")
        elif sel == "tb3":
            paths += bundled_scenarios("tb3")
        elif sel == "all":
            paths += bundled_scenarios()
        else:
            paths.append(Path(sel))
    return paths


def _times(result: PlanResult) -> tuple[float, float, float, int, int]:
    """(stage-1 s, stage-2 s, build s, stage-1 iterations, stage-2 iterations)."""
    s1 = [s for s in result.stages if s.name == "stage1"]
    s2 = [s for s in result.stages if s.name.startswith("stage2")]
    build = sum(s.build_s for s in result.stages)
    return (
        sum(s.solve_s for s in s1), sum(s.solve_s for s in s2), build,
        sum(s.iterations for s in s1), sum(s.iterations for s in s2),
    )


def run_bench(args: argparse.Namespace) -> int:
    planner = BompPlanner()
    rows = []
    _print_header()
    for path in case_paths(args.cases):
        try:
            problem = load_scenario(path)
        except ScenarioError as exc:
            print(f"skip {path}: {exc}")
            continue
        runs = [planner.plan(problem) for _ in range(max(1, args.repeat))]
        totals = [r.total_s - _times(r)[2] for r in runs]
        k = totals.index(statistics.median_low(totals))
        result = runs[k]
        t1, t2, build, it1, it2 = _times(result)
        rows.append({
            "case": problem.name, "ok": result.ok, "I_s": t1, "F_s": t2, "T_s": totals[k], "build_s": build,
            "iter_1": it1, "iter_2": it2, "v_star": result.v_star if result.ok else float("nan"),
            "rounds": sum(1 for s in result.stages if s.name.startswith("stage2")),
            "reason": "" if result.ok else result.reason,
        })
        _print_row(rows[-1])
    _print_summary(rows)
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)
    return 0 if rows and all(r["ok"] for r in rows) else 1


_HEADER = (
    f"{'case':<7}{'ok':<4}{'I (s)':>7}{'F (s)':>7}{'T (s)':>7}{'build':>7}{'it1':>6}{'it2':>5}"
    f"{'rnd':>4}{'v*':>8} | {'paper I':>8}{'F':>6}{'T':>6}{'v*':>7}"
)


def _print_header() -> None:
    print(f"machine: {platform.processor() or platform.machine()}, python {platform.python_version()}")
    print(_HEADER)
    print("-" * len(_HEADER))


def _print_row(row: dict) -> None:
    paper = PAPER_BOMP.get(row["case"])
    tail = f"{paper[0]:>8.2f}{paper[1]:>6.2f}{paper[2]:>6.2f}{paper[3]:>7.2f}" if paper else f"{'-':>8}"
    mark = "yes" if row["ok"] else "✗"
    print(
        f"{row['case']:<7}{mark:<4}{row['I_s']:>7.2f}{row['F_s']:>7.2f}{row['T_s']:>7.2f}{row['build_s']:>7.2f}"
        f"{row['iter_1']:>6}{row['iter_2']:>5}{row['rounds']:>4}{row['v_star']:>8.2f} | {tail}"
        + (f"  {row['reason'][:60]}" if row["reason"] else ""),
        flush=True,
    )


def _print_summary(rows: list[dict]) -> None:
    ok = [r for r in rows if r["ok"]]
    print("-" * len(_HEADER))
    print(f"validated: {len(ok)}/{len(rows)}")
    if ok:
        totals = [r["T_s"] for r in ok]
        print(
            f"total solve time T: median {statistics.median(totals):.3f} s, max {max(totals):.3f} s, "
            f"min {min(totals):.3f} s (NLP builds, once per structure: {sum(r['build_s'] for r in rows):.2f} s)"
        )
        paper = [PAPER_BOMP[r["case"]][2] for r in ok if r["case"] in PAPER_BOMP]
        if paper:
            print(f"paper's BOMP (C++, i7-7700K): median {statistics.median(paper):.2f} s, max {max(paper):.2f} s")
