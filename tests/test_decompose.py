"""Convex decomposition: pieces are convex and their union is exactly the polygon."""

import numpy as np
import pytest
import shapely

from bomp_core.geometry.decompose import decompose
from bomp_core.geometry.polygons import PolygonError, is_convex_ccw, signed_area

L_SHAPE = [(0, 0), (3, 0), (3, 1), (1, 1), (1, 3), (0, 3)]
U_SHAPE = [(0, 0), (3, 0), (3, 3), (2, 3), (2, 1), (1, 1), (1, 3), (0, 3)]


def _check(poly: shapely.Polygon, pieces):
    for p in pieces:
        assert signed_area(p) > 0 and is_convex_ccw(p)
    union = shapely.union_all([shapely.Polygon(p) for p in pieces])
    assert union.symmetric_difference(poly).area < 1e-9 * poly.area
    assert sum(shapely.Polygon(p).area for p in pieces) == pytest.approx(poly.area, rel=1e-9)  # no overlap


@pytest.mark.parametrize("shape, max_pieces", [(L_SHAPE, 2), (U_SHAPE, 3)])
def test_l_and_u_walls(shape, max_pieces):
    pieces = decompose(shape)
    _check(shapely.Polygon(shape), pieces)
    assert len(pieces) <= max_pieces


def test_convex_input_is_one_piece_any_order():
    square = [(1, 1), (0, 1), (0, 0), (1, 0)]  # clockwise
    pieces = decompose(square)
    assert len(pieces) == 1 and signed_area(pieces[0]) == pytest.approx(1.0)


def test_random_star_polygons():
    rng = np.random.default_rng(5)
    for _ in range(30):
        n = int(rng.integers(5, 14))
        ang = np.sort(rng.uniform(0, 2 * np.pi, n))
        rad = rng.uniform(0.3, 1.0, n)
        pts = np.column_stack([rad * np.cos(ang), rad * np.sin(ang)])
        poly = shapely.Polygon(pts)
        if not poly.is_valid:
            continue
        pieces = decompose(pts)
        _check(poly, pieces)
        assert len(pieces) <= n - 2  # never more than a triangulation


def test_polygon_with_hole():
    ring = shapely.Polygon([(0, 0), (4, 0), (4, 4), (0, 4)], [[(1, 1), (3, 1), (3, 3), (1, 3)]])
    pieces = decompose(ring)
    _check(ring, pieces)


def test_self_intersecting_is_rejected():
    with pytest.raises(PolygonError, match="self-intersecting"):
        decompose([(0, 0), (2, 2), (2, 0), (0, 2)])
    with pytest.raises(PolygonError, match="at least 3"):
        decompose([(0, 0), (1, 1)])
