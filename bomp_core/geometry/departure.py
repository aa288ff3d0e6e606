"""Leaving obstacles a motion starts in: the one rule by which a motion may touch an obstacle.

A robot whose footprint already overlaps an obstacle (drift, a push, an obstacle that appeared on
it) cannot plan a collision-free motion, but it can leave. A motion *departs* from each obstacle
its first sample overlaps when its signed gap to that obstacle (minus the penetration depth while
they overlap, `ObstacleSet.signed_distances`) never decreases until the first sample that is in
contact with it no more: it only moves away from what it touches. Contacts with a departed
obstacle before that sample are the departure's; every other contact is a collision. The planner's
validation and the node's check of the plan being driven both apply this rule.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bomp_core.geometry.footprint import ObstacleSet

# Round-off allowed on the signed gap's increase (m): exact geometry, but in floating point.
MONOTONE_TOL_M = 1e-9


@dataclass(frozen=True)
class Departure:
    """How a motion leaves one obstacle its first sample overlaps."""

    obstacle: int
    end: int  # the first sample in contact with it no more (the number of samples if none is)
    depth_m: float  # penetration depth at the first sample
    monotone: bool  # the signed gap never decreases over samples [0, end]
    left: bool  # some sample is out of contact with it

    @property
    def ok(self) -> bool:
        return self.monotone and self.left


def departures(obstacles: ObstacleSet, poses: np.ndarray, contact_samples: np.ndarray,
               contact_obstacles: np.ndarray) -> tuple[Departure, ...]:
    """The departures of the motion sampled at poses (m, 3) from the obstacles poses[0] overlaps;
    contact pairs (sample, obstacle) as the caller's check found them (overlaps, or samples not
    proved clear). Empty when the first sample is free, which is the cost of the usual case."""
    _, touched = obstacles.overlap_pairs(poses[:1])
    out = []
    for j in touched.tolist():
        hit = np.zeros(len(poses), dtype=bool)
        hit[contact_samples[contact_obstacles == j]] = True
        hit[0] = True
        free = np.flatnonzero(~hit)
        end = int(free[0]) if len(free) else len(poses)
        gap = obstacles.signed_distances(poses[:end + 1], j)
        out.append(Departure(j, end, float(-gap[0]), bool(np.all(np.diff(gap) >= -MONOTONE_TOL_M)), end < len(poses)))
    return tuple(out)


def excused(found: tuple[Departure, ...], samples: np.ndarray, obstacles_idx: np.ndarray) -> np.ndarray:
    """(n,) bool: which contact pairs (sample, obstacle) the departures excuse."""
    keep = np.zeros(len(samples), dtype=bool)
    for d in found:
        if d.ok:
            keep |= (obstacles_idx == d.obstacle) & (samples < d.end)
    return keep


def departure_reasons(found: tuple[Departure, ...]) -> list[str]:
    """Why departures fail: the motion goes deeper into an obstacle it starts in, or never leaves it."""
    reasons = []
    for d in found:
        depth = f"{1000 * d.depth_m:.1f} mm deep at the start"
        if not d.monotone:
            reasons.append(f"the motion moves further into obstacle {d.obstacle}, which its start overlaps ({depth})")
        elif not d.left:
            reasons.append(f"the motion never leaves obstacle {d.obstacle}, which its start overlaps ({depth})")
    return reasons
