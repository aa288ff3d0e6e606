"""Escape from contact: when the start footprint overlaps obstacles, a short motion that only moves
away from them (`bomp_core.geometry.departure`) to a pose clear of every obstacle, and the plan to
the goal from there, as one motion.

A robot can end up in contact with an obstacle (odometry drift, a push, an obstacle that appeared
on it); no collision-free plan starts there, but a motion that only leaves what it touches is
safe. Like Nav2's back-up recovery, the escape is a single piece, chosen among a few candidates:
straight back or forward, a turn in place each way (differential drive), or an arc at full lock
each way and direction (car), each cut at the shortest length whose end pose clears every
obstacle by `PlannerConfig.escape_clearance_fraction` × √(footprint area). Each candidate is driven
exactly under the vehicle's limits (`bomp_core.search.drive`) and validated with the departure
rule; the quickest valid one is taken. The escape starts from rest (a moving robot stops first).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from bomp_core.geometry.polygons import signed_area
from bomp_core.model.problem import EndpointCollision, Goal, PlanningProblem, Pose, Start, endpoint_collision
from bomp_core.model.vehicles import footprint_array
from bomp_core.ocp.rollout import Motion, joined
from bomp_core.planner.result import Escape, PlanResult, PlanStatus
from bomp_core.search.drive import UndrivablePath, drive
from bomp_core.search.pieces import Piece, sample_piece
from bomp_core.validation import ValidationReport, validate

# End poses tried per candidate piece, evenly along it: the escape is cut at the first that clears.
CANDIDATE_ENDS = 64
# The goal tolerance of an escape's own validation: it must end exactly where it was cut.
_END_TOL = 1e-6


def needs_escape(problem: PlanningProblem) -> EndpointCollision | None:
    """The start's overlap when an escape can answer it: only the start overlaps, and the robot
    is at rest."""
    blocked = endpoint_collision(problem)
    if blocked is None or blocked.end != "start":
        return None
    start = problem.start
    if start.v_mps != 0.0 or start.omega_radps != 0.0:
        return None
    local = problem.translated(-start.pose.x, -start.pose.y)
    goal_hit = local.obstacle_set().first_overlap(local.goal.pose.as_array()[None, :])
    return blocked if goal_hit is None else None


def _candidates(problem: PlanningProblem, reach_m: float) -> list[tuple[str, Piece]]:
    """(description, the longest piece of its kind) for every candidate direction."""
    vehicle = problem.vehicle
    out = [("driving forward", Piece(0.0, reach_m)), ("reversing", Piece(0.0, -reach_m))]
    if vehicle.is_car:
        k = math.tan(vehicle.steer_max_rad) / vehicle.wheelbase_m
        for side, sign in (("left", 1.0), ("right", -1.0)):
            out += [(f"driving forward on full {side} lock", Piece(sign * k, reach_m)),
                    (f"reversing on full {side} lock", Piece(sign * k, -reach_m))]
    else:
        out += [("turning left in place", Piece(0.0, 0.0, math.pi / 2)),
                ("turning right in place", Piece(0.0, 0.0, -math.pi / 2))]
    return out


def _cut(problem: PlanningProblem, piece: Piece, clearance_m: float) -> Piece | None:
    """The piece cut at its first candidate end clear of every obstacle by clearance_m."""
    ends = sample_piece(problem.start.pose.as_array(), piece, CANDIDATE_ENDS)
    clear = np.all(problem.obstacle_set().distances(ends) >= clearance_m, axis=1)
    if not clear.any():
        return None
    f = (int(np.argmax(clear)) + 1) / CANDIDATE_ENDS
    return Piece(piece.curvature_per_m, f * piece.length_m, f * piece.turn_rad)


def _escape_along(problem: PlanningProblem, piece: Piece) -> tuple[Motion, ValidationReport] | None:
    """The piece driven from the start and its validation, if that motion departs validly and
    ends at rest."""
    try:
        motion = drive(problem.vehicle, problem.start.pose.as_array(), [piece], problem.beta,
                       start_steer_rad=problem.start.steer_rad)
    except UndrivablePath:
        return None
    end = Pose(*(float(v) for v in motion.states[:3, -1]))
    report = validate(replace(problem, goal=Goal(end, _END_TOL, _END_TOL)), motion, clearance=False)
    return (motion, report) if report.ok else None


def find_escape(problem: PlanningProblem, clearance_fraction: float) -> Escape | None:
    """The quickest valid escape from the obstacles the start overlaps, or None (in the problem's
    frame; call it in the local frame far from the origin)."""
    size_m = math.sqrt(abs(signed_area(footprint_array(problem.vehicle))))
    best: tuple[Motion, ValidationReport, str] | None = None
    for description, longest in _candidates(problem, reach_m=size_m):
        piece = _cut(problem, longest, clearance_fraction * size_m)
        found = _escape_along(problem, piece) if piece is not None else None
        if found is not None and (best is None or found[0].t_final_s < best[0].t_final_s):
            amount = f"{abs(piece.turn_rad):.2f} rad" if piece.turn_rad else f"{100 * abs(piece.length_m):.1f} cm"
            best = (*found, f"{description} {amount}")
    if best is None:
        return None
    motion, report, description = best
    return Escape(motion, report.departed, report.start_depth_m, description)


def plan_escaping(problem: PlanningProblem, clearance_fraction: float,
                  plan: Callable[[PlanningProblem], PlanResult]) -> PlanResult:
    """The escape and the plan from its end (`plan`), joined and validated as one motion; FAILED
    (infeasible) when no escape exists."""
    dx, dy = -problem.start.pose.x, -problem.start.pose.y
    local = problem.translated(dx, dy)
    escape = find_escape(local, clearance_fraction)
    if escape is None:
        blocked = endpoint_collision(problem)
        return PlanResult(PlanStatus.FAILED, f"infeasible: {blocked}, and no escape moves only away from it",
                          problem, infeasible=True)
    end = escape.motion.states[:, -1]
    steer = float(end[3]) if problem.vehicle.is_car else None
    rest = plan(replace(problem, start=Start(Pose(float(end[0] - dx), float(end[1] - dy), float(end[2])), steer)))
    if not rest.status.executable or rest.trajectory is None:
        return replace(rest, problem=problem, reason=f"{escape.summary()}, then: {rest.reason}")
    escape = replace(escape, motion=escape.motion.translated(-dx, -dy))
    motion = joined(escape.motion, rest.trajectory)
    report = validate(local, motion.translated(dx, dy))
    status = rest.status if report.ok else PlanStatus.FAILED
    return replace(rest, status=status, problem=problem, reason=f"{escape.summary()}; then {rest.reason}",
                   trajectory=motion if report.ok else None, unvalidated=None if report.ok else motion,
                   validation=report, escape=escape)
