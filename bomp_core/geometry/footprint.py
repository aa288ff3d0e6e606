"""The footprint-against-obstacles test, the one every collision check of the project uses.

`ObstacleSet(footprint, obstacles)` prepares convex obstacles once for tests of one convex
footprint (body frame) placed at many poses (x, y, θ):

- `overlaps` / `overlap_pairs` / `first_overlap`: exact separating-axis tests, vectorized over
  poses and obstacles; touching counts as an overlap (as GEOS `intersects` does);
- `distances`, `min_clearance`, `point_distances`: exact footprint (or point) to obstacle gaps
  (GEOS); `signed_distances`: the gap, or minus the penetration depth on overlap;
- `sweep_contacts`: where a densely sampled motion (`Sweep`) is not proved clear.

`sweep(path, footprint)` samples any timed path (`TimedPath`: a collocated `Trajectory` or an
integrated `Motion`) so finely that no footprint vertex moves more than a step between samples.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple, Protocol

import numpy as np
import shapely

from bomp_core.geometry.polygons import footprints_at, halfplanes, polygon_array

# From this many obstacles on, candidate pose–obstacle pairs come from a spatial index instead of
# a test of every pair: a map brings hundreds of pieces, and a sweep thousands of poses.
_INDEX_MIN_OBSTACLES = 32


class TimedPath(Protocol):
    """What a sweep needs of a path: its duration, its states at times and their rates."""

    @property
    def t_final_s(self) -> float: ...

    def at(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def state_rates(self, times: np.ndarray) -> np.ndarray: ...


# ---------------------------------------------------------------------------- sweeps
def sweep_times(path: TimedPath, radius_m: float, max_step_m: float, max_heading_step_rad: float) -> np.ndarray:
    """Uniform times fine enough that vertex travel ≤ max_step_m and heading steps ≤ the bound
    (radius_m: the largest distance from the body origin to a footprint vertex).

    The rate bound comes from the state rates on a pilot grid, with a 25 % allowance for the
    motion between pilot samples; `Sweep.max_vertex_step_m` measures the result.
    """
    pilot = np.linspace(0.0, path.t_final_s, 400)
    rates = path.state_rates(pilot)
    speed = np.hypot(rates[0], rates[1])
    turn = np.abs(rates[2])
    need = max(np.max(speed + radius_m * turn) / max_step_m, np.max(turn) / max_heading_step_rad)
    n = int(np.ceil(1.25 * need * path.t_final_s)) + 2
    return np.linspace(0.0, path.t_final_s, max(n, 50))


@dataclass(frozen=True)
class Sweep:
    """A footprint sampled along a path: times (m,), poses (m, 3), world vertices (m, n, 2)."""

    times_s: np.ndarray
    poses: np.ndarray
    vertices: np.ndarray

    @property
    def vertex_steps_m(self) -> np.ndarray:
        """(m − 1,) largest straight-line vertex travel between consecutive samples."""
        if len(self.vertices) < 2:
            return np.zeros(0)
        return np.max(np.linalg.norm(np.diff(self.vertices, axis=0), axis=2), axis=1)

    @property
    def max_vertex_step_m(self) -> float:
        steps = self.vertex_steps_m
        return float(np.max(steps)) if len(steps) else 0.0


def sweep(path: TimedPath, footprint: np.ndarray, max_step_m: float = 0.01,
          max_heading_step_rad: float = 0.01) -> Sweep:
    """The footprint (body frame, (n, 2)) along path at `sweep_times`."""
    radius = float(np.max(np.linalg.norm(footprint, axis=1)))
    times = sweep_times(path, radius, max_step_m, max_heading_step_rad)
    states, _ = path.at(times)
    poses = np.ascontiguousarray(states[:3].T)
    return Sweep(times, poses, footprints_at(footprint, poses))


class Contacts(NamedTuple):
    """Sample–obstacle pairs of a sweep that are not proved clear, in time order; overlap: the
    footprint overlaps the obstacle at that sample (else it only comes too close to prove the
    motion to the next sample free)."""

    samples: np.ndarray
    obstacles: np.ndarray
    overlap: np.ndarray


# ---------------------------------------------------------------------------- convex helpers
def inflate_convex(ccw: np.ndarray, clearance_m: float) -> np.ndarray:
    """Every edge pushed out by clearance_m (mitred corners), which contains the clearance disc sum."""
    n, h = halfplanes(ccw)
    h = h + clearance_m
    n2, h2 = np.roll(n, 1, axis=0), np.roll(h, 1, axis=0)  # edge k−1 meets edge k at vertex k
    det = n2[:, 0] * n[:, 1] - n2[:, 1] * n[:, 0]
    x = (h2 * n[:, 1] - h * n2[:, 1]) / det
    y = (n2[:, 0] * h - n[:, 0] * h2) / det
    return np.stack([x, y], axis=1)


def _padded(polys: Sequence[np.ndarray]) -> np.ndarray:
    """(k, n_max, 2): shorter polygons repeat their last vertex, which changes no projection."""
    n_max = max(len(p) for p in polys)
    return np.stack([np.vstack([p, np.repeat(p[-1:], n_max - len(p), axis=0)]) for p in polys])


def _edge_normals(verts: np.ndarray) -> np.ndarray:
    """Unit normals of the edges of (…, n, 2) polygons; zero for the zero-length padding edges."""
    e = np.roll(verts, -1, axis=-2) - verts
    n = np.stack([e[..., 1], -e[..., 0]], axis=-1)
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    return np.divide(n, norm, out=np.zeros_like(n), where=norm > 1e-12)


# ---------------------------------------------------------------------------- the obstacle set
class ObstacleSet:
    """Convex obstacles (world frame, CCW) prepared once for one convex footprint (body frame).

    Two convex polygons are disjoint iff their projections on some edge normal of either are
    disjoint. A pose–obstacle pair is skipped when the footprint's bounding disc lies wholly
    outside one of the obstacle's half-planes, a cheap sufficient test (`disc_gap`); with many
    obstacles, only the pairs whose bounding boxes meet (a spatial index) are tried at all.
    """

    def __init__(self, footprint: np.ndarray, obstacles: Sequence[np.ndarray]) -> None:
        self.footprint = np.asarray(footprint, dtype=float)
        self.obstacles = tuple(obstacles)
        self.body_normals = _edge_normals(self.footprint)
        self.center_b = self.footprint.mean(axis=0)
        self.radius = float(np.max(np.linalg.norm(self.footprint - self.center_b, axis=1)))
        body = self.footprint @ self.body_normals.T  # (na vertices, na normals)
        self.body_min, self.body_max = body.min(axis=0), body.max(axis=0)
        if self.obstacles:
            self._prepare_obstacles()

    def _prepare_obstacles(self) -> None:
        self.padded = _padded(self.obstacles)
        self.obstacle_normals = _edge_normals(self.padded)
        # Half-planes of the real edges; a padding edge (zero length, zero normal) takes the
        # closing edge's, the last one, so that the max over edges is exact.
        real = np.any(self.obstacle_normals != 0.0, axis=2, keepdims=True)
        self.plane_n = np.where(real, self.obstacle_normals, self.obstacle_normals[:, -1:])
        self.plane_h = np.sum(self.plane_n * np.where(real, self.padded, self.padded[:, -1:]), axis=2)
        proj = np.einsum("ked,kjd->kej", self.obstacle_normals, self.padded)
        self.plane_min, self.plane_max = proj.min(axis=2), proj.max(axis=2)  # (k, E), 0 for padding

    @cached_property
    def shapes(self) -> np.ndarray:
        """The obstacles as shapely polygons (GEOS gaps and the spatial index)."""
        return polygon_array(self.obstacles)

    @cached_property
    def _index(self) -> shapely.STRtree:
        return shapely.STRtree(self.shapes)

    @property
    def n_obstacles(self) -> int:
        return len(self.obstacles)

    def place(self, poses: np.ndarray) -> np.ndarray:
        """(m, 3) poses → (m, n, 2) world footprint vertices."""
        return footprints_at(self.footprint, poses)

    def centers(self, poses: np.ndarray) -> np.ndarray:
        """(m, 2) world positions of the footprint's vertex mean (the bounding disc's centre)."""
        c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
        cb = self.center_b
        return np.stack([poses[:, 0] + c * cb[0] - s * cb[1], poses[:, 1] + s * cb[0] + c * cb[1]], axis=1)

    def disc_gap(self, poses: np.ndarray, only: np.ndarray | None = None) -> np.ndarray:
        """(m, k) lower bounds on the gap between each pose's bounding disc and each obstacle (or
        each obstacle of the index array `only`): positive means certainly disjoint, by at least
        that much."""
        n, h = (self.plane_n, self.plane_h) if only is None else (self.plane_n[only], self.plane_h[only])
        c = self.centers(poses)
        sep = c[:, 0, None, None] * n[None, :, :, 0] + c[:, 1, None, None] * n[None, :, :, 1] - h[None]
        return sep.max(axis=2) - self.radius

    # ------------------------------------------------------------------ exact overlap (SAT)
    def overlaps(self, poses: np.ndarray, only: np.ndarray | None = None) -> np.ndarray:
        """(m, 3) poses → (m,) bool: the footprint overlaps or touches an obstacle; only: the
        indices of the obstacles that can be hit at all (None: every obstacle)."""
        hit = np.zeros(len(poses), dtype=bool)
        hit[self.overlap_pairs(poses, only)[0]] = True
        return hit

    def overlap_pairs(self, poses: np.ndarray, only: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(pose indices, obstacle indices) of every overlapping pair, ordered by pose, then by
        obstacle (by position in `only` when given)."""
        if not self.obstacles or not len(poses) or (only is not None and not len(only)):
            empty = np.zeros(0, dtype=int)
            return empty, empty
        if only is None and self.n_obstacles >= _INDEX_MIN_OBSTACLES:
            pi, oj = self._indexed_candidates(poses)
        else:
            pi, oj = np.nonzero(self.disc_gap(poses, only) <= 0.0)
            if only is not None:
                oj = only[oj]
        return self._separating_axes(poses, pi, oj)

    def first_overlap(self, poses: np.ndarray) -> tuple[int, int] | None:
        """(pose index, obstacle index) of the earliest pose that overlaps an obstacle, with the
        lowest such obstacle; None when every pose is free."""
        pi, oj = self.overlap_pairs(poses)
        return (int(pi[0]), int(oj[0])) if len(pi) else None

    def _indexed_candidates(self, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The pairs whose bounding boxes meet (the disc's box, padded for round-off far from the
        origin) and that pass the disc test, by pose, then obstacle."""
        centers = self.centers(poses)
        pad = self.radius + 1e-9 * np.maximum(1.0, np.abs(centers).max(axis=1))
        boxes = shapely.box(centers[:, 0] - pad, centers[:, 1] - pad, centers[:, 0] + pad, centers[:, 1] + pad)
        pi, oj = self._index.query(boxes)
        order = np.lexsort((oj, pi))
        pi, oj = pi[order], oj[order]
        sep = np.einsum("pd,ped->pe", centers[pi], self.plane_n[oj]) - self.plane_h[oj]
        near = sep.max(axis=1) - self.radius <= 0.0
        return pi[near], oj[near]

    def _separating_axes(self, poses: np.ndarray, pi: np.ndarray, oj: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The pairs (pose pi[i], obstacle oj[i]) that no edge normal of either polygon separates."""
        if not len(pi):
            return pi, oj
        pp = poses[pi]
        c, s = np.cos(pp[:, 2])[:, None], np.sin(pp[:, 2])[:, None]
        fx, fy = self.footprint[:, 0], self.footprint[:, 1]
        # Work in the body frame, where the footprint is constant: its projections on any axis are
        # a product with the fixed vertices, and obstacle intervals on their own normals are
        # constants shifted by the pose.
        on = self.obstacle_normals[oj]  # (p, E, 2) world
        onx, ony = on[..., 0], on[..., 1]
        bx, by = c * onx + s * ony, c * ony - s * onx  # the normals in the body frame
        fp = bx[..., None] * fx + by[..., None] * fy  # (p, E, na): footprint on obstacle normals, minus n·t
        shift = onx * pp[:, 0, None] + ony * pp[:, 1, None]
        lo, hi = fp.min(axis=2) + shift, fp.max(axis=2) + shift
        sep_o = ((lo > self.plane_max[oj]) | (hi < self.plane_min[oj])).any(axis=1)
        todo = np.flatnonzero(~sep_o)
        if not len(todo):
            return pi[todo], oj[todo]
        ob = self.padded[oj[todo]]  # (q, nb, 2) world
        rx, ry = ob[..., 0] - pp[todo, 0, None], ob[..., 1] - pp[todo, 1, None]
        ct, st = c[todo], s[todo]
        ox, oy = ct * rx + st * ry, ct * ry - st * rx  # (q, nb) body frame
        nb = self.body_normals
        op = ox[..., None] * nb[:, 0] + oy[..., None] * nb[:, 1]  # (q, nb, na): obstacle on footprint normals
        sep_f = ((op.min(axis=1) > self.body_max[None]) | (op.max(axis=1) < self.body_min[None])).any(axis=1)
        keep = todo[~sep_f]
        return pi[keep], oj[keep]

    def signed_distances(self, poses: np.ndarray, obstacle: int) -> np.ndarray:
        """(m,) signed gap from the footprint at each pose to one obstacle: the distance when
        apart, minus the penetration depth when they overlap. For two convex polygons the depth
        is the smallest overlap of their projections on the edge normals of either (the length
        of the shortest translation that separates them)."""
        feet = self.place(poses)
        gap = shapely.distance(shapely.polygons(feet), self.shapes[obstacle])
        inside = np.flatnonzero(gap <= 0.0)
        if len(inside):
            obstacle_v = np.asarray(self.obstacles[obstacle], dtype=float)
            c, s = np.cos(poses[inside, 2])[:, None], np.sin(poses[inside, 2])[:, None]
            nb = self.body_normals
            body = np.stack([c * nb[:, 0] - s * nb[:, 1], s * nb[:, 0] + c * nb[:, 1]], axis=2)  # (q, na, 2)
            axes = np.concatenate([body, np.broadcast_to(_edge_normals(obstacle_v), (len(inside), len(obstacle_v), 2))],
                                  axis=1)
            pf = np.einsum("qad,qvd->qav", axes, feet[inside])
            po = np.einsum("qad,vd->qav", axes, obstacle_v)
            overlap = np.minimum(pf.max(axis=2), po.max(axis=2)) - np.maximum(pf.min(axis=2), po.min(axis=2))
            gap[inside] = -overlap.min(axis=1)
        return gap

    # ------------------------------------------------------------------ exact gaps (GEOS)
    def distances(self, poses: np.ndarray, within_m: float = math.inf) -> np.ndarray:
        """(m, k) distance from the footprint at each pose to each obstacle (0 on overlap);
        with within_m, pairs farther apart than that are inf (and cost nothing)."""
        if math.isinf(within_m) and self.obstacles:
            return shapely.distance(shapely.polygons(self.place(poses))[:, None], self.shapes[None, :])
        return self._near_distances(self.place(poses), within_m)

    def point_distances(self, points: np.ndarray) -> np.ndarray:
        """(m, k) distance from each of (m, 2) points (a body point already placed, e.g. the
        footprint centre) to each obstacle."""
        return shapely.distance(shapely.points(points)[:, None], self.shapes[None, :])

    def inside(self, points: np.ndarray) -> np.ndarray:
        """(m,) bool: each of (m, 2) points lies in (or on) some obstacle."""
        hit = np.zeros(len(points), dtype=bool)
        if self.obstacles:
            hit[self._index.query(shapely.points(points), predicate="intersects")[0]] = True
        return hit

    def sweep_contacts(self, path: Sweep) -> Contacts:
        """Samples in contact, judged over the whole motion to the next sample.

        A body point moves at most m_i (the largest vertex travel, footprint convex) from sample i
        to i + 1, so at any time in between it lies within a of its place at sample i and within
        m_i − a of its place at i + 1. If it were inside an obstacle then, the distances d_i and
        d_(i+1) from the two sampled footprints to that obstacle would sum to at most m_i. Hence
        d_i + d_(i+1) > m_i proves the interval free; otherwise sample i counts as a contact. The
        chord stands for the vertex arc with a 10 % allowance (sweeps take arcs ≤ 1 cm long).
        """
        if not self.obstacles:
            empty = np.zeros(0, dtype=int)
            return Contacts(empty, empty, np.zeros(0, dtype=bool))
        travel = 1.1 * path.vertex_steps_m
        reach = float(np.max(travel)) if len(travel) else 0.0
        dist = self._near_distances(path.vertices, reach)  # only the near pairs can fail
        bad = np.zeros(dist.shape, dtype=bool)
        bad[:-1] = dist[:-1] + dist[1:] <= travel[:, None]
        overlap = dist <= 0.0
        bad |= overlap
        a, b = np.nonzero(bad)  # row-major: by sample, then obstacle
        return Contacts(a, b, overlap[a, b])

    def _plane_gaps(self, verts: np.ndarray) -> np.ndarray:
        """(m, k) lower bounds on the distance from each placed footprint (m, n, 2) to each
        obstacle. For a half-plane n·p ≤ h of an obstacle, every footprint point q has n·q ≥ the
        minimum over its vertices, so the distance is at least that minimum minus h; the largest
        such bound is taken (≤ 0 on overlap)."""
        k, e = self.plane_h.shape
        out = np.empty((len(verts), k))
        block = max(64, (1 << 20) // (k * e * verts.shape[1]))  # footprints per pass: bounded memory
        nx, ny = self.plane_n[..., 0].ravel(), self.plane_n[..., 1].ravel()
        for start in range(0, len(verts), block):
            part = verts[start : start + block]
            proj = part[:, 0, 0, None] * nx + part[:, 0, 1, None] * ny  # (m, k e), vertex by vertex
            for v in range(1, part.shape[1]):
                np.minimum(proj, part[:, v, 0, None] * nx + part[:, v, 1, None] * ny, out=proj)
            out[start : start + block] = (proj.reshape(len(part), k, e) - self.plane_h[None]).max(axis=2)
        return out

    def _near_distances(self, verts: np.ndarray, within_m: float) -> np.ndarray:
        """(m, k) exact distances of the placed footprints (m, n, 2) to the obstacles, inf for the
        pairs farther apart than within_m. GEOS polygons are built only for the pairs whose boxes,
        grown by within_m, meet (the spatial index) and that the half-plane bound of
        `_plane_gaps` does not rule out: a sweep has thousands of samples."""
        dist = np.full((len(verts), self.n_obstacles), np.inf)
        if not self.obstacles or not len(verts):
            return dist
        pad = within_m + 1e-9 * (1.0 + np.abs(verts[:, 0]).max(axis=1))  # round-off far from the origin
        lo, hi = verts.min(axis=1) - pad[:, None], verts.max(axis=1) + pad[:, None]
        i, j = self._index.query(shapely.box(lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1]))
        proj = np.einsum("pvd,ped->pev", verts[i], self.plane_n[j]).min(axis=2)  # (pairs, edges)
        near = (proj - self.plane_h[j]).max(axis=1) <= pad[i]
        i, j = i[near], j[near]
        if len(i):
            dist[i, j] = self._pair_distances(verts, i, j)
            dist[dist > within_m] = np.inf
        return dist

    def _pair_distances(self, verts: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """GEOS distances of the footprints verts[i] to the obstacles j, pair by pair."""
        rows, slot = np.unique(i, return_inverse=True)
        return shapely.distance(shapely.polygons(verts[rows])[slot], self.shapes[j])

    def min_clearance(self, path: Sweep, stride: int = 10) -> float:
        """Smallest footprint–obstacle distance over the samples, exact but without all the pairs.

        At every stride-th sample, the pair with the least `_plane_gaps` bound gives an upper bound
        on the minimum, and only the pairs whose bound is below it are computed exactly. The
        distance to an obstacle changes by at most the Hausdorff distance between two footprints,
        which for convex footprints is at most their largest vertex displacement; so these
        distances bound those of the samples around them from below, and again only the pairs
        whose bound is under the best so far are computed exactly.
        """
        if not self.obstacles:
            return math.inf
        verts = path.vertices
        coarse = np.arange(0, len(verts), stride)
        d = self._plane_gaps(verts[coarse])  # (coarse, obstacles): lower bounds, made exact where needed
        rows, first = np.arange(len(coarse)), d.argmin(axis=1)
        d[rows, first] = self._pair_distances(verts[coarse], rows, first)
        best = float(d[rows, first].min())
        i, j = np.nonzero(d < best)
        if len(i):
            d[i, j] = self._pair_distances(verts[coarse], i, j)
            best = min(best, float(d[i, j].min()))
        nearest = np.minimum(np.rint(np.arange(len(verts)) / stride).astype(int), len(coarse) - 1)
        moved = np.max(np.linalg.norm(verts - verts[coarse[nearest]], axis=2), axis=1)  # per sample
        bound = d[nearest] - moved[:, None]
        i, j = np.nonzero(bound < best)
        if len(i):
            best = min(best, float(np.min(self._pair_distances(verts, i, j))))
        return best
