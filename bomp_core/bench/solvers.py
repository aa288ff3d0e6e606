"""`python -m bomp_core.bench.solvers`: the planner's own stage-1 and stage-2 NLPs, solved by
IPOPT with each linear solver this CasADi wheel carries (MUMPS, SPRAL; the HSL solvers are not
there) and by fatrop on the stage-wise reordering of `bomp_core.ocp.staged`.

Every case runs the planner's normal path as far as stage 2's first round (the search guess,
the obstacles near it, the ε sequence of stage 1, the first hp mesh), and records every NLP call
on the way. Each solver then solves each recorded call from the same initial guess, bounds and
parameters, with the same tolerances, and only the solver call is timed. Stage 2's results are
validated the planner's way (`Context.check`: the integrated commands, checked densely).
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import time
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field, replace
from enum import StrEnum
from typing import Any

import casadi as ca

from bomp_core.bench.suite import load_cases
from bomp_core.model.problem import PlanningProblem
from bomp_core.ocp.blas import ENV_THREADS
from bomp_core.ocp.mesh import Mesh
from bomp_core.ocp.nlp import BuiltNlp, NlpCall, NlpOutcome
from bomp_core.ocp.nlp_cache import NlpCache
from bomp_core.ocp.shared import trajectory_of
from bomp_core.ocp.staged import StagedNlp, StructureError, fatrop_options
from bomp_core.planner.config import PlannerConfig
from bomp_core.planner.context import Context
from bomp_core.planner.guesses import anchored, as_trajectory, default_guess, relevant_obstacles
from bomp_core.planner.result import StageKind
from bomp_core.planner.stage1 import Stage1
from bomp_core.planner.stage2 import Stage2



class Solver(StrEnum):
    MUMPS = "ipopt-mumps"
    SPRAL = "ipopt-spral"
    FATROP = "fatrop"


@dataclass
class _RecordingNlp(BuiltNlp):
    """A built NLP that keeps every call made on it (filled and run by the planner's stages)."""

    key: Hashable = None
    log: list = field(default_factory=list)

    def new_call(self) -> NlpCall:
        call = super().new_call()
        self.log.append((self, call))
        return call


class RecordingCache(NlpCache):
    """The planner's NLP cache, recording every call in order."""

    def __init__(self) -> None:
        super().__init__()
        self.calls: list[tuple[_RecordingNlp, NlpCall]] = []

    def get(self, key: Hashable, build: Callable[[], BuiltNlp],
            affordable_s: float | None = None) -> tuple[BuiltNlp, float]:
        return super().get(key, lambda: _RecordingNlp(**vars(build()), key=key, log=self.calls), affordable_s)


@dataclass(frozen=True)
class Captured:
    """One NLP call of the planner's path: which stage, its mesh and IPOPT options."""

    case: str
    kind: StageKind
    nlp: BuiltNlp
    call: NlpCall
    mesh: Mesh
    options: dict[str, Any]


def _near_obstacles(problem: PlanningProblem, guess, cfg: PlannerConfig) -> PlanningProblem:
    """The planner's obstacle subset for this guess (`relevant_obstacles`)."""
    keep = sorted(relevant_obstacles(problem, guess, cfg))
    return problem.subset(keep)


def capture(problem: PlanningProblem, cfg: PlannerConfig) -> tuple[list[Captured], Context | None]:
    """The NLP calls of stage 1 (its ε sequence) and of stage 2's first round, as the planner
    makes them, and the context that validates their results (local frame)."""
    local = problem.translated(-problem.start.pose.x, -problem.start.pose.y)
    guess = default_guess(cfg, local, [])
    if guess is None:
        return [], None
    ctx = Context(_near_obstacles(local, guess, cfg))
    cache = RecordingCache()
    first = Stage1(cfg, cache).run(ctx, anchored(as_trajectory(guess), ctx.problem), cfg.stage1.between, "stage1")
    stage2 = Stage2(cfg, cache)
    seed2 = None
    if first.traj is not None:
        seed2 = first.traj.on_mesh(stage2.first_mesh(first.traj))
        stage2.solve(ctx, seed2, cfg.stage2.between[0], "stage2")
    base = dict(cfg.solver_options)
    out = []
    for nlp, call in cache.calls:
        stage1 = nlp.key[0] == "stage1"
        kind = StageKind.STAGE1 if stage1 else StageKind.STAGE2
        mesh = Mesh.single(cfg.stage1.nodes) if stage1 else seed2.mesh
        extra = cfg.stage1.solver_options if stage1 else cfg.stage2.solver_options
        out.append(Captured(problem.name, kind, nlp, call, mesh, base | dict(extra)))
    return out, ctx


@dataclass(frozen=True)
class Solved:
    solver: Solver
    build_s: float
    solve_s: float  # median over the repeats
    outcome: NlpOutcome | None
    note: str = ""


class _Run:
    """One solver made for one NLP (once, reused for every call of that NLP): IPOPT with another
    linear solver over the NLP's own functions (`BuiltNlp.with_options`), or fatrop."""

    def __init__(self, solver: Solver, cap: Captured, fatrop_extra: dict[str, Any]) -> None:
        self.solver = solver
        t = time.perf_counter()
        if solver is Solver.FATROP:
            self._staged = StagedNlp(cap.nlp, cap.mesh, fatrop_options(cap.options) | fatrop_extra)
        else:
            self._ipopt = cap.nlp.with_options((("ipopt.linear_solver", solver.value.removeprefix("ipopt-")),))
        self.build_s = time.perf_counter() - t

    def solve(self, cap: Captured) -> tuple[NlpOutcome, float]:
        t = time.perf_counter()
        out = self._staged.run(cap.call) if self.solver is Solver.FATROP else replace(cap.call, nlp=self._ipopt).run()
        return out, time.perf_counter() - t


def solve_all(captured: list[Captured], solvers: dict[StageKind, tuple[Solver, ...]], repeat: int,
              fatrop_extra: dict[str, Any] | None = None) -> list[dict[Solver, Solved]]:
    """Per captured call, the outcome of each solver of its stage (IPOPT+MUMPS first, the
    reference), with the median time of `repeat` solves. fatrop_extra: fatrop options beyond
    the planner's tolerances (its barrier start, say)."""
    runs: dict[tuple[int, Solver], _Run | str] = {}
    results = []
    for cap in captured:
        row = {}
        for solver in dict.fromkeys((Solver.MUMPS, *solvers[cap.kind])):
            key = (id(cap.nlp), solver)
            if key not in runs:
                try:
                    runs[key] = _Run(solver, cap, fatrop_extra or {})
                except StructureError as exc:
                    runs[key] = f"no stage structure: {exc}"
            run = runs[key]
            if isinstance(run, str):
                row[solver] = Solved(solver, 0.0, math.nan, None, run)
                continue
            build_s, run.build_s = run.build_s, 0.0  # counted once, at its first call
            times, out = [], None
            for _ in range(repeat):
                out, dt = run.solve(cap)
                times.append(dt)
            row[solver] = Solved(solver, build_s, statistics.median(times), out)
        results.append(row)
    return results


@dataclass(frozen=True)
class StageRow:
    """One case's stage (stage 1: its ε sequence summed) for one solver."""

    case: str
    kind: StageKind
    solver: Solver
    variables: int
    calls: int
    converged: int
    iterations: int
    solve_s: float
    build_s: float
    f: float
    rel_df: float  # against IPOPT+MUMPS on the last call
    valid: bool | None
    note: str


def summarize(captured: list[Captured], results: list[dict[Solver, Solved]], ctx: Context | None) -> list[StageRow]:
    rows = []
    for kind in (StageKind.STAGE1, StageKind.STAGE2):
        idx = [i for i, c in enumerate(captured) if c.kind is kind]
        if not idx:
            continue
        ref = results[idx[-1]].get(Solver.MUMPS)
        for solver in results[idx[0]]:
            got = [results[i][solver] for i in idx]
            outs = [g.outcome for g in got if g.outcome is not None]
            last = got[-1].outcome
            rel = math.nan
            if last is not None and ref is not None and ref.outcome is not None:
                rel = (last.f - ref.outcome.f) / max(abs(ref.outcome.f), 1e-12)
            valid = None
            if kind is StageKind.STAGE2 and last is not None and last.converged and ctx is not None:
                cap = captured[idx[-1]]
                valid = ctx.check(trajectory_of(ctx.problem.vehicle, last, cap.mesh)).ok
            rows.append(StageRow(
                captured[idx[0]].case, kind, solver, captured[idx[0]].nlp.nx, len(idx),
                sum(o.converged for o in outs), sum(o.iterations for o in outs),
                sum(g.solve_s for g in got) if outs else math.nan, sum(g.build_s for g in got),
                last.f if last is not None else math.nan, rel, valid, got[-1].note or (last.status if last else ""),
            ))
    return rows


def print_rows(rows: list[StageRow]) -> None:
    print("| case | stage | vars | solver | calls | conv | iters | solve s | build s | f | Δf/f vs MUMPS | valid | status |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        valid = "" if r.valid is None else ("yes" if r.valid else "NO")
        print(f"| {r.case} | {r.kind.value} | {r.variables} | {r.solver.value} | {r.calls} | {r.converged} | {r.iterations} "
              f"| {r.solve_s:.3f} | {r.build_s:.2f} | {r.f:.6g} | {r.rel_df:+.1e} | {valid} | {r.note[:40]} |")


def print_summary(rows: list[StageRow]) -> None:
    """Per stage and solver, over the cases: solve time median / total, iterations, agreement."""
    print("\n| stage | solver | cases | all converged | median solve s | total solve s | median iters | max |Δf/f| | valid |")
    print("|---|---|---|---|---|---|---|---|---|")
    for kind in (StageKind.STAGE1, StageKind.STAGE2):
        for solver in Solver:
            sel = [r for r in rows if r.kind is kind and r.solver is solver and math.isfinite(r.solve_s)]
            if not sel:
                continue
            dfs = [abs(r.rel_df) for r in sel if math.isfinite(r.rel_df)]
            valid = [r.valid for r in sel if r.valid is not None]
            print(f"| {kind.value} | {solver.value} | {len(sel)} | {sum(r.converged == r.calls for r in sel)} "
                  f"| {statistics.median(r.solve_s for r in sel):.3f} | {sum(r.solve_s for r in sel):.2f} "
                  f"| {statistics.median(r.iterations for r in sel):.0f} | {max(dfs) if dfs else math.nan:.1e} "
                  f"| {f'{sum(valid)}/{len(valid)}' if valid else ''} |")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m bomp_core.bench.solvers", description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", default="paper,tb3", help="paper, tb3, hard, all or scenario paths (comma separated)")
    parser.add_argument("--solvers", default=",".join(s.value for s in Solver))
    # Stage 1 is one LGL segment: fatrop sees one dense stage there (16 s a solve).
    parser.add_argument("--stage1-solvers", default="ipopt-mumps,ipopt-spral", help="solvers for stage 1")
    # fatrop's barrier rule is monotone only; of the starts 0.1, 0.01 and 0.001, 0.01 solves S1C1
    # fastest (2.6, 1.3 and 1.7 s).
    parser.add_argument("--fatrop-mu-init", type=float, default=0.01)
    parser.add_argument("--repeat", type=int, default=3, help="solves per call and solver; the median time counts")
    args = parser.parse_args(argv)
    cfg = PlannerConfig()
    solvers = tuple(Solver(s) for s in args.solvers.split(","))
    stage1_solvers = tuple(Solver(s) for s in args.stage1_solvers.split(","))
    print(f"load {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}, "
          f"casadi {ca.__version__}, OPENBLAS_NUM_THREADS={os.environ.get(ENV_THREADS, 'unset (one thread)')}")
    rows: list[StageRow] = []
    for problem, _hard in load_cases(tuple(args.cases.split(","))):
        captured, ctx = capture(problem, cfg)
        if not captured:
            print(f"{problem.name}: no guess, skipped")
            continue
        results = solve_all(captured, {StageKind.STAGE1: stage1_solvers, StageKind.STAGE2: solvers}, args.repeat,
                            {"mu_init": args.fatrop_mu_init})
        case_rows = summarize(captured, results, ctx)
        print_rows(case_rows)
        rows += case_rows
    print("\nall cases:")
    print_rows(rows)
    print_summary(rows)
    print(f"load {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
