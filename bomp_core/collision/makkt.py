"""Collision formulations that plug into a transcription: MAKKT-relaxed MJ (eq. 20) and APMJ (eq. 22).

All geometry is in the J2 frame of the paper: origin at the footprint centre, axes of the body.
The footprint A is constant there; an obstacle's vertices become B(x) = R(θ)ᵀ (O − c(x)) with
c(x) = (x, y) + R(θ) c_b.

Where obstacles move, a formulation is declared with `moving=True`: the world vertices of a
constraint point at time s t_f (s its fraction of the horizon) are then expressions of t_f,
O(t_f) = O(s t̂_f) + s Ȯ(s t̂_f) (t_f − t̂_f), exact for a constant velocity and the first-order
expansion of any other motion about the reference horizon t̂_f (`PointTimes`): the NLP sees what
arriving later does. Static scenes declare no such terms, so their NLPs are unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from bomp_core.geometry.motion import polygons_at, vertex_rates
from bomp_core.model.problem import PlanningProblem
from bomp_core.ocp.nlp import NlpBuilder, NlpCall


@dataclass(frozen=True)
class PointTimes:
    """When the constraint points are: fractions s ∈ [0, 1] of t_f (one per point, in NLP
    order) and the horizon t̂_f the moving vertices are expanded about."""

    fractions: np.ndarray
    t_final_ref_s: float

    def times_s(self) -> np.ndarray:
        return self.fractions * self.t_final_ref_s


def timed_vertices(builder: NlpBuilder, name: str, base: ca.SX, t_final: ca.SX) -> ca.SX:
    """World vertices base (rows × m, at the reference times) plus rate × (t_f − t̂_f)."""
    rate = builder.par(f"{name}_rate", *base.shape)
    t_ref = builder.par(f"{name}_tref", 1)
    return base + rate * (t_final - t_ref)


def moving_polygon(problem: PlanningProblem, j: int, times: PointTimes, point: int) -> tuple[np.ndarray, np.ndarray]:
    """Obstacle j at a constraint point's reference time, and its vertices' rates per unit t_f."""
    s = times.fractions[point]
    at = np.array([s * times.t_final_ref_s])
    motion = problem.motion(j)
    return polygons_at(problem.obstacles[j], motion, at)[0], s * vertex_rates(problem.obstacles[j], motion, at)[0]


def obstacle_in_vehicle_frame(pose: ca.SX, obstacle_w: ca.SX, center_b: np.ndarray) -> ca.SX:
    """2 × n obstacle vertices in the J2 frame for a 3-vector pose (x, y, θ); obstacle_w is n × 2."""
    c, s = ca.cos(pose[2]), ca.sin(pose[2])
    cx = pose[0] + c * center_b[0] - s * center_b[1]
    cy = pose[1] + s * center_b[0] + c * center_b[1]
    dx = obstacle_w[:, 0].T - cx
    dy = obstacle_w[:, 1].T - cy
    return ca.vertcat(c * dx + s * dy, -s * dx + c * dy)


@dataclass(frozen=True)
class SlotLayout:
    """Which obstacle fills each stage-1 slot: obstacle[k, s] for constraint point k and slot s,
    −1 for an empty slot."""

    obstacle: np.ndarray  # (n_points, slots) int

    @property
    def slots(self) -> int:
        return self.obstacle.shape[1]

    def flat(self) -> np.ndarray:
        """Slot columns in NLP order (point-major)."""
        return self.obstacle.ravel()

    def padded(self, slots: int) -> SlotLayout:
        """The same layout with empty slots added up to `slots`."""
        extra = np.full((self.obstacle.shape[0], slots - self.slots), -1, dtype=self.obstacle.dtype)
        return SlotLayout(np.hstack([self.obstacle, extra]))


@dataclass(frozen=True)
class MakktJ2:
    """Stage 1 (Algorithm 1, steps 1–8): for every constraint point and obstacle near it, the
    lower-level MJ LP is replaced by its ε-MAKKT conditions (eq. 20d–f):

        1 + cᵀp ≥ ε + δ,  Q p = b,  p ≥ 0,  λ ≥ 0,  ‖c − λ + Qᵀv‖² ≤ ε,  λᵀp ≤ ε.

    Like `Apmj`, the NLP has a fixed structure so that one build serves any scene: every
    constraint point carries `slots` slots, each for one obstacle of up to `max_vertices`
    vertices given as parameters. A shorter obstacle repeats its last vertex, with the weight p
    of the repeats fixed at 0 (so the LP is unchanged; its λ stays free, which keeps the
    stationarity rows of the repeats consistent). An empty slot has its variables fixed and its
    constraints lifted. ε and δ enter only through bounds, so one built NLP serves the whole ε
    sequence. Variables per slot: p, λ ∈ R^(n_a+max_vertices), v ∈ R³.
    """

    slots: int
    max_vertices: int

    def declare(self, builder: NlpBuilder, poses: ca.SX, footprint_c: np.ndarray, center_b: np.ndarray,
                t_final: ca.SX | None = None) -> None:
        """t_final: the horizon symbol, for obstacles that move (see the module docstring)."""
        na, nb = len(footprint_c), self.max_vertices
        m = poses.shape[1] * self.slots
        a_t = ca.DM(footprint_c.T)
        obs = builder.par("mk_obs", 2 * nb, m)  # columns: (x_1 … x_nb, y_1 … y_nb), world frame
        if t_final is not None:
            obs = timed_vertices(builder, "mk_obs", obs, t_final)
        p = builder.var("mk_p", na + nb, m)
        lam = builder.var("mk_lam", na + nb, m)
        v = builder.var("mk_v", 3, m)
        c = ca.DM(np.concatenate([np.zeros(na), -np.ones(nb)]))
        eq, stat, comp, val = [], [], [], []
        for k in range(m):
            b_k = obstacle_in_vehicle_frame(poses[:, k // self.slots], ca.reshape(obs[:, k], nb, 2), center_b)
            q = ca.vertcat(ca.horzcat(a_t, -b_k), ca.horzcat(ca.DM.ones(1, na), ca.DM.zeros(1, nb)))
            eq.append(ca.mtimes(q, p[:, k]) - ca.DM([0.0, 0.0, 1.0]))
            stat.append(ca.sumsqr(c - lam[:, k] + ca.mtimes(q.T, v[:, k])))
            comp.append(ca.dot(lam[:, k], p[:, k]))
            val.append(1.0 + ca.dot(c, p[:, k]))
        builder.con("mk_eq", ca.horzcat(*eq))
        builder.con("mk_stat", ca.horzcat(*stat))
        builder.con("mk_comp", ca.horzcat(*comp))
        builder.con("mk_val", ca.horzcat(*val))

    def fill(self, call: NlpCall, layout: SlotLayout, n_a: int, problem: PlanningProblem,
             times: PointTimes | None = None) -> None:
        """Obstacle parameters and the variable bounds that do not depend on ε; times: where the
        NLP was declared for moving obstacles."""
        if not layout.slots:
            return
        nb = self.max_vertices
        flat = layout.flat()
        par = np.zeros((2 * nb, len(flat)))
        rate = np.zeros_like(par)
        p_ub = np.zeros((n_a + nb, len(flat)))
        v_lim = np.zeros((3, len(flat)))
        obstacles = problem.obstacles
        for k, j in enumerate(flat):
            if j < 0:
                continue
            polygon = obstacles[j]
            if times is not None and not problem.motion(j).is_static:
                polygon, rates = moving_polygon(problem, j, times, k // layout.slots)
                rate[:, k] = _padded_vertices(rates, nb).T.ravel()
            par[:, k] = _padded_vertices(polygon, nb).T.ravel()
            p_ub[: n_a + len(obstacles[j]), k] = np.inf
            v_lim[:, k] = np.inf
        call.set_par("mk_obs", par)
        if times is not None:
            call.set_par("mk_obs_rate", rate)
            call.set_par("mk_obs_tref", np.array([[times.t_final_ref_s]]))
        call.set_var_bounds("mk_p", 0.0, p_ub)
        call.set_var_bounds("mk_lam", 0.0, np.where(flat >= 0, np.inf, 0.0)[None, :])
        call.set_var_bounds("mk_v", -v_lim, v_lim)

    @staticmethod
    def set_bounds(call: NlpCall, layout: SlotLayout, epsilon: float, margins: np.ndarray) -> None:
        """margins: (n_obstacles, n_points) lower bounds on the MJ value, δ away from the ends."""
        if not layout.slots:
            return
        inf = np.inf
        flat = layout.flat()
        used = flat >= 0
        points = np.repeat(np.arange(layout.obstacle.shape[0]), layout.slots)
        val_lb = np.full(len(flat), -inf)
        val_lb[used] = epsilon + margins[flat[used], points[used]]
        off = np.where(used, 0.0, inf)
        call.set_con_bounds("mk_eq", -np.repeat(off, 3), np.repeat(off, 3))  # 3 rows per slot
        call.set_con_bounds("mk_stat", -inf, np.where(used, epsilon, inf)[None, :])
        call.set_con_bounds("mk_comp", -inf, np.where(used, epsilon, inf)[None, :])
        call.set_con_bounds("mk_val", val_lb[None, :], inf)


def _padded_vertices(obstacle: np.ndarray, n: int) -> np.ndarray:
    """(n, 2): the obstacle's vertices, the last one repeated up to n."""
    return np.vstack([obstacle, np.repeat(obstacle[-1:], n - len(obstacle), axis=0)])


