"""The moving demo's figure: the planned footprints and the moving obstacles where they were at the
same instants, coloured by time, over the still obstacles and the driven path (ground truth).

ROS-free: drawn from an `EpisodeResult` and its scenario.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402

from bomp_core.geometry.polygons import footprints_at  # noqa: E402
from bomp_core.model.scenario import load_scenario  # noqa: E402
from bomp_core.model.vehicles import footprint_array, preset  # noqa: E402
from sim.episode import EpisodeResult  # noqa: E402
from sim.moving_episodes import judge, movers  # noqa: E402

EVERY_S = 0.5
VIEW_MARGIN_M = 0.8


def _driven_plan(result: EpisodeResult) -> np.ndarray:
    """Rows (t, x, y, θ) of the plans as they were in force: each until the next one starts."""
    rows = []
    for i, plan in enumerate(result.plans):
        poses = plan.poses
        if not len(poses):
            continue
        end = result.plans[i + 1].poses[0, 0] if i + 1 < len(result.plans) and len(result.plans[i + 1].poses) else np.inf
        rows.append(poses[poses[:, 0] < end])
    return np.vstack(rows) if rows else np.zeros((0, 4))


def draw_moving_figure(result: EpisodeResult, path: Path) -> None:
    problem = load_scenario(result.config.scenario_path)
    foot = footprint_array(preset(result.config.robot_model))
    moving = movers(problem, result.goal_sent_s)
    plan = _driven_plan(result)
    t0, t1 = result.goal_sent_s, max(result.finished_s, result.goal_sent_s + 1.0)
    times = np.arange(t0, t1 + 1e-9, EVERY_S)
    cmap, norm = plt.get_cmap("viridis"), plt.Normalize(0.0, t1 - t0)
    fig, ax = plt.subplots(figsize=(11, 5))
    still = [np.asarray(problem.obstacles[j]) for j in range(len(problem.obstacles)) if j not in problem.moving_indices]
    ax.add_collection(PolyCollection(still, facecolor="0.75", edgecolor="0.4"))
    if len(plan):
        picked = plan[np.clip(np.searchsorted(plan[:, 0], times), 0, len(plan) - 1)]
        feet = footprints_at(foot, picked[:, 1:4])
        ax.add_collection(PolyCollection(feet, facecolor="none", edgecolor=cmap(norm(picked[:, 0] - t0)), lw=1.2))
    for obstacle in moving:
        boxes = [obstacle.at(t) for t in times]
        ax.add_collection(PolyCollection(boxes, facecolor=cmap(norm(times - t0)), alpha=0.35,
                                         edgecolor=cmap(norm(times - t0))))
    truth = result.truth
    ax.plot(truth[:, 1], truth[:, 2], "-", color="k", lw=1.0, label="driven (ground truth)")
    ax.plot(result.goal.x, result.goal.y, "*", color="k", ms=11, label="goal")
    outcome = judge(result)
    ax.set_title(f"{result.config.scenario_path.stem}: {result.final_state}, {outcome.contacts} contacts, clearance "
                 f"to moving obstacles {100 * outcome.clearance_m:.1f} cm, {outcome.stops} stops\nplanned footprints "
                 f"(outlines) and moving obstacles (filled) every {EVERY_S} s, coloured by time", fontsize=9)
    fig.colorbar(plt.cm.ScalarMappable(norm=norm, cmap=cmap), ax=ax, label="seconds after the goal")
    ax.set_aspect("equal")
    # The scene, not wherever the moving obstacles walk off to after the meeting.
    scene = np.vstack(still + [truth[:, 1:3], np.array([[result.goal.x, result.goal.y]])])
    low, high = scene.min(axis=0) - VIEW_MARGIN_M, scene.max(axis=0) + VIEW_MARGIN_M
    ax.set_xlim(low[0], high[0])
    ax.set_ylim(low[1], high[1])
    ax.legend(loc="lower left", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
