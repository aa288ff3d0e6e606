"""Scan -> obstacles time per scan, on seeded lidar scenes (LDS-01, 360 beams, 5 Hz).

    python -m sim.bench_scan                      # 10 scenes of 8 boxes, 50 scans each, burger still
    python -m sim.bench_scan --boxes 20 --map     # more boxes, and a room map whose walls are dropped

Each scan goes through the whole pipeline as the node runs it (`ScanObstacles.process`: beams to
odometry points, map points dropped, clusters, covering polygons, tracking); the scans are cast
beforehand, so the figures are the pipeline's alone. Prints the median, 95th percentile and
worst time per scan against the 20 ms target (a TurtleBot3's LDS turns at 5 Hz: 200 ms a scan).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from bomp_core.geometry.gridmap import OccupancyGrid
from bomp_core.model.problem import Pose
from bomp_ros.perception.pipeline import ScanObstacles, config_from_values
from sim.scan_scenes import Box, ScanWorld, random_boxes

TARGET_MS = 20.0
PERIOD_S = 0.2
ROOM_HALF_M = 3.0
CELL_M = 0.05


def room() -> tuple[list[Box], OccupancyGrid]:
    """Four walls of a 6 m x 6 m room round the origin, as boxes and as a map."""
    h, t = ROOM_HALF_M, CELL_M / 2
    walls = [Box((0.0, -h + t), (h, t)), Box((0.0, h - t), (h, t)), Box((-h + t, 0.0), (t, h)), Box((h - t, 0.0), (t, h))]
    n = round(2 * h / CELL_M)
    data = np.zeros((n, n), dtype=np.int8)
    data[0, :] = data[-1, :] = data[:, 0] = data[:, -1] = 100
    return walls, OccupancyGrid(data, CELL_M, -h, -h)


def run_scene(seed: int, boxes: int, scans: int, with_map: bool) -> tuple[list[float], int]:
    scene = random_boxes(seed, boxes, area=(-2.7, -2.7, 2.7, 2.7))
    walls, grid = room() if with_map else ([], None)
    robot = Pose(0.0, 0.0, 0.3 * seed)
    with ScanWorld(walls + scene, seed=seed) as world:
        cast = [world.scan(robot, k * PERIOD_S).scan for k in range(scans)]
    pipeline = ScanObstacles(config_from_values({"odom_history_s": 60.0}))
    pipeline.set_map(grid)
    for t in np.arange(-0.1, scans * PERIOD_S + 0.1, 0.02):
        pipeline.add_odometry(float(t), robot.x, robot.y, robot.theta)
    times = []
    for scan in cast:
        start = time.perf_counter()
        pipeline.process(scan)
        times.append(time.perf_counter() - start)
    return times, len(pipeline.tracker.tracks)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenes", type=int, default=10)
    parser.add_argument("--boxes", type=int, default=8)
    parser.add_argument("--scans", type=int, default=50)
    parser.add_argument("--map", action="store_true", help="a walled room, given as the map")
    args = parser.parse_args(argv)
    times, tracks = [], []
    for seed in range(1, args.scenes + 1):
        scene_times, scene_tracks = run_scene(seed, args.boxes, args.scans, args.map)
        times += scene_times[1:]  # the first scan builds the tracks from nothing
        tracks.append(scene_tracks)
    ms = np.array(times) * 1e3
    print(f"scan -> obstacles: {len(ms)} scans, {args.scenes} scenes of {args.boxes} boxes"
          f"{' in a mapped room' if args.map else ''}, {np.mean(tracks):.1f} tracked obstacles a scene")
    print(f"  median {np.median(ms):.2f} ms, p95 {np.percentile(ms, 95):.2f} ms, max {ms.max():.2f} ms "
          f"(target <= {TARGET_MS:g} ms a scan)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
