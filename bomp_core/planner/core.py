"""The two-stage BOMP algorithm (Algorithm 1), with every result validated as it is driven.

Stage 1 solves the ε-MAKKT problem (eq. 20) on `stage1_nodes` LGL nodes for a decreasing ε
sequence until the trajectory is collision-free at its nodes (the paper's rule); each node
carries only the obstacles near the guess around it (fixed-structure slots). Stage 2 puts it on
its mesh (hp Radau segments with a break at every gear change, or the paper's 30 LGL nodes),
picks the active constraints (exact MJ ≤ J_a) at the nodes and at points between them, and
solves the APMJ problem (eq. 22) on their active points. The commands of the result are
integrated (`bomp_core.ocp.rollout`) and that motion is validated. Where it strays from the
collocated one, the mesh is refined by the segment errors (`bomp_core.ocp.refinement`); where it
touches an obstacle, stage 2 is solved again with denser constraint points in the node
intervals that touch (`local_refinement`; `stage2_between`, one entry per round). If that quick
path does not validate, stage 1 is solved again from the initial guess with constraint points
between its nodes, and stage 2 starts again from it. Only a validated motion is reported as a
success.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from enum import Enum
from typing import Any

import casadi as ca
import numpy as np
import shapely

from bomp_core.collision.makkt import ActiveConstraint, Apmj, MakktJ2, SlotLayout
from bomp_core.ocp.mesh import Mesh, Scheme
from bomp_core.ocp.refinement import (
    MeshErrors, gear_changes, grown, initial_mesh, method_order, redistributed, segment_errors, structure_size,
)
from bomp_core.ocp.rollout import Motion, motion_of
from bomp_core.geometry.polygons import footprints_at, polygon_array, wrap_angle
from bomp_core.collision.j2 import mj_eval, mj_kkt_point, to_vehicle_frame
from bomp_core.ocp.nlp import BuiltNlp, NlpCall, NlpOutcome
from bomp_core.ocp.shared import declare_ocp, finish_ocp, place_free_points, seed_ocp, set_ocp_bounds, trajectory_of
from bomp_core.model.problem import PlanningProblem, endpoint_collision
from bomp_core.ocp.trajectory import Trajectory
from bomp_core.ocp.transcription import Pseudospectral
from bomp_core.search.hybrid_astar import SearchConfig, goal_unreachable
from bomp_core.validation import ValidationReport, swept_contacts, validate
from bomp_core.search.warmstart import search_guess
from bomp_core.model.vehicles import footprint_array, footprint_center, footprint_radius

GUESS_SEGMENTS = 64


class MeshChoice(str, Enum):
    HP = "hp"
    PAPER = "paper"


DEFAULT_IPOPT: tuple[tuple[str, Any], ...] = (
    ("ipopt.print_level", 0),
    ("ipopt.sb", "yes"),
    ("print_time", False),
    ("ipopt.tol", 1e-8),
    ("ipopt.acceptable_tol", 1e-6),
    ("ipopt.acceptable_iter", 10),
    ("ipopt.max_iter", 3000),
    ("ipopt.linear_solver", "mumps"),
)


@dataclass(frozen=True)
class PlannerConfig:
    stage1_nodes: int = 15
    # Stage 2's transcription: HP, Radau segments with the controls linear across each (what a
    # robot executes), sized to t_f and refined by the integration error (bomp_core.ocp.refinement);
    # PAPER, one LGL segment of `paper_nodes` nodes, for the reproduction of the paper's table.
    mesh: MeshChoice = MeshChoice.HP
    paper_nodes: int = 30
    hp_nodes_per_segment: int = 4  # support points: 3 Radau points and the segment's end
    hp_segment_s: float = 0.5  # the longest segment the first mesh aims for
    hp_sizes: tuple[int, ...] = (12, 20, 32, 48)  # segment counts (one built NLP each)
    # When the executed motion strays more than integration_tolerance_m from the collocated one,
    # the mesh is refined (up to mesh_rounds times) where the segment error e_k exceeds
    # segment_tolerance_m (bomp_core.ocp.refinement).
    integration_tolerance_m: float = 0.01
    segment_tolerance_m: float = 0.0025
    mesh_rounds: int = 2
    epsilons: tuple[float, ...] = (0.1, 0.01, 0.001)
    active_threshold: float = 0.3  # J_a of Algorithm 1, step 9
    stage1_between: int = 0  # extra MAKKT constraint points inside each stage-1 node interval
    # When the quick path fails and its stage-1 result cuts an obstacle between nodes, stage 1 is
    # solved once more from the initial guess with this many points inside every node interval.
    stage1_dense_between: int = 1
    # Candidate APMJ points inside each stage-2 node interval, one entry per round: the first
    # round puts them in every interval; each refinement round raises the node intervals where
    # validation found contact (and, one level lower, their neighbours) to the next entry, with
    # up to `refine_pool` points in all (`local_refinement`). Contact too widespread for that means
    # the quick path's stage 2 is in the wrong place (the thorough path follows); on the thorough
    # path it falls back to the next entries up to `global_between_max` in every interval.
    stage2_between: tuple[int, ...] = (1, 3, 7, 15)
    refine_pool: int = 48
    global_between_max: int = 7
    stage2_slots: int = 2  # APMJ constraints per point (the nearest obstacles)
    # A caller's initial guess (e.g. the rest of the plan being driven, when replanning) goes
    # straight to stage 2; stage 1 runs only if that does not validate.
    direct_stage2: bool = True
    bound_between: int = 4  # points per node interval where state bounds are imposed too
    end_ramp: float = 0.15  # fraction of t_f over which the margin may ramp up near tight ends
    # Obstacles farther than this many footprint radii from the guessed path stay out of the NLP
    # until a result touches them.
    obstacle_horizon: float = 3.0
    # Stage 1 gives each constraint point only the obstacles within `slot_horizon` footprint radii
    # of the guess's footprints within ±`slot_window` (fraction of t_f) of the point's time, and
    # recomputes them from a result (up to `slot_repairs` times per ε) when it comes near another.
    slot_horizon: float = 1.0
    slot_window: float = 0.1
    slot_repairs: int = 2
    t_final_bounds_s: tuple[float, float] = (0.1, 600.0)
    t_final_guess_s: float | None = None
    # "search": a Hybrid A* path, timed (bomp_core.search.warmstart), falling back to "line" when the
    # search finds nothing; "line": start to goal along a straight line; "constant": the paper's
    # τ₀, the start state held for the whole horizon.
    initial_guess: str = "search"
    search: SearchConfig = SearchConfig()
    solver: str = "ipopt"
    solver_options: tuple[tuple[str, Any], ...] = DEFAULT_IPOPT
    # Stage 1 only seeds stage 2 and picks its active points, so it need not be solved tightly:
    # feasible to 1e-4 and a scaled optimality error of 1e-2. Its MAKKT problems are degenerate,
    # and IPOPT spends most of a tight solve creeping along a flat objective (t_f + ∫v² within
    # 0.2 % after a quarter of the iterations); the loose tolerance cut stage-1 time by a third.
    # The adaptive barrier update without the monotone fallback cut stage-1 iterations on crowded
    # scenes several-fold (a 56-obstacle room: 51 s → 7 s), where the monotone rule stalls with
    # heavy Hessian regularisation at ε = 0.01.
    stage1_solver_options: tuple[tuple[str, Any], ...] = (
        ("ipopt.tol", 1e-2), ("ipopt.constr_viol_tol", 1e-4), ("ipopt.compl_inf_tol", 1e-4),
        ("ipopt.mu_strategy", "adaptive"), ("ipopt.adaptive_mu_globalization", "never-monotone-mode"),
    )
    # Stage 2 starts next to its solution and converges in 15–65 iterations; a hundred mean it
    # is lost, and the thorough path (or the fallback) does better than more of the same.
    stage2_solver_options: tuple[tuple[str, Any], ...] = (
        ("ipopt.max_iter", 100), ("ipopt.mu_strategy", "adaptive"), ("ipopt.adaptive_mu_globalization", "never-monotone-mode"),
    )


@dataclass(frozen=True)
class StageStats:
    name: str
    epsilon: float | None
    nodes: int
    iterations: int
    status: str
    solve_s: float
    build_s: float
    n_variables: int
    n_constraints: int

    def as_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


@dataclass(frozen=True)
class PlanResult:
    status: str  # "success", "partial" (validated, not the final stage) or "failed"
    reason: str
    problem: PlanningProblem
    trajectory: Motion | None = None  # what is executed: the integration of its commands, validated
    stage1: Trajectory | None = None
    stages: tuple[StageStats, ...] = ()
    total_s: float = 0.0
    validation: ValidationReport | None = None
    unvalidated: Motion | None = None  # the best failed candidate, for diagnosis only
    collocated: Trajectory | None = None  # the collocation solution whose commands `trajectory` executes

    @property
    def ok(self) -> bool:
        return self.status == "success"

    @property
    def objective(self) -> float:
        """β t_f + (1 − β) ∫ v² dt of the returned trajectory."""
        return objective_value(self.trajectory, self.problem.beta) if self.trajectory else math.nan

    @property
    def v_star(self) -> float:
        """The paper's reported value t_f + ∫ v² dt."""
        return objective_value(self.trajectory, 0.5) * 2.0 if self.trajectory else math.nan


