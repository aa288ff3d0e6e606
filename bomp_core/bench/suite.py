"""One `bomp bench` run: the paper's comparison table, measured here for BOMP and its peers side
by side, with the paper's own numbers beside.

Every method runs on every case in one process (or, with `workers` or `scheduler`, each case in a
Dask worker process, every worker with methods of its own: the same rows in the same order), on
the same OCP, guess and IPOPT settings, and every result is validated with the dense check of
`bomp plan`; a cell counts as solved only when it validates. Times are wall-clock seconds. NLP
construction (once per problem structure and process, then cached) is reported apart as "build"; "T" is planning time without it, what a long-running
planner pays per plan; I and F split T's solver time into initial and final stages.

The case selector "hard" runs the seeded scene families of `bomp_core.bench.scenes.hard_set`
instead of scenario files, with the warm-start search as BOMP's (and, where the bench can give
it, the peers') initial guess, and checks the issue's targets against the scenes the search alone
solves.
"""

from __future__ import annotations

import csv
import json
import math
import time
from collections.abc import Iterator
from dataclasses import dataclass
from functools import partial
from pathlib import Path

from bomp_core.bench.engine import Case, Progress, serial_outputs
from bomp_core.bench.lineup import make_methods, make_warm_methods
from bomp_core.bench.methods import Method
from bomp_core.bench.peers import PeerRun, family_of, make_peers, print_peer_table, print_peer_targets, quality
from bomp_core.bench.scenes import hard_set
from bomp_core.bench.table import print_hard_summary, print_line, print_machine, print_summary, print_table
from bomp_core.model.problem import PlanningProblem
from bomp_core.model.scenario import ScenarioError, bundled_scenarios, load_scenario, save_scenario
from bomp_core.ocp.nlp_store import NlpStore, default_directory
from bomp_core.planner import MeshChoice, PlanResult, StageKind
from bomp_core.report import result_to_dict
from bomp_core.search.warmstart import search_guess
from bomp_core.segments import trajectory_segments

HARD = "hard"


@dataclass(frozen=True)
class BenchOptions:
    cases: tuple[str, ...]  # "paper", "tb3", "all", HARD, or scenario paths
    methods: tuple[str, ...]  # expanded bench names (bomp_core.bench.methods.expand_method_names)
    repeat: int = 1  # the run with the median T of this many, per case and method
    max_solve_s: float | None = None  # IPOPT wall-time cap per NLP
    mesh: MeshChoice = MeshChoice.HP  # BOMP's stage-2 transcription
    plans_dir: Path | None = None  # also write every case and its plans here
    csv_path: Path | None = None
    plot_path: Path | None = None
    peers: tuple[str, ...] = ()  # the search alone and OMPL planners (bomp_core.bench.peers.PEER_NAMES)
    ompl_budgets_s: tuple[float, ...] = (1.0,)  # one run per budget and seed for every OMPL planner
    ompl_seeds: tuple[int, ...] = (1, 2, 3)
    warm_start: bool = False  # scenario cases from the planner's own warm start (the search), as the hard set
    workers: int = 1  # 1: every case in this process, in order; more: on a Dask LocalCluster of that many processes
    scheduler: str | None = None  # an existing Dask cluster's scheduler address (then workers does not count)
    disk_cache: bool = False  # the methods' NLPs also in the on-disk store (`NlpStore`) of each process
    progress: bool = True  # a progress bar on stderr when it is a terminal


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


def load_cases(selectors: tuple[str, ...]) -> Iterator[tuple[PlanningProblem, bool]]:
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


