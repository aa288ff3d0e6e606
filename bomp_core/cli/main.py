"""`bomp plan SCENARIO.yaml -o TRAJ.json`, `bomp plot TRAJ.json --scenario SCENARIO.yaml -o fig.png`,
`bomp bench`."""

from __future__ import annotations

import argparse
import json
import os
import sys
from dataclasses import replace
from pathlib import Path

from bomp_core.cli.bench import add_bench_parser
from bomp_core.cli.library import add_library_option, add_library_parser, library_of
from bomp_core.cli.nlp import add_nlp_parser
from bomp_core.library import plan_with_library
from bomp_core.ocp.nlp_store import ENV_DIR, NlpStore, default_directory
from bomp_core.planner import BompPlanner, ConfigError, PlannerConfig, PlanStatus, config_from_mapping
from bomp_core import __version__
from bomp_core.report import write_trajectory
from bomp_core.model.scenario import ScenarioError, load_scenario, scenario_mapping

# `bomp plan`'s budget when neither the command line nor the scenario gives one: enough for the
# slowest scene the benchmarks hold, and an end for the ones no budget would save.
DEFAULT_TIME_LIMIT_S = 30.0


def nlp_store(args: argparse.Namespace) -> NlpStore | None:
    """The on-disk NLP cache of a command (`--no-nlp-cache`: none)."""
    return None if args.no_nlp_cache else NlpStore(default_directory())


def _add_cache_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--no-nlp-cache", action="store_true",
                        help=f"build every NLP in this process (default: load the ones an earlier run built from "
                             f"${ENV_DIR}, else $XDG_CACHE_HOME/bomp/nlp, and save the ones it builds there)")


def planner_config(path: str | Path, time_limit_s: float | None) -> PlannerConfig:
    """The scenario file's `planner:` section, with the command line's budget (0: none) over the
    file's, and DEFAULT_TIME_LIMIT_S where neither gives one."""
    data = scenario_mapping(path)
    try:
        config = config_from_mapping(data.get("planner") if isinstance(data, dict) else None)
    except ConfigError as exc:
        raise ScenarioError(f"{path}: {exc}") from None
    if time_limit_s is not None:
        return replace(config, time_limit_s=time_limit_s or None)
    return config if config.time_limit_s is not None else replace(config, time_limit_s=DEFAULT_TIME_LIMIT_S)


def _plan(args: argparse.Namespace) -> int:
    try:
        problem = load_scenario(args.scenario)
        config = planner_config(args.scenario, args.time_limit)
    except ScenarioError as exc:
        print(f"bomp plan: invalid scenario: {exc}", file=sys.stderr)
        return 2
    store = nlp_store(args)
    planner = BompPlanner(config, store=store)
    library = library_of(args)
    result, hit = plan_with_library(planner, library, problem) if library is not None else (planner.plan(problem), None)
    if args.output:
        write_trajectory(result, args.output)
    if args.verbose:
        cache = planner.cache
        where = f"from {store.directory}" if store is not None else "(no on-disk cache)"
        if library is not None:
            print(f"  library: {library.path}, {len(library)} plans; "
                  + (f"started from entry {hit.entry_id} (ends {hit.end_shift_m:.3f} m away)" if hit
                     else "not from an entry (none close enough, or the plan from it failed or was longer)"))
        print(f"  NLPs: {cache.loaded} loaded ({cache.prefetched} ahead of time, {cache.compiled} compiled), "
              f"waited for {cache.loaded_s:.2f} s, "
              f"{cache.built} built in {cache.built_s:.2f} s "
              f"{where}")
        for s in result.stages:
            eps = "" if s.epsilon is None else f" eps={s.epsilon:g}"
            print(
                f"  {s.name:<15}{eps:<11} nodes={s.nodes:<3} iter={s.iterations:<4} {s.status:<28} "
                f"solve={s.solve_s:.3f}s build={s.build_s:.3f}s vars={s.n_variables} cons={s.n_constraints}"
            )
        if result.validation:
            v = result.validation
            print(
                f"  validation: {v.n_samples} samples, vertex step <= {v.max_vertex_step_m * 100:.2f} cm, "
                f"min clearance {v.min_clearance_m:.3f} m, final error {v.final_position_error_m:.3f} m / "
                f"{v.final_heading_error_rad:.3f} rad"
                + (f", to moving obstacles {v.min_clearance_moving_m:.3f} m" if problem.is_dynamic else "")
            )
    if result.ok:
        print(
            f"bomp plan: {problem.name}: validated, t_f = {result.trajectory.t_final_s:.2f} s, "
            f"v* = {result.v_star:.2f}, solved in {result.total_s:.2f} s"
        )
        return 0
    if result.status is PlanStatus.PARTIAL:  # worded as the node words it
        print(f"bomp plan: {problem.name}: partial (validated, not fully optimised), "
              f"t_f = {result.trajectory.t_final_s:.2f} s, in {result.total_s:.2f} s: {result.reason}", file=sys.stderr)
        return 3
    print(f"bomp plan: {problem.name}: {result.status} in {result.total_s:.2f} s: {result.reason}", file=sys.stderr)
    return 1


