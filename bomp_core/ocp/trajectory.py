"""A collocated trajectory: node values on a collocation mesh, free final time, piecewise
polynomial interpolant (`bomp_core.ocp.mesh`). This is the solver's view of a plan; what is executed
is its rollout (`bomp_core.ocp.rollout.Motion`)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from bomp_core.ocp.mesh import Mesh


@dataclass(frozen=True)
class Trajectory:
    """States X (n_states × N) and controls U (n_controls × N) at the nodes of `mesh` on
    [0, t_final_s]; mesh None stands for one LGL segment of N nodes (the paper's scheme)."""

    state_names: tuple[str, ...]
    control_names: tuple[str, ...]
    states: np.ndarray
    controls: np.ndarray
    t_final_s: float
    mesh: Mesh = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        if self.mesh is None:
            object.__setattr__(self, "mesh", Mesh.single(self.states.shape[1]))
        if self.mesh.n_nodes != self.states.shape[1] or self.controls.shape[1] != self.states.shape[1]:
            raise ValueError(f"{self.states.shape[1]} node values for a mesh of {self.mesh.n_nodes} nodes")

    @property
    def n_nodes(self) -> int:
        return self.states.shape[1]

    @property
    def tau(self) -> np.ndarray:
        return self.mesh.tau

    @property
    def node_times(self) -> np.ndarray:
        return self.t_final_s * self.mesh.node_s

    def at(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(states, controls) at times clipped to [0, t_f]: shapes (n, m) each.

        States follow the collocation polynomials. Controls are interpolated linearly between
        nodes: collocation defines them only at the nodes, and a polynomial through a bang-bang
        input overshoots its bounds between them, while a convex combination of admissible node
        values is admissible.
        """
        t = np.clip(np.atleast_1d(np.asarray(times, dtype=float)), 0.0, self.t_final_s)
        mat = self.mesh.interpolation_matrix(t / self.t_final_s)
        nodes = self.node_times
        controls = np.array([np.interp(t, nodes, row) for row in self.controls]).reshape(len(self.controls), len(t))
        return self.states @ mat.T, controls

    def state_rates(self, times: np.ndarray) -> np.ndarray:
        """d/dt of the state interpolant at the given times."""
        t = np.clip(np.atleast_1d(np.asarray(times, dtype=float)), 0.0, self.t_final_s)
        return self.states @ self.mesh.derivative_matrix(t / self.t_final_s).T / self.t_final_s

    def on_mesh(self, mesh: Mesh) -> Trajectory:
        """This trajectory's states and controls sampled at the nodes of another mesh."""
        states, controls = self.at(self.t_final_s * mesh.node_s)
        return Trajectory(self.state_names, self.control_names, states, controls, self.t_final_s, mesh)

    def resampled(self, n_nodes: int) -> Trajectory:
        """On one LGL segment of n_nodes nodes (exact for a single segment when n_nodes ≥ N)."""
        return self.on_mesh(Mesh.single(n_nodes))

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
        return replace(self, states=states)