def result_row(case: str, method: str, result: PlanResult) -> dict:
    """One table cell: the stage times split as the paper's I (initial) and F (final)."""
    initial = [s for s in result.stages if s.kind is StageKind.STAGE1]
    final = [s for s in result.stages if s.kind is StageKind.STAGE2]
    build = sum(s.build_s for s in result.stages)
    largest = max(result.stages, key=lambda s: s.n_variables, default=None)
    return {
        "case": case, "method": method, "ok": result.ok,
        "solved": bool(final) and final[-1].converged,
        "I_s": sum(s.solve_s for s in initial) if initial else math.nan,
        "F_s": sum(s.solve_s for s in final), "T_s": result.total_s - build, "build_s": build,
        "iterations": sum(s.iterations for s in result.stages if s.name != "search"), "rounds": len(final),
        "v_star": result.v_star if result.ok else math.nan,
        "n_variables": largest.n_variables if largest else 0, "n_constraints": largest.n_constraints if largest else 0,
        "reason": "" if result.ok else result.reason,
    }


def _median_run(problem: PlanningProblem, name: str, method: Method, repeat: int) -> tuple[dict, PlanResult]:
    """The row and result of the run with the median T of `repeat` runs."""
    results = [method.plan(problem) for _ in range(max(1, repeat))]
    runs = sorted(((result_row(problem.name, name, r), r) for r in results), key=lambda rr: rr[0]["T_s"])
    return runs[(len(runs) - 1) // 2]


def run_case(problem: PlanningProblem, methods: dict[str, Method], repeat: int, plans: Path | None = None) -> list[dict]:
    """Every method on one case; with repeat > 1 the run with the median T per method."""
    rows = []
    for name, method in methods.items():
        row, result = _median_run(problem, name, method, repeat)
        row.update(family=family_of(problem.name, False), **quality(result), seed="", budget_s=math.nan)
        rows.append(row)
        write_plan(plans, problem, name, result)
        print_line(row)
    return rows


def run_peers(problem: PlanningProblem, hard: bool, peers: list[PeerRun], plans: Path | None = None,
              hard_fields: dict | None = None) -> list[dict]:
    """Every peer run (method, budget, seed) on one case, once each."""
    rows = []
    for run in peers:
        result = run.method.plan(problem)
        row = result_row(problem.name, run.label, result)
        row.update(family=family_of(problem.name, hard), **quality(result), seed="" if run.seed is None else run.seed,
                   budget_s=math.nan if run.budget_s is None else run.budget_s, **(hard_fields or {}))
        rows.append(row)
        write_plan(plans, problem, run.label if run.seed is None else f"{run.label}.seed{run.seed}", result)
        print_line(row)
    return rows


def run_hard_case(problem: PlanningProblem, methods: dict[str, Method], repeat: int,
                  plans: Path | None = None) -> list[dict]:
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
        row, result = _median_run(problem, name, method, repeat)
        write_plan(plans, problem, name, result)
        segments = trajectory_segments(result.trajectory, problem.vehicle) if result.ok else ()
        row.update(hard=True, n_obstacles=len(problem.obstacles), search=found, search_s=search_s,
                   refinements=sum("refine" in s.name for s in result.stages), segments=len(segments),
                   family=family_of(problem.name, True), **quality(result), seed="", budget_s=math.nan)
        rows.append(row)
        print_line(row)
    return rows


def write_plan(plans: Path | None, problem: PlanningProblem, method: str, result: PlanResult) -> None:
    """With a plans directory DIR: the scenario as DIR/CASE.yaml and the plan as
    DIR/CASE.METHOD.json (the TRAJ.json of `bomp plan`), for a re-check by an independent tool."""
    if plans is None:
        return
    plans.mkdir(parents=True, exist_ok=True)
    save_scenario(problem, plans / f"{problem.name}.yaml")
    (plans / f"{problem.name}.{method}.json").write_text(json.dumps(result_to_dict(result), indent=1))


def write_csv(path: Path, rows: list[dict]) -> None:
    """Every row, with the union of their keys as columns in first-seen order."""
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(dict.fromkeys(k for r in rows for k in r)))
        writer.writeheader()
        writer.writerows(rows)


