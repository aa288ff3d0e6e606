"""Stage 2's constraint points beyond the nodes: where a refinement round puts them, and where
a contact covers them."""

from __future__ import annotations

import numpy as np

from bomp_core.ocp.mesh import with_points_between

# Validation samples of an overlap with gaps below this many mean sample spacings are one contact.
CONTACT_RUN_GAP = 4.0


def local_refinement(
    tau: np.ndarray, hits: np.ndarray, levels: dict[int, int], density: int, previous: int, base: int, pool: int
) -> np.ndarray | None:
    """Constraint points for a local refinement round on nodes tau: every node interval that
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
    have = {round(float(t), 12) for t in with_points_between(tau, base)}
    extra = set()
    for i, d in levels.items():
        frac = np.arange(1, d + 1) / (d + 1)
        extra |= {round(float(t), 12) for t in tau[i] + frac * (tau[i + 1] - tau[i])}
    points = np.array(sorted(extra - have))
    return points if len(points) <= pool else None


def contact_points(hits: np.ndarray, n_samples: int) -> np.ndarray:
    """Per run of contact samples hits (τ; a run's gaps are below `CONTACT_RUN_GAP` sample
    spacings of a validation with n_samples) its first, middle and last sample, sorted."""
    hits = np.sort(np.asarray(hits, dtype=float))
    if not len(hits):
        return hits
    gap = CONTACT_RUN_GAP * 2.0 / max(n_samples - 1, 1)
    runs = np.split(hits, np.flatnonzero(np.diff(hits) > gap) + 1)
    return np.unique(np.concatenate([[r[0], r[len(r) // 2], r[-1]] for r in runs]))


def overlaps_at(taus: np.ndarray, t_final_s: float, hits_s: np.ndarray, n_samples: int) -> bool:
    """Whether overlap samples at hits_s (s, sorted) cover one of the points taus: at a point, or
    inside a run of samples whose gaps are below `CONTACT_RUN_GAP` mean sample spacings."""
    if not len(hits_s):
        return False
    times = 0.5 * t_final_s * (taus + 1.0)
    gap = CONTACT_RUN_GAP * t_final_s / max(n_samples - 1, 1)
    i = np.searchsorted(hits_s, times)  # hits_s[i - 1] < time ≤ hits_s[i]
    before, after = hits_s[np.maximum(i - 1, 0)], hits_s[np.minimum(i, len(hits_s) - 1)]
    inside = (i > 0) & (i < len(hits_s)) & (after - before <= gap)
    near = np.minimum(np.abs(times - before), np.abs(after - times)) <= gap
    return bool(np.any(inside | near))
