"""The MJ linear program (eq. 14/15) and its closed form used by the planner."""

import numpy as np
import pytest
import shapely

from bomp_core.geometry.polygons import convex_polygon
from bomp_core.collision.j2 import mj_eval, mj_eval_many, mj_lp, to_vehicle_frame, to_vehicle_frames


def _random_convex(rng, n_max=8, scale=1.0, center=(0.0, 0.0)):
    pts = rng.normal(size=(rng.integers(3, n_max), 2)) * scale + np.asarray(center)
    ring = np.asarray(shapely.MultiPoint(pts).convex_hull.exterior.coords)[:-1]
    return convex_polygon(ring)


def _vehicle(rng):
    a = _random_convex(rng)
    return a - np.asarray(shapely.Polygon(a).centroid.coords[0])  # origin strictly inside


def test_lp_agrees_with_closed_form_and_shapely_on_random_pairs():
    rng = np.random.default_rng(7)
    overlapping = separated = 0
    for _ in range(600):
        a = _vehicle(rng)
        b = _random_convex(rng, scale=rng.uniform(0.2, 1.5), center=rng.normal(size=2) * 3)
        lp = mj_lp(a, b)
        ev = mj_eval(a, b)
        hit = shapely.Polygon(a).intersects(shapely.Polygon(b))
        assert abs(lp.value - ev.value) < 1e-7
        assert -1e-12 <= lp.value <= 1.0 + 1e-12
        if hit:
            overlapping += 1
            assert lp.value < 1e-9 and ev.value == 0.0
        else:
            separated += 1
            assert lp.value > 0.0 and ev.value > 0.0
    assert overlapping > 60 and separated > 60  # both cases really exercised


def test_zero_exactly_when_overlapping_touching_included():
    a = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    touching = a + np.array([2.0, 0.0])
    assert mj_eval(a, touching).value == pytest.approx(0.0, abs=1e-12)
    assert mj_lp(a, touching).value == pytest.approx(0.0, abs=1e-9)
    inside = 0.3 * a + np.array([0.5, 0.2])
    assert mj_eval(a, inside).value == 0.0


def test_monotone_in_separation():
    a = np.array([[-1.0, -0.5], [1.0, -0.5], [1.0, 0.5], [-1.0, 0.5]])
    b = np.array([[0.0, 0.0], [0.5, 0.0], [0.5, 0.5], [0.0, 0.5]])
    values = [mj_lp(a, b + np.array([1.2 + d, 0.1])).value for d in np.linspace(0.0, 5.0, 30)]
    assert all(v2 > v1 for v1, v2 in zip(values, values[1:]))
    # closed form of the geometric problem (13): J = 1 − 1/(gauge of the nearest point)
    assert values[0] == pytest.approx(1.0 - 1.0 / 1.2, abs=1e-9)


def test_active_points_are_nonzero_lp_weights():
    a = np.array([[-1.0, -0.5], [1.0, -0.5], [1.0, 0.5], [-1.0, 0.5]])
    # an obstacle corner in front of the vehicle's front edge (edge 1: vertices 1 -> 2)
    b = np.array([[2.0, 0.1], [3.0, -0.3], [3.0, 0.6]])
    ev = mj_eval(a, b)
    lp = mj_lp(a, b)
    assert set(ev.active_a) == {1, 2} and ev.active_b == (0,)
    assert set(np.nonzero(lp.x > 1e-9)[0]) == {1, 2}
    assert set(np.nonzero(lp.y > 1e-9)[0]) == {0}


def test_uncapped_lp_duals_satisfy_kkt():
    rng = np.random.default_rng(3)
    a = _vehicle(rng)
    b = _random_convex(rng, center=(4.0, 1.0))
    sol = mj_lp(a, b, capped=False)
    from bomp_core.collision.j2 import compact_form

    c, q, rhs = compact_form(a, b)
    p = np.concatenate([sol.x, sol.y])
    assert np.allclose(q @ p, rhs, atol=1e-9)
    assert np.allclose(c - sol.duals_bound + q.T @ sol.duals_eq, 0.0, atol=1e-8)  # c − λ + Qᵀv = 0
    assert np.all(sol.duals_bound >= -1e-12)
    assert abs(sol.duals_bound @ p) < 1e-8  # complementarity


def test_closed_form_kkt_point_matches_lp():
    from bomp_core.collision.j2 import compact_form, mj_kkt_point

    rng = np.random.default_rng(11)
    for _ in range(300):
        a = _vehicle(rng)
        b = _random_convex(rng, scale=0.5, center=rng.normal(size=2) * 4 + 3)
        lp = mj_lp(a, b, capped=False)
        kkt = mj_kkt_point(a, b)
        if lp is None:
            assert kkt is None
            continue
        p, lam, v = kkt
        c, q, rhs = compact_form(a, b)
        assert np.allclose(q @ p, rhs, atol=1e-8)
        assert 1.0 + c @ p == pytest.approx(lp.value, abs=1e-8)
        assert np.allclose(c - lam + q.T @ v, 0.0, atol=1e-7)
        assert abs(lam @ p) < 1e-8


def test_batched_evaluation_equals_one_at_a_time():
    rng = np.random.default_rng(11)
    a = _vehicle(rng)
    for nb in (3, 4, 6):
        angles = np.sort(rng.uniform(0.0, 2.0 * np.pi, (300, nb)), axis=1)
        radii = rng.uniform(0.2, 1.5, (300, 1))
        b = np.stack([radii * np.cos(angles), radii * np.sin(angles)], axis=2) + rng.normal(size=(300, 1, 2)) * 2.0
        assert mj_eval_many(a, b) == [mj_eval(a, poly) for poly in b]
    obstacle, center = _random_convex(rng), np.array([0.3, -0.1])
    poses = np.column_stack([rng.normal(size=(50, 2)) * 3.0, rng.uniform(-4.0, 4.0, 50)])
    frames = to_vehicle_frames(obstacle, poses, center)
    assert np.allclose(frames, [to_vehicle_frame(obstacle, pose, center) for pose in poses], atol=1e-12)
