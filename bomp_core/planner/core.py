"""The two-stage BOMP algorithm (Algorithm 1), with every result validated as it is driven.

Stage 1 solves the ε-MAKKT problem (eq. 20) on `stage1.nodes` LGL nodes for a decreasing ε
sequence until the trajectory is collision-free at its nodes (the paper's rule); each node
carries only the obstacles near the guess around it (fixed-structure slots). Stage 2 puts it on
its mesh (hp Radau segments with a break at every gear change, or the paper's 30 LGL nodes),
picks the active constraints (exact MJ ≤ J_a) at the nodes and at points between them, and
solves the APMJ problem (eq. 22) on their active points. The commands of the result are
integrated (`bomp_core.ocp.rollout`) and that motion is validated. Where it strays from the
collocated one, the mesh is refined by the segment errors (`bomp_core.ocp.refinement`); where it
touches an obstacle, stage 2 is solved again with denser constraint points in the node
intervals that touch (`local_refinement`; `stage2.between`, one entry per round). If that quick
path does not validate, stage 1 is solved again from the initial guess with constraint points
between its nodes, and stage 2 starts again from it; a stage 1 whose footprint centroid crosses
an obstacle at any ε (`Stage1Pass.crosses`) goes to that thorough path at once. If that fails
too, the whole algorithm runs once more on `stage1.retry_nodes` stage-1 nodes; a search path too
long for `stage1.nodes` (`stage1.long_path_widths`) goes to them first, with
`stage1.dense_between` points between them, and the retry is on `stage1.nodes`; a path that only
the search's coarser retry found starts on `stage1.nodes` with those points. Only a validated
motion is reported as a success.

The stages live in `stage1` and `stage2`, the initial guesses and the obstacles near them in
`guesses`; this module holds the orchestration: the local frame and the order of the paths.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from bomp_core.geometry.motion import ConstantVelocity
from bomp_core.model.problem import Goal, PlanningProblem, Pose, Start
from bomp_core.model.vehicles import VehicleModel, footprint_width
from bomp_core.ocp.nlp import never
from bomp_core.ocp.nlp_cache import NlpCache, NlpUnaffordable
from bomp_core.ocp.nlp_store import NlpStore
from bomp_core.ocp.rollout import Motion
from bomp_core.ocp.trajectory import Trajectory
from bomp_core.planner.config import InitialGuess, PlannerConfig
from bomp_core.planner.context import Budget, Candidate, Context, Solved
from bomp_core.planner.escape import needs_escape, plan_escaping
from bomp_core.planner.quick import margin_clearance_m, search_plan
from bomp_core.planner.guesses import (
    SearchMemo, anchored, as_trajectory, default_guess, relevant_obstacles, simple_guess,
)
from bomp_core.planner.result import PlanResult, PlanStatus, StageStats, blocked_result
from bomp_core.planner.stage1 import Stage1
from bomp_core.planner.stage2 import Stage2
from bomp_core.validation import validate

AT_ORIGIN = Start(Pose(0.0, 0.0, 0.0))
# Obstacle slots per stage-1 constraint point in the scenes this planner meets most (even counts
# only): 8 is a car in a parking row, its long footprint near every car beside it. A scene that
# needs more slots than are in memory and has no time to build them pads a wider NLP.
PREBUILT_SLOTS = (0, 2, 4, 8)
# Stage 1's t_f against its guess's (the search's path, timed): 0.51–0.96 on the paper's cases,
# the rooms, the parking rows and TPCAP (68 scenes), median 0.82; the first stage-2 NLP is
# prefetched for a seed of this much of the guess's t_f (its mesh size right in 52 of the 68).
STAGE1_T_FINAL_RATIO = 0.8


class BompPlanner:
    """Plans with Algorithm 1. Holds the built NLPs, keyed by problem structure; with a store
    (`NlpStore`), also on disk, where the next process loads them instead of building."""

    def __init__(self, config: PlannerConfig | None = None, store: NlpStore | None = None) -> None:
        self.config = config or PlannerConfig()
        self.cache = NlpCache(store, self.config.nlp_context())
        self._stage1 = Stage1(self.config, self.cache)
        self._stage2 = Stage2(self.config, self.cache)
        cfg1 = self.config.stage1
        retry = replace(self.config, stage1=replace(cfg1, nodes=cfg1.retry_nodes))
        self._retry_stage1 = Stage1(retry, self.cache) if cfg1.retry_nodes > cfg1.nodes else None
        # A long path's first stage 1 has the thorough path's points between its nodes as well, and
        # so has a path only the search's coarser retry found (docs/decisions.md, "Stage 1's nodes
        # for a long path").
        dense = max(cfg1.between, cfg1.dense_between)
        long = replace(retry, stage1=replace(retry.stage1, between=dense))
        self._long_stage1 = Stage1(long, self.cache) if self._retry_stage1 is not None else None
        self._dense_stage1 = Stage1(replace(self.config, stage1=replace(cfg1, between=dense)), self.cache)

    def prebuild_steps(self, vehicle: VehicleModel, beta: float = 0.5,
                       slot_counts: tuple[int, ...] = PREBUILT_SLOTS, vertices: int = 4,
                       moving: bool = True) -> list[Callable[[], object]]:
        """The builds of the NLPs a plan for this vehicle is most likely to need, most likely
        first, one callable each: stage 2's first round on every mesh size, stage 1 with these
        slot counts for obstacles of up to `vertices` vertices; then, with `moving`, the same
        among moving obstacles (whose NLPs take the vertices as functions of t_f). A caller may
        run them between plans (the node does); a plan that needs one not yet built builds it
        itself, or waits for it (`NlpCache.wanted`) when it has no time to."""
        steps = self._prebuild_steps(PlanningProblem(vehicle, AT_ORIGIN, Goal(Pose(1.0, 0.0, 0.0)), beta=beta),
                                     slot_counts, vertices)
        if moving:
            # One box far away walking slowly: a problem with the moving NLPs' keys.
            box = np.array([[50.0, 50.0], [51.0, 50.0], [51.0, 51.0], [50.0, 51.0]])
            dynamic = PlanningProblem(vehicle, AT_ORIGIN, Goal(Pose(1.0, 0.0, 0.0)), obstacles=(box,),
                                      motions=(ConstantVelocity((0.1, 0.0)),), beta=beta)
            steps += self._prebuild_steps(dynamic, slot_counts, vertices)
        return steps

    def _prebuild_steps(self, problem: PlanningProblem, slot_counts: tuple[int, ...],
                        vertices: int) -> list[Callable[[], object]]:
        ctx = Context(problem)
        stage1 = self._stage1.prebuild_steps(ctx, slot_counts, vertices)
        stage2 = self._stage2.prebuild_steps(ctx)
        return stage1[:2] + stage2[:2] + stage1[2:] + stage2[2:]

    def wanted_steps(self) -> list[Callable[[], object]]:
        """The NLPs that a plan could not wait for in its time (`NlpCache.wanted`), one call each
        that makes one ready: for a caller's idle time."""
        return self.cache.wanted_steps()

    def prebuild(self, vehicle: VehicleModel, beta: float = 0.5) -> float:
        """Run every `prebuild_steps` build now; the seconds spent."""
        t = time.perf_counter()
        for step in self.prebuild_steps(vehicle, beta):
            step()
        return time.perf_counter() - t

    def plan(
        self, problem: PlanningProblem, initial_guess: Trajectory | Motion | None = None,
        time_limit_s: float | None = None, cancelled: Callable[[], bool] = never,
    ) -> PlanResult:
        """Plan; status SUCCESS (validated optimum), PARTIAL (the budget ran out or stage 2
        failed, and `trajectory` is an earlier result that did validate) or FAILED.
        initial_guess: e.g. the rest of the plan being driven; it goes straight to stage 2.
        cancelled: polled while planning; once true the plan ends as if its time limit had come
        (`Budget`). time_limit_s: None takes the config's."""
        try:
            return self._plan(problem, initial_guess, time_limit_s, cancelled)
        finally:
            self.cache.cancel_prefetches()  # what this plan would have wanted next

    def _plan(self, problem: PlanningProblem, initial_guess: Trajectory | Motion | None,
              time_limit_s: float | None, cancelled: Callable[[], bool]) -> PlanResult:
        t0 = time.perf_counter()
        time_limit_s = self.config.time_limit_s if time_limit_s is None else time_limit_s
        budget = Budget(t0 + time_limit_s if time_limit_s is not None else math.inf, cancelled)
        blocked = blocked_result(problem)
        if blocked is not None:
            if not (self.config.escape and needs_escape(problem)):
                return blocked
            return plan_escaping(problem, self.config.escape_clearance_fraction,
                                 lambda p: self.plan(p, None, budget.left_s(), cancelled))
        dx, dy = -problem.start.pose.x, -problem.start.pose.y
        local = problem.translated(dx, dy)
        stages: list[StageStats] = []
        memo = SearchMemo()
        quick = self._yielding_start(problem, budget)
        stages += quick.stages if quick is not None else ()
        if initial_guess is not None:
            guess = initial_guess.translated(dx, dy)
        elif quick is not None:  # stage 2 from a drive that already yields, as from a plan being driven
            guess = quick.trajectory.translated(dx, dy)
        else:
            self._prefetch_stage1(local)  # loads while the search runs
            guess = default_guess(self.config, local, stages, budget, memo)
        if guess is None:
            reason = "infeasible: goal unreachable (no passage even for the footprint's inscribed disc)"
            return PlanResult(PlanStatus.FAILED, reason, problem, stages=tuple(stages), total_s=time.perf_counter() - t0,
                              infeasible=True)
        given = initial_guess is not None or quick is not None
        direct = given and self.config.stage2.direct
        first = None if given else self._stage1_for(local, memo)
        if first is not None and first.config.stage1.nodes != self.config.stage1.nodes:
            guess = default_guess(first.config, local, stages, budget, memo)  # the path timed on its nodes
        solved = self._solve_relevant(local, guess, stages, budget, direct, first)
        if given and solved.status is PlanStatus.FAILED and not (budget.spent() or solved.out_of_time):
            # Stage 2 from the caller's guess (the rest of a plan, from a pose it no longer starts
            # at) did not validate: the whole algorithm from the planner's own guess, as for a new
            # goal (a collision-free search path from where the robot is, not the old plan's).
            own = default_guess(self.config, local, stages, budget, memo)
            if own is not None:
                solved = self._solve_relevant(local, own, stages, budget, False)
        result = self._result(problem, solved, (dx, dy), stages, t0)
        if result.status is PlanStatus.FAILED and (budget.spent() or solved.out_of_time):
            result = replace(result, out_of_time=True)
            if quick is not None:  # the yielding drive validated: drive that rather than nothing
                result = self._driven_search_instead(problem, result, budget, t0, quick)
        elif (result.status is PlanStatus.FAILED and initial_guess is None
              and self.config.initial_guess is InitialGuess.SEARCH):
            result = self._instead_of_failure(problem, local, (dx, dy), result, budget, t0, quick, memo, first)
        elif result.status is PlanStatus.FAILED and quick is not None:
            result = self._driven_search_instead(problem, result, budget, t0, quick)
        return result

    def _yielding_start(self, problem: PlanningProblem, budget: Budget) -> PlanResult | None:
        """Among moving obstacles: the search's path driven to yield to them (`search_plan`),
        when it validates; None otherwise. It is stage 2's seed when no guess is given, and
        what is driven if nothing better validates in time (a replan in motion that runs out of
        its time then still has a plan to hand over)."""
        if not problem.is_dynamic:
            return None
        if self.config.initial_guess is not InitialGuess.SEARCH:
            return None
        quick = self._search_plan(problem, budget)
        return quick if quick.status is PlanStatus.SUCCESS else None

    def _stage1_for(self, local: PlanningProblem, memo: SearchMemo) -> Stage1 | None:
        """Stage 1 on `stage1.retry_nodes` with `stage1.dense_between` points between them when
        the search's path is longer than `stage1.long_path_widths` footprint widths per interval
        of `stage1.nodes`, which cannot follow it; on `stage1.nodes` with those points when only
        the search's coarser retry found the path, through clutter (docs/decisions.md, "Stage 1's
        nodes for a long path"). None: the configured stage 1."""
        path = memo.paths.get(self.config.search)
        if path is None:
            return None
        return self._stage1_for_length(local, path.length_m) or (self._dense_stage1 if path.coarse else None)

    def _stage1_for_length(self, local: PlanningProblem, length_m: float) -> Stage1 | None:
        cfg = self.config.stage1
        if self._long_stage1 is None:
            return None
        long = length_m / (cfg.nodes - 1) > cfg.long_path_widths * footprint_width(local.vehicle)
        return self._long_stage1 if long else None

    def _prefetch_stage1(self, local: PlanningProblem) -> None:
        """Start loading the stored stage-1 NLP that the straight line to the goal would take
        (`Stage1.prefetch`), for the time the search runs. The search's path takes the line's
        NLP in 38 of 48 scenes of the paper's cases, the parking rows and TPCAP, and in 10 of
        the 20 rooms (docs/decisions.md, "Loading the next NLPs ahead of time")."""
        if local.is_dynamic or self.config.initial_guess is not InitialGuess.SEARCH:
            return
        line = simple_guess(local, InitialGuess.LINE, self.config.stage1.nodes)
        stage1 = self._stage1_for_length(local, math.dist(local.start.pose.as_array()[:2],
                                                          local.goal.pose.as_array()[:2])) or self._stage1
        sub = local.subset(sorted(relevant_obstacles(local, line, self.config)))
        stage1.prefetch(Context(sub), line, stage1.config.stage1.between)

    def _instead_of_failure(self, problem: PlanningProblem, local: PlanningProblem, shift: tuple[float, float],
                            failed: PlanResult, budget: Budget, t0: float, quick: PlanResult | None = None,
                            memo: SearchMemo | None = None, first: Stage1 | None = None) -> PlanResult:
        """Where Algorithm 1 from the search's path failed with stage 1 `first` (None: the
        configured one): the same with the other node count (`stage1.retry_nodes` or
        `stage1.nodes`) if that validates, else the search's path driven exactly (PARTIAL) if that
        does, else the failure. quick: that driven path, when already planned; memo: the
        searches so far."""
        fallback = self._driven_search_instead(problem, failed, budget, t0, quick)
        tried = (first or self._stage1).config.stage1.nodes
        other = self._stage1 if tried != self.config.stage1.nodes else self._retry_stage1
        finer = self._with_other_stage1(problem, local, shift, budget, t0, other, memo)
        if finer is None:
            return fallback
        if finer.status is PlanStatus.SUCCESS:
            reason = f"validated with stage 1 on {other.config.stage1.nodes} nodes (on {tried}: {failed.reason})"
            return replace(finer, stages=fallback.stages + finer.stages, reason=reason)
        return replace(fallback, stages=fallback.stages + finer.stages, total_s=time.perf_counter() - t0)

    def _with_other_stage1(self, problem: PlanningProblem, local: PlanningProblem, shift: tuple[float, float],
                           budget: Budget, t0: float, retry: Stage1 | None,
                           memo: SearchMemo | None = None) -> PlanResult | None:
        """Algorithm 1 once more with stage 1 `retry`, from the search's path (memo's, when it
        holds it) timed on its nodes; None when there are no other nodes to try or no time left."""
        if retry is None or budget.spent():
            return None
        stages: list[StageStats] = []
        guess = default_guess(retry.config, local, stages, budget, memo)
        if guess is None:
            return None
        solved = self._solve_relevant(local, guess, stages, budget, False, retry)
        return self._result(problem, solved, shift, stages, t0)

    def _driven_search_instead(self, problem: PlanningProblem, failed: PlanResult, budget: Budget,
                               t0: float, quick: PlanResult | None = None) -> PlanResult:
        """Where the optimisation of the search's path did not validate, that path driven
        exactly, if it validates: PARTIAL, a plan the robot can drive rather than none."""
        fresh = quick is None  # a quick plan given is already among the failed plan's stages
        quick = quick or self._search_plan(problem, budget)
        if quick.status is not PlanStatus.SUCCESS:
            return failed
        return replace(quick, status=PlanStatus.PARTIAL, stages=failed.stages + (quick.stages if fresh else ()),
                       total_s=time.perf_counter() - t0, unvalidated=failed.unvalidated,
                       reason=f"{failed.reason}; returning the search's path, driven exactly (not optimised)")

    def _search_plan(self, problem: PlanningProblem, budget: Budget) -> PlanResult:
        """The search's path driven and validated, with the clearance the safety margin keeps;
        the search ends with the budget (its deadline, or a caller that cancels)."""
        search = self.config.search.with_clearance(margin_clearance_m(problem)).within(budget.left_s())
        return search_plan(problem, replace(self.config, search=search), budget.spent)

    def plan_quick(self, problem: PlanningProblem, time_limit_s: float | None = None,
                   cancelled: Callable[[], bool] = never) -> PlanResult:
        """A plan to drive at once: the search's path driven exactly and validated
        (`bomp_core.planner.quick`), status PARTIAL (validated, not optimised); the optimum can
        follow from its rest as the initial guess. Where there is no such path (the search fails,
        the start needs an escape) the whole algorithm answers instead."""
        if blocked_result(problem) is None:
            deadline_s = time.perf_counter() + time_limit_s if time_limit_s is not None else math.inf
            quick = self._search_plan(problem, Budget(deadline_s, cancelled))
            if quick.status is PlanStatus.SUCCESS:
                return replace(quick, status=PlanStatus.PARTIAL,
                               reason="the search's path, driven exactly (not optimised)")
        return self.plan(problem, None, time_limit_s, cancelled)

    @staticmethod
    def _result(problem: PlanningProblem, solved: Solved, shift: tuple[float, float], stages: list[StageStats],
                t0: float) -> PlanResult:
        """The plan in the caller's frame. Validation is translation-invariant, so the
        local-frame report stands for the caller's frame."""
        dx, dy = shift
        best = solved.best.translated(-dx, -dy) if solved.best is not None else None
        stage1 = solved.stage1.translated(-dx, -dy) if solved.stage1 is not None else None
        status, reason = solved.status, solved.reason
        if status.executable and (best is None or not best.ok):
            status, reason = PlanStatus.FAILED, "validation failed"
        return PlanResult(
            status, reason, problem, best.motion if status.executable else None, stage1, tuple(stages),
            time.perf_counter() - t0, best.report if best else None,
            unvalidated=best.motion if best and not status.executable else None,
            collocated=best.traj if best else None,
        )

    def _solve_relevant(
        self, local: PlanningProblem, guess: Trajectory | Motion, stages: list[StageStats], budget: Budget,
        direct: bool, stage1: Stage1 | None = None,
    ) -> Solved:
        """Plan against the obstacles near the guess only (the paper's step-9 idea applied to
        whole obstacles); obstacles the result then touches are added and the plan is repeated."""
        included = relevant_obstacles(local, guess, self.config)
        while True:
            order = sorted(included)
            sub = local.subset(order)
            ctx = Context(sub, stages, budget)
            try:
                solved = self._solve(ctx, guess, direct, stage1)
            except NlpUnaffordable as exc:  # a budget overrun that no solver iteration could stop
                return Solved(None, None, PlanStatus.FAILED, f"time limit reached: {exc}", out_of_time=True)
            if solved.best is None or ctx.out_of_time() or order == list(range(len(local.obstacles))):
                return solved  # numbering already the caller's when every obstacle was included
            best = solved.best
            full = validate(local, best.motion, best.traj)
            missing = {c.obstacle for c in full.collisions} - included
            if not missing:
                checked = Candidate(best.traj, best.motion, full)
                if full.ok:
                    return replace(solved, best=checked)
                return Solved(checked, solved.stage1, PlanStatus.FAILED, "validation failed: " + "; ".join(full.reasons))
            included |= missing

    def _solve(self, ctx: Context, guess: Trajectory | Motion, direct: bool = False,
               stage1: Stage1 | None = None) -> Solved:
        """The best candidate, the stage-1 trajectory, status and reason, in the local frame.

        direct: the guess is itself a good approximate solution (the rest of a validated plan), so
        it takes stage 1's role: APMJ on its active points, and nothing more (see `plan`); among
        moving obstacles with its refinement rounds, since the solution shifts in time where a
        seed's active points do not follow it.
        """
        cfg = self.config
        stage1, stage2 = stage1 or self._stage1, self._stage2
        guess = anchored(as_trajectory(guess), ctx.problem)
        if direct and cfg.stage2.between:
            rounds = cfg.stage2.between if ctx.problem.is_dynamic else cfg.stage2.between[:1]
            seed = guess.on_mesh(stage2.first_mesh(guess))
            best, reason = stage2.rounds(ctx, seed, rounds, "stage2-direct", cfg.stage2.direct_solver_options)
            status = PlanStatus.SUCCESS if best is not None and best.ok else PlanStatus.FAILED
            return Solved(best, None, status, reason)  # failed: the caller falls back to its own guess
        # Algorithm 1 as the paper states it: stage 1 stops at the first ε whose trajectory is
        # collision-free at its constraint points; stage 2 and its first refinement rounds follow.
        # Stored NLPs that come next load on a background thread while stage 1 solves.
        stage2.prefetch(ctx, STAGE1_T_FINAL_RATIO * guess.t_final_s)

        def ahead(traj: Trajectory) -> None:
            stage2.prefetch(ctx, traj.t_final_s)

        first = stage1.run(ctx, guess, stage1.config.stage1.between, "stage1", ahead, stage1.has_thorough)
        if first.traj is None:
            out1 = first.out
            why = "time limit reached" if ctx.out_of_time() else f"stage 1 solver failed ({out1.status if out1 else 'not run'})"
            return Solved(None, None, PlanStatus.FAILED, why)
        stage1.prefetch_thorough(ctx, guess)  # queued before the refinement NLP stage 2 loads ahead
        if first.crossed:  # stage 2 from it goes astray
            best, reason = None, "stage 1 crosses an obstacle"
        else:
            seed = first.traj.on_mesh(stage2.first_mesh(first.traj))
            best, reason = stage2.rounds(ctx, seed, cfg.stage2.between)
        if best is not None and best.ok:
            return Solved(best, first.traj, PlanStatus.SUCCESS, "validated")
        # Otherwise the thorough path: a stage 1 that still cuts an obstacle between its points is
        # solved again from the initial guess with MAKKT points between its nodes too, and stage 2
        # starts again from it.
        traj1 = first.traj
        if stage1.has_thorough and not ctx.out_of_time() and (first.crossed or first.collides(ctx)):
            traj1 = stage1.thorough(ctx, guess, first, ahead)
            seed = traj1.on_mesh(stage2.first_mesh(traj1))
            best, reason = stage2.rounds(ctx, seed, cfg.stage2.between, "stage2-thorough")
        if best is not None and best.ok:
            return Solved(best, traj1, PlanStatus.SUCCESS, "validated")
        fallback = ctx.fallback()
        if fallback is not None:
            return Solved(fallback, traj1, PlanStatus.PARTIAL, f"{reason}; returning the validated stage-1 trajectory")
        return Solved(best, traj1, PlanStatus.FAILED, reason)
