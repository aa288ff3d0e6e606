"""Scan points grouped into objects by the gap between neighbouring beams.

obstacle_detector's rule: two points next to each other in beam order belong to one object when
they are closer than `gap_m + gap_ratio · range` (0.1 m + 0.00628 · range by default: a beam's
footprint grows with range). Beams without a valid point in between (no return, dropped map
points) do not split an object by themselves; the distance decides. On a 360° scanner the last
beam neighbours the first, so an object across angle 0 stays one.

Density-based clustering (DBSCAN, as costmap_converter uses on costmap cells) would find the same
groups here at a higher cost: a scan is already ordered, so neighbours are known without a search.

ROS-free.
"""

from __future__ import annotations

import numpy as np
import shapely
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components


def gap_clusters(points: np.ndarray, ranges_m: np.ndarray, gap_m: float, gap_ratio: float,
                 wraps: bool = False, min_points: int = 1) -> list[np.ndarray]:
    """Index arrays into `points` (ordered by beam), one per object with at least min_points points."""
    n = len(points)
    if n == 0:
        return []
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    limits = gap_m + gap_ratio * np.minimum(ranges_m[:-1], ranges_m[1:])
    breaks = np.flatnonzero(steps > limits) + 1
    groups = np.split(np.arange(n), breaks)
    if wraps and len(groups) > 1:
        step = np.linalg.norm(points[0] - points[-1])
        if step <= gap_m + gap_ratio * min(ranges_m[0], ranges_m[-1]):
            groups[0] = np.concatenate([groups.pop(), groups[0]])
    return [g for g in groups if len(g) >= min_points]


def merge_close(points: np.ndarray, groups: list[np.ndarray], gap_m: float) -> list[np.ndarray]:
    """Groups whose points come within gap_m of each other joined: at a grazing angle the beams on
    one face fall farther apart than the gap rule allows, and the face would otherwise come out in
    fragments, each its own obstacle. (The distance is between the groups' convex hulls, all of
    them in one vectorised shapely call.)"""
    if len(groups) < 2:
        return groups
    owner = np.concatenate([np.full(len(g), k) for k, g in enumerate(groups)])
    hulls = shapely.convex_hull(shapely.multipoints(points[np.concatenate(groups)], indices=owner))
    close = shapely.distance(hulls[:, None], hulls[None, :]) <= gap_m
    _, labels = connected_components(csr_matrix(close), directed=False)
    return [np.concatenate([g for g, label in zip(groups, labels) if label == k]) for k in range(labels.max() + 1)]


def split_large(points: np.ndarray, group: np.ndarray, max_extent_m: float, tolerance_m: float) -> list[np.ndarray]:
    """A group wider than max_extent_m split where it bends (iterative end-point fit, as
    obstacle_detector splits segments), until each piece is narrow enough or straight: the convex
    cover of a long L (two walls and their corner) would otherwise fill the room inside the L."""
    p = points[group]
    if len(group) < 3 or float(np.hypot(*np.ptp(p, axis=0))) <= max_extent_m:
        return [group]
    a, b = p[0], p[-1]
    chord = b - a
    length = float(np.hypot(*chord))
    if length < 1e-9:
        deviation = np.linalg.norm(p - a, axis=1)
    else:
        deviation = np.abs(chord[0] * (p[:, 1] - a[1]) - chord[1] * (p[:, 0] - a[0])) / length
    k = int(np.argmax(deviation[1:-1])) + 1
    if deviation[k] <= tolerance_m:
        return [group]
    return (split_large(points, group[: k + 1], max_extent_m, tolerance_m)
            + split_large(points, group[k:], max_extent_m, tolerance_m))
