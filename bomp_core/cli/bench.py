"""`bomp bench`: the paper's comparison table, measured here for BOMP and its peers side by side,
with the paper's own numbers beside; `bomp bench --scaling` for growth with the obstacle count.

Every method runs on every case in one process, on the same OCP, guess and IPOPT settings, and
every result is validated with the dense check of `bomp plan`; a cell counts as solved only when
it validates. Times are wall-clock seconds. NLP construction (once per problem structure, then
cached) is reported apart as "build"; "T" is planning time without it, what a long-running
planner pays per plan; I and F split T's solver time into initial and final stages.

`--cases hard` runs the seeded scene families of `bomp_core.bench.scenes.hard_set` instead of scenario
files, with the warm-start search as BOMP's (and, where the bench can give it, the peers')
initial guess, and checks the issue's targets against the scenes the search alone solves.
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import platform
import statistics
import time
from collections.abc import Iterator
from pathlib import Path

import yaml

from bomp_core.bench.methods import BompMethod, MjacMethod, SingleStageMethod, expand_method_names, line_guess, make_method
from bomp_core.bench.methods.runner import CONVERGED, MethodConfig, all_pairs
from bomp_core.planner.core import DEFAULT_IPOPT, MeshChoice, PlannerConfig, PlanResult, StageStats
from bomp_core.model.problem import PlanningProblem
from bomp_core.report import result_to_dict
from bomp_core.model.scenario import ScenarioError, bundled_scenarios, load_scenario, scenario_to_dict
from bomp_core.bench.scenes import hard_set
from bomp_core.segments import trajectory_segments
from bomp_core.search.warmstart import search_guess

# Table "computation results comparison" of the paper: BOMP I, F, T (s) and v*.
PAPER_BOMP = {
    "S1C1": (2.82, 0.30, 3.12, 17.14), "S1C2": (2.45, 0.27, 2.72, 13.07), "S1C3": (2.41, 0.36, 2.77, 17.33),
    "S2C1": (3.85, 0.30, 4.15, 15.73), "S2C2": (3.55, 0.27, 3.82, 19.40), "S2C3": (1.56, 0.62, 2.18, 14.88),
    "S3C1": (4.25, 0.49, 4.74, 17.36), "S3C2": (4.36, 0.32, 4.68, 14.55), "S3C3": (3.82, 0.44, 4.26, 19.65),
    "S4C1": (5.05, 0.45, 5.50, 16.58), "S4C2": (6.03, 0.59, 6.62, 17.81), "S4C3": (6.95, 0.35, 7.30, 18.35),
}
# The same table, MJAC: I is BOMP's ("∗"), then F, T (s) and v*.
PAPER_MJAC = {
    "S1C1": (42.46, 45.28, 16.52), "S1C2": (10.20, 12.65, 12.76), "S1C3": (17.40, 19.81, 17.18),
    "S2C1": (21.86, 25.71, 15.41), "S2C2": (14.81, 18.36, 19.13), "S2C3": (12.54, 14.10, 14.88),
    "S3C1": (33.22, 37.47, 16.65), "S3C2": (19.34, 23.70, 13.73), "S3C3": (57.08, 60.90, 18.11),
    "S4C1": (31.18, 36.23, 16.39), "S4C2": (42.68, 48.11, 14.64), "S4C3": (26.92, 33.87, 15.89),
}
# The same table, AC: I, F, T (s) and v*; None where AC failed (all in the initial stage).
PAPER_AC = {
    "S1C1": (86.43, 62.61, 149.04, 16.98), "S1C2": (96.34, 58.50, 154.84, 14.64), "S1C3": (83.15, 58.47, 141.62, 17.58),
    "S2C1": (94.01, 50.95, 144.96, 15.26), "S2C2": None, "S2C3": (80.82, 46.84, 127.66, 14.88),
    "S3C1": None, "S3C2": (132.64, 71.00, 203.64, 13.57), "S3C3": (123.78, 84.73, 208.51, 18.46),
    "S4C1": None, "S4C2": None, "S4C3": None,
}
FAIL = "✗"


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


HARD = "hard"


def load_cases(selectors: list[str]) -> Iterator[tuple[PlanningProblem, bool]]:
    """(problem, is_hard) per case: the hard set's generated problems, or loaded scenario files
    (those that do not load are reported and skipped)."""
    for sel in selectors:
        if sel == HARD:
            yield from ((p, True) for p in hard_set())
            continue
        for path in case_paths([sel]):
            try:
                yield load_scenario(path), False
            except ScenarioError as exc:
                print(f"skip {path}: {exc}")


def paper_total_s(method: str, case: str) -> float | None:
    """The paper's T for a method and case (None: not reported or failed)."""
    if method == "bomp" and case in PAPER_BOMP:
        return PAPER_BOMP[case][2]
    if method == "mjac" and case in PAPER_MJAC:
        return PAPER_MJAC[case][1]
    if method == "ac" and PAPER_AC.get(case):
        return PAPER_AC[case][2]
    return None


