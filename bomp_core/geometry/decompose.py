"""Convex decomposition of simple polygons (holes allowed): the J2 machinery needs convex pieces.

Hertel–Mehlhorn: triangulate (shapely's constrained Delaunay triangulation, exact on the polygon's
edges), then merge neighbouring pieces across a shared edge whenever the union stays convex,
largest union first. The result has at most four times the minimum number of convex pieces and
covers the polygon exactly (no area is lost or added), which the tests check.
"""

from __future__ import annotations

import numpy as np
import shapely

from bomp_core.geometry.polygons import PolygonError, convex_polygon, is_convex_ccw, local_frame, signed_area, simple_polygon


def decompose(points_or_polygon, what: str = "polygon", tol: float = 1e-9) -> list[np.ndarray]:
    """Convex CCW pieces whose union is the polygon. Raises PolygonError for invalid input."""
    poly = _as_polygon(points_or_polygon, what)
    if _is_convex(poly, tol):
        return [convex_polygon(np.asarray(poly.exterior.coords)[:-1], what)]
    triangles = shapely.constrained_delaunay_triangles(poly)
    pieces = [np.asarray(t.exterior.coords)[:-1] for t in triangles.geoms if t.area > tol * poly.area]
    pieces = _merge_convex(pieces, tol)
    return [convex_polygon(p, what) for p in pieces]


def _as_polygon(value, what: str) -> shapely.Polygon:
    if isinstance(value, shapely.Polygon):
        if not value.is_valid:
            raise PolygonError(f"{what}: self-intersecting or degenerate ({shapely.is_valid_reason(value)})")
        if value.area <= 0:
            raise PolygonError(f"{what}: has zero area")
        return shapely.Polygon(shapely.orient_polygons(value).exterior, [h for h in value.interiors])
    return shapely.Polygon(simple_polygon(value, what))


def _is_convex(poly: shapely.Polygon, tol: float) -> bool:
    return not poly.interiors and poly.convex_hull.area <= poly.area * (1.0 + tol)


def _merge_convex(pieces: list[np.ndarray], tol: float) -> list[np.ndarray]:
    """Hertel–Mehlhorn in one pass: remove each diagonal (longest first) when the two pieces it
    separates merge into a convex polygon. Linear in the number of triangles times piece size."""
    rings = [[_key(p) for p in _ccw(t)] for t in pieces]
    coords = {k: np.array(k) for ring in rings for k in ring}
    owner = list(range(len(rings)))  # union-find over pieces
    diagonals: dict[tuple, list[int]] = {}
    for i, ring in enumerate(rings):
        for a, b in zip(ring, ring[1:] + ring[:1]):
            diagonals.setdefault(tuple(sorted((a, b))), []).append(i)
    shared = [(e, ts) for e, ts in diagonals.items() if len(ts) == 2]
    shared.sort(key=lambda item: -float(np.hypot(*(coords[item[0][0]] - coords[item[0][1]]))))
    for (a, b), (i, j) in shared:
        ri, rj = _find(owner, i), _find(owner, j)
        if ri == rj:
            continue
        merged = _join(rings[ri], rings[rj], a, b)
        if merged is not None and is_convex_ccw(np.array([coords[k] for k in merged]), tol):
            rings[ri], owner[rj] = merged, ri
    roots = sorted({_find(owner, i) for i in range(len(rings))})
    return [np.array([coords[k] for k in rings[r]]) for r in roots]


def _key(point: np.ndarray) -> tuple[float, float]:
    return (float(point[0]), float(point[1]))


def _find(owner: list[int], i: int) -> int:
    while owner[i] != i:
        owner[i] = owner[owner[i]]
        i = owner[i]
    return i


def _join(ring_a: list, ring_b: list, u, v) -> list | None:
    """Two CCW rings sharing the edge {u, v} as one ring without it (None if not shared)."""
    ia, ib = _edge_start(ring_a, u, v), _edge_start(ring_b, u, v)
    if ia is None or ib is None:
        return None
    # ring_a runs ... p → q ..., ring_b runs ... q → p ... (opposite orientation along the edge).
    a_rot = ring_a[ia + 1:] + ring_a[:ia + 1]  # starts after p ... ends at p: q, ..., p
    b_rot = ring_b[ib + 1:] + ring_b[:ib + 1]  # p, ..., q
    return a_rot[:-1] + b_rot[:-1] if a_rot[0] == b_rot[-1] else None


def _edge_start(ring: list, u, v) -> int | None:
    n = len(ring)
    for k in range(n):
        if {ring[k], ring[(k + 1) % n]} == {u, v}:
            return k
    return None


def _ccw(points: np.ndarray) -> np.ndarray:
    return points if signed_area(points) > 0 else points[::-1]


def obstacle_pieces(points, what: str = "obstacle") -> list[np.ndarray]:
    """The convex pieces of an obstacle as a user gives it: a simple ring, in either winding, is
    decomposed (one piece when convex), judged relative to itself (see local_frame). A ring that
    crosses itself is malformed input and is rejected, as the node rejects it on its topics."""
    arr = np.asarray(points, dtype=float) if not isinstance(points, shapely.Polygon) else None
    if arr is not None and arr.ndim == 2 and len(arr) >= 3 and np.all(np.isfinite(arr)):
        arr, origin = local_frame(arr)
        return [p + origin for p in decompose(arr, what)]
    return decompose(points, what)
