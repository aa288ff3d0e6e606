"""`bomp plan SCENARIO.yaml -o TRAJ.json`, `bomp plot TRAJ.json --scenario SCENARIO.yaml -o fig.png`,
`bomp bench`."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from bomp_core.planner.core import BompPlanner
from bomp_core.report import result_to_dict
from bomp_core.model.scenario import ScenarioError, load_scenario


def _plan(args: argparse.Namespace) -> int:
    try:
        problem = load_scenario(args.scenario)
    except ScenarioError as exc:
        print(f"bomp plan: invalid scenario: {exc}", file=sys.stderr)
        return 2
    result = BompPlanner().plan(problem, time_limit_s=args.time_limit)
    doc = result_to_dict(result)
    if args.output:
        Path(args.output).write_text(json.dumps(doc, indent=1))
    if args.verbose:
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
            )
    if result.ok:
        print(
            f"bomp plan: {problem.name}: validated, t_f = {result.trajectory.t_final_s:.2f} s, "
            f"v* = {result.v_star:.2f}, solved in {result.total_s:.2f} s"
        )
        return 0
    print(f"bomp plan: {problem.name}: {result.status}: {result.reason}", file=sys.stderr)
    return 3 if result.status == "partial" else 1


def _plot(args: argparse.Namespace) -> int:
    from bomp_core.cli.plot import plot_trajectory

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


def _bench(args: argparse.Namespace) -> int:
    from bomp_core.cli.bench import run_bench

    return run_bench(args)


def _demo(args: argparse.Namespace) -> int:
    from bomp_core.cli.demo import run_demo

    return run_demo(args)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="bomp", description="Bilevel optimal motion planning (BOMP).")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("plan", help="plan a scenario; exit 0 only for a validated trajectory")
    p.add_argument("scenario")
    p.add_argument("-o", "--output", help="write TRAJ.json here")
    p.add_argument("-v", "--verbose", action="store_true", help="print the stage timings")
    p.add_argument("--time-limit", type=float, metavar="S", help="wall-clock budget in seconds")
    p.set_defaults(func=_plan)
    q = sub.add_parser("plot", help="draw a TRAJ.json over its scenario")
    q.add_argument("trajectory")
    q.add_argument("--scenario", required=True)
    q.add_argument("-o", "--output", required=True)
    q.set_defaults(func=_plot)
    b = sub.add_parser("bench", help="BOMP and its peers on the paper's 12 cases, the paper's numbers beside")
    b.add_argument("--cases", nargs="+", default=["paper"], help="paper, tb3, all, hard (seeded scene families, bomp_core.bench.scenes.hard_set), or scenario paths")
    b.add_argument("--methods", default="bomp,mjac,ac,obca,circles",
                   help="comma-separated: bomp, mjac, ac, obca (= obca15,obca30), obca15, obca30, circles")
    b.add_argument("--repeat", type=int, default=1, help="median of N runs per case and method")
    b.add_argument("--csv", help="also write the rows as CSV")
    b.add_argument("--plans", metavar="DIR", help="also write every case as DIR/CASE.yaml and its plans as DIR/CASE.METHOD.json")
    b.add_argument("--plot", help="write the total-time bar chart (PNG) here")
    b.add_argument("--scaling", action="store_true", help="corridor scenes with 1..64 obstacles instead of cases")
    b.add_argument("--scaling-max", type=int, help="largest obstacle count for every method in --scaling")
    b.add_argument("--mesh", choices=("hp", "paper"), default="hp",
                   help="BOMP's stage-2 mesh: hp (Radau segments, refined by the integration error) or paper "
                        "(one LGL segment of 30 nodes, as in the paper)")
    b.add_argument("--max-solve-s", type=float, default=None,
                   help="IPOPT wall-time cap per NLP, for every method (default: none; --scaling: 120)")
    b.set_defaults(func=_bench)
    d = sub.add_parser("demo", help="plan the TurtleBot3 scene and a parking case, write figures")
    d.add_argument("--out", default="out")
    d.set_defaults(func=_demo)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
