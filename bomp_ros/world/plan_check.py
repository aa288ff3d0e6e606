"""The obstacles a plan is checked against, and the check: where a plan first meets one of them.

Obstacles are (id, convex polygon) pairs; ids name them in logs (`bomp_ros.world.maps.obstacle_label`:
message ids, or "map piece k" for pieces of the occupancy map).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bomp_core.geometry.departure import departures, excused
from bomp_core.geometry.footprint import ObstacleSet, sweep
from bomp_core.model.problem import EndpointCollision
from bomp_core.model.vehicles import VehicleModel, footprint_array
from bomp_core.ocp.rollout import Motion
from bomp_ros.world.maps import obstacle_label

# Footprint sampling of the remaining-plan collision check: bomp_core.validation.validate's defaults.
VALIDATION_STEP_M = 0.01
VALIDATION_STEP_RAD = 0.01


@dataclass(frozen=True, eq=False)
class ObstaclesInForce:
    """One obstacle set in force; `version` changes whenever the set does."""

    items: tuple[tuple[int, np.ndarray], ...] = ()
    version: int = 0
    # The set prepared for footprint tests, per vehicle (built on first use: a map brings many pieces).
    _prepared: dict[VehicleModel, ObstacleSet] = field(init=False, repr=False, default_factory=dict)

    @property
    def polygons(self) -> tuple[np.ndarray, ...]:
        """In order: bomp_core numbers obstacles by their position here."""
        return tuple(p for _, p in self.items)

    def label(self, index: int) -> str:
        """The user's name of the obstacle bomp_core calls `index`."""
        return obstacle_label(self.items[index][0])

    def blocked_label(self, blocked: EndpointCollision) -> str:
        """A start or goal footprint's overlap, in the user's names of obstacles."""
        return f"{blocked.end} footprint overlaps {self.label(blocked.obstacle)}"

    def first_collision(self, traj: Motion, vehicle: VehicleModel) -> tuple[int, float] | None:
        """(obstacle id, time) of the first overlap of traj with the current obstacles, or None;
        overlaps of a departure from an obstacle traj starts in (`bomp_core.geometry.departure`)
        do not count.

        The footprint is sampled exactly as bomp_core's validation samples it, and tested with the
        footprint test every check of the project uses (`bomp_core.geometry.footprint`)."""
        if not self.items:
            return None
        if vehicle not in self._prepared:
            self._prepared[vehicle] = ObstacleSet(footprint_array(vehicle), self.polygons)
        swept = sweep(traj, footprint_array(vehicle), VALIDATION_STEP_M, VALIDATION_STEP_RAD)
        prepared = self._prepared[vehicle]
        samples, pieces = prepared.overlap_pairs(swept.poses)  # by sample, then obstacle index
        if len(samples):
            # An escape (a plan that starts in contact) may touch what it leaves, as validation allows.
            hits = ~excused(departures(prepared, swept.poses, samples, pieces), samples, pieces)
            samples, pieces = samples[hits], pieces[hits]
        if not len(samples):
            return None
        return self.items[int(pieces[0])][0], float(swept.times_s[samples[0]])
