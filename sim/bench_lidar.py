"""Episodes on the lidar alone beside the same episodes on ground-truth polygons.

    AMENT_PREFIX_PATH=.venv .venv/bin/python -m sim.bench_lidar --runs 10

The scene of `sim.lidar_episodes` (box A in the way, two boxes, two walls), run `--runs` times
with lidar seeds 1, 2, ... in each of three ways (`--ways`): the planner on the scenario's polygons
(truth), on scan_obstacles alone without a map (lidar), and on scan_obstacles plus a map that lacks
box A (lidar+map). Two more ways take the person crossing the corridor of `sim.moving_episodes`
(seeds 0, 1, ...): on its true stamped polygons (crossing) and on scan_obstacles alone
(crossing+lidar), which then has to see the person move.
Per run: outcome, contacts, replans, travel time (first command -> arrival); then how many of the
runs reached the goal without contact, and the median travel time against ground truth's. Not a
test: it prints a table and exits 0.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
from pathlib import Path

from sim.episode import EpisodeConfig, EpisodeResult
from sim.episode_runner import run_episode
from sim.lidar_episodes import WITHOUT_BOX_A, lidar_scenario
from sim.moving_episodes import write_scene

DOMAIN_ID = 97
PLANNER = (("prebuild_nlps", False), ("goal_position_tolerance_m", 0.03))
WAYS: dict[str, dict[str, object]] = {
    "truth": {},  # the scenario's polygons
    "lidar": {"lidar_only": True},  # scan_obstacles, no map
    "lidar+map": {"lidar_only": True, "map_obstacles": WITHOUT_BOX_A},  # scan_obstacles, a map lacking box A
    "crossing": {},  # a person crossing: its true polygons at 10 Hz
    "crossing+lidar": {"lidar_only": True},  # the same, scan_obstacles alone
}
CROSSING_WAYS = ("crossing", "crossing+lidar")


def _scene(way: str, run: int, folder: Path, room: Path) -> Path:
    return write_scene("crossing", run, folder) if way in CROSSING_WAYS else room


def _line(i: int, r: EpisodeResult) -> str:
    return (f"  run {i}: {r.final_state} {r.timed_out} ({r.reason}), contacts {r.contacts}, replans "
            f"{r.replan_count}, travel {r.travel_time_s:.1f} s, error {100 * r.position_error_m:.1f} cm, "
            f"{r.wall_s:.0f} s wall")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--ways", default="truth,lidar,lidar+map", help=f"comma-separated, of: {', '.join(WAYS)}")
    args = parser.parse_args(argv)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # read by rmw at init: keep the episodes private
    travel: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix="bomp_bench_lidar_") as folder:
        room = lidar_scenario(Path(folder))
        for way in args.ways.split(","):
            results = []
            print(f"\n{way}:", flush=True)
            for i in range(args.runs):
                scenario = _scene(way, i, Path(folder), room)
                config = EpisodeConfig(domain_id=DOMAIN_ID, scenario_path=scenario, real_time_factor=1.0,
                                       wall_time_limit_s=150.0, planner_parameters=PLANNER, lidar_seed=1 + i,
                                       **WAYS[way])
                results.append(run_episode(config))
                print(_line(i, results[-1]), flush=True)
            reached = [r for r in results if r.reached()]
            travel[way] = statistics.median(r.travel_time_s for r in reached) if reached else float("nan")
            print(f"  reached without contact: {len(reached)} of {len(results)}, median travel {travel[way]:.1f} s",
                  flush=True)
    for reference, ways in (("truth", ("lidar", "lidar+map")), ("crossing", ("crossing+lidar",))):
        if travel.get(reference):
            print(f"\ntravel time against {reference}'s polygons: " + ", ".join(
                f"{way} {travel[way] / travel[reference]:.2f}x" for way in ways if way in travel))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
