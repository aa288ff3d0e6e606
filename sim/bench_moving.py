"""The node in the sim among moving obstacles: the families of `sim.moving_episodes` in turn (the
TurtleBot3's person crossing, one head-on, two crossing, overtaking a slow one; the car parking
while a pedestrian crosses the aisle), a new seed each lap.

    AMENT_PREFIX_PATH=.venv .venv/bin/python -m sim.bench_moving --runs 20 [--rtf 1.0]

Per run: the scene, reached (succeeded within 5 cm / 0.1 rad by ground truth; a car within its
slot's goal tolerance), contacts (the sim's contact watch), the least clearance to a moving
obstacle at the same instants (ground truth), stops to plan from rest, goal → arrival (sim s);
then the totals. Exact odometry, so that what it measures is the meeting, not drift. Not a
test: it prints a table and exits 0.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import tempfile
from pathlib import Path

from sim.episode_runner import run_episode
from sim.moving_episodes import FAMILIES, MovingOutcome, episode_config, judge

DOMAIN_ID = 97


def table(rows: list[tuple[str, MovingOutcome]]) -> str:
    lines = [f"{'scene':<18} {'reached':>7} {'contacts':>8} {'clearance cm':>12} {'stops':>5} {'goal→arrival s':>14}"]
    for name, r in rows:
        arrival = f"{r.arrival_s:.1f}" if math.isfinite(r.arrival_s) else "-"
        lines.append(f"{name:<18} {'yes' if r.reached else 'no':>7} {r.contacts:>8} {100 * r.clearance_m:>12.1f} "
                     f"{r.stops:>5} {arrival:>14}")
    outcomes = [r for _, r in rows]
    good = sum(r.reached and r.contacts == 0 and r.clearance_m >= 0.01 and r.stops <= 1 for r in outcomes)
    arrivals = [r.arrival_s for r in outcomes if math.isfinite(r.arrival_s)]
    lines.append(f"reached {sum(r.reached for r in outcomes)} of {len(outcomes)}, contacts "
                 f"{sum(r.contacts for r in outcomes)}, least clearance "
                 f"{100 * min(r.clearance_m for r in outcomes):.1f} cm, stops {sum(r.stops for r in outcomes)}, "
                 f"median arrival {statistics.median(arrivals) if arrivals else math.nan:.1f} s; "
                 f"reached with 0 contacts, clearance >= 1 cm and at most one stop: {good} of {len(outcomes)}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=20)
    parser.add_argument("--rtf", type=float, default=1.0, help="the sim's real_time_factor")
    parser.add_argument("--families", default=",".join(FAMILIES), help="comma-separated, of: " + ", ".join(FAMILIES))
    parser.add_argument("--first-seed", type=int, default=0, help="the seed of the first lap")
    args = parser.parse_args(argv)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # read by rmw at init: keep the episodes private
    families = [f for f in args.families.split(",") if f]
    rows = []
    with tempfile.TemporaryDirectory(prefix="bomp_moving_") as folder:
        for i in range(args.runs):
            family, seed = families[i % len(families)], args.first_seed + i // len(families)
            config = episode_config(family, seed, Path(folder), domain_id=DOMAIN_ID, real_time_factor=args.rtf,
                                    sim_time_limit_s=90.0, wall_time_limit_s=240.0)
            rows.append((f"{family} {seed}", judge(run_episode(config))))
            print(f"run {i}: {rows[-1][0]}: {rows[-1][1]}", flush=True)
    print(table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
