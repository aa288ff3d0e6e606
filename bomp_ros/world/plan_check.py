"""The obstacles a plan is checked against, and the check: where a plan first meets one of them.

Obstacles are (id, convex polygon) pairs; ids name them in logs (`bomp_ros.world.maps.obstacle_label`:
message ids, or "map piece k" for pieces of the occupancy map). Moving ones carry a
`ConstantVelocity` motion from `t0_s` (node time: where their polygons are), and a plan is
checked against each where it is when the footprint gets there (`TimedObstacles`, the footprint
test at the same instant), for `horizon_s` of the plan: a prediction is not believed farther.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from bomp_core.geometry.departure import departures, excused
from bomp_core.geometry.footprint import sweep
from bomp_core.geometry.motion import STATIC, ConstantVelocity, ObstacleMotion
from bomp_core.geometry.spacetime import TimedObstacles
from bomp_core.model.problem import EndpointCollision
from bomp_core.model.vehicles import VehicleModel, footprint_array
from bomp_core.ocp.rollout import Motion
from bomp_ros.world.maps import obstacle_label
from bomp_ros.world.obstacles import ObstacleUpdate, UpdateKind
from bomp_ros.world.tracks import Track, centroid

# Footprint sampling of the remaining-plan collision check: bomp_core.validation.validate's defaults.
VALIDATION_STEP_M = 0.01
VALIDATION_STEP_RAD = 0.01


@dataclass(frozen=True, eq=False)
class ObstaclesInForce:
    """One obstacle set in force; `version` changes whenever the set does."""

    items: tuple[tuple[int, np.ndarray], ...] = ()
    version: int = 0
    # Per item, (vx, vy) in m/s; empty: all still.
    velocities: tuple[tuple[float, float], ...] = ()
    t0_s: float = 0.0  # node time at which the items' polygons are where they are
    horizon_s: float = math.inf  # moving obstacles' contacts later than this into a plan do not count
    # The set prepared for footprint tests, per vehicle (built on first use: a map brings many pieces).
    _prepared: dict[VehicleModel, TimedObstacles] = field(init=False, repr=False, default_factory=dict)

    @property
    def polygons(self) -> tuple[np.ndarray, ...]:
        """In order: bomp_core numbers obstacles by their position here."""
        return tuple(p for _, p in self.items)

    @property
    def motions(self) -> tuple[ObstacleMotion, ...]:
        """One per item (empty when nothing moves), as a `PlanningProblem` takes them."""
        if not any(v != (0.0, 0.0) for v in self.velocities):
            return ()
        return tuple(STATIC if v == (0.0, 0.0) else ConstantVelocity(v) for v in self.velocities)

    def at(self, t_s: float) -> tuple[tuple[np.ndarray, ...], tuple[ObstacleMotion, ...]]:
        """(polygons, motions) for a plan that starts at node time t_s."""
        if not self.motions:
            return self.polygons, ()
        dt_s = t_s - self.t0_s
        return tuple(p + np.array(v) * dt_s for p, v in zip(self.polygons, self.velocities)), self.motions

    def predicted_polygon(self, index: int, t_s: float) -> np.ndarray:
        """Item index's polygon at node time t_s."""
        v = self.velocities[index] if self.velocities else (0.0, 0.0)
        return self.items[index][1] + np.array(v) * (t_s - self.t0_s)

    def deviation_m(self, obstacle_id: int, pieces: tuple[np.ndarray, ...], t_s: float) -> float:
        """How far an observation at node time t_s of obstacle_id (its convex pieces) is from where
        this set predicts it then: the distance of their centroids; inf for an id not in force."""
        predicted = tuple(self.predicted_polygon(k, t_s) for k, (i, _) in enumerate(self.items) if i == obstacle_id)
        if not predicted or not pieces:
            return math.inf
        return float(np.linalg.norm(centroid(tuple(pieces)) - centroid(predicted)))

    def moving_at(self, t_s: float) -> tuple[tuple[int, np.ndarray, tuple[float, float]], ...]:
        """(id, polygon at node time t_s, velocity) of each moving piece."""
        return tuple((i, self.predicted_polygon(k, t_s), self.velocities[k])
                     for k, (i, _) in enumerate(self.items) if self.velocities and self.velocities[k] != (0.0, 0.0))

    def moving_ids(self) -> frozenset[int]:
        return frozenset(i for (i, _), v in zip(self.items, self.velocities) if v != (0.0, 0.0))

    def label(self, index: int) -> str:
        """The user's name of the obstacle bomp_core calls `index`."""
        return obstacle_label(self.items[index][0])

    def blocked_label(self, blocked: EndpointCollision) -> str:
        """A start or goal footprint's overlap, in the user's names of obstacles."""
        return f"{blocked.end} footprint overlaps {self.label(blocked.obstacle)}"

    def moving_only(self) -> ObstaclesInForce:
        """The moving items alone (their velocities, t0_s and horizon), as a set of their own."""
        keep = [k for k, v in enumerate(self.velocities) if v != (0.0, 0.0)]
        return ObstaclesInForce(tuple(self.items[k] for k in keep), self.version,
                                tuple(self.velocities[k] for k in keep), self.t0_s, self.horizon_s)

    def _timed(self, vehicle: VehicleModel) -> TimedObstacles:
        if vehicle not in self._prepared:
            self._prepared[vehicle] = TimedObstacles(footprint_array(vehicle), self.polygons,
                                                     self.motions or (STATIC,) * len(self.items))
        return self._prepared[vehicle]

    def rest_contact_s(self, vehicle: VehicleModel, pose: np.ndarray, start_s: float, duration_s: float) -> float:
        """Seconds after node time start_s at which the footprint at rest at pose first overlaps
        a moving obstacle where it is then, within duration_s (and the prediction horizon, counted
        from start_s); inf when none does."""
        duration_s = min(duration_s, self.horizon_s)
        if not self.items or not self.motions or not duration_s > 0.0:
            return math.inf
        prepared = self._timed(vehicle)
        swept = prepared.rest_sweep(np.asarray(pose, dtype=float), start_s - self.t0_s, VALIDATION_STEP_M, duration_s)
        samples, pieces = prepared.overlap_pairs(swept.poses, swept.times_s)
        hits = samples[np.isin(pieces, prepared.moving_idx)]
        return float(swept.times_s[hits[0]] - swept.times_s[0]) if len(hits) else math.inf

    def first_collision(self, traj: Motion, vehicle: VehicleModel, start_s: float | None = None,
                        rate: float = 1.0, horizon_s: float | None = None) -> tuple[int, float] | None:
        """(obstacle id, time on traj) of the first overlap of traj with the obstacles, or None;
        traj's time 0 is node time start_s (t0_s when None), and its clock runs rate times the
        node's; moving obstacles count for horizon_s of it (None: the set's horizon_s). Overlaps of a departure from a still obstacle traj starts in
        (`bomp_core.geometry.departure`) do not count.

        The footprint is sampled exactly as bomp_core's validation samples it, and tested with the
        footprint test every check of the project uses (`bomp_core.geometry.spacetime`)."""
        if not self.items:
            return None
        prepared = self._timed(vehicle)
        swept = sweep(traj, footprint_array(vehicle), VALIDATION_STEP_M, VALIDATION_STEP_RAD)
        times_s = (self.t0_s if start_s is None else start_s) - self.t0_s + swept.times_s / rate
        samples, pieces = prepared.overlap_pairs(swept.poses, times_s)  # by sample, then obstacle index
        if len(samples) and len(prepared.moving_idx):
            moving = np.isin(pieces, prepared.moving_idx)
            limit_s = self.horizon_s if horizon_s is None else horizon_s
            believed = ~moving | (swept.times_s[samples] / rate <= limit_s)
            samples, pieces = samples[believed], pieces[believed]
        if len(samples):
            # An escape (a plan that starts in contact) may touch what it leaves, as validation
            # allows: of the still obstacles (numbered in their own set), the only ones it departs from.
            still = np.flatnonzero(np.isin(pieces, prepared.static_idx))
            local = np.searchsorted(prepared.static_idx, pieces[still])
            found = departures(prepared.static, swept.poses, samples[still], local)
            hits = np.ones(len(samples), dtype=bool)
            hits[still] = ~excused(found, samples[still], local)
            samples, pieces = samples[hits], pieces[hits]
        if not len(samples):
            return None
        return self.items[int(pieces[0])][0], float(swept.times_s[samples[0]])


def renews(in_force: ObstaclesInForce, update: ObstacleUpdate, track: Track | None, pieces: tuple[np.ndarray, ...],
           stamp_s: float, tolerance_m: float) -> tuple[bool, bool]:
    """(whether an obstacle update changes the obstacles in force, whether it changes a moving
    obstacle's prediction): an id added or removed, a still one's new geometry, one that starts or
    stops moving, or a moving one seen farther than tolerance_m from its prediction (pieces: its
    polygon now, stamped stamp_s). A moving obstacle seen where it was predicted changes nothing."""
    if update.kind in (UpdateKind.ADDED, UpdateKind.REMOVED):
        return True, False
    if update.kind not in (UpdateKind.UPDATED, UpdateKind.REFRESHED):
        return False, False
    moving_now = track is not None and track.moving
    was_moving = update.obstacle_id in in_force.moving_ids()
    if not (was_moving or moving_now):
        return update.changed, False
    if was_moving != moving_now:
        return True, True
    off = in_force.deviation_m(update.obstacle_id, pieces, stamp_s) > tolerance_m
    return off, off
