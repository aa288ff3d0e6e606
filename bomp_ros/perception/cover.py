"""One object's scan points -> a convex polygon that covers the object, not only the side the lidar lit.

A lidar sees the faces of an object that turn towards it; the planner needs the whole object. So:

1. Depth. Behind its lit side an object is assumed as deep as it is wide across the line of sight
   (a box seen face on is taken for a square, a corner seen head on for the box behind it), within
   [min_depth_m, max_depth_m]: each lit point is repeated that far behind itself, along the mean
   line of sight, away from the sensor (along each point's own beam, the beams that graze a face
   seen from close by would carry the repeats sideways, past the object's ends). A thin pole still
   gets min_depth_m; a long sofa seen face on gets max_depth_m, and more of it shows as the robot
   moves.
2. Hull. The convex hull of the lit points and their repeats, simplified by simplify_m (fewer
   vertices for the planner), which may cut corners by up to simplify_m.
3. Margin. The hull grown by noise_margin_m + simplify_m (mitred joins, bevelled at sharp
   corners): the simplification's cuts are given back, and a true surface point whose reading fell
   up to noise_margin_m behind it is still inside (the readings' noise is along the beam). The
   default 0.03 m is three standard deviations of the LDS-01's 0.01 m noise.

ROS-free.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from shapely.geometry.polygon import orient

MITRE_LIMIT = 2.0  # beyond this the corner is bevelled, so a sharp corner does not reach far out


@dataclass(frozen=True)
class CoverConfig:
    noise_margin_m: float = 0.03
    min_depth_m: float = 0.1
    max_depth_m: float = 0.5
    simplify_m: float = 0.01

    def __post_init__(self) -> None:
        if not 0.0 <= self.min_depth_m <= self.max_depth_m:
            raise ValueError(f"cover needs 0 <= min_depth_m <= max_depth_m, got {self.min_depth_m}, "
                             f"{self.max_depth_m}")
        if self.noise_margin_m + self.simplify_m <= 0.0:
            raise ValueError("cover needs noise_margin_m + simplify_m > 0, or a lone point has no area")


def assumed_depth_m(points: np.ndarray, origins: np.ndarray, config: CoverConfig) -> float:
    """The object's width across the mean line of sight, clipped to [min_depth_m, max_depth_m]."""
    view = (points - origins).mean(axis=0)
    across = np.array([-view[1], view[0]]) / max(float(np.hypot(*view)), 1e-9)
    spread = points @ across
    return float(np.clip(spread.max() - spread.min(), config.min_depth_m, config.max_depth_m))


def cover_polygon(points: np.ndarray, origins: np.ndarray, config: CoverConfig) -> np.ndarray:
    """CCW vertices (m, 2) of a convex polygon covering the object behind `points` (seen from `origins`)."""
    view = (points - origins).mean(axis=0)
    behind = points + view / max(float(np.hypot(*view)), 1e-9) * assumed_depth_m(points, origins, config)
    hull = shapely.MultiPoint(np.vstack([points, behind])).convex_hull
    if config.simplify_m > 0 and isinstance(hull, shapely.Polygon):
        simplified = hull.simplify(config.simplify_m, preserve_topology=False)
        # A sliver thinner than the tolerance simplifies to nothing: then the hull stays as it is.
        hull = simplified if isinstance(simplified, shapely.Polygon) and not simplified.is_empty else hull
    grown = hull.buffer(config.noise_margin_m + config.simplify_m, join_style="mitre", mitre_limit=MITRE_LIMIT)
    return float32_hull(np.asarray(grown.exterior.coords)[:-1])


def float32_hull(points: np.ndarray) -> np.ndarray:
    """CCW convex hull of the points rounded to float32, as geometry_msgs/Point32 carries them.

    Its vertices are float32 values already, so the polygon the planner reads back is exactly
    this one and exactly convex; rounding a hull's own vertices instead can turn a nearly straight
    corner inwards, and the planner would then split the obstacle into pieces."""
    rounded = np.asarray(points, dtype=np.float32).astype(float)
    hull = shapely.MultiPoint(rounded).convex_hull
    return np.asarray(orient(hull, 1.0).exterior.coords)[:-1]
