"""Occupancy-grid maps for the planner node: convex pieces, their ids, and conversion off the executor.

A map (nav_msgs/OccupancyGrid on `map`, adapted by `bomp_ros.ros.conversions.grid_from_message`) becomes
convex obstacles through `bomp_core.geometry.gridmap.grid_to_polygons`. The conversion time grows quickly
with the map (the 4 m × 4 m sample map takes ~15 ms, the same room tiled 3 × 3 several seconds), so
`MapConverter` runs it on its own thread and the newest map wins: a map superseded before its
conversion starts is skipped, and the node drops results of superseded maps.

Map pieces are planned against together with the `obstacles` topic's polygons. They get ids below
the int64 range of `geometry_msgs/PolygonInstance.id` (piece k → MAP_ID_BASE − k), so no message
id can ever clash with them, and `obstacle_label` names them "map piece k" in logs and status.

`MapLayer` holds the pieces of the newest converted map for the node: a new map replaces the
previous map's pieces all at once; a map whose conversion fails leaves the previous one in force.
Map pieces never expire (`obstacle_timeout_s` is for the `obstacles` topic).

ROS-free: times are plain seconds.
"""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Callable

import numpy as np

from bomp_core.geometry.gridmap import GridConversion, OccupancyGrid, grid_to_polygons, occupied_mask
from bomp_ros.status import Severity

MAP_ID_BASE = -(2**63) - 1  # just below the smallest int64 message id


def map_piece_id(index: int) -> int:
    return MAP_ID_BASE - index


def is_map_id(obstacle_id: int) -> bool:
    return obstacle_id <= MAP_ID_BASE


def obstacle_label(obstacle_id: int) -> str:
    """How logs and status name an obstacle: 'map piece k' or 'obstacle id i' (the message id)."""
    if is_map_id(obstacle_id):
        return f"map piece {MAP_ID_BASE - obstacle_id}"
    return f"obstacle id {obstacle_id}"


@dataclass(frozen=True)
class MapJob:
    seq: int
    grid: OccupancyGrid
    conversion: GridConversion
    frame_id: str


@dataclass(frozen=True)
class MapResult:
    job: MapJob
    pieces: tuple[tuple[int, np.ndarray], ...] = ()  # (map piece id, convex CCW polygon)
    occupied_cells: int = 0
    conversion_s: float = 0.0
    error: str = ""  # set when the conversion raised; the previous map then stays in force

    @property
    def ok(self) -> bool:
        return not self.error


def convert_map(job: MapJob) -> MapResult:
    """The map's convex pieces with their ids; a failure becomes an error, never an exception."""
    t0 = time.perf_counter()
    try:
        cells = int(np.count_nonzero(occupied_mask(job.grid, job.conversion)))
        polygons = grid_to_polygons(job.grid, job.conversion)
    except Exception as exc:  # noqa: BLE001 - a bad map must not kill the conversion thread
        return MapResult(job, error=f"map conversion raised {type(exc).__name__}: {exc}",
                         conversion_s=time.perf_counter() - t0)
    pieces = tuple((map_piece_id(k), np.asarray(p, dtype=float)) for k, p in enumerate(polygons))
    return MapResult(job, pieces, cells, time.perf_counter() - t0)


class MapConverter:
    """Converts maps one at a time on a worker thread; `on_done` is called on that thread."""

    def __init__(self, on_done: Callable[[MapResult], None]) -> None:
        self._on_done = on_done
        self._lock = threading.Lock()
        self._latest_seq = 0
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="bomp_map")

    @property
    def latest_seq(self) -> int:
        """Sequence number of the newest submitted map (0: none yet)."""
        with self._lock:
            return self._latest_seq

    def submit(self, grid: OccupancyGrid, conversion: GridConversion, frame_id: str) -> MapJob:
        with self._lock:
            self._latest_seq += 1
            job = MapJob(self._latest_seq, grid, conversion, frame_id)
        self._pool.submit(self._run, job)
        return job

    def is_latest(self, seq: int) -> bool:
        return seq == self.latest_seq

    def _run(self, job: MapJob) -> None:
        if not self.is_latest(job.seq):
            return  # superseded while queued
        self._on_done(convert_map(job))

    def shutdown(self) -> None:
        """Skip queued maps; a conversion in progress finishes in the background."""
        self._pool.shutdown(wait=False, cancel_futures=True)


@dataclass(frozen=True)
class MapUpdate:
    changed: bool  # the map's pieces were replaced
    severity: Severity  # of the log line
    text: str


class MapLayer:
    """The newest map's convex pieces, and whether a conversion is still on its way."""

    def __init__(self, on_done: Callable[[MapResult], None]) -> None:
        self._converter = MapConverter(on_done)
        self._settled_seq = 0  # newest map whose conversion came back (done or failed)
        self.grid: OccupancyGrid | None = None  # newest accepted map, re-converted on a parameter change
        self.frame_id = ""
        self.pieces: tuple[tuple[int, np.ndarray], ...] = ()
        self.version = 0  # increases whenever the pieces are replaced
        self.last: MapResult | None = None  # the last conversion that came back

    @property
    def busy(self) -> bool:
        """A conversion of the newest map is queued or running."""
        return self._converter.latest_seq != self._settled_seq

    def submit(self, grid: OccupancyGrid, conversion: GridConversion, frame_id: str) -> MapJob:
        self.grid, self.frame_id = grid, frame_id
        return self._converter.submit(grid, conversion, frame_id)

    def accept(self, result: MapResult) -> MapUpdate | None:
        """Take a conversion result (executor thread); None when a newer map superseded it."""
        if not self._converter.is_latest(result.job.seq):
            return None
        self._settled_seq = result.job.seq
        self.last = result
        if not result.ok:
            kept = f"the previous map's {len(self.pieces)} pieces stay in force" if self.version else "no map in force"
            return MapUpdate(False, Severity.WARN, f"map dropped: {result.error}; {kept}")
        self.pieces = result.pieces
        self.version += 1
        grid = result.job.grid
        return MapUpdate(True, Severity.INFO, (
            f"map {grid.data.shape[1]} x {grid.data.shape[0]} cells at {grid.resolution_m} m in "
            f"'{result.job.frame_id}': {result.occupied_cells} obstacle cells -> {len(result.pieces)} convex "
            f"pieces in {result.conversion_s * 1e3:.1f} ms"))

    def shutdown(self) -> None:
        self._converter.shutdown()