def _seconds(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number of seconds: {text!r}") from None
    if not (value >= 0.0 and value != float("inf")):
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds >= 0, got {text!r}")
    return value


def _plot(args: argparse.Namespace) -> int:
    from bomp_core.cli.plot import plot_trajectory  # matplotlib (the `plot` extra) only for the commands that draw

    doc = json.loads(Path(args.trajectory).read_text())
    if not doc.get("samples"):
        print(f"bomp plot: {args.trajectory} holds no validated trajectory ({doc.get('reason')})", file=sys.stderr)
        return 1
    try:
        problem = load_scenario(args.scenario)
    except ScenarioError as exc:
        print(f"bomp plot: invalid scenario: {exc}", file=sys.stderr)
        return 2
    plot_trajectory(doc, problem, args.output)
    print(f"bomp plot: wrote {args.output}")
    return 0


def _demo(args: argparse.Namespace) -> int:
    from bomp_core.cli.demo import run_demo  # draws: matplotlib, the `plot` extra

    return run_demo(args)


def build_parser() -> argparse.ArgumentParser:
    """The `bomp` command line; each subcommand's `func` runs it."""
    parser = argparse.ArgumentParser(prog="bomp", description="Bilevel optimal motion planning (BOMP).")
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("plan", help="plan a scenario; exit 0 only for a validated trajectory")
    p.add_argument("scenario")
    p.add_argument("-o", "--output", help="write TRAJ.json here")
    p.add_argument("-v", "--verbose", action="store_true", help="print the stage timings")
    p.add_argument("--time-limit", type=_seconds, metavar="S",
                   help=f"wall-clock budget in seconds, 0 for none (default: the scenario's planner.time_limit_s, "
                        f"else {DEFAULT_TIME_LIMIT_S:g})")
    _add_cache_flag(p)
    add_library_option(p)
    p.set_defaults(func=_plan)
    q = sub.add_parser("plot", help="draw a TRAJ.json over its scenario")
    q.add_argument("trajectory")
    q.add_argument("--scenario", required=True)
    q.add_argument("-o", "--output", required=True)
    q.set_defaults(func=_plot)
    add_bench_parser(sub)
    add_library_parser(sub)
    add_nlp_parser(sub)
    d = sub.add_parser("demo", help="plan the TurtleBot3 scene and a parking case, write figures")
    d.add_argument("--out", default="out")
    _add_cache_flag(d)
    d.set_defaults(func=_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        code = args.func(args)
        sys.stdout.flush()
        return code
    except BrokenPipeError:
        # The reader of stdout left (`bomp nlp list | head`): stop quietly, as Unix tools do, and
        # keep the interpreter's final flush from failing on the closed pipe too.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


if __name__ == "__main__":
    sys.exit(main())