def make_methods(names: tuple[str, ...], max_solve_s: float | None, mesh: MeshChoice = MeshChoice.HP) -> dict:
    """One instance per method (each with its NLP cache), all with the same IPOPT settings;
    mesh: BOMP's stage-2 transcription."""
    options = DEFAULT_IPOPT + ((("ipopt.max_wall_time", float(max_solve_s)),) if max_solve_s else ())
    config = MethodConfig(solver_options=DEFAULT_IPOPT, max_solve_s=max_solve_s, final_mesh=mesh)
    planner = PlannerConfig(solver_options=options, mesh=mesh)
    return {n: make_method(n, config, planner) for n in names}


class SearchGuessSingleStage(SingleStageMethod):
    """A single-stage peer (OBCA, circles) started from the same warm-start search as BOMP, in the
    same local frame, falling back to the straight line where the search finds nothing; the
    search's time counts in T as it does in BOMP's."""

    def _run(self, local, stages: list[StageStats]):
        t = time.perf_counter()
        found = search_guess(local.problem, self.nodes)
        status = "found" if found else "no path (straight-line guess instead)"
        stages.append(StageStats("search", None, self.nodes, found[1].expansions if found else 0, status,
                                 time.perf_counter() - t, 0.0, 0, 0))
        guess = found[0] if found else line_guess(local.problem, self.nodes)
        n_obs = len(local.problem.obstacles)
        return self._final_stage(local, self.formulation, self.nodes, guess, lambda taus: all_pairs(len(taus), n_obs),
                                 stages, None)


def make_warm_methods(names: tuple[str, ...], max_solve_s: float | None, mesh: MeshChoice = MeshChoice.HP) -> dict:
    """The methods for the hard set: BOMP and MJAC's stage 1 with the planner's default warm start
    ("search"), OBCA and circles from the same search; AC keeps the straight line (its stages
    live in bomp_core.bench.methods and take no guess)."""
    options = DEFAULT_IPOPT + ((("ipopt.max_wall_time", float(max_solve_s)),) if max_solve_s else ())
    config = MethodConfig(solver_options=DEFAULT_IPOPT, max_solve_s=max_solve_s, final_mesh=mesh)
    planner = PlannerConfig(solver_options=options, mesh=mesh)
    methods = {}
    for n in names:
        if n == "bomp":
            methods[n] = BompMethod(planner)
        elif n == "mjac":
            methods[n] = MjacMethod(config, planner)
        elif n == "ac":
            methods[n] = make_method(n, config, planner)
        else:
            peer = make_method(n, config, planner)
            methods[n] = SearchGuessSingleStage(peer.name, peer.formulation, peer.nodes, config)
    return methods


