"""Figures in the style of the paper: the scene with footprints along the path, and the state and
control curves. Application code (the CLI); the library itself never plots."""

from __future__ import annotations

from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Polygon as PolygonPatch  # noqa: E402

from bomp_core.geometry.polygons import footprints_at  # noqa: E402
from bomp_core.model.problem import PlanningProblem  # noqa: E402
from bomp_core.model.vehicles import footprint_array  # noqa: E402


def draw_scene(ax: Any, problem: PlanningProblem, samples: dict[str, list[float]], n_footprints: int = 12) -> None:
    for obs in problem.obstacles:
        ax.add_patch(PolygonPatch(obs, closed=True, facecolor="#d9534f", edgecolor="#8b1a1a", alpha=0.8))
    fp = footprint_array(problem.vehicle)
    poses = np.column_stack([samples["x"], samples["y"], samples["theta"]])
    idx = np.unique(np.linspace(0, len(poses) - 1, n_footprints).astype(int))
    for k, verts in zip(idx, footprints_at(fp, poses[idx])):
        edge = "#f0ad4e" if k in (idx[0], idx[-1]) else "#5b7fbf"
        ax.add_patch(PolygonPatch(verts, closed=True, fill=False, edgecolor=edge, lw=1.2))
    goal = problem.footprint_at(problem.goal.pose)
    ax.add_patch(PolygonPatch(goal, closed=True, fill=False, edgecolor="k", ls="--", lw=1.0))
    ax.plot(poses[:, 0], poses[:, 1], color="#c2185b", lw=1.5, label="body origin")
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.grid(alpha=0.3)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def plot_trajectory(traj: dict[str, Any], problem: PlanningProblem, out_path: str) -> None:
    samples, nodes = traj["samples"], traj["nodes"]
    state_keys = [k for k in ("x", "y", "theta", "steer") if k in samples]
    control_keys = [k for k in ("v", "omega", "steer_rate") if k in samples]
    fig = plt.figure(figsize=(13, 6.5))
    grid = fig.add_gridspec(2, 2, width_ratios=[1.4, 1.0])
    ax = fig.add_subplot(grid[:, 0])
    draw_scene(ax, problem, samples)
    ax.set_title(f"{problem.name}: {traj['status']}, t_f = {traj['t_final_s']:.2f} s")
    for row, keys, title in ((0, state_keys, "states"), (1, control_keys, "controls")):
        axk = fig.add_subplot(grid[row, 1])
        for key in keys:
            line = axk.plot(samples["t"], samples[key], label=key)[0]
            axk.plot(nodes["t"], nodes[key], "o", ms=3, color=line.get_color())
        axk.set_title(title)
        axk.set_xlabel("t [s]")
        axk.grid(alpha=0.3)
        axk.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(out_path, dpi=110)
    plt.close(fig)
