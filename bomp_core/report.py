"""A plan result as the TRAJ.json document of `bomp plan`."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from bomp_core.planner import PlanResult
from bomp_core.segments import trajectory_segments


def result_to_dict(result: PlanResult) -> dict[str, Any]:
    traj = result.trajectory
    col = result.collocated
    doc: dict[str, Any] = {
        "status": result.status,
        "reason": result.reason,
        "name": result.problem.name,
        "model": result.problem.vehicle.kind.value,
        "vehicle": result.problem.vehicle.name,
        "objective": result.objective if traj else None,
        "v_star": result.v_star if traj else None,
        "beta": result.problem.beta,
        "t_final_s": traj.t_final_s if traj else None,
        # Only validated trajectories ("success", or "partial": an earlier stage that validated).
        # The samples are the motion the commands produce: the controls (and the bicycle's
        # steer) held linearly between samples, integrated from the start; "nodes" are the
        # collocation solution those commands came from.
        "control_hold": traj.hold.value if traj else None,
        "sample_step_s": traj.sample_step_s if traj else None,
        "samples": traj.as_table() if traj else None,
        "nodes": col.nodes_table() if traj and col else None,
        "mesh": {"scheme": col.mesh.scheme.value, "breaks": list(col.mesh.breaks),
                 "nodes_per_segment": list(col.mesh.nodes_per_segment)} if traj and col else None,
        # Direction segments (forward / reverse / turn_in_place) tiling [0, t_f]: a controller
        # stops at each boundary.
        "segments": [s.as_dict() for s in trajectory_segments(traj, result.problem.vehicle)] if traj else None,
        # A start that overlapped obstacles: the samples begin with the escape out of them, up to
        # t_end_s (the nodes are those of the plan from there, their times from that instant).
        "escape": {"t_end_s": result.escape.motion.t_final_s, "obstacles": list(result.escape.obstacles),
                   "depth_m": result.escape.depth_m, "description": result.escape.description}
        if traj and result.escape else None,
        "stats": {
            "stages": [s.as_dict() for s in result.stages],
            "total_s": result.total_s,
        },
    }
    if result.validation is not None:
        v = result.validation
        doc["validation"] = {
            "ok": v.ok,
            "reasons": list(v.reasons),
            "n_samples": v.n_samples,
            "max_vertex_step_m": v.max_vertex_step_m,
            "min_clearance_m": v.min_clearance_m,
            "max_bound_violation": v.max_bound_violation,
            "final_position_error_m": v.final_position_error_m,
            "final_heading_error_rad": v.final_heading_error_rad,
            "integration_error_m": v.integration_error_m,
            "integration_error_rad": v.integration_error_rad,
            "departed_obstacles": list(v.departed),
        }
        if result.problem.is_dynamic:
            doc["validation"]["min_clearance_moving_m"] = v.min_clearance_moving_m
    return doc


def write_trajectory(result: PlanResult, path: str | Path) -> Path:
    """Write the result as TRAJ.json (`result_to_dict`) and return the path written."""
    path = Path(path)
    path.write_text(json.dumps(result_to_dict(result), indent=1))
    return path
