"""Gear changes of a validated trajectory as explicit segments, for TRAJ.json.

A controller must stop at every change between forward and reverse driving (and, for a
differential drive, around every turn in place), so the plan is split into segments that each
have one direction. They are read off the trajectory itself, not off the warm start: the sign
of v on the dense validation samples, with a small speed threshold under which the vehicle
counts as standing (a unicycle that turns while standing is turning in place).

Segments tile [0, t_f]: the boundary between two of them lies in the middle of the stop between
them. Stretches too short to matter (a blip of v through zero, a sliver of rotation while a
unicycle reverses its wheels) are dropped before neighbouring segments of one direction merge.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bomp_core.ocp.trajectory import Trajectory
from bomp_core.geometry.footprint import sweep_times
from bomp_core.model.vehicles import VehicleModel, footprint_array, footprint_radius

FORWARD, REVERSE, TURN_IN_PLACE = "forward", "reverse", "turn_in_place"


@dataclass(frozen=True)
class MotionSegment:
    start_s: float
    end_s: float
    direction: str  # "forward", "reverse" or "turn_in_place"

    def as_dict(self) -> dict[str, float | str]:
        return {"start_s": self.start_s, "end_s": self.end_s, "direction": self.direction}


@dataclass(frozen=True)
class SegmentThresholds:
    """What counts as moving: fractions of the vehicle's own limits and size."""

    speed_fraction: float = 0.01  # |v| ≤ this × v_max: standing
    turn_rate_fraction: float = 0.01  # |ω| > this × ω_max while standing: turning in place
    min_travel_fraction: float = 0.01  # a run shorter than this × footprint length is dropped
    min_turn_rad: float = 0.02  # a turn in place smaller than this is dropped


@dataclass(frozen=True)
class _Run:
    direction: str
    first_s: float
    last_s: float
    amount: float  # metres travelled, or radians turned in place


def trajectory_segments(
    traj: Trajectory, vehicle: VehicleModel, thresholds: SegmentThresholds = SegmentThresholds()
) -> tuple[MotionSegment, ...]:
    """The direction segments of traj, tiling [0, t_f]; () when the vehicle never moves."""
    times = sweep_times(traj, footprint_radius(vehicle), 0.01, 0.01)
    _, controls = traj.at(times)
    labels = _labels(controls, vehicle, thresholds)
    runs = _runs(times, controls, labels)
    kept = _merge([r for r in runs if _significant(r, vehicle, thresholds)])
    return _tile(kept, traj.t_final_s)


def _labels(controls: np.ndarray, vehicle: VehicleModel, th: SegmentThresholds) -> list[str | None]:
    v = controls[0]
    moving = np.abs(v) > th.speed_fraction * vehicle.v_max_mps
    if not vehicle.is_car:
        turning = ~moving & (np.abs(controls[1]) > th.turn_rate_fraction * vehicle.omega_max_radps)
    else:
        turning = np.zeros_like(moving)
    return [FORWARD if m and x > 0 else REVERSE if m else TURN_IN_PLACE if t else None
            for m, t, x in zip(moving, turning, v)]


def _runs(times: np.ndarray, controls: np.ndarray, labels: list[str | None]) -> list[_Run]:
    """Maximal stretches of equal, non-standing labels, with the distance or angle covered."""
    runs: list[_Run] = []
    dt = np.gradient(times)
    start = 0
    for k in range(1, len(labels) + 1):
        if k < len(labels) and labels[k] == labels[start]:
            continue
        if labels[start] is not None:
            rate = controls[1] if labels[start] == TURN_IN_PLACE else controls[0]
            amount = float(np.sum(np.abs(rate[start:k]) * dt[start:k]))
            runs.append(_Run(labels[start], float(times[start]), float(times[k - 1]), amount))
        start = k
    return runs


def _significant(run: _Run, vehicle: VehicleModel, th: SegmentThresholds) -> bool:
    if run.direction == TURN_IN_PLACE:
        return run.amount >= th.min_turn_rad
    foot = footprint_array(vehicle)
    length = float(np.ptp(foot[:, 0]))
    return run.amount >= th.min_travel_fraction * length


def _merge(runs: list[_Run]) -> list[_Run]:
    merged: list[_Run] = []
    for r in runs:
        if merged and merged[-1].direction == r.direction:
            last = merged[-1]
            merged[-1] = _Run(r.direction, last.first_s, r.last_s, last.amount + r.amount)
        else:
            merged.append(r)
    return merged


def _tile(runs: list[_Run], t_final_s: float) -> tuple[MotionSegment, ...]:
    cuts = [0.0] + [0.5 * (a.last_s + b.first_s) for a, b in zip(runs, runs[1:])] + [t_final_s]
    return tuple(MotionSegment(cuts[i], cuts[i + 1], r.direction) for i, r in enumerate(runs))