def objective_value(motion: Motion, beta: float) -> float:
    """β t_f + (1 − β) ∫ v² dt of the executed motion."""
    return beta * motion.t_final_s + (1.0 - beta) * motion.integral_v2()


@dataclass(frozen=True)
class _Candidate:
    """A collocated solution, the motion its commands produce and that motion's validation."""

    traj: Trajectory
    motion: Motion
    report: ValidationReport

    @property
    def ok(self) -> bool:
        return self.report.ok

    def translated(self, dx: float, dy: float) -> _Candidate:
        return _Candidate(self.traj.translated(dx, dy), self.motion.translated(dx, dy), self.report)


@dataclass(frozen=True)
class _Solved:
    best: _Candidate | None
    stage1: Trajectory | None
    status: str
    reason: str


@dataclass(frozen=True)
class _Stage1Pass:
    traj: Trajectory | None
    out: NlpOutcome | None  # the last solver outcome (of the failed solve when traj is None)
    collides: bool  # the trajectory overlaps an obstacle somewhere between its points


@dataclass
class _Context:
    problem: PlanningProblem  # in the local frame: start position at the origin
    footprint_c: np.ndarray
    center_b: np.ndarray
    stages: list[StageStats] = field(default_factory=list)
    deadline_s: float = math.inf  # time.perf_counter() value at which to give up
    fallback: _Candidate | None = None  # a stage-1 result whose motion passed the full validation

    def out_of_time(self) -> bool:
        return time.perf_counter() > self.deadline_s


