"""Planar polygon helpers: validation, orientation, half-planes and rigid transforms."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import shapely

FloatArray = np.ndarray


class PolygonError(ValueError):
    """A polygon that cannot be planned against (too few points, NaN, self-intersecting, ...)."""


def as_points(points: Sequence[Sequence[float]] | FloatArray, what: str = "polygon") -> FloatArray:
    """Return an (n, 2) float array, rejecting wrong shapes and non-finite numbers."""
    try:
        arr = np.asarray(points, dtype=float)
    except (TypeError, ValueError) as exc:
        raise PolygonError(f"{what}: vertices must be [x, y] number pairs ({exc})") from None
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise PolygonError(f"{what}: vertices must be a list of [x, y] pairs, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise PolygonError(f"{what}: vertices contain NaN or infinite numbers")
    return arr


def dedupe(points: FloatArray, tol: float = 1e-9) -> FloatArray:
    """Drop consecutive duplicates, including a closing vertex equal to the first."""
    keep = [points[0]]
    for p in points[1:]:
        if np.max(np.abs(p - keep[-1])) > tol:
            keep.append(p)
    if len(keep) > 1 and np.max(np.abs(keep[-1] - keep[0])) <= tol:
        keep.pop()
    return np.array(keep)


def signed_area(points: FloatArray) -> float:
    """Shoelace area, positive for counter-clockwise order."""
    x, y = points[:, 0], points[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def is_convex_ccw(points: FloatArray, tol: float = 1e-12) -> bool:
    """True when every turn of the closed CCW polygon is a left turn (or straight)."""
    e = np.roll(points, -1, axis=0) - points
    cross = e[:, 0] * np.roll(e[:, 1], -1) - e[:, 1] * np.roll(e[:, 0], -1)
    return bool(np.all(cross >= -tol))


def local_frame(points: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(points − o, o) with o the first point: every area, convexity and overlap test runs on
    coordinates relative to the polygon itself, so a scene 5e9 m from the origin is judged as
    the same scene at the origin (in world coordinates an area would lose all its digits)."""
    origin = np.array(points[0], dtype=float)
    return points - origin, origin


def simple_polygon(points: Sequence[Sequence[float]] | FloatArray, what: str = "polygon") -> FloatArray:
    """Validate a simple polygon and return it counter-clockwise without repeated vertices."""
    arr, origin = local_frame(as_points(points, what))
    return _simple_local(dedupe(arr), what) + origin


def _simple_local(arr: FloatArray, what: str) -> FloatArray:
    if len(arr) < 3:
        raise PolygonError(f"{what}: needs at least 3 distinct vertices, got {len(arr)}")
    poly = shapely.Polygon(arr)
    if not poly.is_valid:
        raise PolygonError(f"{what}: self-intersecting or degenerate ({shapely.is_valid_reason(poly)})")
    if abs(signed_area(arr)) < 1e-12:
        raise PolygonError(f"{what}: has zero area")
    return arr if signed_area(arr) > 0 else arr[::-1].copy()


def convex_polygon(points: Sequence[Sequence[float]] | FloatArray, what: str = "polygon") -> FloatArray:
    """Validate a convex polygon (a simple ring, either winding); return its CCW hull vertices.

    A ring that crosses itself is malformed and rejected, as `simple_polygon` rejects it; a
    simple ring whose hull differs from it is not convex and is rejected.
    """
    arr, origin = local_frame(as_points(points, what))
    return _convex_local(dedupe(arr), what) + origin


def _convex_local(arr: FloatArray, what: str) -> FloatArray:
    if len(arr) < 3:
        raise PolygonError(f"{what}: needs at least 3 distinct vertices, got {len(arr)}")
    hull = shapely.MultiPoint(arr).convex_hull
    if not isinstance(hull, shapely.Polygon) or hull.area < 1e-12:
        raise PolygonError(f"{what}: vertices are collinear (zero area)")
    ring = np.asarray(hull.exterior.coords)[:-1]
    ring = ring if signed_area(ring) > 0 else ring[::-1]
    as_given = shapely.Polygon(arr)
    if not as_given.is_valid:
        raise PolygonError(f"{what}: self-intersecting or degenerate ({shapely.is_valid_reason(as_given)})")
    if as_given.area < hull.area * (1.0 - 1e-9):
        raise PolygonError(f"{what}: is not convex (area {as_given.area:.4g} < hull {hull.area:.4g})")
    return np.ascontiguousarray(_drop_collinear(ring))


def _drop_collinear(ring: FloatArray, tol: float = 1e-12) -> FloatArray:
    prev = np.roll(ring, 1, axis=0)
    nxt = np.roll(ring, -1, axis=0)
    a, b = ring - prev, nxt - ring
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    scale = np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1)
    return ring[np.abs(cross) > tol * np.maximum(scale, 1e-300)]


def halfplanes(ccw: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Outward unit normals n_k and offsets h_k with polygon = {q : n_k · q ≤ h_k}.

    Edge k runs from vertex k to vertex k + 1.
    """
    e = np.roll(ccw, -1, axis=0) - ccw
    n = np.stack([e[:, 1], -e[:, 0]], axis=1)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return n, np.sum(n * ccw, axis=1)


def rotation(theta: float) -> FloatArray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def transform(points: FloatArray, x: float, y: float, theta: float) -> FloatArray:
    """Body-frame points to the world frame: p_w = R(θ) p_b + (x, y)."""
    return points @ rotation(theta).T + np.array([x, y])


def footprints_at(points: FloatArray, poses: FloatArray) -> FloatArray:
    """Footprint vertices at many poses: (m, 3) poses → (m, n, 2) world vertices."""
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    px, py = points[:, 0][None, :], points[:, 1][None, :]
    wx = c[:, None] * px - s[:, None] * py + poses[:, 0][:, None]
    wy = s[:, None] * px + c[:, None] * py + poses[:, 1][:, None]
    return np.stack([wx, wy], axis=2)


def wrap_angle(a: FloatArray | float) -> FloatArray | float:
    """Wrap to (−π, π]."""
    return np.pi - np.mod(np.pi - np.asarray(a), 2.0 * np.pi)


def centroid(ccw: FloatArray) -> FloatArray:
    c = shapely.Polygon(ccw).centroid
    return np.array([c.x, c.y])


def polygon_array(polygons: Sequence[FloatArray]) -> np.ndarray:
    """A numpy object array of shapely polygons, for shapely's vectorized predicates (the
    polygons may have different vertex counts)."""
    return np.array([shapely.Polygon(p) for p in polygons], dtype=object)
