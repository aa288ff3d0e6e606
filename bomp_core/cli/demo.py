"""`bomp demo`: plan the TurtleBot3 scene and a parking case, print a report, write figures."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from bomp_core.cli.plot import plot_trajectory
from bomp_core.ocp.nlp_store import NlpStore, default_directory
from bomp_core.planner import BompPlanner
from bomp_core.report import result_to_dict
from bomp_core.model.scenario import bundled_scenarios, load_scenario

DEMO_CASES = ("tb3_experiment", "S2C3")


def run_demo(args: argparse.Namespace) -> int:
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    planner = BompPlanner(store=None if args.no_nlp_cache else NlpStore(default_directory()))
    failures = 0
    for case in DEMO_CASES:
        problem = load_scenario(bundled_scenarios(case)[0])
        result = planner.plan(problem)
        doc = result_to_dict(result)
        (out / f"{case}.json").write_text(json.dumps(doc, indent=1))
        if not result.ok:
            failures += 1
            print(f"{case}: FAILED: {result.reason}")
            continue
        plot_trajectory(doc, problem, str(out / f"{case}.png"))
        v = result.validation
        print(
            f"{case}: validated in {result.total_s:.2f} s (incl. NLP build); t_f = {result.trajectory.t_final_s:.2f} s, "
            f"v* = {result.v_star:.2f}, min clearance {v.min_clearance_m * 100:.1f} cm over {v.n_samples} samples "
            f"-> {out / (case + '.png')}"
        )
    return 1 if failures else 0
