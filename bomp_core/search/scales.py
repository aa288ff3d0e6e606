"""The search's lengths, derived from the footprint where the configuration leaves them open, so
that one configuration serves a 4.7 m car and an 18 cm TurtleBot."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import shapely

from bomp_core.geometry.footprint import inflate_convex
from bomp_core.geometry.polygons import halfplanes
from bomp_core.search.config import SearchConfig
from bomp_core.search.motion import MotionModel


@dataclass(frozen=True)
class Scales:
    """Lengths derived from the footprint and the config (metres)."""

    clearance: float
    check_step: float
    cell: float
    step: float
    radius: float  # turning radius of the search's arcs
    gear_change_cost: float
    steer_change_cost: float
    turn_cost_per_rad: float
    rs_range: float
    pad: float
    inradius: float  # of the inflated footprint around its vertex mean, for the 2-D grid


def scales(footprint: np.ndarray, model: MotionModel, config: SearchConfig, end_gap_m: float) -> Scales:
    """end_gap_m: the smallest gap between the true footprint at the start or goal and an obstacle."""
    extent = footprint.max(axis=0) - footprint.min(axis=0)
    length = float(max(extent))
    area = float(shapely.Polygon(footprint).area)
    clearance = config.clearance.m if config.clearance.m is not None else config.clearance.fraction * math.sqrt(area)
    clearance = min(clearance, config.clearance.end_fraction * end_gap_m)
    # Continuous safety: when no vertex moves more than 2 × clearance between consecutive checked
    # poses, every point of the true footprint in between lies within clearance of its place at one
    # of the two checked poses (point speed is a convex function of the body point, so vertices
    # move most), hence inside an inflated footprint that was found free.
    check_step = min(config.primitives.check_step_m, 2.0 * clearance) if clearance > 0 else config.primitives.check_step_m
    cell = config.grid.xy_cell_m or length / model.cells_per_length(config)
    step = config.primitives.step_m or 1.5 * math.sqrt(2.0) * cell
    radius = model.turning_radius_m(config, step)
    inflated = inflate_convex(footprint, clearance)
    n, h = halfplanes(inflated)
    inradius = float(np.min(h - n @ inflated.mean(axis=0)))
    return Scales(
        clearance=clearance,
        check_step=check_step,
        cell=cell,
        step=step,
        radius=radius,
        gear_change_cost=config.costs.gear_change_cost_m if config.costs.gear_change_cost_m is not None else 0.5 * length,
        steer_change_cost=config.costs.steer_change_cost_m if config.costs.steer_change_cost_m is not None else 0.1 * step,
        turn_cost_per_rad=model.turn_cost_per_rad,
        rs_range=config.goal.reeds_shepp_heuristic_range_m or 2.0 * radius + length,
        pad=config.grid.region_pad_m if config.grid.region_pad_m is not None else 2.0 * radius + length,
        inradius=inradius,
    )