@dataclass(frozen=True)
class ActiveConstraint:
    """One APMJ constraint: at τ, obstacle j, vehicle points a_idx and obstacle points b_idx."""

    tau: float
    obstacle: int
    a_idx: tuple[int, ...]
    b_idx: tuple[int, ...]
    x_guess: tuple[float, ...]
    y_guess: tuple[float, ...]
    value: float  # exact MJ of the seed trajectory here


@dataclass(frozen=True)
class Apmj:
    """Stage 2 (step 11, eq. 22): on each active constraint only the active points remain,

        A_a x − B_a(x) y = 0,  Σ x = 1,  1 − Σ y ≥ δ,  x, y ≥ 0,

    a system of linear equations in (x, y) for a fixed state, with no multipliers.

    The NLP has a fixed structure so that it is built once: every constraint point carries
    `slots` slots of two vehicle and two obstacle points, given as parameters (a vertex is a
    point given twice). A slot with on = 0 is inert: its equations become A_a (x − y) = 0, always
    solvable, and its value bound is lifted.
    """

    slots: int

    def declare(self, builder: NlpBuilder, poses: ca.SX, center_b: np.ndarray, t_final: ca.SX | None = None) -> None:
        """t_final: the horizon symbol, for obstacles that move (see the module docstring)."""
        m = poses.shape[1] * self.slots
        p = builder.var("ap_p", 4, m)
        a_pts = builder.par("ap_a", 4, m)  # columns: (a1x, a1y, a2x, a2y) in the J2 frame
        o_pts = builder.par("ap_o", 4, m)  # columns: (o1x, o1y, o2x, o2y) in the world frame
        if t_final is not None:
            o_pts = timed_vertices(builder, "ap_o", o_pts, t_final)
        on = builder.par("ap_on", 1, m)
        eq, val = [], []
        for k in range(m):
            pose = poses[:, k // self.slots]
            a_k = ca.reshape(a_pts[:, k], 2, 2)
            obs = ca.reshape(o_pts[:, k], 2, 2).T
            b_k = on[k] * obstacle_in_vehicle_frame(pose, obs, center_b) + (1.0 - on[k]) * a_k
            x, y = p[0:2, k], p[2:4, k]
            eq.append(ca.vertcat(ca.mtimes(a_k, x) - ca.mtimes(b_k, y), ca.sum1(x) - 1.0))
            val.append(1.0 - ca.sum1(y))
        builder.con("ap_eq", ca.horzcat(*eq))
        builder.con("ap_val", ca.horzcat(*val))

    def fill(
        self,
        call: NlpCall,
        n_points: int,
        active: list[list[ActiveConstraint]],
        footprint_c: np.ndarray,
        problem: PlanningProblem,
        margins: list[list[float]],
        times: PointTimes | None = None,
    ) -> None:
        """Parameters, bounds and seeds for the active constraints of each point (≤ slots each);
        times: where the NLP was declared for moving obstacles."""
        m = n_points * self.slots
        a_par = np.tile(np.concatenate([footprint_c[0], footprint_c[1]])[:, None], (1, m))
        o_par = np.zeros((4, m))
        o_rate = np.zeros((4, m))
        on = np.zeros((1, m))
        seed = np.full((4, m), 0.5)
        lb = np.full((1, m), -np.inf)
        for i, acts in enumerate(active):
            for s, act in enumerate(acts[: self.slots]):
                k = i * self.slots + s
                a_i, b_i = _two(act.a_idx), _two(act.b_idx)
                a_par[:, k] = footprint_c[list(a_i)].ravel()
                polygon = problem.obstacles[act.obstacle]
                if times is not None and not problem.motion(act.obstacle).is_static:
                    polygon, rates = moving_polygon(problem, act.obstacle, times, i)
                    o_rate[:, k] = rates[list(b_i)].ravel()
                o_par[:, k] = polygon[list(b_i)].ravel()
                on[0, k] = 1.0
                seed[:, k] = np.concatenate([_split(act.x_guess), _split(act.y_guess)])
                lb[0, k] = margins[i][s]
        call.set_par("ap_a", a_par)
        call.set_par("ap_o", o_par)
        if times is not None:
            call.set_par("ap_o_rate", o_rate)
            call.set_par("ap_o_tref", np.array([[times.t_final_ref_s]]))
        call.set_par("ap_on", on)
        call.set_var_bounds("ap_p", 0.0, np.inf)
        call.set_x0("ap_p", seed)
        call.set_con_bounds("ap_eq", 0.0, 0.0)
        call.set_con_bounds("ap_val", lb, np.inf)


def _two(idx: tuple[int, ...]) -> tuple[int, int]:
    return (idx[0], idx[-1])


def _split(weights: tuple[float, ...]) -> np.ndarray:
    """Weights over one or two points as two columns (a single point's weight is halved)."""
    if len(weights) == 1:
        return np.array([weights[0] / 2, weights[0] / 2])
    return np.array(weights[:2])
