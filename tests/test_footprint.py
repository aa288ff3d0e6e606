"""The one footprint-against-obstacles test (`bomp_core.geometry.footprint`) against shapely/GEOS:
exact overlaps (touching included), pair order, gaps, clearance, and the sweep's step bound."""

import math

import numpy as np
import pytest
import shapely

from bomp_core.geometry import footprint as fp_module
from bomp_core.geometry.footprint import ObstacleSet, inflate_convex, sweep, sweep_times
from bomp_core.geometry.polygons import convex_polygon, footprints_at
from bomp_core.model.vehicles import BURGER, PAPER_CAR, footprint_array
from bomp_core.ocp.rollout import rollout, sample_times

BOX = np.array([[-0.5, -0.375], [1.5, -0.375], [1.5, 0.375], [-0.5, 0.375]])  # exact in binary


def _random_convex(rng: np.random.Generator, centre: np.ndarray, size: float) -> np.ndarray:
    pts = centre + rng.uniform(-size, size, (int(rng.integers(3, 9)), 2))
    return convex_polygon(np.asarray(shapely.MultiPoint(pts).convex_hull.exterior.coords)[:-1])


def _reference(footprint: np.ndarray, obstacles, poses: np.ndarray) -> np.ndarray:
    """(m, k) GEOS intersects of the placed footprint with every obstacle."""
    feet = shapely.polygons(footprints_at(footprint, poses))
    shapes = np.array([shapely.Polygon(o) for o in obstacles], dtype=object)
    return shapely.intersects(feet[:, None], shapes[None, :])


def _random_case(seed: int, n_obstacles: int = 12, n_poses: int = 2000):
    rng = np.random.default_rng(seed)
    footprint = _random_convex(rng, np.zeros(2), 1.0)
    obstacles = [_random_convex(rng, rng.uniform(-6, 6, 2), rng.uniform(0.2, 1.5)) for _ in range(n_obstacles)]
    poses = np.column_stack([rng.uniform(-7, 7, (n_poses, 2)), rng.uniform(-4, 4, n_poses)])
    return footprint, obstacles, poses


@pytest.mark.parametrize("seed", range(4))
def test_overlaps_equal_shapely_intersects_on_random_convex_shapes(seed):
    footprint, obstacles, poses = _random_case(seed)
    reference = _reference(footprint, obstacles, poses)
    assert 0 < reference.any(axis=1).sum() < len(poses)
    tested = ObstacleSet(footprint, obstacles)
    assert np.array_equal(tested.overlaps(poses), reference.any(axis=1))
    pi, oj = tested.overlap_pairs(poses)
    expected = np.nonzero(reference)  # row-major: by pose, then by obstacle
    assert np.array_equal(pi, expected[0]) and np.array_equal(oj, expected[1])
    only = np.array([7, 2, 5])
    assert np.array_equal(tested.overlaps(poses, only), reference[:, only].any(axis=1))


def test_touching_counts_as_overlap_as_in_geos():
    """Contacts built exactly in binary floating point (θ = 0, dyadic coordinates): edge on
    edge, vertex on edge, corner on corner, and the same shapes a hair apart."""
    obstacles = [
        np.array([[2.5, -1.0], [3.5, -1.0], [3.5, 1.0], [2.5, 1.0]]),  # left edge at x = 2.5
        np.array([[0.0, 2.375], [1.0, 3.0], [-1.0, 3.0]]),  # apex at y = 2.375
        np.array([[-2.5, -3.375], [-1.5, -3.375], [-1.5, -2.375], [-2.5, -2.375]]),  # corner (−1.5, −2.375)
    ]
    tested = ObstacleSet(BOX, obstacles)
    touching = np.array([[1.0, 0.0, 0.0], [0.5, 2.0, 0.0], [-1.0, -2.0, 0.0]])
    apart = touching + np.array([[-1e-9, 0.0, 0.0], [0.0, -1e-9, 0.0], [1e-9, 1e-9, 0.0]])
    poses = np.vstack([touching, apart])
    reference = _reference(BOX, obstacles, poses)
    assert reference.any(axis=1).tolist() == [True, True, True, False, False, False]
    assert np.array_equal(tested.overlaps(poses), reference.any(axis=1))
    pi, oj = tested.overlap_pairs(poses)
    assert pi.tolist() == [0, 1, 2] and oj.tolist() == [0, 1, 2]
    assert tested.first_overlap(apart) is None and tested.first_overlap(poses[::-1]) == (3, 2)
    assert np.all(tested.distances(touching).min(axis=1) == 0.0)


