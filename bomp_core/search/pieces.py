"""Motions of the search: pieces (arcs, straights, turns in place), their sampling at poses close
enough for the continuous sweep to be safe, and the assembled path."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from bomp_core.geometry.footprint import ObstacleSet

# Every this many poses of a motion are checked first (`is_free`).
COARSE_EVERY = 8


class Piece(NamedTuple):
    """One motion: a translation of signed length_m at curvature_per_m, or a turn in place."""

    curvature_per_m: float
    length_m: float
    turn_rad: float = 0.0

    @property
    def direction(self) -> int:
        if self.turn_rad != 0.0:
            return 0
        return 1 if self.length_m > 0 else -1


@dataclass(frozen=True)
class GeometricPath:
    """Dense poses (m, 3) with θ continuous (unwrapped); directions[i] and curvatures_per_m[i]
    belong to the motion that arrives at pose i (index 0 copies index 1). Direction 0 is a turn
    in place (unicycle). The curvature is the steering's: dθ = κ ds with ds signed (negative in
    reverse), so tan(steer) = κ · wheelbase whichever way the car drives."""

    poses: np.ndarray
    directions: np.ndarray
    curvatures_per_m: np.ndarray
    expansions: int
    seconds: float

    @property
    def length_m(self) -> float:
        return float(np.sum(np.hypot(*np.diff(self.poses[:, :2], axis=0).T)))


class Chunk(NamedTuple):
    """Sampled poses (m, 3) of one or more pieces, with the direction and steering curvature of
    the motion arriving at each."""

    poses: np.ndarray
    directions: np.ndarray
    curvatures: np.ndarray


def max_vertex_motion(footprint: np.ndarray, piece: Piece) -> float:
    """Largest distance any vertex of footprint (body frame) travels along the piece."""
    x, y = footprint[:, 0], footprint[:, 1]
    if piece.turn_rad:
        return abs(piece.turn_rad) * float(np.max(np.hypot(x, y)))
    k = piece.curvature_per_m
    return abs(piece.length_m) * float(np.max(np.hypot(1.0 - k * y, k * x)))


def sample_piece(pose: np.ndarray, piece: Piece, n: int) -> np.ndarray:
    """(n, 3) poses at fractions 1/n … 1 of the piece from pose (the start pose excluded)."""
    return _piece_at(pose, piece, np.arange(1, n + 1) / n)


def _piece_at(pose: np.ndarray, piece: Piece, f: np.ndarray) -> np.ndarray:
    """(len(f), 3) poses at fractions f of the piece from pose."""
    n = len(f)
    x, y, th = pose
    if piece.turn_rad:
        return np.stack([np.full(n, x), np.full(n, y), th + f * piece.turn_rad], axis=1)
    s = f * piece.length_m
    k = piece.curvature_per_m
    if abs(k) < 1e-12:
        return np.stack([x + s * math.cos(th), y + s * math.sin(th), np.full(n, th)], axis=1)
    th1 = th + k * s
    return np.stack([x + (np.sin(th1) - math.sin(th)) / k, y - (np.cos(th1) - math.cos(th)) / k, th1], axis=1)


def _counts(pieces: tuple[Piece, ...], footprint: np.ndarray, step_m: float) -> list[int]:
    """Samples per piece: enough that no footprint vertex moves more than step_m between them."""
    return [max(1, math.ceil(max_vertex_motion(footprint, piece) / step_m)) for piece in pieces]


def sample_pieces(pose: np.ndarray, pieces: tuple[Piece, ...], footprint: np.ndarray, step_m: float) -> Chunk:
    """The pieces driven from pose, sampled so that no footprint vertex moves more than step_m."""
    parts, dirs, curv = [], [], []
    for piece, n in zip(pieces, _counts(pieces, footprint, step_m)):
        samples = sample_piece(pose, piece, n)
        parts.append(samples)
        dirs.append(np.full(n, piece.direction))
        curv.append(np.full(n, 0.0 if piece.turn_rad else piece.curvature_per_m))
        pose = samples[-1]
    return Chunk(np.vstack(parts), np.concatenate(dirs), np.concatenate(curv))


def sample_pieces_every(pose: np.ndarray, pieces: tuple[Piece, ...], footprint: np.ndarray, step_m: float,
                        every: int) -> np.ndarray:
    """`sample_pieces(...).poses[::every]`, the same numbers, without sampling the other poses:
    a blocked shot is rejected on these alone."""
    parts, offset = [], 0
    for piece, n in zip(pieces, _counts(pieces, footprint, step_m)):
        local = np.arange((-offset) % every, n, every)
        at = _piece_at(pose, piece, np.append((local + 1) / n, 1.0))  # and the last sample, n / n
        parts.append(at[:-1])
        pose = at[-1]
        offset += n
    return np.vstack(parts)


def is_free(chunk: Chunk, obstacles: ObstacleSet, batch: int = 256, coarse: int = COARSE_EVERY) -> bool:
    """Collision-free check of every pose; every coarse-th pose first, since a blocked shot is
    usually blocked over many consecutive poses and so is rejected at a fraction of the cost."""
    if obstacles.overlaps(chunk.poses[::coarse]).any():
        return False
    return batches_free(chunk.poses, obstacles, batch)


def batches_free(poses: np.ndarray, obstacles: ObstacleSet, batch: int = 256) -> bool:
    """Collision-free check of every pose, batch by batch, stopping at the first hit."""
    for i in range(0, len(poses), batch):
        if obstacles.overlaps(poses[i : i + batch]).any():
            return False
    return True


def assemble(root: np.ndarray, chunks: list[Chunk]) -> Chunk:
    """The root pose followed by the chunks."""
    if not chunks:  # the root already satisfies the target
        return Chunk(root[None, :].copy(), np.zeros(1, dtype=int), np.zeros(1))
    poses = np.vstack([root[None, :], *[c.poses for c in chunks]])
    dirs = np.concatenate([[chunks[0].directions[0]], *[c.directions for c in chunks]]).astype(int)
    curv = np.concatenate([[chunks[0].curvatures[0]], *[c.curvatures for c in chunks]])
    return Chunk(poses, dirs, curv)


def reversed_chunk(path: Chunk) -> Chunk:
    """The same curve driven the other way: pose order and direction (forward ↔ reverse) flip;
    the steering curvature (dθ / signed ds) does not, since both dθ and ds change sign."""
    poses = path.poses[::-1].copy()
    dirs = np.concatenate([[0], -path.directions[1:][::-1]])
    curv = np.concatenate([[0.0], path.curvatures[1:][::-1]])
    dirs[0], curv[0] = dirs[min(1, len(dirs) - 1)], curv[min(1, len(curv) - 1)]
    return Chunk(poses, dirs, curv)