class BompPlanner:
    """Plans with Algorithm 1. Holds the built stage-1 NLPs, keyed by problem structure."""

    def __init__(self, config: PlannerConfig | None = None) -> None:
        self.config = config or PlannerConfig()
        self._cache: dict[tuple, BuiltNlp] = {}

    # ------------------------------------------------------------------ public
    def plan(
        self, problem: PlanningProblem, initial_guess: Trajectory | Motion | None = None,
        time_limit_s: float | None = None,
    ) -> PlanResult:
        """Plan; status "success" (validated optimum), "partial" (the budget ran out or stage 2
        failed, and `trajectory` is an earlier result that did validate) or "failed".
        initial_guess: e.g. the rest of the plan being driven; it goes straight to stage 2."""
        t0 = time.perf_counter()
        deadline = t0 + time_limit_s if time_limit_s is not None else math.inf
        blocked = endpoint_collision(problem)
        if blocked:
            return PlanResult("failed", f"infeasible: {blocked}", problem)
        dx, dy = -problem.start.pose.x, -problem.start.pose.y
        local = problem.translated(dx, dy)
        stages: list[StageStats] = []
        if initial_guess is not None:
            guess = initial_guess.translated(dx, dy)
        else:
            guess = self._default_guess(local, stages, deadline)
        if guess is None:
            reason = "infeasible: goal unreachable (no passage even for the footprint's inscribed disc)"
            return PlanResult("failed", reason, problem, stages=tuple(stages), total_s=time.perf_counter() - t0)
        direct = initial_guess is not None and self.config.direct_stage2
        solved = self._solve_relevant(local, guess, stages, deadline, direct)
        if initial_guess is not None and solved.status == "failed" and time.perf_counter() < deadline:
            # Stage 2 from the caller's guess (the rest of a plan, from a pose it no longer starts
            # at) did not validate: the whole algorithm from the planner's own guess, as for a new
            # goal (a collision-free search path from where the robot is, not the old plan's).
            own = self._default_guess(local, stages, deadline)
            if own is not None:
                solved = self._solve_relevant(local, own, stages, deadline, False)
        # Validation is translation-invariant, so the local-frame report stands for the caller's frame.
        best = solved.best.translated(-dx, -dy) if solved.best is not None else None
        stage1 = solved.stage1.translated(-dx, -dy) if solved.stage1 is not None else None
        status, reason = solved.status, solved.reason
        if status in ("success", "partial") and (best is None or not best.ok):
            status, reason = "failed", "validation failed"
        validated = status in ("success", "partial")
        return PlanResult(
            status, reason, problem, best.motion if validated else None, stage1, tuple(stages),
            time.perf_counter() - t0, best.report if best else None,
            unvalidated=best.motion if best and not validated else None, collocated=best.traj if best else None,
        )

    def _solve_relevant(
        self, local: PlanningProblem, guess: Trajectory | Motion, stages: list[StageStats], deadline_s: float,
        direct: bool,
    ) -> _Solved:
        """Plan against the obstacles near the guess only (the paper's step-9 idea applied to
        whole obstacles); obstacles the result then touches are added and the plan is repeated."""
        center_b = footprint_center(local.vehicle)
        footprint_c = footprint_array(local.vehicle) - center_b
        included = self._relevant_obstacles(local, guess)
        while True:
            order = sorted(included)
            sub = replace(local, obstacles=tuple(local.obstacles[i] for i in order))
            ctx = _Context(sub, footprint_c, center_b, stages, deadline_s)
            solved = self._solve(ctx, guess, direct)
            if solved.best is None or ctx.out_of_time() or order == list(range(len(local.obstacles))):
                return solved  # numbering already the caller's when every obstacle was included
            best = solved.best
            full = validate(local, best.motion, best.traj)
            missing = {c.obstacle for c in full.collisions} - included
            if not missing:
                checked = _Candidate(best.traj, best.motion, full)
                if full.ok:
                    return replace(solved, best=checked)
                return _Solved(checked, solved.stage1, "failed", "validation failed: " + "; ".join(full.reasons))
            included |= missing

    def _relevant_obstacles(self, problem: PlanningProblem, guess: Trajectory) -> set[int]:
        """Obstacles within `obstacle_horizon` footprint radii of the guessed footprints."""
        if not problem.obstacles:
            return set()
        radius = footprint_radius(problem.vehicle)
        states, _ = guess.at(np.linspace(0.0, guess.t_final_s, 60))
        swept = shapely.union_all(shapely.polygons(footprints_at(footprint_array(problem.vehicle), states[:3].T)))
        obstacles = polygon_array(problem.obstacles)
        near = shapely.distance(obstacles, swept) <= self.config.obstacle_horizon * radius
        return set(np.flatnonzero(near).tolist())

    # ------------------------------------------------------------------ algorithm
    def _solve(self, ctx: _Context, guess: Trajectory | Motion, direct: bool = False) -> _Solved:
        """The best candidate, the stage-1 trajectory, status and reason, in the local frame.

        direct: the guess is itself a good approximate solution (the rest of a validated plan), so
        it takes stage 1's role: APMJ on its active points, and nothing more (see `plan`).
        """
        cfg = self.config
        guess = _anchored(_as_trajectory(guess), ctx.problem)
        if direct and cfg.stage2_between:
            best, reason = self._stage2_rounds(ctx, guess.on_mesh(self._stage2_mesh(guess)), cfg.stage2_between[:1],
                                               "stage2-direct")
            if best is not None and best.ok:
                return _Solved(best, None, "success", "validated")
            return _Solved(best, None, "failed", reason)  # the caller falls back to its own guess
        # Algorithm 1 as the paper states it: stage 1 stops at the first ε whose trajectory is
        # collision-free at its constraint points; stage 2 and its first refinement rounds follow.
        first = self._stage1_pass(ctx, guess, cfg.stage1_between, "stage1", cfg.epsilons)
        if first.traj is None:
            out1 = first.out
            why = "time limit reached" if ctx.out_of_time() else f"stage 1 solver failed ({out1.status if out1 else 'not run'})"
            return _Solved(None, None, "failed", why)
        seed = first.traj.on_mesh(self._stage2_mesh(first.traj))
        best, reason = self._stage2_rounds(ctx, seed, cfg.stage2_between)
        if best is not None and best.ok:
            return _Solved(best, first.traj, "success", "validated")
        # Otherwise the thorough path: a stage 1 that still cuts an obstacle between its points is
        # solved again from the initial guess with MAKKT points between its nodes too, and stage 2
        # starts again from it.
        stage1 = first.traj
        if first.collides and not ctx.out_of_time():
            stage1 = self._stage1_thorough(ctx, guess, first)
            seed = stage1.on_mesh(self._stage2_mesh(stage1))
            best, reason = self._stage2_rounds(ctx, seed, cfg.stage2_between, "stage2-thorough", widen=True)
        if best is not None and best.ok:
            return _Solved(best, stage1, "success", "validated")
        if ctx.fallback is not None:
            return _Solved(ctx.fallback, stage1, "partial", f"{reason}; returning the validated stage-1 trajectory")
        return _Solved(best, stage1, "failed", reason)

    def _stage2_rounds(
        self, ctx: _Context, seed: Trajectory, rounds: tuple[int, ...], name: str = "stage2", widen: bool = False
    ) -> tuple[_Candidate | None, str]:
        """Stage 2 with refinement of the mesh and of the constraint points.

        After every solve the commands are integrated and validated. Where the motion strays
        from the collocated one (integration error over `integration_tolerance_m`), the mesh is
        refined by its segment errors (`_refined_mesh`) and the round repeated on it. Where the
        motion touches an obstacle, the next round adds denser constraint points there
        (`local_refinement`; the first round has rounds[0] points in every node interval).
        widen: when contact is too widespread for that, refine in every interval instead of
        giving up (and after a failed first solve, try the next round). Refinement stops once a
        round's solve fails or its t_f exceeds its seed's by more than half (a result pushed off
        its seed's path, which denser points only make costlier: a detour, or a lost solve).
        Returns the last candidate and the reason of a failure."""
        best: _Candidate | None = None
        report: ValidationReport | None = None  # what the next constraint layout answers to
        reason = "stage 2 not run"
        between, levels = None, {}  # levels: node interval → points inside it
        attempt, mesh_round, label = 0, 0, name
        while attempt < len(rounds):
            if ctx.out_of_time():
                return best, "time limit reached"
            layout = self._round_layout(best.traj if best else None, report, levels, rounds[attempt], attempt, between, widen)
            if layout is None:
                return best, reason
            between, free = layout
            traj, out = self._stage2(ctx, seed, between, label, free)
            if traj is None:
                reason = "time limit reached" if ctx.out_of_time() else f"stage 2 solver failed ({out.status})"
                if best is None and widen:
                    attempt, label = attempt + 1, f"{name}-refine{attempt + 1}"
                    continue  # the last resort: denser points everywhere may still converge
                return best, reason
            lost = traj.t_final_s > 1.5 * seed.t_final_s
            best = self._check(ctx, traj)
            finer = self._refined_mesh(ctx, best, mesh_round)
            if finer is not None:  # the same round on a finer mesh, from this solution
                seed, mesh_round, label = traj.on_mesh(finer), mesh_round + 1, f"{name}-mesh{mesh_round + 1}"
                report, between, levels = None, None, {}
                continue
            if best.ok:
                return best, "validated"
            reason = "validation failed: " + "; ".join(best.report.reasons)
            if lost:
                return best, reason
            seed, report = traj, best.report  # nearer the optimum than stage 1, and contact only in places
            attempt, label = attempt + 1, f"{name}-refine{attempt + 1}"
        return best, reason

    def _refined_mesh(self, ctx: _Context, cand: _Candidate, rounds_done: int) -> Mesh | None:
        """A finer mesh when the candidate's motion strays from its collocation by more than
        `integration_tolerance_m`: the breaks redistributed by the segment errors, or the next
        structure size (`bomp_core.ocp.refinement`); None when the mesh is fine, or may not change."""
        cfg = self.config
        mesh = cand.traj.mesh
        if mesh.scheme is not Scheme.LGR or rounds_done >= cfg.mesh_rounds:
            return None
        if not cand.report.integration_error_m > cfg.integration_tolerance_m:
            return None
        if swept_contacts(ctx.problem, cand.traj):
            return None  # the solution itself is in contact: constraint points, not the mesh, are wanting
        errors = segment_errors(cand.traj, ctx.problem.vehicle, footprint_radius(ctx.problem.vehicle),
                                cfg.segment_tolerance_m)
        if errors.ok:
            errors = MeshErrors(errors.per_segment_m, 0.5 * errors.max_m)  # the sum is what strays
        order = method_order(mesh)
        cusps = gear_changes(cand.traj)
        finer = redistributed(mesh, errors, cusps, order)
        if finer is None:
            bigger = grown(mesh, errors, cfg.hp_sizes, order)
            finer = initial_mesh(bigger, cand.traj) if bigger is not None else None
        return finer

    def _check(self, ctx: _Context, traj: Trajectory, clearance: bool = True) -> _Candidate:
        """The motion traj commands, validated."""
        motion = motion_of(traj, ctx.problem.vehicle)
        return _Candidate(traj, motion, validate(ctx.problem, motion, traj, clearance=clearance))

    def _stage2_mesh(self, seed: Trajectory) -> Mesh:
        """Stage 2's first mesh: the paper's single segment, or hp segments of at most
        `hp_segment_s` (as far as the sizes reach) with a break at every gear change of the seed."""
        cfg = self.config
        if cfg.mesh is MeshChoice.PAPER:
            return Mesh.single(cfg.paper_nodes)
        size = structure_size(seed.t_final_s, cfg.hp_segment_s, cfg.hp_sizes)
        return initial_mesh(Mesh.uniform(size, cfg.hp_nodes_per_segment), seed)

    def _round_layout(
        self, last: Trajectory | None, report: ValidationReport | None, levels: dict[int, int], density: int,
        attempt: int, between: int | None, widen: bool,
    ) -> tuple[int, np.ndarray] | None:
        """Constraint points of a stage-2 round as (points inside every node interval, free
        points), or None to stop: the first round (no report) has `density` in every interval;
        a refinement round adds free points where the report asks (`local_refinement`) or, once
        they do not fit the pool and only with widen, `density` in every interval."""
        cfg = self.config
        base = cfg.stage2_between[0]
        if report is None:
            return density, np.empty(0)
        times = _refine_times(report)
        if not times:
            return None  # denser points cannot fix the goal or a node
        if between in (None, base):  # no round in every interval denser than the first yet
            previous = cfg.stage2_between[attempt - 1] if attempt > 0 else base
            hits = 2.0 * np.array(times) / last.t_final_s - 1.0
            free = local_refinement(last.tau, hits, levels, density, previous, base, cfg.refine_pool)
            if free is not None:
                return base, free
        if not widen or density > cfg.global_between_max:
            return None
        return density, np.empty(0)

    def _stage1_thorough(self, ctx: _Context, guess: Trajectory, first: _Stage1Pass) -> Trajectory:
        """Stage 1 once more from the initial guess, with `stage1_dense_between` MAKKT points inside
        every node interval, down the ε sequence to the first result free at all its points; the
        first pass's result when that fails. Not from the first pass's result: it cuts obstacles
        between nodes, and an ε continuation from it stays in its homotopy (measured: a U bay and
        an L corner then fail, or take 3–5 s, where this validates in 1–1.6 s)."""
        cfg = self.config
        if cfg.stage1_dense_between <= cfg.stage1_between:
            return first.traj
        dense = self._stage1_pass(ctx, guess, cfg.stage1_dense_between, "stage1-dense", cfg.epsilons)
        return dense.traj if dense.traj is not None else first.traj

    def _stage1_pass(
        self, ctx: _Context, guess: Trajectory, between: int, name: str, epsilons: tuple[float, ...]
    ) -> _Stage1Pass:
        """The ε loop on one constraint-point layout, stopping at the first ε whose result is
        collision-free at the constraint points (the paper's test).

        Each point carries only the obstacles near the guess around it (`_slot_layout`); when a
        result comes close to an obstacle its point does not carry, the slots are recomputed from
        that result and the same ε is solved again."""
        cfg = self.config
        problem = ctx.problem
        mesh = Mesh.single(cfg.stage1_nodes)
        taus = Pseudospectral(mesh).constraint_taus(between)
        seed = guess.on_mesh(mesh)
        layout = self._slot_layout(ctx, seed, taus)
        prev = None
        result = _Stage1Pass(None, None, True)
        repairs, i = 0, 0
        while i < len(epsilons):
            eps = epsilons[i]
            nlp, build_s = self._stage1_nlp(ctx, between, layout)
            call = nlp.new_call()
            set_ocp_bounds(call, ctx.problem, mesh, self.config.t_final_bounds_s)
            formulation = MakktJ2(layout.slots, _max_vertices(problem))
            formulation.fill(call, layout, len(ctx.footprint_c), problem.obstacles)
            formulation.set_bounds(call, layout, eps, self._margins(ctx, taus, eps))
            if prev is None:
                self._seed_stage1(call, ctx, seed, taus, layout)
            else:
                call.x0[:] = prev.x
            t = time.perf_counter()
            out = call.run(ctx.deadline_s)
            ctx.stages.append(self._stats(name, eps, cfg.stage1_nodes, out, time.perf_counter() - t, build_s))
            if not out.success and out.status not in ("Solved_To_Acceptable_Level",):
                # keep the previous ε's trajectory, if any
                return result if result.traj is not None else replace(result, out=out)
            traj = trajectory_of(problem.vehicle, out, mesh)
            wider = self._slot_layout(ctx, traj, taus, layout, close_only=True)
            if wider is not None and repairs < cfg.slot_repairs and not ctx.out_of_time():
                layout, seed, prev, repairs = wider, traj, None, repairs + 1
                continue  # the same ε again, with the slots this result needs
            prev = out
            cand = self._check(ctx, traj, clearance=False)
            if cand.ok:
                ctx.fallback = cand
            result = _Stage1Pass(traj, out, bool(swept_contacts(problem, traj)))
            if not self._collides_at(ctx, traj, taus) or ctx.out_of_time():
                break
            i, repairs = i + 1, 0
        return result

    def _slot_layout(
        self, ctx: _Context, traj: Trajectory, taus: np.ndarray, previous: SlotLayout | None = None,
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
        frac = np.linspace(0.0, 1.0, 121)
        states, _ = traj.at(frac * traj.t_final_s)
        feet = shapely.polygons(footprints_at(footprint_array(ctx.problem.vehicle), states[:3].T))
        dist = shapely.distance(feet[:, None], polygon_array(obstacles)[None, :])  # (samples, obstacles)
        window = np.abs(frac[None, :] - 0.5 * (taus[:, None] + 1.0)) <= cfg.slot_window
        near = np.where(window[:, :, None], dist[None, :, :], np.inf).min(axis=1)  # (points, obstacles)
        horizon = cfg.slot_horizon * footprint_radius(ctx.problem.vehicle)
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

    def _collides_at(self, ctx: _Context, traj: Trajectory, taus: np.ndarray) -> bool:
        """Whether the footprint overlaps an obstacle at any of the constraint points."""
        if not ctx.problem.obstacles:
            return False
        states, _ = traj.at(0.5 * traj.t_final_s * (taus + 1.0))
        feet = shapely.polygons(footprints_at(footprint_array(ctx.problem.vehicle), states[:3].T))
        obstacles = polygon_array(ctx.problem.obstacles)
        return bool(shapely.intersects(feet[:, None], obstacles[None, :]).any())

    def _stage2(
        self, ctx: _Context, seed: Trajectory, between: int, name: str, free_taus: np.ndarray | None = None
    ) -> tuple[Trajectory | None, NlpOutcome]:
        """APMJ on the nodes, `between` points inside every node interval and the points
        free_taus (on the NLP's pool of `refine_pool` free points; unused ones carry no
        constraint)."""
        cfg = self.config
        problem = ctx.problem
        formulation = Apmj(cfg.stage2_slots)
        free_taus = np.empty(0) if free_taus is None else free_taus
        pool = cfg.refine_pool if len(free_taus) else 0
        nlp, build_s = self._stage2_nlp(ctx, seed.mesh, between, pool)
        fixed = Pseudospectral(seed.mesh).constraint_taus(between)
        unused = np.full(pool - len(free_taus), -1.0)
        taus = np.concatenate([fixed, free_taus, unused])
        active = self._active_constraints(ctx, seed, taus[: len(taus) - len(unused)]) + [[] for _ in unused]
        margins = self._margins(ctx, taus, 0.0)
        call = nlp.new_call()
        # Stage 1 (or the plan being replaced) chose how far to turn; stage 2 refines, so it stays
        # on that terminal-heading branch (no extra turn in place, see set_ocp_bounds).
        set_ocp_bounds(call, ctx.problem, seed.mesh, self.config.t_final_bounds_s, float(seed.states[2, -1]))
        formulation.fill(
            call, len(taus), active, ctx.footprint_c, problem.obstacles,
            [[margins[a.obstacle, i] for a in acts] for i, acts in enumerate(active)],
        )
        seed_ocp(call, seed, fixed)
        if pool:
            place_free_points(call, seed, taus[len(fixed):])
        t = time.perf_counter()
        out = call.run(ctx.deadline_s)
        ctx.stages.append(self._stats(name, None, seed.mesh.n_nodes, out, time.perf_counter() - t, build_s))
        if not out.success and out.status != "Solved_To_Acceptable_Level":
            return None, out
        return trajectory_of(problem.vehicle, out, seed.mesh), out

    def _margins(self, ctx: _Context, taus: np.ndarray, epsilon: float) -> np.ndarray:
        """Lower bounds on MJ − ε per (obstacle, τ): δ, except near a start or goal pose that
        itself clears an obstacle by less than ε + δ. There the bound ramps linearly from 90 % of
        that end's own value to ε + δ over the first (last) `end_ramp` of the time span, so a
        robot that starts close to a wall may still leave it."""
        problem = ctx.problem
        delta = problem.safety_margin
        ramp = self.config.end_ramp
        s = 0.5 * (np.asarray(taus) + 1.0)
        out = np.full((len(problem.obstacles), len(s)), delta)
        ends = ((problem.start.pose.as_array(), s), (problem.goal.pose.as_array(), 1.0 - s))
        for j, obs in enumerate(problem.obstacles):
            for pose, dist in ends:
                j_end = mj_eval(ctx.footprint_c, to_vehicle_frame(obs, pose, ctx.center_b)).value
                target = epsilon + delta
                if j_end >= target:
                    continue
                w = np.clip(dist / ramp, 0.0, 1.0)
                bound = 0.9 * j_end + w * (target - 0.9 * j_end) - epsilon
                out[j] = np.minimum(out[j], bound)
        return out

    # ------------------------------------------------------------------ active sets
    def _active_constraints(self, ctx: _Context, traj: Trajectory, taus: np.ndarray) -> list[list[ActiveConstraint]]:
        """Steps 9–10: per constraint point, the obstacles with exact MJ ≤ J_a, nearest first,
        with their active points (eq. 16)."""
        states, _ = traj.at(0.5 * traj.t_final_s * (taus + 1.0))
        candidates = self._within_reach(ctx, states[:3])
        found = []
        for k, tau in enumerate(taus):
            acts = [self._active_at(ctx, states[:3, k], j, ctx.problem.obstacles[j], float(tau)) for j in candidates[k]]
            found.append(sorted((a for a in acts if a is not None), key=lambda a: a.value))
        return found

    def _within_reach(self, ctx: _Context, poses: np.ndarray) -> list[np.ndarray]:
        """Per pose, the obstacles that can have MJ ≤ J_a at all: MJ ≤ J_a needs σ* ≥ 1 − J_a, so
        some obstacle point within r_max / (1 − J_a) of the footprint centre (r_max the largest
        centre-to-vertex distance). A cheap vectorized distance test spares most exact MJ
        evaluations."""
        if not ctx.problem.obstacles:
            return [np.empty(0, dtype=int)] * poses.shape[1]
        reach = np.max(np.linalg.norm(ctx.footprint_c, axis=1)) / max(1.0 - self.config.active_threshold, 1e-6)
        c, s = np.cos(poses[2]), np.sin(poses[2])
        cx = poses[0] + c * ctx.center_b[0] - s * ctx.center_b[1]
        cy = poses[1] + s * ctx.center_b[0] + c * ctx.center_b[1]
        centres = shapely.points(np.column_stack([cx, cy]))
        obstacles = polygon_array(ctx.problem.obstacles)
        dist = shapely.distance(centres[:, None], obstacles[None, :])
        return [np.flatnonzero(row <= reach * (1.0 + 1e-9)) for row in dist]

    def _active_at(self, ctx: _Context, pose: np.ndarray, j: int, obs: np.ndarray, tau: float) -> ActiveConstraint | None:
        b_pts = to_vehicle_frame(obs, pose, ctx.center_b)
        ev = mj_eval(ctx.footprint_c, b_pts)
        if not ev.active_a or ev.value > self.config.active_threshold:
            return None
        x, y = _active_weights(ctx.footprint_c[list(ev.active_a)], b_pts[list(ev.active_b)])
        return ActiveConstraint(tau, j, ev.active_a, ev.active_b, tuple(x), tuple(y), ev.value)

    # ------------------------------------------------------------------ NLP assembly
    def _stage1_nlp(self, ctx: _Context, between: int, layout: SlotLayout) -> tuple[BuiltNlp, float]:
        cfg = self.config
        formulation = MakktJ2(layout.slots, _max_vertices(ctx.problem))
        key = ("stage1", ctx.problem.vehicle, ctx.problem.beta, cfg.stage1_nodes, between, formulation)
        return self._cached(key, lambda: self._build_stage1(ctx, between, formulation))

    def _stage2_nlp(self, ctx: _Context, mesh: Mesh, between: int, pool: int) -> tuple[BuiltNlp, float]:
        cfg = self.config
        key = ("stage2", ctx.problem.vehicle, ctx.problem.beta, mesh.structure, between, pool, cfg.stage2_slots)
        return self._cached(key, lambda: self._build_stage2(ctx, mesh, between, pool))

    def _cached(self, key: tuple, build) -> tuple[BuiltNlp, float]:
        """The NLP for key and the seconds spent building it now (0 when it was cached)."""
        if key in self._cache:
            return self._cache[key], 0.0
        t = time.perf_counter()
        self._cache[key] = build()
        return self._cache[key], time.perf_counter() - t

    def _build_stage1(self, ctx: _Context, between: int, formulation: MakktJ2) -> BuiltNlp:
        cfg = self.config
        draft = declare_ocp(ctx.problem.vehicle, Mesh.single(cfg.stage1_nodes))
        b, ps = draft.builder, draft.transcription
        if formulation.slots:
            poses = ps.states_at(draft.syms, ps.constraint_taus(between), b)[:3, :]
            formulation.declare(b, poses, ctx.footprint_c, ctx.center_b)
        options = dict(cfg.solver_options) | dict(cfg.stage1_solver_options)
        return finish_ocp(draft, ctx.problem.vehicle, ctx.problem.beta, cfg.solver, options, cfg.bound_between)

    def _build_stage2(self, ctx: _Context, mesh: Mesh, between: int, pool: int) -> BuiltNlp:
        cfg = self.config
        draft = declare_ocp(ctx.problem.vehicle, mesh)
        ps = draft.transcription
        taus = ps.constraint_taus(between)
        poses = ps.states_at(draft.syms, taus, draft.builder)[:3, :]
        if pool:
            poses = ca.horzcat(poses, ps.states_at_free(draft.syms, draft.builder, pool)[:3, :])
        Apmj(cfg.stage2_slots).declare(draft.builder, poses, ctx.center_b)
        options = dict(cfg.solver_options) | dict(cfg.stage2_solver_options)
        return finish_ocp(draft, ctx.problem.vehicle, ctx.problem.beta, cfg.solver, options, cfg.bound_between)

    def _seed_stage1(self, call: NlpCall, ctx: _Context, seed: Trajectory, taus: np.ndarray, layout: SlotLayout) -> None:
        """Initial guess: the given trajectory, and for every filled slot the primal and dual
        solution of the exact (uncapped) MJ LP at the guessed pose (repeated vertices: p = 0,
        λ of the vertex they repeat)."""
        seed_ocp(call, seed, taus)
        if not layout.slots:
            return
        states, _ = seed.at(0.5 * seed.t_final_s * (taus + 1.0))
        na, nb = len(ctx.footprint_c), _max_vertices(ctx.problem)
        flat = layout.flat()
        p = np.zeros((na + nb, len(flat)))
        lam = np.zeros_like(p)
        v = np.zeros((3, len(flat)))
        for col, j in enumerate(flat):
            if j < 0:
                continue
            obs = ctx.problem.obstacles[j]
            kkt = mj_kkt_point(ctx.footprint_c, to_vehicle_frame(obs, states[:3, col // layout.slots], ctx.center_b))
            if kkt is None:
                continue
            n = na + len(obs)
            p[:n, col], lam[:n, col], v[:, col] = kkt
            lam[n:, col] = kkt[1][-1]
        call.set_x0("mk_p", p)
        call.set_x0("mk_lam", lam)
        call.set_x0("mk_v", v)

    def _default_guess(
        self, problem: PlanningProblem, stages: list[StageStats] | None = None, deadline_s: float = math.inf
    ) -> Trajectory | None:
        """τ₀ of Algorithm 1, None when the search proves the goal unreachable. "search" is a
        collision-free Hybrid A* path in the right homotopy;
        "constant" is the paper's: the start state held, zero controls; "line" runs the body origin
        along the straight segment to the goal (heading turning the short way) at half the speed
        limit."""
        kind = self.config.initial_guess
        if kind == "search":
            t = time.perf_counter()
            search = self.config.search
            if math.isfinite(deadline_s):  # the search shares the plan's time budget
                budget = max(0.0, deadline_s - time.perf_counter())
                search = replace(search, time_limit_s=min(search.time_limit_s, budget))
            found = search_guess(problem, self.config.stage1_nodes, search)
            if stages is not None:
                status = "found" if found else "no path (straight-line guess instead)"
                its = found[1].expansions if found else 0
                stages.append(StageStats("search", None, self.config.stage1_nodes, its, status,
                                         time.perf_counter() - t, 0.0, 0, 0))
            if found is not None:
                return found[0]
            if goal_unreachable(problem, self.config.search):
                return None
            kind = "line"
        return self._simple_guess(problem, kind)

    def _simple_guess(self, problem: PlanningProblem, kind: str) -> Trajectory:
        vehicle = problem.vehicle
        n = self.config.stage1_nodes
        start = problem.start.pose.as_array()
        goal = problem.goal.pose.as_array()
        dist = math.hypot(*(goal[:2] - start[:2]))
        tf = self.config.t_final_guess_s or max(2.0, 2.0 * dist / vehicle.v_max_mps)
        x = np.zeros((len(vehicle.state_names), n))
        u = np.zeros((len(vehicle.control_names), n))
        x[:3] = start[:, None]
        if len(x) > 3 and problem.start.steer_rad is not None:
            x[3] = problem.start.steer_rad
        if kind == "line":
            s = Mesh.single(n).node_s
            x[:2] = start[:2, None] + s[None, :] * (goal[:2] - start[:2])[:, None]
            x[2] = start[2] + s * float(wrap_angle(goal[2] - start[2]))
            u[0, 1:-1] = dist / tf
        elif kind != "constant":
            raise ValueError(f"initial_guess must be 'search', 'line' or 'constant', got {kind!r}")
        return Trajectory(vehicle.state_names, vehicle.control_names, x, u, tf)

    @staticmethod
    def _stats(name: str, eps: float | None, nodes: int, out: NlpOutcome, solve_s: float, build_s: float) -> StageStats:
        return StageStats(name, eps, nodes, out.iterations, out.status, solve_s, build_s, out.nlp.nx, out.nlp.ng)


def local_refinement(
    tau: np.ndarray, hits: np.ndarray, levels: dict[int, int], density: int, previous: int, base: int, pool: int
) -> np.ndarray | None:
    """Constraint points for a local refinement round on LGL nodes tau: every node interval that
    contains one of the times `hits` (in τ) gets `density` equally spaced points inside it, its
    two neighbours `previous` (the solution moves a little between rounds). levels holds each
    interval's count across rounds (raised in place; never lowered). Returns the points, sorted,
    that the base layout (`base` points inside every interval) lacks, or None when they are more
    than `pool`."""
    last = len(tau) - 2
    for i in set(np.clip(np.searchsorted(tau, hits, side="right") - 1, 0, last).tolist()):
        for j, d in ((i - 1, previous), (i + 1, previous), (i, density)):
            if 0 <= j <= last:
                levels[j] = max(levels.get(j, base), d)
    have = {round(float(t), 12) for t in _between(tau, base)}
    extra = set()
    for i, d in levels.items():
        frac = np.arange(1, d + 1) / (d + 1)
        extra |= {round(float(t), 12) for t in tau[i] + frac * (tau[i + 1] - tau[i])}
    points = np.array(sorted(extra - have))
    return points if len(points) <= pool else None


def _between(tau: np.ndarray, between: int) -> np.ndarray:
    """The points tau plus `between` equally spaced points inside every interval between them."""
    frac = np.arange(1, between + 1) / (between + 1)
    inner = (tau[:-1, None] + frac[None, :] * np.diff(tau)[:, None]).ravel()
    return np.sort(np.concatenate([tau, inner]))


def _refine_times(report: ValidationReport) -> list[float]:
    """The times at which a failed validation asks for denser constraint points: contact, and
    state bounds exceeded between nodes."""
    return [c.time_s for c in report.collisions] + list(report.bound_violation_times_s)


def _max_vertices(problem: PlanningProblem) -> int:
    """Vertices per stage-1 slot: the largest obstacle's, at least 4 (boxes), so that most scenes
    share a built NLP."""
    return max([4, *(len(o) for o in problem.obstacles)])


def _as_trajectory(guess: Trajectory | Motion) -> Trajectory:
    """A caller's guess as a collocated trajectory: a Motion on linear segments between its
    samples (at most GUESS_SEGMENTS of them), which keeps its gear changes."""
    if isinstance(guess, Trajectory):
        return guess
    knots = guess.times_s[np.linspace(0, len(guess.times_s) - 1, min(GUESS_SEGMENTS, len(guess.times_s) - 1) + 1).astype(int)]
    mesh = Mesh(tuple(knots / guess.t_final_s), (2,) * (len(knots) - 1), Scheme.LGR)
    return guess.on_mesh(mesh)


def _anchored(guess: Trajectory, problem: PlanningProblem, fade: float = 0.3) -> Trajectory:
    """The guess moved to begin exactly at the start: the offset at t = 0 fades out linearly over
    the first `fade` of the time span. A replan's guess (the rest of the plan) begins where the
    robot should be, not where odometry says it is; starting the solver consistent with the
    fixed initial state saves iterations."""
    states = guess.states.copy()
    offset = problem.start.pose.as_array() - states[:3, 0]
    offset[2] = float(wrap_angle(offset[2]))
    weight = np.clip(1.0 - 0.5 * (guess.tau + 1.0) / fade, 0.0, 1.0)
    states[:3] += offset[:, None] * weight[None, :]
    return replace(guess, states=states)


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
