"""Occupancy grids (nav_msgs/OccupancyGrid, map_server YAML + PGM) → a few convex obstacles.

The paper's TurtleBot3 experiment took its polygons from a SLAM map by convex decomposition; so
does this: occupied cells are merged into polygons, simplified conservatively, inflated, and
decomposed into convex pieces. The result covers every occupied cell (and unknown ones when asked),
which the planner then treats like any other obstacle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely
import yaml
from shapely import affinity

from bomp_core.geometry.decompose import decompose


@dataclass(frozen=True)
class OccupancyGrid:
    """Row-major cells like nav_msgs/OccupancyGrid: data[r, c] ∈ {−1 unknown, 0..100}, row 0 at
    the origin; cell (r, c) spans [c, c + 1] × [r, r + 1] · resolution in the map frame, which is
    placed in the world by origin (x, y, yaw)."""

    data: np.ndarray
    resolution_m: float
    origin_x_m: float = 0.0
    origin_y_m: float = 0.0
    origin_yaw_rad: float = 0.0

    def __post_init__(self) -> None:
        if self.data.ndim != 2:
            raise ValueError(f"occupancy grid must be 2-D, got shape {self.data.shape}")
        if not (math.isfinite(self.resolution_m) and self.resolution_m > 0):
            raise ValueError(f"resolution must be positive, got {self.resolution_m}")

    def cells_world(self, mask: np.ndarray) -> list[shapely.Polygon]:
        """The cells of mask as world-frame squares (for tests and checks)."""
        rows, cols = np.nonzero(mask)
        boxes = [shapely.box(c, r, c + 1, r + 1) for r, c in zip(rows, cols)]
        return [self._to_world(b) for b in boxes]

    def _to_world(self, geom):
        r = self.resolution_m
        g = affinity.scale(geom, r, r, origin=(0, 0))
        g = affinity.rotate(g, self.origin_yaw_rad, origin=(0, 0), use_radians=True)
        return affinity.translate(g, self.origin_x_m, self.origin_y_m)


@dataclass(frozen=True)
class GridConversion:
    """occupied_threshold: cells ≥ this (0..100) are obstacles. simplify_m: vertex reduction
    tolerance; the simplified outline is dilated by the same amount, so it still covers every
    cell. inflation_m: extra margin added around everything."""

    occupied_threshold: int = 65
    include_unknown: bool = False
    simplify_m: float = 0.03
    inflation_m: float = 0.0
    min_area_m2: float = 0.0


def occupied_mask(grid: OccupancyGrid, conv: GridConversion) -> np.ndarray:
    data = np.asarray(grid.data)
    mask = data >= conv.occupied_threshold
    if conv.include_unknown:
        mask |= data < 0
    return mask


def grid_to_polygons(grid: OccupancyGrid, conv: GridConversion | None = None) -> list[np.ndarray]:
    """Convex CCW world-frame polygons whose union covers every occupied cell."""
    conv = conv or GridConversion()
    mask = occupied_mask(grid, conv)
    if not mask.any():
        return []
    merged = shapely.union_all(_row_runs(mask))  # grid units
    pad = (conv.simplify_m + conv.inflation_m) / grid.resolution_m
    tol = conv.simplify_m / grid.resolution_m
    if tol > 0:
        merged = merged.simplify(tol, preserve_topology=True)
    if pad > 0:
        merged = merged.buffer(pad, join_style="mitre", mitre_limit=2.0)
    world = grid._to_world(merged)
    pieces: list[np.ndarray] = []
    for poly in getattr(world, "geoms", [world]):
        if poly.area <= conv.min_area_m2:
            continue
        pieces.extend(decompose(shapely.Polygon(poly.exterior, poly.interiors), "map polygon"))
    return pieces


def _row_runs(mask: np.ndarray) -> list[shapely.Polygon]:
    """One box per horizontal run of occupied cells: far fewer shapes to union than cells."""
    boxes = []
    for r, row in enumerate(mask):
        padded = np.concatenate([[False], row, [False]])
        edges = np.flatnonzero(np.diff(padded.astype(np.int8)))
        for start, stop in zip(edges[::2], edges[1::2]):
            boxes.append(shapely.box(start, r, stop, r + 1))
    return boxes


def load_map_yaml(path: str | Path) -> OccupancyGrid:
    """A map in the ROS map_server format: YAML (image, resolution, origin, negate,
    occupied_thresh, free_thresh) beside a PGM image (row 0 is the top of the map)."""
    path = Path(path)
    meta = yaml.safe_load(path.read_text())
    for key in ("image", "resolution", "origin"):
        if key not in meta:
            raise ValueError(f"{path}: map YAML lacks {key!r}")
    pixels = read_pgm(path.parent / meta["image"])
    occ = pixels / 255.0 if meta.get("negate", 0) else (255.0 - pixels) / 255.0
    data = np.full(pixels.shape, -1, dtype=np.int8)
    data[occ > float(meta.get("occupied_thresh", 0.65))] = 100
    data[occ < float(meta.get("free_thresh", 0.196))] = 0
    x, y, yaw = (float(v) for v in meta["origin"])
    return OccupancyGrid(np.flipud(data), float(meta["resolution"]), x, y, yaw)


def read_pgm(path: str | Path) -> np.ndarray:
    """8-bit binary (P5) or ASCII (P2) PGM as a uint8 array, row 0 at the top."""
    raw = Path(path).read_bytes()
    tokens: list[bytes] = []
    pos = 0
    while len(tokens) < 4:
        while raw[pos:pos + 1].isspace():
            pos += 1
        if raw[pos:pos + 1] == b"#":
            pos = raw.index(b"\n", pos) + 1
            continue
        end = pos
        while not raw[end:end + 1].isspace():
            end += 1
        tokens.append(raw[pos:end])
        pos = end
    magic, width, height, maxval = tokens[0], int(tokens[1]), int(tokens[2]), int(tokens[3])
    if maxval > 255:
        raise ValueError(f"{path}: only 8-bit PGM is supported")
    if magic == b"P5":
        pixels = np.frombuffer(raw[pos + 1: pos + 1 + width * height], dtype=np.uint8)
    elif magic == b"P2":
        pixels = np.array(raw[pos:].split()[: width * height], dtype=np.uint8)
    else:
        raise ValueError(f"{path}: not a PGM file")
    return pixels.reshape(height, width).astype(float) * (255.0 / maxval)


def write_pgm(path: str | Path, pixels: np.ndarray) -> None:
    pixels = np.asarray(pixels, dtype=np.uint8)
    header = f"P5\n{pixels.shape[1]} {pixels.shape[0]}\n255\n".encode()
    Path(path).write_bytes(header + pixels.tobytes())