@pytest.mark.parametrize("offset", [0.0, 1.0e6])
def test_spatial_index_gives_the_same_pairs(monkeypatch, offset):
    footprint, obstacles, poses = _random_case(9, n_obstacles=40)
    obstacles = [o + offset for o in obstacles]
    poses = poses + np.array([offset, offset, 0.0])
    reference = _reference(footprint, obstacles, poses)
    expected = np.nonzero(reference)
    assert len(expected[0])
    for threshold in (1, 10**9):  # always the index, never the index
        monkeypatch.setattr(fp_module, "_INDEX_MIN_OBSTACLES", threshold)
        tested = ObstacleSet(footprint, obstacles)
        pi, oj = tested.overlap_pairs(poses)
        assert np.array_equal(pi, expected[0]) and np.array_equal(oj, expected[1])
        row = int(np.argmax(reference[500:].any(axis=1)))
        assert tested.first_overlap(poses[500:]) == (row, int(np.argmax(reference[500 + row])))


def test_no_obstacles():
    tested = ObstacleSet(BOX, ())
    poses = np.zeros((3, 3))
    assert not tested.overlaps(poses).any() and tested.first_overlap(poses) is None
    assert tested.distances(poses).shape == (3, 0)


def test_distances_are_geos_distances_and_within_limits_them():
    footprint, obstacles, poses = _random_case(5, n_poses=300)
    tested = ObstacleSet(footprint, obstacles)
    feet = shapely.polygons(footprints_at(footprint, poses))
    reference = shapely.distance(feet[:, None], np.array([shapely.Polygon(o) for o in obstacles])[None, :])
    assert np.array_equal(tested.distances(poses), reference)
    near = tested.distances(poses, within_m=0.5)
    assert np.array_equal(near[reference <= 0.5], reference[reference <= 0.5])
    assert np.all(np.isinf(near[reference > 0.5 + 1e-9]))
    # the bounding-disc gap is a lower bound on the true gap
    assert np.all(tested.disc_gap(poses) <= reference + 1e-9)
    centres = tested.centers(poses)
    points = shapely.distance(shapely.points(centres)[:, None], np.array([shapely.Polygon(o) for o in obstacles])[None, :])
    assert np.array_equal(tested.point_distances(centres), points)
    assert np.all(points >= reference)  # the centre lies inside the footprint


def test_inflated_footprint_contains_the_clearance_disc_sum():
    for footprint in (footprint_array(PAPER_CAR), footprint_array(BURGER), _random_convex(np.random.default_rng(2), np.zeros(2), 1.0)):
        grown = shapely.Polygon(inflate_convex(footprint, 0.1))
        assert grown.buffer(1e-9).contains(shapely.Polygon(footprint).buffer(0.1))


def _wiggle(vehicle, seed: int, t_f: float = 8.0):
    """A motion with random, bounded signals: v and ω (or v and steer) varying along the way."""
    rng = np.random.default_rng(seed)
    times = sample_times(t_f, np.linspace(0.0, 1.0, 9))
    lo, hi = vehicle.control_bounds()
    v = np.interp(times, np.linspace(0, t_f, 9), rng.uniform(lo[0], hi[0], 9))
    second = (vehicle.steer_max_rad if vehicle.is_car else vehicle.omega_max_radps) * rng.uniform(-1, 1, 9)
    return rollout(vehicle, times, np.array([3.0, -2.0, 0.4]), np.vstack([v, np.interp(times, np.linspace(0, t_f, 9), second)]))


@pytest.mark.parametrize("vehicle", [BURGER, PAPER_CAR], ids=["burger", "car"])
@pytest.mark.parametrize("step_m", [0.01, 0.05])
def test_sweep_step_bound_holds(vehicle, step_m):
    for seed in range(3):
        motion = _wiggle(vehicle, seed)
        swept = sweep(motion, footprint_array(vehicle), step_m, 0.02)
        assert swept.max_vertex_step_m <= step_m
        assert np.max(np.abs(np.diff(swept.poses[:, 2]))) <= 0.02
        assert swept.times_s[0] == 0.0 and swept.times_s[-1] == motion.t_final_s
        states, _ = motion.at(swept.times_s)
        assert np.array_equal(swept.poses, states[:3].T)


