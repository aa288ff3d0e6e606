"""The modified J2-function (MJ, eq. 14/15): an LP pseudo-distance between convex polygons.

With A the vehicle footprint in a frame whose origin lies inside it and B an obstacle in that
frame, MJ(A, B) = min 1 − Σ y  s.t.  A x − B y = 0, Σ x = 1, Σ y ≤ 1, x, y ≥ 0.
Geometrically (eq. 13) J = 1 − σ*, σ* the largest scale σ ≤ 1 for which σ·conv B meets conv A:
J = 0 exactly when the polygons overlap, and J grows with separation up to 1.

Two evaluations of the same optimum live here: `mj_lp`, the LP as written (HiGHS through scipy),
and `mj_eval`, a closed form for the plane that the planner uses on its hot paths. The closed
form writes σ* = 1 / min_{q ∈ conv B} g_A(q) with the gauge g_A(q) = max_k n_k·q / h_k of
A = {q : n_k·q ≤ h_k}; g_A is linear on each cone spanned by the origin and an edge of A, so the
minimum lies at a vertex of B or where an edge of B crosses a ray through a vertex of A. The
minimizer also names the active points of eq. 16 (the nonzero x*, y* of a basic LP solution).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from bomp_core.geometry.polygons import halfplanes

FloatArray = np.ndarray


@dataclass(frozen=True)
class MjLpSolution:
    value: float  # J = 1 + cᵀp at the optimum
    x: FloatArray  # weights on the vertices of A
    y: FloatArray  # weights on the vertices of B
    duals_eq: FloatArray  # v of eq. 19 for Q p = b (paper sign: c − λ + Qᵀ v = 0)
    duals_bound: FloatArray  # λ ≥ 0 for p ≥ 0


@dataclass(frozen=True)
class MjEval:
    value: float  # J ∈ [0, 1]; 0 when the polygons overlap
    scale: float  # σ* without the cap σ ≤ 1 (∞ when B contains the origin)
    active_a: tuple[int, ...]  # indices into A of the active points
    active_b: tuple[int, ...]  # indices into B


def compact_form(a_pts: FloatArray, b_pts: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """c, Q, b of eq. 15 for vertex arrays (n1, 2) and (n2, 2): p = [x; y], Q p = b."""
    n1, n2 = len(a_pts), len(b_pts)
    c = np.concatenate([np.zeros(n1), -np.ones(n2)])
    q = np.zeros((3, n1 + n2))
    q[:2, :n1] = a_pts.T
    q[:2, n1:] = -b_pts.T
    q[2, :n1] = 1.0
    return c, q, np.array([0.0, 0.0, 1.0])


def mj_lp(a_pts: FloatArray, b_pts: FloatArray, capped: bool = True) -> MjLpSolution | None:
    """Solve the MJ LP with HiGHS. capped=False drops Σ y ≤ 1 (the constraint the MAKKT stage
    omits as inactive); it returns None when that LP is unbounded (B contains the origin)."""
    from scipy.optimize import linprog  # here, not at import: scipy.optimize costs ~0.6 s and only this LP needs it

    c, q, b = compact_form(a_pts, b_pts)
    n1, n2 = len(a_pts), len(b_pts)
    a_ub = np.concatenate([np.zeros(n1), np.ones(n2)])[None, :] if capped else None
    b_ub = np.array([1.0]) if capped else None
    res = linprog(c, A_ub=a_ub, b_ub=b_ub, A_eq=q, b_eq=b, bounds=(0, None), method="highs")
    if res.status != 0:
        return None
    # scipy reports ∂f/∂b_eq = w with c − Qᵀw − λ = 0 (capped: minus the ub term); paper's v = −w.
    return MjLpSolution(
        value=1.0 + float(res.fun),
        x=res.x[:n1],
        y=res.x[n1:],
        duals_eq=-np.asarray(res.eqlin.marginals),
        duals_bound=np.asarray(res.lower.marginals),
    )


def mj_eval(a_pts: FloatArray, b_pts: FloatArray) -> MjEval:
    """Closed-form MJ value and active points; a_pts must contain the origin in its interior."""
    return mj_eval_many(a_pts, np.asarray(b_pts, dtype=float)[None])[0]


def mj_eval_many(a_pts: FloatArray, b_pts: FloatArray) -> list[MjEval]:
    """`mj_eval` of one footprint a_pts against m polygons of nb vertices each, b_pts (m, nb, 2),
    in one batched evaluation (the planner asks for hundreds of pose–obstacle pairs at once)."""
    normals, offsets = halfplanes(a_pts)
    m, nb = b_pts.shape[:2]
    na = len(a_pts)
    # Candidates 1: the vertices of B. Candidates 2: edge j of B crossing the ray through vertex
    # i of A, solved by Cramer's rule from b_j + s e_j = t a_i with 0 ≤ s ≤ 1, t ≥ 0; the pairs
    # without a crossing get an infinite gauge, so the first minimizer is the same candidate as
    # in a list of the crossings alone (vertices first, then by i, then by j).
    e = np.roll(b_pts, -1, axis=1) - b_pts
    ex, ey = e[:, None, :, 0], e[:, None, :, 1]  # (m, 1, nb)
    ax, ay = a_pts[None, :, None, 0], a_pts[None, :, None, 1]  # (1, na, 1)
    rx, ry = -b_pts[:, None, :, 0], -b_pts[:, None, :, 1]
    det = ex * (-ay) - ey * (-ax)  # (m, na, nb)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (rx * (-ay) - ry * (-ax)) / det
        t = (ex * ry - ey * rx) / det
        ok = np.isfinite(s) & (s > 1e-12) & (s < 1.0 - 1e-12) & (t > 0)
        cross = b_pts[:, None, :, :] + s[..., None] * e[:, None, :, :]  # (m, na, nb, 2)
        points = np.concatenate([b_pts, cross.reshape(m, na * nb, 2)], axis=1)
        gauge_k = (points[..., 0, None] * normals[:, 0] + points[..., 1, None] * normals[:, 1]) / offsets
    gauge = np.max(gauge_k, axis=2)
    gauge[:, nb:][~ok.reshape(m, na * nb)] = np.inf
    best = np.argmin(gauge, axis=1)
    rows = np.arange(m)
    g_min = gauge[rows, best]
    k_best = np.argmax(gauge_k[rows, best], axis=1)
    inside = _contains_origin(b_pts)
    out = []
    for q in range(m):
        if inside[q]:
            out.append(MjEval(0.0, np.inf, (), ()))
            continue
        g = float(g_min[q])
        scale = 1.0 / g if g > 0 else np.inf
        value = float(np.clip(1.0 - scale, 0.0, 1.0))
        b = int(best[q])
        if b < nb:
            k = int(k_best[q])
            out.append(MjEval(value, scale, (k, (k + 1) % na), (b,)))
        else:
            i, j = divmod(b - nb, nb)
            out.append(MjEval(value, scale, (i,), (j, (j + 1) % nb)))
    return out


def _contains_origin(ccw: FloatArray) -> np.ndarray:
    """(m,) for (m, n, 2) polygons: whether each contains the origin (boundary included)."""
    e = np.roll(ccw, -1, axis=-2) - ccw
    cross = e[..., 0] * (-ccw[..., 1]) - e[..., 1] * (-ccw[..., 0])
    return np.all(cross >= 0.0, axis=-1)


def to_vehicle_frame(points_w: FloatArray, pose: FloatArray, center_b: FloatArray) -> FloatArray:
    """World points into the J2 frame: origin at the footprint centre, axes of the body."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    rot = np.array([[c, -s], [s, c]])
    origin = pose[:2] + rot @ center_b
    return (points_w - origin) @ rot


