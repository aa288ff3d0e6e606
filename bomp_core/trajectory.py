"""A collocated trajectory: node values on LGL nodes, free final time, polynomial interpolant."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from bomp_core.collocation import differentiation_matrix, interpolation_matrix, lgl_nodes, time_to_tau


@dataclass(frozen=True)
class Trajectory:
    """States X (n_states × N) and controls U (n_controls × N) at the LGL nodes of [0, t_final_s]."""

    state_names: tuple[str, ...]
    control_names: tuple[str, ...]
    states: np.ndarray
    controls: np.ndarray
    t_final_s: float

    @property
    def n_nodes(self) -> int:
        return self.states.shape[1]

    @cached_property
    def tau(self) -> np.ndarray:
        return lgl_nodes(self.n_nodes)

    @property
    def node_times(self) -> np.ndarray:
        return 0.5 * self.t_final_s * (self.tau + 1.0)

    def at(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(states, controls) at times clipped to [0, t_f]: shapes (n, m) each.

        States follow the collocation polynomial. Controls are interpolated linearly between
        nodes: collocation defines them only at the nodes, and the degree-(N−1) polynomial through
        a bang-bang input overshoots its bounds between them, while a convex combination of
        admissible node values is admissible.
        """
        t = np.clip(np.atleast_1d(np.asarray(times, dtype=float)), 0.0, self.t_final_s)
        mat = interpolation_matrix(self.tau, time_to_tau(t, self.t_final_s))
        nodes = self.node_times
        controls = np.array([np.interp(t, nodes, row) for row in self.controls]).reshape(len(self.controls), len(t))
        return self.states @ mat.T, controls

    def state_rates(self, times: np.ndarray) -> np.ndarray:
        """d/dt of the state interpolant at the given times."""
        d = differentiation_matrix(self.tau) * (2.0 / self.t_final_s)
        rates = self.states @ d.T
        t = np.clip(np.atleast_1d(np.asarray(times, dtype=float)), 0.0, self.t_final_s)
        mat = interpolation_matrix(self.tau, time_to_tau(t, self.t_final_s))
        return rates @ mat.T

    def resampled(self, n_nodes: int) -> Trajectory:
        """The same polynomial evaluated on n_nodes LGL nodes (exact when n_nodes ≥ N)."""
        mat = interpolation_matrix(self.tau, lgl_nodes(n_nodes))
        return Trajectory(self.state_names, self.control_names, self.states @ mat.T, self.controls @ mat.T, self.t_final_s)

    def remainder(self, t_from_s: float, n_nodes: int | None = None) -> Trajectory:
        """The part after t_from_s as a trajectory of its own (time restarts at 0), on n_nodes
        LGL nodes: the warm start for a replan from a point along this plan."""
        n = n_nodes or self.n_nodes
        t0 = float(np.clip(t_from_s, 0.0, self.t_final_s))
        span = max(self.t_final_s - t0, 1e-3)
        times = t0 + 0.5 * span * (lgl_nodes(n) + 1.0)
        states, controls = self.at(times)
        return Trajectory(self.state_names, self.control_names, states, controls, span)

    def uniform_times(self, dt_max_s: float) -> np.ndarray:
        n = max(2, int(np.ceil(self.t_final_s / dt_max_s)) + 1)
        return np.linspace(0.0, self.t_final_s, n)

    def column(self, name: str, states: np.ndarray, controls: np.ndarray) -> np.ndarray:
        if name in self.state_names:
            return states[self.state_names.index(name)]
        return controls[self.control_names.index(name)]

    def as_table(self, times: np.ndarray) -> dict[str, list[float]]:
        states, controls = self.at(times)
        table = {"t": [float(t) for t in times]}
        for name in self.state_names + self.control_names:
            table[name] = [float(v) for v in self.column(name, states, controls)]
        return table

    def nodes_table(self) -> dict[str, list[float]]:
        table = {"t": [float(t) for t in self.node_times]}
        for i, name in enumerate(self.state_names):
            table[name] = [float(v) for v in self.states[i]]
        for i, name in enumerate(self.control_names):
            table[name] = [float(v) for v in self.controls[i]]
        return table

    def translated(self, dx: float, dy: float) -> Trajectory:
        states = self.states.copy()
        states[0] += dx
        states[1] += dy
        return Trajectory(self.state_names, self.control_names, states, self.controls, self.t_final_s)