class _Spin:
    """A plain object with the `TimedPath` members: a turn in place about the origin."""

    t_final_s = 2.0
    rate_radps = 1.5

    def at(self, times):
        times = np.asarray(times, dtype=float)
        return np.vstack([np.zeros_like(times), np.zeros_like(times), self.rate_radps * times]), np.zeros((2, len(times)))

    def state_rates(self, times):
        return np.vstack([np.zeros(len(times)), np.zeros(len(times)), np.full(len(times), self.rate_radps)])


def test_sweep_of_any_timed_path():
    footprint = footprint_array(PAPER_CAR)
    radius = float(np.max(np.linalg.norm(footprint, axis=1)))
    times = sweep_times(_Spin(), radius, 0.01, 0.01)
    assert np.max(np.diff(times)) * _Spin.rate_radps * radius <= 0.01
    assert sweep(_Spin(), footprint).max_vertex_step_m <= 0.01


def test_sweep_contacts_and_clearance_match_brute_force():
    motion = _wiggle(BURGER, 4, t_f=30.0)
    swept = sweep(motion, footprint_array(BURGER))
    rng = np.random.default_rng(8)
    along = swept.poses[rng.integers(0, len(swept.poses), 6), :2]
    obstacles = [_random_convex(rng, c + rng.uniform(-0.3, 0.3, 2), 0.08) for c in along]
    tested = ObstacleSet(footprint_array(BURGER), obstacles)
    dist = tested.distances(swept.poses)
    contacts = tested.sweep_contacts(swept)
    travel = 1.1 * swept.vertex_steps_m
    bad = dist <= 0.0
    bad[:-1] |= dist[:-1] + dist[1:] <= travel[:, None]
    assert np.array_equal(contacts.samples, np.nonzero(bad)[0]) and np.array_equal(contacts.obstacles, np.nonzero(bad)[1])
    assert np.array_equal(contacts.overlap, (dist <= 0.0)[bad])
    assert contacts.overlap.any()  # the obstacles sit on the path
    hits = np.zeros(len(swept.poses), dtype=bool)
    hits[contacts.samples[contacts.overlap]] = True
    assert np.array_equal(hits, tested.overlaps(swept.poses))  # SAT and GEOS agree on the samples
    free = ObstacleSet(footprint_array(BURGER), [o + np.array([0.0, 3.0]) for o in obstacles])
    assert free.min_clearance(swept) == pytest.approx(float(free.distances(swept.poses).min()), abs=0.0)
    assert not len(free.sweep_contacts(swept).samples)
    assert math.isinf(ObstacleSet(footprint_array(BURGER), ()).min_clearance(swept))


@pytest.mark.parametrize("seed", range(3))
def test_sweep_contacts_of_coarse_sweeps_match_all_pair_distances(seed):
    """Far-apart samples make the reach large, so that most pairs pass the cheap bound and the
    GEOS distances decide."""
    footprint, obstacles, poses = _random_case(seed, n_poses=400)
    poses = poses[np.argsort(poses[:, 0])]
    swept = fp_module.Sweep(np.arange(len(poses), dtype=float), poses, footprints_at(footprint, poses))
    tested = ObstacleSet(footprint, obstacles)
    dist = tested.distances(poses)
    travel = 1.1 * swept.vertex_steps_m
    bad = dist <= 0.0
    bad[:-1] |= dist[:-1] + dist[1:] <= travel[:, None]
    contacts = tested.sweep_contacts(swept)
    assert 0 < len(contacts.samples) < bad.size
    assert np.array_equal(contacts.samples, np.nonzero(bad)[0]) and np.array_equal(contacts.obstacles, np.nonzero(bad)[1])
    assert np.array_equal(contacts.overlap, (dist <= 0.0)[bad])
    assert tested.min_clearance(swept) == pytest.approx(float(dist.min()), abs=0.0)