class Lineup:
    """The methods and peers of one process of a run, kept across the cases it runs (their NLP
    caches with them): the whole run's when serial, one worker's on Dask. A built solver reused
    for a later case of the same NLP structure may carry what it solved before into that plan
    (a few IPOPT iterations, t_f in its 6th digit), so such rows can depend on which process ran
    which case before: the serial run is the reference."""

    def __init__(self, options: BenchOptions) -> None:
        self.options = options
        self.store = NlpStore(default_directory()) if options.disk_cache else None
        make = make_warm_methods if options.warm_start else make_methods
        self.methods = make(options.methods, options.max_solve_s, options.mesh, self.store)
        self.peers = make_peers(options.peers, options.ompl_budgets_s, options.ompl_seeds)
        self._warm: dict[str, Method] = {}

    def run(self, problem: PlanningProblem, hard: bool) -> list[dict]:
        """Every method and peer on one case, its progress lines printed."""
        o = self.options
        if hard:
            self._warm = self._warm or make_warm_methods(o.methods, o.max_solve_s, o.mesh, self.store)
            rows = run_hard_case(problem, self._warm, o.repeat, o.plans_dir)
            fields = {"hard": True, "n_obstacles": len(problem.obstacles)}
        else:
            rows = run_case(problem, self.methods, o.repeat, o.plans_dir)
            fields = {}
        return rows + run_peers(problem, hard, self.peers, o.plans_dir, fields)


def run_suite(options: BenchOptions) -> int:
    """Run, print, write; 0 when BOMP validates every scenario case and meets the hard set's
    validation target, 1 otherwise, 2 without cases."""
    names = options.methods
    print_machine()
    rows = run_cases(options, list(load_cases(options.cases)))
    if not rows:
        print("bomp bench: no cases")
        return 2
    own = [r for r in rows if r["method"] in names]
    hard_ok = _print_own(own, names)
    if options.peers:
        print_peer_table(rows)
        print_peer_targets(rows)
    if options.csv_path:
        write_csv(options.csv_path, rows)
    if options.plot_path:
        from bomp_core.bench.plots import plot_peers, plot_totals  # matplotlib only when a chart is asked for

        if own:
            plot_totals(own, names, options.plot_path)
            print(f"wrote {options.plot_path}")
        if options.peers:
            path = options.plot_path.with_name(options.plot_path.stem + "_peers" + options.plot_path.suffix)
            plot_peers(rows, path)
            print(f"wrote {path}")
    bomp = [r for r in own if r["method"] == "bomp" and not r.get("hard")]
    return 0 if all(r["ok"] for r in bomp) and hard_ok else 1


def run_cases(options: BenchOptions, cases: list[Case]) -> list[dict]:
    """Every case's rows in case order, each case's lines printed in that order as well (on Dask
    too, where they come back out of order), with the progress bar beside."""
    if not cases:
        return []
    factory = partial(Lineup, options)
    progress = Progress(len(cases), options.progress)
    if options.workers > 1 or options.scheduler is not None:
        from bomp_core.bench.dask_engine import dask_outputs, describe  # dask (the bench extra) only for these

        print(describe(options.workers, options.scheduler), flush=True)
        outputs = dask_outputs(factory, cases, progress.done, options.workers, options.scheduler)
    else:
        outputs = serial_outputs(factory, cases, progress.done)
    rows: list[dict] = []
    try:
        for output in outputs:
            progress.write(output.text)
            rows += output.rows
    finally:
        progress.close()
    return rows


def _print_own(rows: list[dict], names: tuple[str, ...]) -> bool:
    """The paper's table, the summary and the hard set's summary of the collocation methods; True
    when the hard set's validation target is met (or there is no hard set)."""
    if not rows:
        return True
    print_table(rows, names)
    print_summary(rows, names, paper_targets=not all(r.get("hard") for r in rows))
    hard_rows = [r for r in rows if r.get("hard")]
    return print_hard_summary(hard_rows, names) if hard_rows else True