def to_vehicle_frames(points_w: FloatArray, poses: FloatArray, center_b: FloatArray) -> FloatArray:
    """`to_vehicle_frame` of one polygon (n, 2), or of one polygon per pose (m, n, 2), at m
    poses (m, 3): (m, n, 2)."""
    c, s = np.cos(poses[:, 2])[:, None], np.sin(poses[:, 2])[:, None]
    ox = poses[:, 0, None] + c * center_b[0] - s * center_b[1]
    oy = poses[:, 1, None] + s * center_b[0] + c * center_b[1]
    rx, ry = points_w[..., 0] - ox, points_w[..., 1] - oy
    return np.stack([rx * c + ry * s, -rx * s + ry * c], axis=2)


def mj_at_pose(a_centered: FloatArray, obstacle_w: FloatArray, pose: FloatArray, center_b: FloatArray) -> MjEval:
    return mj_eval(a_centered, to_vehicle_frame(obstacle_w, pose, center_b))


def mj_kkt_point(a_pts: FloatArray, b_pts: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray] | None:
    """(p, λ, v) of the uncapped MJ LP from the closed form, without an LP solve.

    The active points give the basic columns B of Q; duality gives v from Q_Bᵀ v = −c_B (λ_B = 0)
    and then λ = c + Qᵀ v. None when B contains the origin (the uncapped LP is unbounded).
    """
    return mj_kkt_points(a_pts, np.asarray(b_pts, dtype=float)[None])[0]


def mj_kkt_points(a_pts: FloatArray,
                  polygons: Sequence[FloatArray]) -> list[tuple[FloatArray, FloatArray, FloatArray] | None]:
    """`mj_kkt_point` of one footprint against each of the polygons (any vertex counts)."""
    out: list[tuple[FloatArray, FloatArray, FloatArray] | None] = []
    na = len(a_pts)
    for b_q, ev in zip(polygons, mj_eval_each(a_pts, polygons)):
        if not ev.active_a:
            out.append(None)
            continue
        c, q, rhs = compact_form(a_pts, b_q)
        basis = list(ev.active_a) + [na + j for j in ev.active_b]
        p = np.zeros(q.shape[1])
        p[basis] = np.maximum(np.linalg.lstsq(q[:, basis], rhs, rcond=None)[0], 0.0)
        v = np.linalg.lstsq(q[:, basis].T, -c[basis], rcond=None)[0]
        out.append((p, np.maximum(c + q.T @ v, 0.0), v))
    return out


def mj_values(a_pts: FloatArray, polygons: Sequence[FloatArray]) -> FloatArray:
    """(k,) MJ values of one footprint against k polygons of any vertex counts."""
    return np.array([ev.value for ev in mj_eval_each(a_pts, polygons)], dtype=float)


def mj_eval_each(a_pts: FloatArray, polygons: Sequence[FloatArray]) -> list[MjEval]:
    """`mj_eval` of one footprint against each of the polygons, batched (`mj_eval_many`) per
    vertex count."""
    out: list[MjEval | None] = [None] * len(polygons)
    by_count: dict[int, list[int]] = {}
    for i, poly in enumerate(polygons):
        by_count.setdefault(len(poly), []).append(i)
    for rows in by_count.values():
        for i, ev in zip(rows, mj_eval_many(a_pts, np.stack([polygons[i] for i in rows]))):
            out[i] = ev
    return out
