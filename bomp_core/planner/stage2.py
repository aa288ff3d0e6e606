"""Stage 2 of Algorithm 1: the APMJ problem (eq. 22) on its mesh, at the active points of the
constraints that stage 1's trajectory (or the plan being replaced) makes active.

After every solve the commands are integrated and validated. Where the motion strays from the
collocated one, the mesh is refined by its segment errors (`bomp_core.ocp.refinement`); where it
touches an obstacle, the next round has denser constraint points in the node intervals that
touch (`local_refinement`; `stage2.between`, one entry per round).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from functools import partial

import casadi as ca
import numpy as np

from bomp_core.collision.j2 import mj_eval_many, to_vehicle_frames
from bomp_core.collision.makkt import ActiveConstraint, Apmj, PointTimes
from bomp_core.geometry.motion import polygons_at
from bomp_core.model.vehicles import footprint_radius
from bomp_core.ocp.mesh import Mesh, Scheme
from bomp_core.ocp.nlp import FAR_FROM_FEASIBLE, BuiltNlp, FeasibleBy, NlpOutcome
from bomp_core.ocp.nlp_cache import NlpCache
from bomp_core.ocp.refinement import (
    MeshErrors, gear_changes, grown, initial_mesh, method_order, redistributed, segment_errors, structure_size,
)
from bomp_core.ocp.shared import declare_ocp, finish_ocp, place_free_points, seed_ocp, set_ocp_bounds, trajectory_of
from bomp_core.ocp.trajectory import Trajectory
from bomp_core.ocp.transcription import Pseudospectral
from bomp_core.planner.config import MeshChoice, PlannerConfig, SolverOptions
from bomp_core.planner.context import Candidate, Context
from bomp_core.planner.points import contact_points, local_refinement, overlaps_at
from bomp_core.planner.result import StageKind
from bomp_core.validation import ValidationReport, swept_contacts

# A refinement round whose t_f exceeds its seed's by more than this factor was pushed off the
# seed's path (a detour, or a lost solve), which denser points only make costlier.
LOST_T_FINAL_FACTOR = 1.5
# A solve none of whose 40th to 50th iterates meets every constraint to within 5e-3 is stopped,
# lost. Of 165 stage-2 solves (the moving bench's 40 scenes; 90 static ones: the paper's, the
# rooms, the hard set, TPCAP, the bundled TurtleBot3 scenes) the 156 that converged had all met
# 2.7e-3 by then (those still running; the static ones 1.5e-4), and 8 of the 9 that ran on to the
# cap or to infeasibility had not met 1.1e-2, in up to 150 iterations of 17–43 ms: a lost solve
# takes small steps and restorations.
LOST_FEASIBILITY = FeasibleBy(40, 50, 5e-3)
# Points at the contact itself mend a graze: on the room sets, rounds from a motion in contact at
# 0.4–3 % of its samples validated, and from one at 21–25 % (through an obstacle) they stalled.
CONTACT_POINTS_MAX_SHARE = 0.05


class Stage2:
    def __init__(self, config: PlannerConfig, cache: NlpCache) -> None:
        self.config = config
        self._cache = cache

    def first_mesh(self, seed: Trajectory) -> Mesh:
        """Stage 2's first mesh: the paper's single segment, or hp segments of at most
        `hp.segment_s` (as far as the sizes reach) with a break at every gear change of the seed.
        A seed that is a stage-2 solution on one of those meshes (a library entry) keeps it: its
        plan validated on it, and its t_f often asks for the next size up (docs/decisions.md)."""
        hp, mesh = self.config.hp, seed.mesh
        if (self.config.mesh is MeshChoice.HP and mesh.scheme is Scheme.LGR and mesh.n_segments in hp.sizes
                and set(mesh.nodes_per_segment) == {hp.nodes_per_segment}):
            return mesh
        structure = self._first_structure(seed.t_final_s)
        return structure if self.config.mesh is MeshChoice.PAPER else initial_mesh(structure, seed)

    def _first_structure(self, t_final_s: float) -> Mesh:
        cfg = self.config
        if cfg.mesh is MeshChoice.PAPER:
            return Mesh.single(cfg.hp.paper_nodes)
        return Mesh.uniform(structure_size(t_final_s, cfg.hp.segment_s, cfg.hp.sizes), cfg.hp.nodes_per_segment)

    def rounds(
        self, ctx: Context, seed: Trajectory, rounds: tuple[int, ...], name: str = "stage2",
        options: SolverOptions = (),
    ) -> tuple[Candidate | None, str]:
        """Stage 2 with refinement of the mesh and of the constraint points; the last candidate
        and the reason of a failure. options: IPOPT options of every solve, on top of the NLP's.

        Where the motion strays from the collocated one (integration error over
        `integration_tolerance_m`), the mesh is refined and the round repeated on it. Where the
        motion touches an obstacle, the next round adds denser constraint points there (the first
        round has rounds[0] points in every node interval). Refinement stops once a round's solve
        fails, its result is lost (`LOST_T_FINAL_FACTOR`), or contact is too widespread for the
        free points: denser points in every interval (twice the NLP) validated on none of the
        scene sets where that happened (docs/decisions.md, "Measured and not kept").
        A refinement round's NLP loads ahead while the first round solves (`prefetch_refinement`),
        queued behind what the caller loads ahead."""
        self.prefetch_refinement(ctx, seed.mesh, rounds)
        best: Candidate | None = None
        report: ValidationReport | None = None  # what the next constraint layout answers to
        reason = "stage 2 not run"
        between, levels, free = None, {}, np.empty(0)  # levels: node interval → points inside it
        attempt, mesh_round, label = 0, 0, name
        while attempt < len(rounds):
            if ctx.out_of_time():
                return best, "time limit reached"
            layout = self._round_layout(best.traj if best else None, report, levels, rounds[attempt], attempt, free)
            if layout is None:
                return best, reason
            between, free = layout
            traj, out = self.solve(ctx, seed, between, label, free, options)
            if traj is None:
                # No retry with denser points: each doubles the NLP, and on the scene sets none
                # converged where the round before had failed.
                if out.status == FAR_FROM_FEASIBLE:
                    by = LOST_FEASIBILITY
                    return best, (f"stage 2 lost (iterates {by.first}–{by.last} all beyond {by.violation:g} "
                                  "of the constraints)")
                return best, "time limit reached" if ctx.out_of_time() else f"stage 2 solver failed ({out.status})"
            lost = traj.t_final_s > LOST_T_FINAL_FACTOR * seed.t_final_s
            best = ctx.check(traj)
            finer = self._refined_mesh(ctx, best, mesh_round)
            if finer is not None:  # the same round on a finer mesh, from this solution
                self.prefetch_refinement(ctx, finer, rounds)
                seed, mesh_round, label = traj.on_mesh(finer), mesh_round + 1, f"{name}-mesh{mesh_round + 1}"
                report, between, levels = None, None, {}
                continue
            if best.ok:
                return best, "validated"
            reason = "validation failed: " + "; ".join(best.report.reasons)
            if lost:
                return best, reason
            if self._moving_overlap_at_points(ctx, traj, between, free, best.report):
                return best, reason  # denser points cannot help
            seed, report = traj, best.report  # nearer the optimum than stage 1, and contact only in places
            attempt, label = attempt + 1, f"{name}-refine{attempt + 1}"
        return best, reason

    @staticmethod
    def _moving_overlap_at_points(ctx: Context, traj: Trajectory, between: int, free: np.ndarray,
                                  report: ValidationReport) -> bool:
        """Whether traj overlaps a moving obstacle at one of its own constraint points. The round's
        active points there did not describe the contact: the obstacle came to points whose seed
        was far from it, as a solution shifts in time. Denser points add more of the same; stage 1,
        with every vertex of the obstacle, is the answer (the caller's next path)."""
        if not ctx.problem.is_dynamic:
            return False
        hits = np.sort([c.time_s for c in report.collisions
                        if c.overlap and not ctx.problem.motion(c.obstacle).is_static])
        taus = np.concatenate([Pseudospectral(traj.mesh).constraint_taus(between), free])
        return overlaps_at(taus, traj.t_final_s, hits, report.n_samples)

    def _refined_mesh(self, ctx: Context, cand: Candidate, rounds_done: int) -> Mesh | None:
        """A finer mesh when the candidate's motion strays from its collocation by more than
        `integration_tolerance_m`: the breaks redistributed by the segment errors, or the next
        structure size; None when the mesh is fine, or may not change."""
        cfg = self.config
        mesh = cand.traj.mesh
        if mesh.scheme is not Scheme.LGR or rounds_done >= cfg.hp.rounds:
            return None
        if not cand.report.integration_error_m > cfg.hp.integration_tolerance_m:
            return None
        if swept_contacts(ctx.problem, cand.traj):
            return None  # the solution itself is in contact: constraint points, not the mesh, are wanting
        errors = segment_errors(cand.traj, ctx.problem.vehicle, footprint_radius(ctx.problem.vehicle),
                                cfg.hp.segment_tolerance_m)
        if errors.ok:
            errors = MeshErrors(errors.per_segment_m, 0.5 * errors.max_m)  # the sum is what strays
        order = method_order(mesh)
        finer = redistributed(mesh, errors, gear_changes(cand.traj), order)
        if finer is None:
            bigger = grown(mesh, errors, cfg.hp.sizes, order)
            finer = initial_mesh(bigger, cand.traj) if bigger is not None else None
        return finer

    def _round_layout(
        self, last: Trajectory | None, report: ValidationReport | None, levels: dict[int, int], density: int,
        attempt: int, previous_free: np.ndarray = np.empty(0),
    ) -> tuple[int, np.ndarray] | None:
        """Constraint points of a round as (points inside every node interval, free points), or
        None to stop: the first round (no report) has `density` in every interval; a refinement
        round adds free points where the report asks (`local_refinement`), while they fit the
        pool. Where those do not fit and the contact is a graze (`CONTACT_POINTS_MAX_SHARE`), the
        round before's free points (previous_free) and points at the contact itself
        (`contact_points`) are tried instead."""
        cfg = self.config
        base = cfg.stage2.between[0]
        if report is None:
            return density, np.empty(0)
        # contact, and state bounds exceeded between nodes
        times = [c.time_s for c in report.collisions] + list(report.bound_violation_times_s)
        if not times:
            return None  # denser points cannot fix the goal or a node
        previous = cfg.stage2.between[attempt - 1] if attempt > 0 else base
        hits = 2.0 * np.array(times) / last.t_final_s - 1.0
        free = local_refinement(last.tau, hits, levels, density, previous, base, cfg.stage2.refine_pool)
        if self._fits(last, free):
            return base, free
        if len(report.collisions) > CONTACT_POINTS_MAX_SHARE * report.n_samples:
            return None
        free = np.union1d(previous_free, contact_points(hits, report.n_samples))
        return (base, free) if self._fits(last, free) else None

    def _fits(self, last: Trajectory, free: np.ndarray | None) -> bool:
        cfg = self.config.stage2
        if free is None or len(free) > cfg.refine_pool:
            return False
        return Pseudospectral(last.mesh).free_slots(free, cfg.refine_per_segment) is not None

    def solve(
        self, ctx: Context, seed: Trajectory, between: int, name: str, free_taus: np.ndarray | None = None,
        options: SolverOptions = (),
    ) -> tuple[Trajectory | None, NlpOutcome]:
        """APMJ on the nodes, `between` points inside every node interval and the points
        free_taus (in the NLP's `refine_per_segment` free points of each segment; empty ones
        carry no constraint; `Pseudospectral.free_slots` says whether they fit)."""
        cfg = self.config
        problem = ctx.problem
        free_taus = np.empty(0) if free_taus is None else free_taus
        per_segment = cfg.stage2.refine_per_segment if len(free_taus) else 0
        nlp, build_s = self._nlp(ctx, seed.mesh, between, per_segment)
        nlp = nlp.with_options(options)
        ps = Pseudospectral(seed.mesh)
        fixed = ps.constraint_taus(between)
        slots = ps.free_slots(free_taus, per_segment) if per_segment else (np.empty(0), np.empty(0, bool))
        if slots is None:
            raise ValueError(f"free constraint points: more than stage2.refine_per_segment ({per_segment}) in a segment")
        slot_taus, used = slots
        taus = np.concatenate([fixed, slot_taus])
        found = iter(self._active_constraints(ctx, seed, np.concatenate([fixed, slot_taus[used]])))
        active = [next(found) if point_used else [] for point_used in np.concatenate([np.ones(len(fixed), bool), used])]
        margins = ctx.margins(taus, 0.0, cfg.constraints.end_ramp, cfg.moving.margin, cfg.moving.clearance_m)
        call = nlp.new_call()
        # Stage 1 (or the plan being replaced) chose how far to turn; stage 2 refines, so it stays
        # on that terminal-heading branch (no extra turn in place, see set_ocp_bounds).
        set_ocp_bounds(call, problem, seed.mesh, cfg.t_final_bounds_s, float(seed.states[2, -1]))
        times = PointTimes(0.5 * (taus + 1.0), seed.t_final_s) if problem.is_dynamic else None
        Apmj(cfg.stage2.slots).fill(
            call, len(taus), active, ctx.footprint_c, problem,
            [[margins[a.obstacle, i] for a in acts] for i, acts in enumerate(active)], times,
        )
        seed_ocp(call, seed, fixed)
        if per_segment:
            place_free_points(call, seed, slot_taus, per_segment)
        t = time.perf_counter()
        out = call.run(ctx.budget.deadline_s, ctx.budget.cancelled, LOST_FEASIBILITY)
        ctx.record(name, StageKind.STAGE2, None, seed.mesh.n_nodes, out, time.perf_counter() - t, build_s)
        if not out.converged:
            return None, out
        return trajectory_of(problem.vehicle, out, seed.mesh), out

    # ------------------------------------------------------------------ active sets
    def _active_constraints(self, ctx: Context, traj: Trajectory, taus: np.ndarray) -> list[list[ActiveConstraint]]:
        """Steps 9–10: per constraint point, the obstacles with exact MJ ≤ J_a, nearest first,
        with their active points (eq. 16). MJ is evaluated per obstacle, at all the points that
        may reach it at once."""
        times = 0.5 * traj.t_final_s * (taus + 1.0)
        states, _ = traj.at(times)
        poses = states[:3].T
        candidates = self._within_reach(ctx, states[:3], times)
        found: list[list[ActiveConstraint]] = [[] for _ in taus]
        problem = ctx.problem
        for j in sorted({int(j) for row in candidates for j in row}):
            points = np.array([k for k, row in enumerate(candidates) if j in row])
            polygon, threshold = problem.obstacles[j], self.config.stage2.active_threshold
            if not problem.motion(j).is_static:
                polygon = polygons_at(polygon, problem.motion(j), times[points])
                threshold = self.config.moving.active_threshold
            b_pts = to_vehicle_frames(polygon, poses[points], ctx.center_b)
            for k, b_k, ev in zip(points.tolist(), b_pts, mj_eval_many(ctx.footprint_c, b_pts)):
                if ev.active_a and ev.value <= threshold:
                    x, y = _active_weights(ctx.footprint_c[list(ev.active_a)], b_k[list(ev.active_b)])
                    found[k].append(ActiveConstraint(float(taus[k]), j, ev.active_a, ev.active_b, tuple(x), tuple(y),
                                                     ev.value))
        return [sorted(acts, key=lambda a: a.value) for acts in found]

    def _within_reach(self, ctx: Context, poses: np.ndarray, times: np.ndarray) -> list[np.ndarray]:
        """Per pose, the obstacles that can have MJ ≤ J_a at all: MJ ≤ J_a needs σ* ≥ 1 − J_a, so
        some obstacle point within r_max / (1 − J_a) of the footprint centre (r_max the largest
        centre-to-vertex distance). A cheap vectorized distance test spares most exact MJ
        evaluations."""
        if not ctx.problem.obstacles:
            return [np.empty(0, dtype=int)] * poses.shape[1]
        cfg = self.config
        loosest = max(cfg.stage2.active_threshold, cfg.moving.active_threshold if ctx.problem.is_dynamic else 0.0)
        reach = np.max(np.linalg.norm(ctx.footprint_c, axis=1)) / max(1.0 - loosest, 1e-6)
        c, s = np.cos(poses[2]), np.sin(poses[2])
        cx = poses[0] + c * ctx.center_b[0] - s * ctx.center_b[1]
        cy = poses[1] + s * ctx.center_b[0] + c * ctx.center_b[1]
        dist = ctx.obstacles.point_distances(np.column_stack([cx, cy]), times)
        return [np.flatnonzero(row <= reach * (1.0 + 1e-9)) for row in dist]

    # ------------------------------------------------------------------ NLP
    def prebuild_steps(self, ctx: Context) -> list[Callable[[], object]]:
        """One build each: the first round's NLP for every mesh size, smallest first (a round's
        structure depends on nothing else)."""
        cfg = self.config
        if not cfg.stage2.between:
            return []
        if cfg.mesh is MeshChoice.PAPER:
            meshes = [Mesh.single(cfg.hp.paper_nodes)]
        else:
            meshes = [Mesh.uniform(size, cfg.hp.nodes_per_segment) for size in sorted(cfg.hp.sizes)]
        return [partial(self._nlp, ctx, mesh, cfg.stage2.between[0], 0) for mesh in meshes]

    def prefetch(self, ctx: Context, t_final_s: float) -> None:
        """Start loading the first round's stored NLP for a seed of this t_f
        (`NlpCache.prefetch`), for a caller that solves the stage 1 that makes the seed meanwhile."""
        if self.config.stage2.between:
            mesh = self._first_structure(t_final_s)
            self._cache.prefetch(self._key(ctx, mesh, self.config.stage2.between[0], 0))

    def prefetch_refinement(self, ctx: Context, mesh: Mesh, rounds: tuple[int, ...]) -> None:
        """Start loading a refinement round's stored NLP on mesh (its free points make it another
        NLP), when rounds has one (docs/decisions.md, "Loading the next NLPs ahead of time")."""
        cfg = self.config.stage2
        if len(rounds) > 1 and cfg.refine_per_segment:
            self._cache.prefetch(self._key(ctx, mesh, cfg.between[0], cfg.refine_per_segment))

    def _key(self, ctx: Context, mesh: Mesh, between: int, per_segment: int) -> tuple:
        key = ("stage2", ctx.problem.vehicle, ctx.problem.beta, mesh.structure, between, per_segment,
               self.config.stage2.slots)
        return key + ("moving",) if ctx.problem.is_dynamic else key

    def _nlp(self, ctx: Context, mesh: Mesh, between: int, per_segment: int) -> tuple[BuiltNlp, float]:
        moving = ctx.problem.is_dynamic
        return self._cache.get(self._key(ctx, mesh, between, per_segment),
                               lambda: self._build(ctx, mesh, between, per_segment, moving), ctx.budget.left_s())

    def _build(self, ctx: Context, mesh: Mesh, between: int, per_segment: int, moving: bool) -> BuiltNlp:
        cfg = self.config
        draft = declare_ocp(ctx.problem.vehicle, mesh)
        ps = draft.transcription
        poses = ps.states_at(draft.syms, ps.constraint_taus(between), draft.builder)[:3, :]
        if per_segment:
            poses = ca.horzcat(poses, ps.states_at_free(draft.syms, draft.builder, per_segment)[:3, :])
        Apmj(cfg.stage2.slots).declare(draft.builder, poses, ctx.center_b, draft.syms.t_final if moving else None)
        options = dict(cfg.solver_options) | dict(cfg.stage2.solver_options)
        if per_segment:  # only refinement rounds have free points
            options["ipopt.max_iter"] = cfg.stage2.refine_max_iter
        options |= dict(cfg.moving.stage2_solver_options) if moving else {}
        return finish_ocp(draft, ctx.problem.vehicle, ctx.problem.beta, cfg.solver, options, cfg.constraints.bound_between)


def _active_weights(a_pts: np.ndarray, b_pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A nonnegative (x, y) with A_a x ≈ B_a y and Σ x = 1: the APMJ seed."""
    na, nb = len(a_pts), len(b_pts)
    q = np.zeros((3, na + nb))
    q[:2, :na] = a_pts.T
    q[:2, na:] = -b_pts.T
    q[2, :na] = 1.0
    sol, *_ = np.linalg.lstsq(q, np.array([0.0, 0.0, 1.0]), rcond=None)
    sol = np.maximum(sol, 0.0)
    return sol[:na], sol[na:]
