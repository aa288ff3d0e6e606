"""Convex decomposition of simple polygons (holes allowed): the J2 machinery needs convex pieces.

Hertel–Mehlhorn: triangulate (shapely's constrained Delaunay triangulation, exact on the polygon's
edges), then merge neighbouring pieces across a shared edge whenever the union stays convex,
largest union first. The result has at most four times the minimum number of convex pieces and
covers the polygon exactly (no area is lost or added), which the tests check.
"""

from __future__ import annotations

import numpy as np
import shapely

from bomp_core.geometry import PolygonError, convex_polygon, signed_area, simple_polygon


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
    """Greedily merge pieces that share an edge while the union stays convex."""
    polys = [shapely.Polygon(p) for p in pieces]
    while True:
        best = None
        for i in range(len(polys)):
            for j in range(i + 1, len(polys)):
                if not _share_edge(polys[i], polys[j], tol):
                    continue
                union = polys[i].union(polys[j])
                if isinstance(union, shapely.Polygon) and _is_convex(union, tol):
                    if best is None or union.area > best[2].area:
                        best = (i, j, union)
        if best is None:
            return [_ccw(np.asarray(p.exterior.coords)[:-1]) for p in polys]
        i, j, union = best
        polys = [p for k, p in enumerate(polys) if k not in (i, j)] + [shapely.Polygon(union.exterior)]


def _share_edge(a: shapely.Polygon, b: shapely.Polygon, tol: float) -> bool:
    common = a.boundary.intersection(b.boundary)
    return common.length > tol * max(a.length, b.length)


def _ccw(points: np.ndarray) -> np.ndarray:
    return points if signed_area(points) > 0 else points[::-1]


def obstacle_pieces(points, what: str = "obstacle") -> list[np.ndarray]:
    """The convex pieces of an obstacle as a user gives it.

    A valid simple ring is decomposed (one piece when convex). A ring that crosses itself is
    accepted only when it lists the vertices of a convex polygon in some other order (the
    scenario format allows any vertex order for convex obstacles); otherwise it is rejected.
    """
    arr = np.asarray(points, dtype=float) if not isinstance(points, shapely.Polygon) else None
    if arr is not None and arr.ndim == 2 and len(arr) >= 3 and np.all(np.isfinite(arr)):
        ring = shapely.Polygon(arr)
        if not ring.is_valid:
            hull = shapely.MultiPoint(arr).convex_hull
            on_hull = isinstance(hull, shapely.Polygon) and all(
                hull.exterior.distance(shapely.Point(p)) < 1e-9 for p in arr
            )
            if on_hull:
                return [convex_polygon(arr, what)]
    return decompose(points, what)
