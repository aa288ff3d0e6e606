"""The sim demo's episode, N times: the pybullet TurtleBot3, the real node, the demo's odometry
errors with a different seed each run.

    AMENT_PREFIX_PATH=.venv .venv/bin/python -m sim.bench_episodes --runs 3 [--robot waffle_pi] [--no-quick-start]
        [--exact-odometry] [--param replan_position_tolerance_m=0.02 ...]

The waffle_pi drives the scene scaled for it (sim.episode.experiment_scenario). Per run: outcome,
replans, stops to replan, goal → first moving command (sim clock), travel (first command →
succeeded), goal → arrival, the final error against ground truth, the odometry's final distance
from the truth and the contacts; then medians. Not a
test: it prints a table and exits 0.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
from pathlib import Path

from dataclasses import dataclass, replace

from sim.episode import (DEMO_ODOMETRY_ERRORS, DEMO_PLANNER_PARAMETERS, EpisodeConfig, EpisodeResult,
                         experiment_scenario, parameter_override)
from sim.episode_runner import run_episode

DOMAIN_ID = 96


@dataclass(frozen=True)
class Run:
    outcome: str
    replans: int
    stops: int
    first_command_s: float
    travel_s: float
    error_m: float
    error_rad: float
    contacts: int
    odometry_drift_m: float


def _run(result: EpisodeResult) -> Run:
    return Run(result.final_state, result.replan_count, len(result.stops),
               result.first_moving_command_s - result.goal_sent_s, result.travel_time_s,
               result.position_error_m, result.heading_error_rad, result.contacts, result.odometry_drift_m)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--robot", choices=("burger", "waffle_pi"), default="burger")
    parser.add_argument("--quick-start", action=argparse.BooleanOptionalAction, default=True,
                        help="the node's quick_start parameter (its default: on)")
    parser.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                        help="a planner parameter over the episode's (YAML value), e.g. replan_position_tolerance_m=0.02")
    parser.add_argument("--exact-odometry", action="store_true", help="no odometry errors (and the default "
                        "episode parameters instead of the demo's)")
    args = parser.parse_args(argv)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # read by rmw at init: keep the episodes private
    params = EpisodeConfig.planner_parameters if args.exact_odometry else DEMO_PLANNER_PARAMETERS
    overrides = dict(parameter_override(text) for text in args.param) | {"quick_start": args.quick_start}
    params = tuple((k, v) for k, v in params if k not in overrides) + tuple(overrides.items())
    runs = []
    with tempfile.TemporaryDirectory(prefix="bomp_bench_") as folder:
        scenario = experiment_scenario(args.robot, Path(folder))
        for i in range(args.runs):
            errors = EpisodeConfig.odometry_errors if args.exact_odometry else replace(DEMO_ODOMETRY_ERRORS, seed=7 + i)
            config = EpisodeConfig(domain_id=DOMAIN_ID, robot_model=args.robot, scenario_path=scenario,
                                   real_time_factor=1.0, odometry_errors=errors, planner_parameters=params)
            runs.append(_run(run_episode(config)))
    scene = "tb3_experiment" + (" (scaled)" if args.robot != "burger" else "")
    print(f"\n{args.robot} on {scene}, odometry errors {'off' if args.exact_odometry else 'on (seeds 7…)'}, "
          f"quick_start {args.quick_start}{''.join(f', {t}' for t in args.param)}:")
    for i, r in enumerate(runs):
        print(f"  run {i}: {r.outcome}, replans {r.replans}, stops {r.stops}, first command {r.first_command_s:.2f} s, "
              f"travel {r.travel_s:.2f} s, arrival {r.first_command_s + r.travel_s:.2f} s, "
              f"error {100 * r.error_m:.1f} cm / {r.error_rad:.3f} rad, "
              f"odometry off the truth {1000 * r.odometry_drift_m:.1f} mm, contacts {r.contacts}")
    print(f"  median: first command {statistics.median(r.first_command_s for r in runs):.2f} s, travel "
          f"{statistics.median(r.travel_s for r in runs):.2f} s, arrival "
          f"{statistics.median(r.first_command_s + r.travel_s for r in runs):.2f} s; replans {sum(r.replans for r in runs)}, stops "
          f"{sum(r.stops for r in runs)}, contacts {sum(r.contacts for r in runs)}, succeeded "
          f"{sum(r.outcome == 'succeeded' for r in runs)} of {len(runs)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
