"""The peer collision formulations, each on the shared OCP: area criterion (AC), OBCA duals and
three-disc covers.

Every formulation constrains a given set of (constraint point, obstacle) pairs, so the same code
serves the full problem (all pairs) and MJAC's active-constraint subset. Each declares its
symbols with `declare(builder, poses, geom, n_vertices, pairs)` and fills parameters, bounds and
seeds per solve with `fill(call, problem, geom, pairs, seed_poses)`, the shape of
`bomp_core.collision.makkt.MakktJ2`.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import shapely
from scipy.optimize import nnls

from bomp_core.collision.makkt import obstacle_in_vehicle_frame
from bomp_core.geometry.polygons import halfplanes, rotation, signed_area
from bomp_core.ocp.nlp import NlpBuilder, NlpCall
from bomp_core.model.problem import PlanningProblem
from bomp_core.model.vehicles import VehicleModel, footprint_array, footprint_center

Pairs = tuple[tuple[int, int], ...]  # (constraint point index, obstacle index)

AC_RATIO = 1.025  # the paper's eq. for AC: triangle areas over polygon area ≥ 1.025
# Areas enter through |cross| / 2, which has a kink where a point lies on an edge's line; IPOPT
# needs C², so |c| becomes sqrt(c² + (κ S)²) with κ small against the 2.5 % of the criterion.
AC_SMOOTHING = 1e-4


@dataclass(frozen=True)
class VehicleGeometry:
    """The footprint in the two frames the formulations use."""

    footprint_b: np.ndarray  # body frame (origin at the rear axle / wheel axle), CCW (n, 2)
    center_b: np.ndarray  # footprint centroid in the body frame: origin of the J2 frame
    footprint_c: np.ndarray  # footprint in the J2 frame

    @staticmethod
    def of(vehicle: VehicleModel) -> VehicleGeometry:
        foot = footprint_array(vehicle)
        center = footprint_center(vehicle)
        return VehicleGeometry(foot, center, foot - center)


def metric_margin_m(problem: PlanningProblem) -> float:
    """BOMP's margin δ (an MJ value) in metres: MJ ≥ δ keeps every obstacle outside the footprint
    scaled by 1/(1 − δ) about its centre, i.e. at least h_min δ / (1 − δ) away, h_min the
    distance from the centre to the nearest footprint edge. That is the clearance BOMP
    guarantees on every side, so peers held to it are never held to more than BOMP."""
    _, offsets = halfplanes(VehicleGeometry.of(problem.vehicle).footprint_c)
    delta = problem.safety_margin
    return float(np.min(offsets) * delta / (1.0 - delta))


def pairs_by_obstacle(pairs: Pairs, n_obstacles: int) -> list[list[int]]:
    """The constraint point indices of each obstacle, in the order the blocks use."""
    out: list[list[int]] = [[] for _ in range(n_obstacles)]
    for k, j in pairs:
        out[j].append(k)
    return out


# --------------------------------------------------------------------------- area criterion
def triangle_fan_ratio(points: ca.SX, polygon: ca.SX, area: float | ca.SX) -> ca.SX:
    """Σ_k S(p, v_k, v_k+1) / S_polygon for each column p of points (2 × m); polygon is 2 × n.

    Exactly 1 for a point inside the polygon (the triangles tile it), > 1 outside.
    """
    n = polygon.shape[1]
    eps = AC_SMOOTHING * area
    rows = []
    for i in range(points.shape[1]):
        total = 0
        for k in range(n):
            d1 = polygon[:, k] - points[:, i]
            d2 = polygon[:, (k + 1) % n] - points[:, i]
            cross = d1[0] * d2[1] - d1[1] * d2[0]
            total += 0.5 * ca.sqrt(cross**2 + eps**2)
        rows.append(total / area)
    return ca.vertcat(*rows)


@dataclass(frozen=True)
class AreaCriterion:
    """AC (the paper's eq. for AC, after Li and Shao): every vehicle corner outside each obstacle
    and every obstacle corner outside the vehicle, each as an area ratio ≥ 1.025, in the J2
    frame (areas are invariant under the rigid change of frame)."""

    name: str = "ac"

    def declare(self, builder: NlpBuilder, poses: ca.SX, geom: VehicleGeometry, n_vertices: tuple[int, ...], pairs: Pairs) -> None:
        foot = ca.DM(geom.footprint_c.T)
        area_a = float(signed_area(geom.footprint_c))
        for j, points in enumerate(pairs_by_obstacle(pairs, len(n_vertices))):
            if not points:
                continue
            obs = builder.par(f"obs{j}", n_vertices[j], 2)
            x, y = obs[:, 0], obs[:, 1]
            area_b = 0.5 * ca.sum1(x * ca.vertcat(y[1:], y[0]) - ca.vertcat(x[1:], x[0]) * y)
            veh, other = [], []
            for k in points:
                b_k = obstacle_in_vehicle_frame(poses[:, k], obs, geom.center_b)
                veh.append(triangle_fan_ratio(foot, b_k, area_b))
                other.append(triangle_fan_ratio(b_k, foot, area_a))
            builder.con(f"ac_veh{j}", ca.horzcat(*veh))
            builder.con(f"ac_obs{j}", ca.horzcat(*other))

    def fill(self, call: NlpCall, problem: PlanningProblem, geom: VehicleGeometry, pairs: Pairs, seed_poses: np.ndarray) -> None:
        for j in range(len(problem.obstacles)):
            if f"ac_veh{j}" in call.nlp.con_blocks:
                call.set_con_bounds(f"ac_veh{j}", AC_RATIO, np.inf)
                call.set_con_bounds(f"ac_obs{j}", AC_RATIO, np.inf)


# --------------------------------------------------------------------------- OBCA
def obca_terms(pose: ca.SX, a_mat: ca.SX, b_vec: ca.SX, g_mat: np.ndarray, g_vec: np.ndarray, lam: ca.SX, mu: ca.SX):
    """(A t − b)ᵀλ − gᵀμ, Gᵀμ + R(θ)ᵀAᵀλ and ‖Aᵀλ‖² for one pose: the OBCA certificate.

    Works on casadi symbols and numpy arrays alike (only products and cos/sin of θ)."""
    c, s = ca.cos(pose[2]), ca.sin(pose[2])
    w = ca.mtimes(a_mat.T, lam)  # Aᵀλ, the separating direction in the world frame
    rot_t_w = ca.vertcat(c * w[0] + s * w[1], -s * w[0] + c * w[1])
    value = ca.dot(ca.mtimes(a_mat, pose[:2]) - b_vec, lam) - ca.dot(ca.DM(g_vec), mu)
    return value, ca.mtimes(ca.DM(g_mat.T), mu) + rot_t_w, ca.sumsqr(w)


@dataclass(frozen=True)
class Obca:
    """OBCA (Zhang, Liniger, Borrelli): for obstacle {p : A p ≤ b} and footprint {q : G q ≤ g} in
    the body frame, duals λ, μ ≥ 0 with (A t(x) − b)ᵀλ − gᵀμ ≥ d_min, Gᵀμ + R(θ)ᵀAᵀλ = 0 and
    ‖Aᵀλ‖² ≤ 1, which certify a Euclidean distance ≥ d_min between the two sets."""

    name: str = "obca"

    def declare(self, builder: NlpBuilder, poses: ca.SX, geom: VehicleGeometry, n_vertices: tuple[int, ...], pairs: Pairs) -> None:
        g_mat, g_vec = halfplanes(geom.footprint_b)
        for j, points in enumerate(pairs_by_obstacle(pairs, len(n_vertices))):
            if not points:
                continue
            a_mat = builder.par(f"ob_A{j}", n_vertices[j], 2)
            b_vec = builder.par(f"ob_b{j}", n_vertices[j], 1)
            lam = builder.var(f"ob_lam{j}", n_vertices[j], len(points))
            mu = builder.var(f"ob_mu{j}", len(g_vec), len(points))
            dist, eq, norm = [], [], []
            for c, k in enumerate(points):
                d, e, n = obca_terms(poses[:, k], a_mat, b_vec, g_mat, g_vec, lam[:, c], mu[:, c])
                dist.append(d)
                eq.append(e)
                norm.append(n)
            builder.con(f"ob_dist{j}", ca.horzcat(*dist))
            builder.con(f"ob_eq{j}", ca.horzcat(*eq))
            builder.con(f"ob_norm{j}", ca.horzcat(*norm))

    def fill(self, call: NlpCall, problem: PlanningProblem, geom: VehicleGeometry, pairs: Pairs, seed_poses: np.ndarray) -> None:
        d_min = metric_margin_m(problem)
        by_obs = pairs_by_obstacle(pairs, len(problem.obstacles))
        for j, obs in enumerate(problem.obstacles):
            if not by_obs[j]:
                continue
            a_mat, b_vec = halfplanes(obs)
            call.set_par(f"ob_A{j}", a_mat)
            call.set_par(f"ob_b{j}", b_vec[:, None])
            call.set_var_bounds(f"ob_lam{j}", 0.0, np.inf)
            call.set_var_bounds(f"ob_mu{j}", 0.0, np.inf)
            call.set_con_bounds(f"ob_dist{j}", d_min, np.inf)
            call.set_con_bounds(f"ob_eq{j}", 0.0, 0.0)
            call.set_con_bounds(f"ob_norm{j}", -np.inf, 1.0)
            seeds = [obca_dual_seed(seed_poses[:, k], geom.footprint_b, obs) for k in by_obs[j]]
            call.set_x0(f"ob_lam{j}", np.stack([s[0] for s in seeds], axis=1))
            call.set_x0(f"ob_mu{j}", np.stack([s[1] for s in seeds], axis=1))


def obca_dual_seed(pose: np.ndarray, footprint_b: np.ndarray, obstacle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """λ, μ ≥ 0 with Aᵀλ = w and Gᵀμ = −R(θ)ᵀw for the unit direction w from the obstacle to
    the footprint: at a separated pose the optimal duals (the certificate equals the distance),
    elsewhere a consistent start pointing the right way. The OBCA seed, as BOMP seeds its
    MAKKT duals with the exact LP solution at the guessed poses."""
    foot_w = footprint_b @ rotation(pose[2]).T + pose[:2]
    fp, op = shapely.Polygon(foot_w), shapely.Polygon(obstacle)
    if fp.distance(op) > 1e-9:
        line = np.asarray(shapely.shortest_line(op, fp).coords)  # obstacle point → footprint point
        w = line[1] - line[0]
    else:
        w = np.mean(foot_w, axis=0) - np.mean(obstacle, axis=0)
    w = w / max(np.linalg.norm(w), 1e-12)
    a_mat, _ = halfplanes(obstacle)
    g_mat, _ = halfplanes(footprint_b)
    lam, _ = nnls(a_mat.T, w)
    mu, _ = nnls(g_mat.T, -rotation(pose[2]).T @ (a_mat.T @ lam))
    return lam, mu


# --------------------------------------------------------------------------- circles
def disc_cover(polygon: np.ndarray, n_discs: int = 3) -> np.ndarray:
    """n_discs discs (rows x, y, r) whose union covers the convex polygon: the polygon is cut
    into equal slabs across the long side of its minimum rotated rectangle and each piece gets
    its minimum bounding circle. For the paper's car this is three discs of radius 1.25 m, the
    paper's "three overlapping circles of radius 1.3 m"."""
    poly = shapely.Polygon(polygon)
    rect = np.asarray(shapely.minimum_rotated_rectangle(poly).exterior.coords)[:4]
    e1, e2 = rect[1] - rect[0], rect[3] - rect[0]
    long_e, short_e = (e1, e2) if np.linalg.norm(e1) >= np.linalg.norm(e2) else (e2, e1)
    discs = []
    for i in range(n_discs):
        lo, hi = rect[0] + long_e * (i / n_discs), rect[0] + long_e * ((i + 1) / n_discs)
        slab = shapely.Polygon([lo, hi, hi + short_e, lo + short_e]).buffer(1e-9)
        piece = poly.intersection(slab)
        circle = shapely.minimum_bounding_circle(piece)
        center = circle.centroid
        radius = shapely.minimum_bounding_radius(piece)
        discs.append((center.x, center.y, radius))
    return np.array(discs)


@dataclass(frozen=True)
class Circles:
    """The vehicle and every obstacle covered by three discs each (the paper's polygon vs
    circle section): ‖c_i(x) − o_k‖ − r_i − ρ_k ≥ d_min for all nine disc pairs, written
    squared to stay smooth."""

    name: str = "circles"
    n_discs: int = 3

    def declare(self, builder: NlpBuilder, poses: ca.SX, geom: VehicleGeometry, n_vertices: tuple[int, ...], pairs: Pairs) -> None:
        veh = disc_cover(geom.footprint_b, self.n_discs)
        for j, points in enumerate(pairs_by_obstacle(pairs, len(n_vertices))):
            if not points:
                continue
            discs = builder.par(f"ci_o{j}", 3, self.n_discs)  # columns (x, y, ρ), world frame
            gap = builder.par(f"ci_gap{j}", self.n_discs, self.n_discs)  # (r_i + ρ_k + d_min)²
            cols = []
            for k in points:
                c, s = ca.cos(poses[2, k]), ca.sin(poses[2, k])
                rows = []
                for i in range(self.n_discs):
                    cx = poses[0, k] + c * veh[i, 0] - s * veh[i, 1]
                    cy = poses[1, k] + s * veh[i, 0] + c * veh[i, 1]
                    for m in range(self.n_discs):
                        rows.append((cx - discs[0, m]) ** 2 + (cy - discs[1, m]) ** 2 - gap[i, m])
                cols.append(ca.vertcat(*rows))
            builder.con(f"ci_d{j}", ca.horzcat(*cols))

    def fill(self, call: NlpCall, problem: PlanningProblem, geom: VehicleGeometry, pairs: Pairs, seed_poses: np.ndarray) -> None:
        d_min = metric_margin_m(problem)
        veh = disc_cover(geom.footprint_b, self.n_discs)
        for j, obs in enumerate(problem.obstacles):
            if f"ci_d{j}" not in call.nlp.con_blocks:
                continue
            discs = disc_cover(obs, self.n_discs)
            call.set_par(f"ci_o{j}", discs.T)
            call.set_par(f"ci_gap{j}", (veh[:, 2][:, None] + discs[:, 2][None, :] + d_min) ** 2)
            call.set_con_bounds(f"ci_d{j}", 0.0, np.inf)