def result_row(case: str, method: str, result: PlanResult) -> dict:
    """One table cell: the stage times split as the paper's I (initial) and F (final)."""
    initial = [s for s in result.stages if s.name.startswith("stage1")]
    final = [s for s in result.stages if not s.name.startswith(("stage1", "search"))]
    build = sum(s.build_s for s in result.stages)
    largest = max(result.stages, key=lambda s: s.n_variables, default=None)
    return {
        "case": case, "method": method, "ok": result.ok,
        "solved": bool(final) and final[-1].status in CONVERGED,
        "I_s": sum(s.solve_s for s in initial) if initial else math.nan,
        "F_s": sum(s.solve_s for s in final), "T_s": result.total_s - build, "build_s": build,
        "iterations": sum(s.iterations for s in result.stages if s.name != "search"), "rounds": len(final),
        "v_star": result.v_star if result.ok else math.nan,
        "n_variables": largest.n_variables if largest else 0, "n_constraints": largest.n_constraints if largest else 0,
        "reason": "" if result.ok else result.reason,
    }


def run_case(problem: PlanningProblem, methods: dict, repeat: int, plans: Path | None = None) -> list[dict]:
    """Every method on one case; with repeat > 1 the run with the median T per method."""
    rows = []
    for name, method in methods.items():
        results = [method.plan(problem) for _ in range(max(1, repeat))]
        runs = sorted(((result_row(problem.name, name, r), r) for r in results), key=lambda rr: rr[0]["T_s"])
        row, result = runs[(len(runs) - 1) // 2]
        rows.append(row)
        write_plan(plans, problem, name, result)
        _print_line(row)
    return rows


def write_plan(plans: Path | None, problem: PlanningProblem, method: str, result: PlanResult) -> None:
    """With --plans DIR: the scenario as DIR/CASE.yaml and the plan as DIR/CASE.METHOD.json (the
    TRAJ.json of `bomp plan`), for a re-check by an independent tool."""
    if plans is None:
        return
    plans.mkdir(parents=True, exist_ok=True)
    scenario = json.loads(json.dumps(scenario_to_dict(problem), default=float))  # numpy numbers as floats
    (plans / f"{problem.name}.yaml").write_text(yaml.safe_dump(scenario, sort_keys=False))
    (plans / f"{problem.name}.{method}.json").write_text(json.dumps(result_to_dict(result), indent=1))


def run_hard_case(problem: PlanningProblem, methods: dict, repeat: int, plans: Path | None = None) -> list[dict]:
    """run_case plus, per row, whether the warm-start search alone solves the scene (run in the
    planner's local frame, start at the origin, as BOMP runs it), the obstacle count and the
    number of stage-2 refinement rounds and of direction segments of a validated result."""
    local = problem.translated(-problem.start.pose.x, -problem.start.pose.y)
    t = time.perf_counter()
    found = search_guess(local) is not None
    search_s = time.perf_counter() - t
    print(f"  {problem.name}: {len(problem.obstacles)} obstacles, search {'solves' if found else 'finds no path'}"
          f" ({search_s:.2f} s)", flush=True)
    rows = []
    for name, method in methods.items():
        results = [method.plan(problem) for _ in range(max(1, repeat))]
        runs = sorted(((result_row(problem.name, name, r), r) for r in results), key=lambda rr: rr[0]["T_s"])
        row, result = runs[(len(runs) - 1) // 2]
        write_plan(plans, problem, name, result)
        segments = trajectory_segments(result.trajectory, problem.vehicle) if result.ok else ()
        row.update(hard=True, n_obstacles=len(problem.obstacles), search=found, search_s=search_s,
                   refinements=sum("refine" in s.name for s in result.stages), segments=len(segments))
        rows.append(row)
        _print_line(row)
    return rows


def run_bench(args: argparse.Namespace) -> int:
    if getattr(args, "scaling", False):
        return run_scaling_cli(args)
    try:
        names = expand_method_names(args.methods)
    except ValueError as exc:
        print(f"bomp bench: {exc}")
        return 2
    mesh = MeshChoice(getattr(args, "mesh", "hp"))
    plans = Path(args.plans) if getattr(args, "plans", None) else None
    methods = make_methods(names, args.max_solve_s, mesh)
    warm: dict = {}
    _print_machine()
    rows: list[dict] = []
    for problem, hard in load_cases(args.cases):
        if hard:
            warm = warm or make_warm_methods(names, args.max_solve_s, mesh)
            rows += run_hard_case(problem, warm, args.repeat, plans)
        else:
            rows += run_case(problem, methods, args.repeat, plans)
    if not rows:
        print("bomp bench: no cases")
        return 2
    print_table(rows, names)
    print_summary(rows, names, paper_targets=not all(r.get("hard") for r in rows))
    hard_rows = [r for r in rows if r.get("hard")]
    hard_ok = print_hard_summary(hard_rows, names) if hard_rows else True
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(dict.fromkeys(k for r in rows for k in r)))
            writer.writeheader()
            writer.writerows(rows)
    if args.plot:
        plot_totals(rows, names, args.plot)
        print(f"wrote {args.plot}")
    bomp = [r for r in rows if r["method"] == "bomp" and not r.get("hard")]
    return 0 if all(r["ok"] for r in bomp) and hard_ok else 1


# ---------------------------------------------------------------------------- printing
def _print_machine() -> None:
    cpu = _cpu_model()
    print(f"machine: {cpu}, {os.cpu_count()} CPUs, python {platform.python_version()}, load {_load()}")


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass  # no /proc (not Linux): the platform's own name below
    return platform.processor() or platform.machine()


def _load() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "n/a"


def _num(value: float, width: int = 7, digits: int = 2) -> str:
    return f"{'-':>{width}}" if value is None or (isinstance(value, float) and math.isnan(value)) else f"{value:>{width}.{digits}f}"


def _print_line(row: dict) -> None:
    """Progress line per (case, method), with the paper's T beside where it has one."""
    paper = paper_total_s(row["method"], row["case"])
    mark = "yes" if row["ok"] else FAIL
    print(
        f"  {row['case']:<{max(7, len(row['case']) + 1)}}{row['method']:<8}{mark:<4}I{_num(row['I_s'])} F{_num(row['F_s'])} T{_num(row['T_s'])}"
        f" build{_num(row['build_s'], 6)} it{row['iterations']:>5} rnd{row['rounds']:>2} v*{_num(row['v_star'])}"
        f" nx{row['n_variables']:>6} ng{row['n_constraints']:>6} | paper T {_num(paper, 6)}"
        + (f"  {row['reason'][:70]}" if row["reason"] else ""),
        flush=True,
    )


def _cell(row: dict | None) -> str:
    """I F T v* of one method and case, ✗ throughout where it did not validate."""
    if row is None:
        return f"{'':>27}"
    if not row["ok"]:
        return f"{FAIL:>6} {FAIL:>6} {FAIL:>6} {FAIL:>6}"
    return f"{_num(row['I_s'], 6)} {_num(row['F_s'], 6)} {_num(row['T_s'], 6)} {_num(row['v_star'], 6)}"


def print_table(rows: list[dict], names: tuple[str, ...]) -> None:
    """The paper's layout: per case, I, F, T and v* for each method; then the paper's own."""
    cases = list(dict.fromkeys(r["case"] for r in rows))
    by = {(r["case"], r["method"]): r for r in rows}
    w = max([6] + [len(c) + 1 for c in cases])
    head = f"{'case':<{w}}" + "".join(f" | {n:^27}" for n in names)
    sub = f"{'':<{w}}" + " | ".join([""] + [f"{'I':>6} {'F':>6} {'T':>6} {'v*':>6}"] * len(names))
    print("\nmeasured (s; ✗ = failed or did not validate; I '-' = single-stage method)")
    print(head)
    print(sub)
    print("-" * len(head))
    for case in cases:
        print(f"{case:<{w}}" + "".join(f" | {_cell(by.get((case, n)))}" for n in names))
    paper_cases = [c for c in cases if c in PAPER_BOMP]
    if paper_cases:
        print("\npaper (C++, i7-7700K, MA86; MJAC's I is BOMP's)")
        print(f"{'case':<6} | {'BOMP':^27} | {'MJAC':^20} | {'AC':^27}")
        for c in paper_cases:
            b, m, a = PAPER_BOMP[c], PAPER_MJAC[c], PAPER_AC[c]
            ac = " ".join(f"{v:>6.2f}" for v in a) if a else f"{FAIL:>6} {FAIL:>6} {FAIL:>6} {FAIL:>6}"
            print(f"{c:<6} | {' '.join(f'{v:>6.2f}' for v in b)} | {' '.join(f'{v:>6.2f}' for v in m)} | {ac}")


def summary_stats(rows: list[dict], names: tuple[str, ...]) -> dict[str, dict]:
    """Per method: cases, solver-converged and validated counts, median and max T over the
    validated cases, and the ratio of its median T to BOMP's on the cases both validated."""
    ok_t = {n: {r["case"]: r["T_s"] for r in rows if r["method"] == n and r["ok"]} for n in names}
    out = {}
    for n in names:
        mine = [r for r in rows if r["method"] == n]
        times = list(ok_t[n].values())
        both = sorted(set(ok_t[n]) & set(ok_t.get("bomp", {})))
        ratio = (
            statistics.median(ok_t[n][c] for c in both) / statistics.median(ok_t["bomp"][c] for c in both)
            if both and "bomp" in ok_t else math.nan
        )
        out[n] = {
            "cases": len(mine), "solved": sum(r["solved"] for r in mine), "validated": len(times),
            "median_s": statistics.median(times) if times else math.nan, "max_s": max(times) if times else math.nan,
            "ratio_to_bomp": ratio, "n_both": len(both),
        }
    return out


def print_summary(rows: list[dict], names: tuple[str, ...], paper_targets: bool = True) -> None:
    stats = summary_stats(rows, names)
    print("\nsummary (T over validated cases; ratio = median T / BOMP's median T on the cases both validated)")
    print(f"{'method':<9}{'solved':>8}{'valid':>7}{'median T':>10}{'max T':>9}{'× BOMP':>8}{'on':>4} | {'paper median T':>14}")
    for n in names:
        s = stats[n]
        paper = [t for c in PAPER_BOMP if (t := paper_total_s(n, c)) is not None]
        paper_med = statistics.median(paper) if paper else None
        print(
            f"{n:<9}{s['solved']:>4}/{s['cases']:<3}{s['validated']:>3}/{s['cases']:<3}{_num(s['median_s'], 10, 3)}"
            f"{_num(s['max_s'], 9, 3)}{_num(s['ratio_to_bomp'], 8)}{s['n_both']:>4} | {_num(paper_med, 14)}"
        )
    if paper_targets:
        _print_targets(rows, stats)


# ---------------------------------------------------------------------------- hard set
HARD_VALID_FRACTION = 0.9
HARD_MEDIAN_S = 1.0
HARD_MAX_S = 5.0


def hard_stats(rows: list[dict], method: str) -> dict:
    """A method on the hard scenes that the search solves: validated count and fraction, median
    and max T (and T + build) over those it validated, and how many needed refinement rounds."""
    mine = [r for r in rows if r["method"] == method and r["search"]]
    ok = [r for r in mine if r["ok"]]
    t = [r["T_s"] for r in ok]
    tb = [r["T_s"] + r["build_s"] for r in ok]
    return {
        "scenes": len(mine), "validated": len(ok), "fraction": len(ok) / len(mine) if mine else math.nan,
        "median_s": statistics.median(t) if t else math.nan, "max_s": max(t) if t else math.nan,
        "median_build_s": statistics.median(tb) if tb else math.nan, "max_build_s": max(tb) if tb else math.nan,
        "refined": sum(r["refinements"] > 0 for r in ok),
        "refine_rounds": [sum(r["refinements"] == k for r in ok) for k in (1, 2, 3)],
        "multi": sum(r["segments"] >= 2 for r in ok), "max_segments": max((r["segments"] for r in ok), default=0),
        "no_search_ok": sum(r["ok"] for r in rows if r["method"] == method and not r["search"]),
        "no_search": sum(1 for r in rows if r["method"] == method and not r["search"]),
    }


def print_hard_summary(rows: list[dict], names: tuple[str, ...]) -> bool:
    """Per scene: obstacles, search, and per method validated / T / refinement rounds; then the
    targets on the scenes the search solves. True when BOMP's validation target is met."""
    cases = list(dict.fromkeys(r["case"] for r in rows))
    by = {(r["case"], r["method"]): r for r in rows}
    print("\nhard set (search = the warm-start search alone finds a path; T s; rf = refinement rounds;"
          " sg = direction segments)")
    print(f"{'scene':<26}{'obs':>4}{'search':>7}" + "".join(f" | {n:^22}" for n in names))
    for c in cases:
        first = by[(c, names[0])]
        cells = "".join(f" | {_hard_cell(by.get((c, n)))}" for n in names)
        print(f"{c:<26}{first['n_obstacles']:>4}{'yes' if first['search'] else 'no':>7}{cells}")
    met = True
    for n in names:
        s = hard_stats(rows, n)
        line = (f"{n}: validates {s['validated']}/{s['scenes']} ({100 * s['fraction']:.1f} %) of the scenes the search"
                f" solves; median T {s['median_s']:.2f} s, max T {s['max_s']:.2f} s (with NLP build:"
                f" {s['median_build_s']:.2f} / {s['max_build_s']:.2f} s); refinement rounds needed on"
                f" {s['refined']}/{s['validated']} (1/2/3 rounds: {'/'.join(map(str, s['refine_rounds']))});"
                f" {s['multi']}/{s['validated']} with >= 2 direction segments (max {s['max_segments']});"
                f" {s['no_search_ok']}/{s['no_search']} validated where the search found nothing")
        print(line)
        if n == "bomp":
            met = s["fraction"] >= HARD_VALID_FRACTION
            print(f"target: BOMP validates >= {HARD_VALID_FRACTION:.0%} of the search-solved scenes:"
                  f" {'met' if met else 'MISSED'}; median T <= {HARD_MEDIAN_S:g} s:"
                  f" {'met' if s['median_s'] <= HARD_MEDIAN_S else 'MISSED'}; max T <= {HARD_MAX_S:g} s:"
                  f" {'met' if s['max_s'] <= HARD_MAX_S else 'MISSED'}")
    return met


def _hard_cell(row: dict | None) -> str:
    if row is None:
        return f"{'':>22}"
    mark = "yes" if row["ok"] else FAIL
    return f"{mark:<4}{_num(row['T_s'], 7)} rf{row['refinements']:>2} sg{row['segments']:>2}"


def _print_targets(rows: list[dict], stats: dict[str, dict]) -> None:
    """The issue's targets, each marked met or missed on this run."""
    if "bomp" not in stats:
        return
    b = stats["bomp"]
    others = [n for n in stats if n != "bomp"]
    most = all(b["validated"] >= stats[n]["validated"] for n in others)
    print(f"target: BOMP validates at least as many cases as every other method: {'met' if most else 'MISSED'}")
    if "obca15" in stats:
        met = b["median_s"] <= stats["obca15"]["median_s"]
        print(f"target: BOMP median T <= OBCA-15 median T ({b['median_s']:.3f} vs {stats['obca15']['median_s']:.3f} s): "
              f"{'met' if met else 'MISSED'}")
    if "ac" in stats and stats["ac"]["n_both"]:
        r = stats["ac"]["ratio_to_bomp"]
        print(f"target: AC median T >= 20 x BOMP's on the cases both solve ({r:.2f} x): {'met' if r >= 20 else 'MISSED'}")


def plot_totals(rows: list[dict], names: tuple[str, ...], path: str) -> None:
    """The paper's total-time bar chart: T per case and method, log scale, ✗ for failures."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    cases = list(dict.fromkeys(r["case"] for r in rows))
    by = {(r["case"], r["method"]): r for r in rows}
    width = 0.8 / len(names)
    fig, ax = plt.subplots(figsize=(max(6.0, 0.9 * len(cases) * len(names) / 3), 4.0))
    x = np.arange(len(cases))
    for i, n in enumerate(names):
        cells = [by.get((c, n)) for c in cases]
        vals = [r["T_s"] if r and r["ok"] else np.nan for r in cells]
        pos = x + (i - (len(names) - 1) / 2) * width
        ax.bar(pos, vals, width, label=n)
        for p, r in zip(pos, cells):
            if r and not r["ok"]:
                ax.text(p, 0.0, "×", ha="center", va="bottom", fontsize=8, transform=ax.get_xaxis_transform())
    ax.set_yscale("log")
    ax.set_xticks(x, cases, rotation=45)
    ax.set_ylabel("total time T (s)")
    ax.set_title("planning time per case (× = failed or not validated)")
    ax.legend(ncol=len(names), fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


# ---------------------------------------------------------------------------- scaling
# Largest obstacle count per method in the default `--scaling` run, so that the whole run stays
# within about ten minutes on a 2-core machine; --scaling-max N overrides them all.
SCALING_FIT_MIN = 4
SCALING_MAX = {"bomp": 64, "mjac": 64, "ac": 32, "obca15": 64, "obca30": 32, "circles": 64}


def run_scaling_cli(args: argparse.Namespace) -> int:
    from bomp_core.bench.scaling import COUNTS, growth_exponent, run_scaling

    try:
        names = expand_method_names(args.methods)
    except ValueError as exc:
        print(f"bomp bench: {exc}")
        return 2
    limits = {n: args.scaling_max or SCALING_MAX.get(n, max(COUNTS)) for n in names}
    _print_machine()
    print("scaling: corridor scenes (bomp_core.bench.scaling.corridor_scene), caps per method:",
          ", ".join(f"{n} <= {limits[n]}" for n in names))
    print(f"  {'method':<9}{'n':>4}{'ok':>4}{'T (s)':>9}{'build':>8}{'vars1':>8}{'cons1':>8}{'varsF':>8}{'consF':>8}")
    rows = run_scaling(names, limits, max_solve_s=args.max_solve_s or 120.0, progress=_print_scaling_row)
    print(f"\ngrowth exponents: log-log least squares over n >= {SCALING_FIT_MIN} (time: validated runs only);"
          " 1 = initial-stage NLP, F = final-stage NLP")
    print(f"  {'method':<9}{'valid':>7}{'time':>8}{'vars1':>8}{'cons1':>8}{'varsF':>8}{'consF':>8}")
    for n in names:
        mine = [r for r in rows if r.method == n]
        ok = [r for r in mine if r.ok]
        counts = [r.n_obstacles for r in mine]

        def fit(xs, ys):
            return _num(growth_exponent(xs, ys, SCALING_FIT_MIN), 8)

        print(
            f"  {n:<9}{len(ok):>3}/{len(mine):<3}{fit([r.n_obstacles for r in ok], [r.total_s for r in ok])}"
            + "".join(fit(counts, [getattr(r, f) for r in mine])
                      for f in ("stage1_variables", "stage1_constraints", "final_variables", "final_constraints"))
        )
    if args.csv:
        with open(args.csv, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0].__dict__))
            writer.writeheader()
            writer.writerows(r.__dict__ for r in rows)
    return 0


def _print_scaling_row(r) -> None:
    mark = "yes" if r.ok else FAIL
    print(
        f"  {r.method:<9}{r.n_obstacles:>4}{mark:>4}{r.total_s:>9.2f}{r.build_s:>8.2f}{r.stage1_variables:>8}"
        f"{r.stage1_constraints:>8}{r.final_variables:>8}{r.final_constraints:>8}",
        flush=True,
    )
