"""The comparison methods as planners: same OCP, initial guess, solver settings, frame and dense
validation as BOMP, differing only in the collision formulation and its stages.

    ac       Algorithm 2: AC at 15 nodes from the guess, then AC at 30 from its interpolation.
    mjac     BOMP's stage 1 (the planner, Algorithm 1 steps 1–8), then AC at 30 nodes on the
             active constraints only: (point, obstacle) pairs with MJ ≤ J_a on the stage-1 path.
    obca15   OBCA in one stage at 15 nodes; obca30 the same at 30 nodes.
    circles  three-disc covers in one stage at 30 nodes.

Every final stage is validated densely and, where it touches an obstacle between nodes, solved
again with `refine_between` constraint points per node interval seeded from the last solution
(BOMP refines its stage 2 the same way), so no method loses a case to a coarse grid alone.
Each returns the planner's `PlanResult`; only a validated trajectory is a success.
"""

from __future__ import annotations

import abc
import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from bomp_core.ocp.mesh import Mesh
from bomp_core.collision.j2 import mj_at_pose
from bomp_core.collision.peers import AreaCriterion, Pairs, VehicleGeometry
from bomp_core.ocp.nlp import BuiltNlp
from bomp_core.ocp.nlp_cache import NlpCache
from bomp_core.ocp.nlp_store import NlpStore
from bomp_core.ocp.shared import declare_ocp, finish_ocp, seed_ocp, set_ocp_bounds, trajectory_of
from bomp_core.planner import (
    DEFAULT_IPOPT, BompPlanner, InitialGuess, MeshChoice, PlannerConfig, PlanResult, StageKind,
    StageStats,
)
from bomp_core.planner.guesses import simple_guess
from bomp_core.ocp.refinement import initial_mesh
from bomp_core.model.problem import PlanningProblem
from bomp_core.planner.result import blocked_result
from bomp_core.ocp.rollout import Motion, motion_of
from bomp_core.ocp.trajectory import Trajectory
from bomp_core.ocp.transcription import Pseudospectral
from bomp_core.validation import ValidationReport, validate

@dataclass(frozen=True)
class MethodConfig:
    initial_nodes: int = 15
    final_nodes: int = 30
    # Constraint points inside each node interval, per round: the paper's nodes-only round, then
    # BOMP's refinement rounds (PlannerConfig.stage2.between).
    refine_between: tuple[int, ...] = (0, 1, 3, 7)
    active_threshold: float = 0.3  # MJAC's J_a, as BOMP's
    bound_between: int = 4  # as PlannerConfig.constraints.bound_between
    t_final_bounds_s: tuple[float, float] = (0.1, 600.0)
    solver_options: tuple[tuple[str, Any], ...] = DEFAULT_IPOPT
    max_solve_s: float | None = None  # IPOPT wall-time cap per NLP (None: only max_iter)
    # The final stage's transcription: HP, Radau segments of 4 nodes with linear controls (what
    # is executed), as many nodes as the method's count; PAPER, one LGL segment (the paper).
    final_mesh: MeshChoice = MeshChoice.HP


class Method(Protocol):
    name: str

    def plan(self, problem: PlanningProblem) -> PlanResult: ...


def line_guess(problem: PlanningProblem, n_nodes: int) -> Trajectory:
    """The planner's straight-line τ₀ (`InitialGuess.LINE`), so that every method starts from the
    same trajectory."""
    return simple_guess(problem, InitialGuess.LINE, n_nodes)


def all_pairs(n_points: int, n_obstacles: int) -> Pairs:
    return tuple((k, j) for k in range(n_points) for j in range(n_obstacles))


@dataclass(frozen=True)
class _Local:
    """A problem in the local frame (start at the origin, as the planner solves) and its geometry."""

    problem: PlanningProblem
    geom: VehicleGeometry

    @property
    def n_vertices(self) -> tuple[int, ...]:
        return tuple(len(o) for o in self.problem.obstacles)


@dataclass(frozen=True)
class _Outcome:
    trajectory: Motion | None  # local frame: what the commands do, validated or the best failed candidate
    initial: Trajectory | None  # local frame
    report: ValidationReport | None
    reason: str
    collocated: Trajectory | None = None  # local frame: the solution whose commands `trajectory` drives


