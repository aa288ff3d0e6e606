"""The collocation mesh, a first-class object: segments of normalized time, each with LGL nodes.

Time t ∈ [0, t_f] is normalized to s = t / t_f ∈ [0, 1] and cut at the breaks
0 = s_0 < s_1 < … < s_K = 1. Segment k carries the n_k LGL nodes of its own reference interval
τ ∈ [−1, 1], mapped by s = s_k + h_k (τ + 1) / 2 with h_k = s_{k+1} − s_k. Neighbouring segments
share their end node, so a state is continuous and the mesh has 1 + Σ (n_k − 1) nodes. Within a
segment the state is the degree n_k − 1 polynomial through its nodes (GPOPS-II's hp layout).

Two node families (`Scheme`): LGL, collocated at every node, is the paper's global scheme on one
segment; on several segments it would collocate every shared node twice, which forces the
state derivative to be continuous there and over-determines the controls. LGR (Radau, as in
GPOPS-II) puts n_k − 1 Radau points and the right end in each segment and collocates at the
Radau points only: as many equations as free states in every segment, and a kink of the
motion (a gear change) can sit on a break.

The NLP structure depends only on `structure` (the node counts): everything that depends on the
breaks (the segment widths h_k, the node spacings, the quadrature weights) is affine in h and
enters the NLP as parameters, so one built NLP serves any placement of the breaks, and moving
them (to gear changes, or where the integration error is large) needs no rebuild.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from functools import cached_property

import numpy as np

from bomp_core.ocp.collocation import (
    differentiation_matrix, interpolation_matrix, lgl_nodes, lgl_weights, lgr_nodes, lgr_weights,
)


class Scheme(str, Enum):
    LGL = "lgl"
    LGR = "lgr"


@dataclass(frozen=True)
class Mesh:
    breaks: tuple[float, ...]
    nodes_per_segment: tuple[int, ...]
    scheme: Scheme = Scheme.LGL

    def __post_init__(self) -> None:
        b = np.asarray(self.breaks, dtype=float)
        if len(b) != len(self.nodes_per_segment) + 1 or len(b) < 2:
            raise ValueError(f"a mesh of {len(self.nodes_per_segment)} segments needs {len(self.nodes_per_segment) + 1} breaks")
        if abs(b[0]) > 1e-12 or abs(b[-1] - 1.0) > 1e-12 or np.any(np.diff(b) <= 0.0):
            raise ValueError(f"mesh breaks must rise strictly from 0 to 1, got {self.breaks}")
        if min(self.nodes_per_segment) < 2:
            raise ValueError(f"every segment needs at least 2 nodes, got {self.nodes_per_segment}")
        object.__setattr__(self, "breaks", tuple(float(x) for x in b))
        object.__setattr__(self, "nodes_per_segment", tuple(int(n) for n in self.nodes_per_segment))

    # ------------------------------------------------------------------ construction
    @staticmethod
    def single(n_nodes: int) -> Mesh:
        """The paper's scheme: one polynomial of degree n − 1 over the whole horizon."""
        return Mesh((0.0, 1.0), (n_nodes,))

    @staticmethod
    def uniform(segments: int, nodes: int, scheme: Scheme = Scheme.LGR) -> Mesh:
        """segments equal segments of `nodes` support points each (LGR: nodes − 1 collocation points)."""
        return Mesh(tuple(np.linspace(0.0, 1.0, segments + 1)), (nodes,) * segments, scheme)

    def with_breaks(self, breaks: np.ndarray) -> Mesh:
        """The same structure with other breaks."""
        return Mesh(tuple(breaks), self.nodes_per_segment, self.scheme)

    def with_segments(self, breaks: np.ndarray, nodes_per_segment: tuple[int, ...]) -> Mesh:
        return Mesh(tuple(breaks), tuple(nodes_per_segment), self.scheme)

    # ------------------------------------------------------------------ layout
    @property
    def structure(self) -> tuple[Scheme, tuple[int, ...]]:
        """What a built NLP depends on: the scheme and the node count of every segment."""
        return self.scheme, self.nodes_per_segment

    def support(self, k: int) -> np.ndarray:
        """The nodes of segment k on its reference interval [−1, 1]."""
        n = self.nodes_per_segment[k]
        return lgl_nodes(n) if self.scheme is Scheme.LGL else np.append(lgr_nodes(n - 1), 1.0)

    def collocated(self, k: int) -> np.ndarray:
        """Indices (within segment k) of the nodes where the dynamics are imposed."""
        n = self.nodes_per_segment[k]
        return np.arange(n if self.scheme is Scheme.LGL else n - 1)

    def reference_weights(self, k: int) -> np.ndarray:
        """Quadrature weights of segment k's nodes on its reference interval (LGR: 0 at the end)."""
        n = self.nodes_per_segment[k]
        return lgl_weights(lgl_nodes(n)) if self.scheme is Scheme.LGL else np.append(lgr_weights(lgr_nodes(n - 1)), 0.0)

    @property
    def n_segments(self) -> int:
        return len(self.nodes_per_segment)

    @cached_property
    def widths(self) -> np.ndarray:
        """h_k = s_{k+1} − s_k."""
        return np.diff(np.asarray(self.breaks))

    @cached_property
    def n_nodes(self) -> int:
        return 1 + sum(n - 1 for n in self.nodes_per_segment)

    @cached_property
    def first_node(self) -> np.ndarray:
        """Global index of every segment's first node (K + 1 entries, the last is the final node)."""
        return np.concatenate([[0], np.cumsum([n - 1 for n in self.nodes_per_segment])])

    def segment_nodes(self, k: int) -> slice:
        """The global node indices of segment k, both ends included."""
        return slice(int(self.first_node[k]), int(self.first_node[k + 1]) + 1)

    @cached_property
    def node_s(self) -> np.ndarray:
        """Normalized time of every node, ascending."""
        s = [0.0]
        for k, n in enumerate(self.nodes_per_segment):
            s.extend(self.breaks[k] + 0.5 * self.widths[k] * (self.support(k)[1:] + 1.0))
        return np.asarray(s)

    @property
    def tau(self) -> np.ndarray:
        """Node positions on [−1, 1] (τ = 2 s − 1): the global coordinate of the single-segment case."""
        return 2.0 * self.node_s - 1.0

    def segment_of(self, s: np.ndarray) -> np.ndarray:
        """Index of the segment holding each s (a break belongs to the segment it starts)."""
        return np.clip(np.searchsorted(self.breaks, np.asarray(s, dtype=float), side="right") - 1, 0, self.n_segments - 1)

    def held_controls(self) -> list[tuple[int, int, int, float]]:
        """The control hold of the scheme as (node, left, right, w): under LGR the controls are
        linear across each segment, so an interior node's control is (1 − w) u_left + w u_right of
        its segment's end nodes. That is the hold a robot executes, so the collocation (of order
        2 n_k − 3 at the segment ends) integrates the very controls that are commanded. LGL
        leaves the controls free at every node (the paper)."""
        if self.scheme is Scheme.LGL:
            return []
        held = []
        for k in range(self.n_segments):
            cols = self.segment_nodes(k)
            first, last = cols.start, cols.stop - 1
            for i, tau in enumerate(self.support(k)[1:-1], start=1):
                held.append((first + i, first, last, 0.5 * (tau + 1.0)))
        return held

    def control_knots(self) -> np.ndarray:
        """Normalized times between which the controls are linear: the breaks under LGR (its
        control hold), every node under LGL."""
        return np.asarray(self.breaks) if self.scheme is Scheme.LGR else self.node_s

    # ------------------------------------------------------------------ linear maps of node values
    def interpolation_matrix(self, s_eval: np.ndarray) -> np.ndarray:
        """L (len(s_eval) × n_nodes) with (L f)_i = p(s_i), p the piecewise polynomial through the
        node values f. Rows sum to one, and depend on the breaks only through each point's
        position inside its segment."""
        return self._piecewise(s_eval, derivative=False)

    def reference_differentiation(self, k: int) -> np.ndarray:
        """D_k of segment k on its reference interval: d/dτ at its nodes. In time,
        d/dt = (2 / (t_f h_k)) d/dτ."""
        return differentiation_matrix(self.support(k))

    def derivative_matrix(self, s_eval: np.ndarray) -> np.ndarray:
        """M (len(s_eval) × n_nodes) with (M f)_i = dp/ds at s_i, from the segment holding s_i."""
        return self._piecewise(s_eval, derivative=True)

    @cached_property
    def _break_array(self) -> np.ndarray:
        return np.asarray(self.breaks)

    def _piecewise(self, s_eval: np.ndarray, derivative: bool) -> np.ndarray:
        """Rows for the points s_eval, each the interpolation (or d/ds) row of the segment that
        holds it, in that segment's columns. Segments with equal node counts share their
        reference nodes, so each node count is one batched evaluation (a sweep asks for
        thousands of rows on dozens of segments)."""
        s_eval = np.clip(np.atleast_1d(np.asarray(s_eval, dtype=float)), 0.0, 1.0)
        mat = np.zeros((len(s_eval), self.n_nodes))
        seg = self.segment_of(s_eval)
        counts = np.asarray(self.nodes_per_segment)[seg]
        for n in np.unique(counts):
            rows = np.flatnonzero(counts == n)
            k = seg[rows]
            local = 2.0 * (s_eval[rows] - self._break_array[k]) / self.widths[k] - 1.0
            tau = self.support(int(k[0]))
            block = interpolation_matrix(tau, local)
            if derivative:
                block = block @ differentiation_matrix(tau) * (2.0 / self.widths[k])[:, None]
            mat[rows[:, None], self.first_node[k][:, None] + np.arange(n)[None, :]] = block
        return mat

    def quadrature_weights(self) -> np.ndarray:
        """w with Σ_i w_i f(s_i) = ∫₀¹ f ds, exact for piecewise polynomials of degree ≤ 2 n_k − 3
        (LGL) or 2 n_k − 4 (LGR)."""
        w = np.zeros(self.n_nodes)
        for k in range(self.n_segments):
            w[self.segment_nodes(k)] += 0.5 * self.widths[k] * self.reference_weights(k)
        return w

    # ------------------------------------------------------------------ points between nodes
    def between_nodes(self, between: int) -> np.ndarray:
        """s of the nodes plus `between` equally spaced points inside every node interval,
        ascending. Their interpolation weights do not depend on the breaks."""
        return with_points_between(self.node_s, between)


