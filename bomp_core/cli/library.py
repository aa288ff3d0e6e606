"""`bomp library build SCENES…` and `bomp library info`: the plan library off line; and the
`--library` option that `bomp plan` shares."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from bomp_core.library import ENV_LIBRARY, PlanLibrary, default_library_path, plan_with_library
from bomp_core.model.scenario import ScenarioError, load_scenario
from bomp_core.ocp.nlp_store import NlpStore, default_directory
from bomp_core.planner import BompPlanner

DEFAULT = "default"
BENCH_CASES = ("S1C1", "S1C2", "S1C3", "S2C1", "S2C2", "S2C3", "S3C1", "S3C2", "S3C3", "S4C1", "S4C2", "S4C3",
               "tb3_experiment")


def add_library_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--library", nargs="?", const=DEFAULT, metavar="PATH",
                        help=f"start from the closest solved plan in this plan library and keep the new one "
                             f"(no PATH: ${ENV_LIBRARY}, else $XDG_CACHE_HOME/bomp/plans.sqlite)")


def library_of(args: argparse.Namespace) -> PlanLibrary | None:
    if getattr(args, "library", None) is None:
        return None
    return PlanLibrary(default_library_path() if args.library == DEFAULT else Path(args.library))


def _build(args: argparse.Namespace) -> int:
    library = library_of(args)
    assert library is not None
    planner = BompPlanner(store=NlpStore(default_directory()))
    failures = 0
    for path in args.scenarios:
        try:
            problem = load_scenario(path)
        except ScenarioError as exc:
            print(f"bomp library build: invalid scenario: {exc}", file=sys.stderr)
            failures += 1
            continue
        before = len(library)
        result, hit = plan_with_library(planner, library, problem, args.time_limit)
        kept = "kept" if len(library) > before else "not kept"
        print(f"{problem.name}: {result.status.value}, {kept}" + (f" (from entry {hit.entry_id})" if hit else ""))
        failures += not result.ok
    print(f"{library.path}: {len(library)} plans")
    return 1 if failures else 0


def _info(args: argparse.Namespace) -> int:
    library = library_of(args)
    assert library is not None
    print(f"{library.path}: {len(library)} plans" + ("" if library.usable else " (unusable)"))
    return 0 if library.usable else 1


def _bench(args: argparse.Namespace) -> int:
    from bomp_core.bench.library import print_library_table, run_library

    names = tuple(args.cases.split(","))
    print_library_table(run_library(names, args.variants, args.shift, args.seed,
                                    planner=BompPlanner(store=NlpStore(default_directory()))))
    return 0


def add_library_parser(sub: argparse._SubParsersAction) -> None:
    lib = sub.add_parser("library", help="the plan library: solved plans that start new ones")
    verbs = lib.add_subparsers(dest="verb", required=True)
    b = verbs.add_parser("build", help="plan each scenario and keep its plan")
    b.add_argument("scenarios", nargs="+")
    b.add_argument("--time-limit", type=float, default=30.0, metavar="S", help="seconds per plan")
    b.set_defaults(func=_build, library=DEFAULT)
    i = verbs.add_parser("info", help="how many plans the library holds")
    i.set_defaults(func=_info, library=DEFAULT)
    bench = verbs.add_parser("bench", help="plan moved copies of scenes with and without the library; print a table")
    bench.add_argument("--cases", default=",".join(BENCH_CASES), help="bundled scenario names, comma-separated")
    bench.add_argument("--variants", type=int, default=3, help="moved copies per scene")
    bench.add_argument("--shift", type=float, default=0.1, help="start and goal moved by up to this fraction of their distance")
    bench.add_argument("--seed", type=int, default=0)
    bench.set_defaults(func=_bench)
    for verb in (b, i):
        verb.add_argument("--library", default=DEFAULT, metavar="PATH", help="the library file (default: as bomp plan)")