class CollocationMethod(abc.ABC):
    """A planner with one collision formulation; holds its built NLPs keyed by structure."""

    name = "collocation"

    def __init__(self, config: MethodConfig | None = None, store: NlpStore | None = None) -> None:
        self.config = config or MethodConfig()
        self._cache = NlpCache(store, repr(self.config))  # with a store, also on disk (see NlpCache)

    def plan(self, problem: PlanningProblem) -> PlanResult:
        t0 = time.perf_counter()
        blocked = blocked_result(problem)
        if blocked is not None:
            return blocked
        dx, dy = -problem.start.pose.x, -problem.start.pose.y
        local = _Local(problem.translated(dx, dy), VehicleGeometry.of(problem.vehicle))
        stages: list[StageStats] = []
        outcome = self._run(local, stages)
        return _result(problem, outcome, stages, time.perf_counter() - t0, dx, dy)

    @abc.abstractmethod
    def _run(self, local: _Local, stages: list[StageStats]) -> _Outcome:
        """The method's stages in the local frame, appending their stats to stages."""

    # ------------------------------------------------------------------ stages
    def _solve_stage(
        self, local: _Local, formulation: Any, mesh: Mesh, between: int, seed: Trajectory,
        pairs: Pairs, name: str, stages: list[StageStats], kind: StageKind = StageKind.STAGE2,
    ) -> Trajectory | None:
        """One NLP solve; its stats go to stages; the trajectory when the solver converged."""
        nodes = mesh.n_nodes
        taus = Pseudospectral(mesh).constraint_taus(between)
        nlp, build_s = self._nlp(local, formulation, mesh, between, pairs)
        seed = seed if seed.mesh == mesh else seed.on_mesh(mesh)
        call = nlp.new_call()
        set_ocp_bounds(call, local.problem, mesh, self.config.t_final_bounds_s)
        seed_ocp(call, seed, taus)
        seed_states, _ = seed.at(0.5 * seed.t_final_s * (taus + 1.0))
        formulation.fill(call, local.problem, local.geom, pairs, seed_states[:3])
        t = time.perf_counter()
        out = call.run()
        stages.append(StageStats(name, None, nodes, out.iterations, out.status, time.perf_counter() - t, build_s,
                                 nlp.nx, nlp.ng, kind))
        return trajectory_of(local.problem.vehicle, out, mesh) if out.converged else None

    def _final_stage(
        self, local: _Local, formulation: Any, nodes: int, seed: Trajectory,
        pairs_at: Callable[[np.ndarray], Pairs], stages: list[StageStats], initial: Trajectory | None,
    ) -> _Outcome:
        """The validated stage: solve, validate the motion its commands produce, and refine the
        constraint grid on contact."""
        mesh = self._final_mesh(nodes, seed)
        best: Motion | None = None
        report: ValidationReport | None = None
        seed_next: Trajectory = seed
        for attempt, between in enumerate(self.config.refine_between):
            taus = Pseudospectral(mesh).constraint_taus(between)
            name = "stage2" if attempt == 0 else f"stage2-refine{attempt}"
            traj = self._solve_stage(local, formulation, mesh, between, seed_next, pairs_at(taus), name, stages)
            if traj is None:
                # A solver failure on a denser grid does not come back on a still denser one.
                return _Outcome(best, initial, report, f"{name} solver failed ({stages[-1].status})", seed_next)
            best = motion_of(traj, local.problem.vehicle)
            report, seed_next = validate(local.problem, best, traj), traj
            if report.ok:
                return _Outcome(best, initial, report, "validated", traj)
        return _Outcome(best, initial, report, "validation failed: " + "; ".join(report.reasons if report else ()),
                        seed_next)

    def _final_mesh(self, nodes: int, seed: Trajectory) -> Mesh:
        """The final stage's mesh for a method of `nodes` nodes (see MethodConfig.final_mesh)."""
        if self.config.final_mesh is MeshChoice.PAPER:
            return Mesh.single(nodes)
        return initial_mesh(Mesh.uniform(max(1, (nodes - 1) // 3), 4), seed)

    def _nlp(self, local: _Local, formulation: Any, mesh: Mesh, between: int, pairs: Pairs) -> tuple[BuiltNlp, float]:
        """The NLP for this structure and the seconds spent building it now (0 when cached)."""
        p = local.problem
        key = (formulation, p.vehicle, p.beta, mesh.structure, between, local.n_vertices, pairs)
        return self._cache.get(key, lambda: self._build(local, formulation, mesh, between, pairs))

    def _build(self, local: _Local, formulation: Any, mesh: Mesh, between: int, pairs: Pairs) -> BuiltNlp:
        p = local.problem
        draft = declare_ocp(p.vehicle, mesh)
        ps = draft.transcription
        # Non-node constraint points get auxiliary states (sparser Hessian), as in BOMP's stage 2.
        poses = ps.states_at(draft.syms, ps.constraint_taus(between), draft.builder)[:3, :]
        formulation.declare(draft.builder, poses, local.geom, local.n_vertices, pairs)
        cfg = self.config
        options = dict(cfg.solver_options)
        if cfg.max_solve_s:
            options["ipopt.max_wall_time"] = float(cfg.max_solve_s)
        return finish_ocp(draft, p.vehicle, p.beta, "ipopt", options, cfg.bound_between)


class AcMethod(CollocationMethod):
    """Algorithm 2 of the paper."""

    name = "ac"

    def _run(self, local: _Local, stages: list[StageStats]) -> _Outcome:
        cfg, ac = self.config, AreaCriterion()
        n_obs = len(local.problem.obstacles)
        guess = line_guess(local.problem, cfg.initial_nodes)
        initial = self._solve_stage(
            local, ac, Mesh.single(cfg.initial_nodes), 0, guess, all_pairs(cfg.initial_nodes, n_obs), "stage1", stages,
            StageKind.STAGE1,
        )
        if initial is None:
            return _Outcome(None, None, None, f"stage 1 solver failed ({stages[-1].status})")
        seed = initial.resampled(cfg.final_nodes)
        return self._final_stage(local, ac, cfg.final_nodes, seed, lambda t: all_pairs(len(t), n_obs), stages, initial)


class MjacMethod(CollocationMethod):
    """BOMP's stage 1, then AC on its active constraints only (the paper's MJAC)."""

    name = "mjac"

    def __init__(self, config: MethodConfig | None = None, planner_config: PlannerConfig | None = None,
                 store: NlpStore | None = None) -> None:
        super().__init__(config, store)
        # No stage-2 rounds: the planner stops after stage 1 and reports its trajectory.
        base = planner_config or PlannerConfig(initial_guess="line")
        self._stage1 = BompPlanner(dataclasses.replace(base, stage2=dataclasses.replace(base.stage2, between=())), store)

    def _run(self, local: _Local, stages: list[StageStats]) -> _Outcome:
        # Its own stage-1 run rather than BOMP's from the same bench row, so that MJAC's time is
        # the wall time of everything it does (MJ seeds, collision checks), as BOMP's is.
        first = self._stage1.plan(local.problem)  # local frame in, local frame out
        stages.extend(s for s in first.stages if s.kind is StageKind.STAGE1)
        stage1 = first.stage1
        if stage1 is None:
            return _Outcome(None, None, None, f"MJ stage 1: {first.reason}")
        seed = stage1.resampled(self.config.final_nodes)
        return self._final_stage(
            local, AreaCriterion(), self.config.final_nodes, seed,
            lambda taus: self._active_pairs(local, seed, taus), stages, stage1,
        )

    def _active_pairs(self, local: _Local, stage1: Trajectory, taus: np.ndarray) -> Pairs:
        """Algorithm 1, step 9 on the interpolated stage-1 trajectory: pairs with MJ ≤ J_a."""
        states, _ = stage1.at(0.5 * stage1.t_final_s * (taus + 1.0))
        geom = local.geom
        return tuple(
            (k, j)
            for k in range(len(taus))
            for j, obs in enumerate(local.problem.obstacles)
            if mj_at_pose(geom.footprint_c, obs, states[:3, k], geom.center_b).value <= self.config.active_threshold
        )


class SingleStageMethod(CollocationMethod):
    """One formulation in one validated stage at `nodes` nodes from the shared guess."""

    def __init__(self, name: str, formulation: Any, nodes: int, config: MethodConfig | None = None,
                 store: NlpStore | None = None) -> None:
        super().__init__(config, store)
        self.name = name
        self.formulation = formulation
        self.nodes = nodes

    def _run(self, local: _Local, stages: list[StageStats]) -> _Outcome:
        n_obs = len(local.problem.obstacles)
        guess = line_guess(local.problem, self.nodes)
        return self._final_stage(local, self.formulation, self.nodes, guess, lambda t: all_pairs(len(t), n_obs), stages, None)


class BompMethod:
    """BOMP itself (Algorithm 1), through the planner."""

    name = "bomp"

    def __init__(self, config: PlannerConfig | None = None, store: NlpStore | None = None) -> None:
        self.planner = BompPlanner(config or PlannerConfig(initial_guess="line"), store)

    def plan(self, problem: PlanningProblem) -> PlanResult:
        return self.planner.plan(problem)


def _result(problem: PlanningProblem, outcome: _Outcome, stages: list[StageStats], total_s: float, dx: float, dy: float) -> PlanResult:
    """The outcome in the caller's frame (validation is translation-invariant)."""
    ok = outcome.report is not None and outcome.report.ok and outcome.reason == "validated"
    traj = outcome.trajectory.translated(-dx, -dy) if outcome.trajectory is not None else None
    initial = outcome.initial.translated(-dx, -dy) if outcome.initial is not None else None
    collocated = outcome.collocated.translated(-dx, -dy) if outcome.collocated is not None else None
    return PlanResult(
        "success" if ok else "failed", outcome.reason, problem, traj if ok else None, initial, tuple(stages),
        total_s, outcome.report, unvalidated=None if ok else traj, collocated=collocated,
    )