def with_points_between(points: np.ndarray, between: int) -> np.ndarray:
    """The ascending points plus `between` equally spaced points inside every interval between them."""
    if between <= 0:
        return points
    frac = np.arange(1, between + 1) / (between + 1)
    inner = (points[:-1, None] + frac[None, :] * np.diff(points)[:, None]).ravel()
    return np.sort(np.concatenate([points, inner]))


def breaks_at(times_s: np.ndarray, structure_segments: int, min_width: float = 0.02) -> np.ndarray:
    """K + 1 breaks for K segments, with breaks as near as possible to the given normalized
    times (gear changes, where the motion has a cusp) and the rest spread evenly in between.

    Every segment keeps a width of at least min_width; requested times closer than that to each
    other or to an end are merged into one.
    """
    wanted = []
    for s in sorted(float(t) for t in np.atleast_1d(times_s)):
        if min_width <= s <= 1.0 - min_width and (not wanted or s - wanted[-1] >= min_width):
            wanted.append(s)
    wanted = wanted[: max(structure_segments - 1, 0)]
    fixed = [0.0, *wanted, 1.0]
    # share the K segments among the stretches between fixed breaks in proportion to length
    spans = np.diff(fixed)
    extra = structure_segments - len(spans)
    counts = np.ones(len(spans), dtype=int)
    for _ in range(extra):
        counts[np.argmax(spans / counts)] += 1
    out = [0.0]
    for a, b, c in zip(fixed[:-1], fixed[1:], counts):
        out.extend(a + (b - a) * np.arange(1, c + 1) / c)
    return np.asarray(out)
