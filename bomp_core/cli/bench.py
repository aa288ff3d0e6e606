"""`bomp bench`: the paper's comparison table for BOMP and its peers (bomp_core.bench.suite);
`bomp bench --scaling` for growth with the obstacle count (bomp_core.bench.scaling);
`bomp bench --cases moving` among moving obstacles (bomp_core.bench.moving)."""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path

from bomp_core.planner import MeshChoice


def add_bench_parser(sub: argparse._SubParsersAction) -> None:
    b = sub.add_parser("bench", help="BOMP and its peers on the paper's 12 cases, the paper's numbers beside")
    b.add_argument("--cases", nargs="+", default=["paper"], help="paper, tb3, all, hard (seeded scene families, bomp_core.bench.scenes.hard_set), or scenario paths; "
                        "space- or comma-separated; or moving alone (seeded scenes with moving obstacles, "
                        "bomp_core.bench.moving_scenes: methods bomp, frozen, search, ompl-st)")
    b.add_argument("--moving-seeds", type=int, default=5,
                   help="--cases moving: seeds per TurtleBot3 family (4 families); the car gets 4 × as many")
    b.add_argument("--time-limit", type=float, default=30.0, help="--cases moving: seconds per plan")
    b.add_argument("--methods", default="bomp,mjac,ac,obca,circles",
                   help="comma-separated: bomp, mjac, ac, obca (= obca15,obca30), obca15, obca30, circles; "
                        "third-party peers: search (the Hybrid A* warm start alone), ompl-bitstar, ompl-rrtconnect, "
                        "ompl-aorrtc, ompl-rrtstar (the `bench` extra); --cases moving: bomp, frozen, search, ompl-st "
                        "(OMPL in space-time, the `bench` extra)")
    b.add_argument("--ompl-budget-s", default="1", help="comma-separated planning budgets (s) per OMPL run")
    b.add_argument("--ompl-seeds", default="1,2,3", help="comma-separated seeds; one OMPL run per budget and seed")
    b.add_argument("--repeat", type=int, default=1, help="median of N runs per case and method")
    b.add_argument("--csv", help="also write the rows as CSV")
    b.add_argument("--plans", metavar="DIR", help="also write every case as DIR/CASE.yaml and its plans as DIR/CASE.METHOD.json")
    b.add_argument("--plot", help="write the total-time bar chart (PNG) here")
    b.add_argument("--scaling", action="store_true", help="corridor scenes with 1..64 obstacles instead of cases")
    b.add_argument("--scaling-max", type=int, help="largest obstacle count for every method in --scaling")
    b.add_argument("--mesh", choices=[m.value for m in MeshChoice], default=MeshChoice.HP.value,
                   help="BOMP's stage-2 mesh: hp (Radau segments, refined by the integration error) or paper "
                        "(one LGL segment of 30 nodes, as in the paper)")
    b.add_argument("--max-solve-s", type=float, default=None,
                   help="IPOPT wall-time cap per NLP, for every method (default: none; --scaling: 120)")
    b.add_argument("--warm-start", action="store_true",
                   help="scenario cases from the planner's own warm start (the search), as `bomp plan` and the "
                        "hard set do; by default every method starts from the same straight line")
    engine = b.add_mutually_exclusive_group()
    engine.add_argument("--workers", type=_count, default=1, metavar="N",
                        help="run the cases on a Dask LocalCluster of N worker processes, 1 thread each (the bench "
                             "extra); the same rows as serial, in the same order (default 1: serial, in this process)")
    engine.add_argument("--scheduler", metavar="ADDRESS",
                        help="run the cases on the existing Dask cluster at ADDRESS (e.g. tcp://host:8786; its "
                             "workers need this bomp_ros installed, best with --nthreads 1)")
    b.add_argument("--no-nlp-cache", action="store_true",
                   help="on Dask: every worker builds its own NLPs (default: the workers share the on-disk NLP "
                        "cache of `bomp plan`, so that one loads what another built)")
    b.add_argument("--quiet", action="store_true", help="no progress bar (there is none when stderr is not a terminal)")
    b.set_defaults(func=run_bench)


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a whole number: {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _path(value: str | None) -> Path | None:
    return Path(value) if value else None


def run_bench(args: argparse.Namespace) -> int:
    # The bench's modules (and its peers' scipy.optimize) load for this command only, not for every `bomp plan`.
    from bomp_core.bench.engine import EngineError
    from bomp_core.bench.lineup import split_method_names
    from bomp_core.bench.peers import PEER_NAMES
    from bomp_core.bench.scaling import ScalingOptions, run_scaling_report
    from bomp_core.bench.suite import BenchOptions, run_suite

    cases = tuple(c for arg in args.cases for c in arg.split(",") if c)
    parallel = args.workers > 1 or args.scheduler is not None
    if parallel and ("moving" in cases or args.scaling):
        print("bomp bench: --workers and --scheduler run the case table only, not --cases moving or --scaling")
        return 2
    try:
        budgets, seeds = _ompl_runs(args)
        # The moving bench's methods are its own (frozen, ompl-st), not the case table's.
        names, peers = split_method_names(args.methods, PEER_NAMES) if "moving" not in cases else ((), ())
    except ValueError as exc:
        print(f"bomp bench: {exc}")
        return 2
    if "moving" in cases:
        return _run_moving(args, cases, budgets, seeds)
    if parallel and not _has_dask():
        print("bomp bench: --workers and --scheduler need dask.distributed (the bench extra: pip install .[bench])")
        return 2
    if args.scaling:
        return run_scaling_report(ScalingOptions(
            names, args.scaling_max, args.max_solve_s or ScalingOptions.max_solve_s, _path(args.csv)))
    options = BenchOptions(
        cases, names, args.repeat, args.max_solve_s,
        MeshChoice(args.mesh),
        _path(args.plans), _path(args.csv), _path(args.plot), peers, budgets, seeds, args.warm_start,
        args.workers, args.scheduler, parallel and not args.no_nlp_cache, not args.quiet)
    try:
        return run_suite(options)
    except EngineError as exc:
        print(f"bomp bench: {exc}")
        return 2


def _ompl_runs(args: argparse.Namespace) -> tuple[tuple[float, ...], tuple[int, ...]]:
    """--ompl-budget-s and --ompl-seeds; ValueError naming the option."""
    try:
        budgets = tuple(float(b) for b in args.ompl_budget_s.split(",") if b.strip())
    except ValueError:
        raise ValueError(f"--ompl-budget-s: not a list of seconds: {args.ompl_budget_s!r}") from None
    try:
        seeds = tuple(int(s) for s in args.ompl_seeds.split(",") if s.strip())
    except ValueError:
        raise ValueError(f"--ompl-seeds: not a list of whole numbers: {args.ompl_seeds!r}") from None
    return budgets, seeds


def _has_dask() -> bool:
    return importlib.util.find_spec("distributed") is not None


def _run_moving(args: argparse.Namespace, cases: tuple[str, ...], budgets: tuple[float, ...],
                seeds: tuple[int, ...]) -> int:
    """0 when every BOMP plan validates against the true motion, 1 otherwise, 2 on bad options."""
    from bomp_core.bench.moving import DEFAULT_METHODS, METHODS, OmplRuns, print_moving_table, run_moving

    default = args.methods == "bomp,mjac,ac,obca,circles"
    methods = tuple(m for m in args.methods.split(",") if m) if not default else DEFAULT_METHODS
    unknown = [m for m in methods if m not in METHODS]
    if cases != ("moving",) or unknown:
        print(f"bomp bench: --cases moving runs alone, with methods from {list(METHODS)}")
        return 2
    rows = run_moving(methods, args.time_limit, args.moving_seeds, 4 * args.moving_seeds, plans=_path(args.plans),
                      ompl=OmplRuns(budgets, seeds))
    print_moving_table(rows)
    return 0 if all(r.ok for r in rows if r.method == "bomp") else 1
