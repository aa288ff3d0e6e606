"""Stage 1 of Algorithm 1: the ε-MAKKT problem (eq. 20) on one LGL segment, down a decreasing ε
sequence until the trajectory is collision-free at its constraint points (the paper's rule).

Each constraint point carries only the obstacles near the guess around it (fixed-structure slots,
`slot_layout`), so that one built NLP serves many scenes.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial

import numpy as np

from bomp_core.collision.j2 import mj_kkt_points, to_vehicle_frame
from bomp_core.collision.makkt import MakktJ2, PointTimes, SlotLayout
from bomp_core.geometry.footprint import sweep_times
from bomp_core.geometry.motion import polygons_at
from bomp_core.geometry.polygons import footprints_at
from bomp_core.model.vehicles import footprint_radius
from bomp_core.ocp.mesh import Mesh
from bomp_core.ocp.nlp import BuiltNlp, NlpCall, NlpOutcome
from bomp_core.ocp.nlp_cache import NlpCache
from bomp_core.ocp.shared import declare_ocp, finish_ocp, seed_ocp, set_ocp_bounds, trajectory_of
from bomp_core.ocp.trajectory import Trajectory
from bomp_core.ocp.transcription import Pseudospectral
from bomp_core.planner.config import PlannerConfig
from bomp_core.planner.context import Context, max_vertices
from bomp_core.planner.result import StageKind
from bomp_core.validation import swept_contacts

SLOT_SAMPLES = 121  # footprints along the trajectory from which the slots are chosen
CROSSING_STEP_M = 0.02  # the footprint centroid's travel between the samples of `crosses`


def _unwatched(traj: Trajectory) -> None:
    """The `ahead` of a caller that prefetches nothing."""


@dataclass(frozen=True)
class Stage1Pass:
    traj: Trajectory | None
    out: NlpOutcome | None  # the last solver outcome (of the failed solve when traj is None)
    crossed: bool = False  # ended at a result that `crosses` an obstacle (`Stage1.run`'s stop_crossing)

    def collides(self, ctx: Context) -> bool:
        """The trajectory overlaps an obstacle somewhere between its points (asked only once
        stage 2 from it has failed, so not swept for every ε)."""
        return self.traj is None or bool(swept_contacts(ctx.problem, self.traj))

    def crosses(self, ctx: Context) -> bool:
        """The footprint's centroid, the J2 frame's origin, enters an obstacle somewhere. There MJ
        scales the footprint about a point inside the obstacle, so no scaling separates them and
        the active points stage 2 takes from this pose hold no side of it: on the scene sets,
        stage 2 from such a result failed every time (docs/decisions.md, "Stage 1 through an
        obstacle")."""
        if self.traj is None or not ctx.problem.obstacles:
            return False
        times = sweep_times(self.traj, float(np.linalg.norm(ctx.center_b)), CROSSING_STEP_M, np.inf)
        states, _ = self.traj.at(times)
        centres = footprints_at(ctx.center_b[None, :], states[:3].T)[:, 0]
        return bool(ctx.obstacles.inside(centres, times).any())


class Stage1:
    def __init__(self, config: PlannerConfig, cache: NlpCache) -> None:
        self.config = config
        self._cache = cache

    def thorough(self, ctx: Context, guess: Trajectory, first: Stage1Pass,
                 ahead: Callable[[Trajectory], None] = _unwatched) -> Trajectory:
        """Stage 1 once more from the initial guess, with `stage1.dense_between` MAKKT points inside
        every node interval, down the ε sequence to the first result free at all its points; the
        first pass's result when that fails. Not from the first pass's result: it cuts obstacles
        between nodes, and an ε continuation from it stays in its homotopy. Only for a stage 1
        that `has_thorough`."""
        dense = self.run(ctx, guess, self.config.stage1.dense_between, "stage1-dense", ahead)
        return dense.traj if dense.traj is not None else first.traj

    @property
    def has_thorough(self) -> bool:
        """Whether `thorough` solves anything (`stage1.dense_between` above `stage1.between`)."""
        return self.config.stage1.dense_between > self.config.stage1.between

    def prefetch_thorough(self, ctx: Context, guess: Trajectory) -> None:
        """Start loading the stored NLP of `thorough`'s first solve, for a caller that solves
        stage 2 meanwhile, after which it may need it."""
        if self.has_thorough:
            self.prefetch(ctx, guess, self.config.stage1.dense_between)

    def prefetch(self, ctx: Context, guess: Trajectory, between: int) -> None:
        """Start loading the stored NLP of `run`'s first solve from guess (`NlpCache.prefetch`):
        its slots come from the guess alone."""
        *_, layout = self._first_layout(ctx, guess, between)
        self._cache.prefetch(self._key(ctx, between, self._exact(ctx, layout)))

    def run(self, ctx: Context, guess: Trajectory, between: int, name: str,
            ahead: Callable[[Trajectory], None] = _unwatched, stop_crossing: bool = False) -> Stage1Pass:
        """The ε loop on one constraint-point layout, stopping at the first ε whose result is
        collision-free at the constraint points (the paper's test). ahead: told every result
        (a caller that prefetches what comes next). stop_crossing: stop at a result that crosses
        an obstacle, before any slot repair of it, for a caller that then solves stage 1 again
        (the thorough path): on the scene sets, no stage 2 validated from a pass with such a
        result at any ε, nor from one whose crossing result a repair had mended.

        When a result comes close to an obstacle its point does not carry, the slots are
        recomputed from that result and the same ε is solved again."""
        cfg = self.config
        mesh, taus, seed, layout = self._first_layout(ctx, guess, between)
        prev = None
        result = Stage1Pass(None, None)
        repairs, i = 0, 0
        while i < len(cfg.stage1.epsilons):
            eps = cfg.stage1.epsilons[i]
            out = self._solve(ctx, mesh, taus, between, layout, eps, prev, seed, name)
            if not out.converged:
                # keep the previous ε's trajectory, if any
                return result if result.traj is not None else replace(result, out=out)
            traj = trajectory_of(ctx.problem.vehicle, out, mesh)
            solved = Stage1Pass(traj, out)
            if stop_crossing and solved.crosses(ctx):
                ctx.stage1_results.append(traj)
                return replace(solved, crossed=True)
            wider = self.slot_layout(ctx, traj, taus, layout, close_only=True)
            if wider is not None and repairs < cfg.stage1.slot_repairs and not ctx.out_of_time():
                layout, seed, prev, repairs = wider, traj, None, repairs + 1
                continue  # the same ε again, with the slots this result needs
            prev = out
            ctx.stage1_results.append(traj)
            result = solved
            ahead(traj)
            if not self._collides_at(ctx, traj, taus) or ctx.out_of_time():
                break
            i, repairs = i + 1, 0
        return result

    def _first_layout(self, ctx: Context, guess: Trajectory,
                      between: int) -> tuple[Mesh, np.ndarray, Trajectory, SlotLayout]:
        """`run`'s mesh, constraint points, seed and slots before its first solve."""
        mesh = Mesh.single(self.config.stage1.nodes)
        taus = Pseudospectral(mesh).constraint_taus(between)
        seed = guess.on_mesh(mesh)
        return mesh, taus, seed, self.slot_layout(ctx, seed, taus)

    @staticmethod
    def _exact(ctx: Context, layout: SlotLayout) -> MakktJ2:
        """The formulation that carries layout's slots and the scene's widest obstacle."""
        return MakktJ2(layout.slots, max_vertices(ctx.problem))

    def _solve(self, ctx: Context, mesh: Mesh, taus: np.ndarray, between: int, layout: SlotLayout, eps: float,
               prev: NlpOutcome | None, seed: Trajectory, name: str) -> NlpOutcome:
        """One ε: from the previous ε's solution, or from seed when there is none."""
        problem = ctx.problem
        layout, formulation = self._fitted(ctx, between, layout)
        nlp, build_s = self._nlp(ctx, between, formulation)
        call = nlp.new_call()
        set_ocp_bounds(call, problem, mesh, self.config.t_final_bounds_s)
        t_ref = seed.t_final_s if prev is None else float(prev.value("tf")[0, 0])
        times = PointTimes(0.5 * (taus + 1.0), t_ref) if problem.is_dynamic else None
        formulation.fill(call, layout, len(ctx.footprint_c), problem, times)
        formulation.set_bounds(call, layout, eps, ctx.margins(taus, eps, self.config.constraints.end_ramp,
                                                           self.config.moving.margin, self.config.moving.clearance_m))
        if prev is None:
            self._seed(call, ctx, seed, taus, layout)
        else:
            call.x0[:] = prev.x
        t = time.perf_counter()
        out = call.run(ctx.budget.deadline_s, ctx.budget.cancelled)
        ctx.record(name, StageKind.STAGE1, eps, self.config.stage1.nodes, out, time.perf_counter() - t, build_s)
        return out

    def slot_layout(
        self, ctx: Context, traj: Trajectory, taus: np.ndarray, previous: SlotLayout | None = None,
        close_only: bool = False,
    ) -> SlotLayout | None:
        """Per constraint point, the obstacles within `slot_horizon` footprint radii of the
        footprints that traj sweeps within ±`slot_window` of the point's time (a fraction of t_f:
        the solver moves points along the path as well as across it), nearest first, plus those
        of `previous`. close_only: None unless traj comes within half that distance of an
        obstacle that `previous` does not give its point."""
        cfg = self.config
        obstacles = ctx.problem.obstacles
        if not obstacles:
            return None if close_only else SlotLayout(np.full((len(taus), 0), -1))
        frac = np.linspace(0.0, 1.0, SLOT_SAMPLES)
        states, _ = traj.at(frac * traj.t_final_s)
        dist = ctx.obstacles.distances(states[:3].T, frac * traj.t_final_s)  # (samples, obstacles)
        window = np.abs(frac[None, :] - 0.5 * (taus[:, None] + 1.0)) <= cfg.stage1.slot_window
        near = np.where(window[:, :, None], dist[None, :, :], np.inf).min(axis=1)  # (points, obstacles)
        horizon = cfg.stage1.slot_horizon * footprint_radius(ctx.problem.vehicle)
        chosen = near <= horizon
        had = np.zeros_like(chosen)
        if previous is not None:
            for k, row in enumerate(previous.obstacle):
                had[k, row[row >= 0]] = True
        if close_only and not np.any((near <= 0.5 * horizon) & ~had):
            return None
        chosen |= had
        slots = int(np.max(chosen.sum(axis=1)))
        slots += slots % 2  # even slot counts only, so that similar scenes share one built NLP
        table = np.full((len(taus), slots), -1)
        for k in range(len(taus)):
            picked = np.flatnonzero(chosen[k])
            picked = picked[np.argsort(near[k, picked])]
            table[k, : len(picked)] = picked
        return SlotLayout(table)

    @staticmethod
    def _collides_at(ctx: Context, traj: Trajectory, taus: np.ndarray) -> bool:
        """Whether the footprint overlaps an obstacle at any of the constraint points."""
        if not ctx.problem.obstacles:
            return False
        times = 0.5 * traj.t_final_s * (taus + 1.0)
        states, _ = traj.at(times)
        return ctx.obstacles.first_overlap(states[:3].T, times) is not None

    def prebuild_steps(self, ctx: Context, slot_counts: tuple[int, ...], vertices: int) -> list[Callable[[], object]]:
        """One build each: the first pass's NLP for these slot counts, obstacles of up to `vertices`
        (among moving obstacles: those with slots only, the others are the static ones)."""
        between = self.config.stage1.between
        counts = [slots for slots in slot_counts if slots or not ctx.problem.is_dynamic]
        return [partial(self._nlp, ctx, between, MakktJ2(slots, max(4, vertices))) for slots in counts]

    def _key(self, ctx: Context, between: int, formulation: MakktJ2) -> tuple:
        key = ("stage1", ctx.problem.vehicle, ctx.problem.beta, self.config.stage1.nodes, between, formulation)
        # Without slots no obstacle enters the NLP, moving or not.
        return key + ("moving",) if ctx.problem.is_dynamic and formulation.slots else key

    def _nlp(self, ctx: Context, between: int, formulation: MakktJ2) -> tuple[BuiltNlp, float]:
        moving = ctx.problem.is_dynamic and formulation.slots > 0
        build = partial(self._build, ctx, between, formulation, moving)
        return self._cache.get(self._key(ctx, between, formulation), build, ctx.budget.left_s())

    def _fitted(self, ctx: Context, between: int, layout: SlotLayout) -> tuple[SlotLayout, MakktJ2]:
        """The layout and its formulation; but when that NLP is not in memory and making it ready
        would not fit in the time left, the narrowest wider one in memory (a scene with more
        obstacles near the path than the prebuilt NLPs carry), the layout padded with empty slots."""
        exact = self._exact(ctx, layout)
        key, left_s = self._key(ctx, between, exact), ctx.budget.left_s()
        if left_s is None or self._cache.cost_s(key) <= left_s:
            return layout, exact
        in_memory = set(self._cache.keys())
        stage1 = [k[5] for k in in_memory if isinstance(k, tuple) and k[:1] == ("stage1",)]
        wider = [f for f in stage1 if f.slots >= exact.slots and f.max_vertices >= exact.max_vertices
                 and self._key(ctx, between, f) in in_memory]
        if not wider:
            return layout, exact
        chosen = min(wider, key=lambda f: (f.slots, f.max_vertices))
        return layout.padded(chosen.slots), chosen

    def _build(self, ctx: Context, between: int, formulation: MakktJ2, moving: bool) -> BuiltNlp:
        cfg = self.config
        draft = declare_ocp(ctx.problem.vehicle, Mesh.single(cfg.stage1.nodes))
        b, ps = draft.builder, draft.transcription
        if formulation.slots:
            poses = ps.states_at(draft.syms, ps.constraint_taus(between), b)[:3, :]
            formulation.declare(b, poses, ctx.footprint_c, ctx.center_b, draft.syms.t_final if moving else None)
        options = dict(cfg.solver_options) | dict(cfg.stage1.solver_options)
        return finish_ocp(draft, ctx.problem.vehicle, ctx.problem.beta, cfg.solver, options, cfg.constraints.bound_between)

    @staticmethod
    def _seed(call: NlpCall, ctx: Context, seed: Trajectory, taus: np.ndarray, layout: SlotLayout) -> None:
        """Initial guess: the given trajectory, and for every filled slot the primal and dual
        solution of the exact (uncapped) MJ LP at the guessed pose (repeated vertices: p = 0,
        λ of the vertex they repeat)."""
        seed_ocp(call, seed, taus)
        if not layout.slots:
            return
        times = 0.5 * seed.t_final_s * (taus + 1.0)
        states, _ = seed.at(times)
        na, nb = len(ctx.footprint_c), max_vertices(ctx.problem)
        flat = layout.flat()
        p = np.zeros((na + nb, len(flat)))
        lam = np.zeros_like(p)
        v = np.zeros((3, len(flat)))
        problem = ctx.problem
        obstacles = problem.obstacles
        cols = np.flatnonzero(flat >= 0)

        def frame(col: int) -> np.ndarray:
            j, point = flat[col], col // layout.slots
            polygon = polygons_at(obstacles[j], problem.motion(j), times[point:point + 1])[0]
            return to_vehicle_frame(polygon, states[:3, point], ctx.center_b)

        frames = [frame(col) for col in cols]
        for col, kkt in zip(cols, mj_kkt_points(ctx.footprint_c, frames)):
            if kkt is None:
                continue
            n = na + len(obstacles[flat[col]])
            p[:n, col], lam[:n, col], v[:, col] = kkt
            lam[n:, col] = kkt[1][-1]
        call.set_x0("mk_p", p)
        call.set_x0("mk_lam", lam)
        call.set_x0("mk_v", v)
