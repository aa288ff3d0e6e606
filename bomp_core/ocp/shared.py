"""The optimal control problem shared by every method: kinematics, bounds, boundary conditions and
objective on a transcription, with collision constraints left to a formulation.

    min β t_f + (1 − β) ∫ v² dt   s.t.  ẋ = f(x, u),  x(0) = x_s, v(0) = v(t_f) = 0 (and ω for a
        differential drive),
        x ∈ X, u ∈ U,  ‖p(t_f) − p_g‖ ≤ tol_p,  1 − cos(θ(t_f) − θ_g) ≤ 1 − cos(tol_θ)

Everything problem-specific (start, goal, bounds, obstacles) is filled in per call, so a built
NLP is reused across scenarios of the same structure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from bomp_core.ocp.mesh import Mesh
from bomp_core.ocp.nlp import BuiltNlp, NlpBuilder, NlpCall, NlpOutcome
from bomp_core.model.problem import PlanningProblem
from bomp_core.ocp.trajectory import Trajectory
from bomp_core.ocp.transcription import OcpSymbols, Pseudospectral, set_mesh
from bomp_core.model.vehicles import VehicleModel


# The NLP aims for this fraction of the goal tolerances: a time-optimal solution ends on the
# boundary of its terminal set, and the executed motion may end a few millimetres from the
# collocated one (validation checks the executed end pose against the full tolerances).
TERMINAL_FRACTION = 0.9


@dataclass(frozen=True)
class OcpDraft:
    builder: NlpBuilder
    transcription: Pseudospectral
    syms: OcpSymbols


def declare_ocp(vehicle: VehicleModel, mesh: Mesh) -> OcpDraft:
    """Variables, dynamics and the terminal set on a mesh of mesh.structure; collision
    constraints are added by the caller."""
    b = NlpBuilder()
    ps = Pseudospectral(mesh)
    syms = ps.declare(b, vehicle)
    if not vehicle.is_car:
        _declare_wheel_limits(b, ps, syms, vehicle)
    goal = b.par("goal", 3)
    xf = syms.states[:, -1]
    b.con("goal_position", (xf[0] - goal[0]) ** 2 + (xf[1] - goal[1]) ** 2)
    b.con("goal_heading", 1.0 - ca.cos(xf[2] - goal[2]))
    return OcpDraft(b, ps, syms)


def _declare_wheel_limits(b: NlpBuilder, ps: Pseudospectral, syms: OcpSymbols, vehicle: VehicleModel) -> None:
    """Rim speeds w = v ± ω L/2 of both wheels within ±r ω_w,max, and their change between nodes
    within r α_w,max Δt. Controls are linear between nodes, so node values bound them everywhere;
    Δt = t_f Δs (Δs affine in the mesh widths) makes the acceleration rows bilinear in (U, t_f)."""
    v, w = syms.controls[0, :], syms.controls[1, :]
    half = 0.5 * vehicle.wheel_separation_m
    rims = ca.vertcat(v + half * w, v - half * w)
    if math.isfinite(vehicle.wheel_speed_max_radps):
        b.con("wheel_speeds", rims)
    if math.isfinite(vehicle.wheel_accel_max_radps2):
        step = rims[:, 1:] - rims[:, :-1]
        allowance = vehicle.wheel_radius_m * vehicle.wheel_accel_max_radps2 * syms.t_final
        ds = ps.node_spacing(syms)
        b.con("wheel_accel_up", step - allowance * ca.repmat(ds, 2, 1))
        b.con("wheel_accel_down", step + allowance * ca.repmat(ds, 2, 1))


def finish_ocp(
    draft: OcpDraft, vehicle: VehicleModel, beta: float, solver: str, options: dict, bound_between: int
) -> BuiltNlp:
    """State bounds at `bound_between` points inside every node interval, then build.

    Linear rows touching only the bounded states' node values, cheap to factorize. Controls need
    none: they are interpolated linearly between nodes, so node bounds hold everywhere.
    """
    ps, syms = draft.transcription, draft.syms
    dense = ps.inner_taus(ps.constraint_taus(bound_between))
    lo_x, hi_x = vehicle.state_bounds()
    bounded = [i for i in range(len(lo_x)) if np.isfinite(lo_x[i]) or np.isfinite(hi_x[i])]
    if bounded and len(dense):
        mat = ca.sparsify(ca.DM(ps.free_weights(dense)))
        draft.builder.con("between_state_bounds", ca.mtimes(syms.states[bounded, :], mat))
    return draft.builder.build(ps.objective(syms, beta), solver, options if solver == "ipopt" else {})


def set_ocp_bounds(
    call: NlpCall, problem: PlanningProblem, mesh: Mesh, t_final_bounds_s: tuple[float, float],
    final_heading_rad: float | None = None,
) -> None:
    """Mesh, bounds, start, terminal set and obstacle parameters of one solve.

    The terminal heading constraint 1 − cos(θ_f − θ_goal) ≤ 1 − cos(tol) is met on every branch
    θ_goal + 2πk, so a solve can end a whole turn away from its seed (a local optimum with an
    extra turn in place). final_heading_rad, the seed's final heading, picks the branch: θ_f is
    kept within π of the goal heading nearest to it."""
    vehicle = problem.vehicle
    nlp = call.nlp
    set_mesh(call, mesh)
    n = nlp.var_blocks["X"].cols
    lo_x, hi_x = vehicle.state_bounds()
    lo_u, hi_u = vehicle.control_bounds()
    lbx, ubx = _tile(lo_x, n), _tile(hi_x, n)
    start = problem.start
    lbx[:3, 0] = ubx[:3, 0] = start.pose.as_array()
    if vehicle.is_car and start.steer_rad is not None:
        lbx[3, 0] = ubx[3, 0] = start.steer_rad
    if final_heading_rad is not None:
        theta_goal = problem.goal.pose.theta
        branch = theta_goal + 2.0 * math.pi * round((final_heading_rad - theta_goal) / (2.0 * math.pi))
        lbx[2, -1], ubx[2, -1] = branch - math.pi, branch + math.pi
    call.set_var_bounds("X", lbx, ubx)
    lbu, ubu = _tile(lo_u, n), _tile(hi_u, n)
    # The first commands are the ones in force at the start (zero at rest); the plan ends at rest.
    lbu[0, 0] = ubu[0, 0] = start.v_mps
    lbu[0, -1] = ubu[0, -1] = 0.0
    if not vehicle.is_car:
        lbu[1, 0] = ubu[1, 0] = start.omega_radps
        lbu[1, -1] = ubu[1, -1] = 0.0  # a differential drive at rest does not turn either
    call.set_var_bounds("U", lbu, ubu)
    call.set_var_bounds("tf", *t_final_bounds_s)
    if "wheel_speeds" in nlp.con_blocks:
        rim = vehicle.wheel_rim_speed_max_mps
        call.set_con_bounds("wheel_speeds", -rim, rim)
    if "wheel_accel_up" in nlp.con_blocks:
        call.set_con_bounds("wheel_accel_up", -np.inf, 0.0)
        call.set_con_bounds("wheel_accel_down", 0.0, np.inf)
    call.set_con_bounds("dynamics", 0.0, 0.0)
    if "control_hold" in nlp.con_blocks:
        call.set_con_bounds("control_hold", 0.0, 0.0)
    goal = problem.goal
    call.set_par("goal", goal.pose.as_array()[:, None])
    call.set_con_bounds("goal_position", -np.inf, (TERMINAL_FRACTION * goal.position_tolerance_m) ** 2)
    call.set_con_bounds("goal_heading", -np.inf, 1.0 - math.cos(TERMINAL_FRACTION * goal.heading_tolerance_rad))
    for j, obs in enumerate(problem.obstacles):
        if f"obs{j}" in nlp.par_blocks:
            call.set_par(f"obs{j}", obs)
    if "interp" in nlp.con_blocks:
        call.set_con_bounds("interp", 0.0, 0.0)
    if "Z" in nlp.var_blocks:
        cols = nlp.var_blocks["Z"].cols
        call.set_var_bounds("Z", _tile(lo_x, cols), _tile(hi_x, cols))
    if "ZF" in nlp.var_blocks:
        cols = nlp.var_blocks["ZF"].cols
        call.set_var_bounds("ZF", _tile(lo_x, cols), _tile(hi_x, cols))
        call.set_con_bounds("free_interp", 0.0, 0.0)
    if "between_state_bounds" in nlp.con_blocks:
        bounded = np.isfinite(lo_x) | np.isfinite(hi_x)
        cols = nlp.con_blocks["between_state_bounds"].size // int(np.sum(bounded))
        call.set_con_bounds("between_state_bounds", _tile(lo_x[bounded], cols), _tile(hi_x[bounded], cols))


def seed_ocp(call: NlpCall, seed: Trajectory, taus: np.ndarray | None = None) -> None:
    """Initial guess for the OCP variables (and the states Z at the non-node points of taus)."""
    call.set_x0("X", seed.states)
    call.set_x0("U", seed.controls)
    call.set_x0("tf", seed.t_final_s)
    if "Z" in call.nlp.var_blocks and taus is not None:
        inner = Pseudospectral(seed.mesh).inner_taus(taus)
        states, _ = seed.at(0.5 * seed.t_final_s * (inner + 1.0))
        call.set_x0("Z", states)


def place_free_points(call: NlpCall, seed: Trajectory, slot_taus: np.ndarray, per_segment: int) -> None:
    """Put the NLP's free constraint points (`Pseudospectral.states_at_free`, per_segment in
    every segment) at slot_taus (`Pseudospectral.free_slots`) and seed their states from seed."""
    call.set_par("free_w", Pseudospectral(seed.mesh).free_slot_weights(slot_taus, per_segment))
    states, _ = seed.at(0.5 * seed.t_final_s * (np.asarray(slot_taus) + 1.0))
    call.set_x0("ZF", states)


def trajectory_of(vehicle: VehicleModel, out: NlpOutcome, mesh: Mesh) -> Trajectory:
    return Trajectory(
        vehicle.state_names, vehicle.control_names, out.value("X"), out.value("U"), float(out.value("tf")[0, 0]), mesh
    )


def _tile(values: np.ndarray, cols: int) -> np.ndarray:
    return np.repeat(np.asarray(values, dtype=float)[:, None], cols, axis=1)
