"""The robot's own room: no published polygon reaches within 1 cm of its footprint, and one cut back
leaves it a clearance.

A cover polygon is a guess behind what the lidar lit (an assumed depth, a noise margin, a polygon
grown over scans and held while the robot drives round it), and a guess may reach back to the
robot: a box seen face on is taken as deep as it is wide, and the robot, driving round it, may
stand where that depth was assumed. A planner then starts inside an obstacle. So every polygon is
cut back from the keep-out, the robot's footprint at the scan's poses grown by a clearance:

1. Points inside the bare footprint are the robot's own (or a contact the planner cannot undo):
   dropped.
2. A group whose points, as one hull, reach into the footprint (a group that wraps round a corner
   of the robot) is split, in beam order, into runs whose hulls are clear of it.
3. Each polygon that comes within TRIGGER_M (1 cm) of the footprint is cut back to the clearance
   by one straight line: the half-plane that keeps every lit point and the most of the polygon,
   among lines parallel to the keep-out's own edges, facing each lit point and a fan of directions. The line lies on the keep-out's edge; where
   something really stands within the clearance, the clearance shrinks to the nearest lit point's
   distance from the footprint. What remains is convex (a polygon cut by a half-plane), clear of the
   footprint, and still holds every lit point.

ROS-free.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import shapely
from shapely.geometry.polygon import orient

from bomp_core.geometry.polygons import footprints_at
from bomp_ros.perception.cover import float32_hull

FAN_DIRECTIONS = 72  # candidate cut directions beyond the keep-out's edge normals and the points' bearings
CUT_GAP_M = 1e-3  # a cut stays this clear of the keep-out (the footprint test counts touching as overlap)
# and of the lit points it passes (float32 rounding of the published vertices must not leave them out)
FAR_M = 1e3  # half-planes are drawn as boxes this large
# A polygon is cut when it comes this close to the footprint, and then back to the clearance: a robot
# driving past a polygon cut once cuts it again only when it comes this close again, instead of on
# every scan (each cut is a new polygon for the planner to check its plan against, and a centroid
# that shifts scan after scan looks to its velocity estimate like motion).
TRIGGER_M = 0.01


@dataclass(frozen=True, eq=False)
class KeepOut:
    """The footprint over the scan (`body`, convex) and the clearance kept from it."""

    body: shapely.Polygon
    clearance_m: float

    @cached_property
    def zone(self) -> shapely.Polygon:
        """The body grown by the clearance."""
        return orient(self.body.buffer(self.clearance_m, quad_segs=2), 1.0) if self.clearance_m > 0 else self.body

    def inside_body(self, points: np.ndarray) -> np.ndarray:
        return shapely.intersects_xy(self.body, points[:, 0], points[:, 1]) if len(points) else np.zeros(0, bool)

    @cached_property
    def trigger(self) -> shapely.Polygon:
        """The body grown by TRIGGER_M (at most the clearance): a polygon that reaches into it is cut."""
        reach_m = min(TRIGGER_M, self.clearance_m)
        return self.body.buffer(reach_m, quad_segs=2) if reach_m > 0 else self.body

    def meets(self, polygon: np.ndarray) -> bool:
        return len(polygon) >= 3 and shapely.Polygon(polygon).intersects(self.trigger)

    def clear_runs(self, points: np.ndarray, group: np.ndarray) -> list[np.ndarray]:
        """`group` (indices in beam order) split into runs whose points' hull is clear of the body."""
        if len(group) < 2 or not shapely.MultiPoint(points[group]).convex_hull.intersects(self.body):
            return [group]
        half = len(group) // 2
        return self.clear_runs(points, group[:half]) + self.clear_runs(points, group[half:])

    def cut(self, polygon: np.ndarray, lit: np.ndarray) -> np.ndarray:
        """The part of `polygon` beyond the best cut: convex CCW, clear of the body, clear of the
        zone but as far as lit points stand in it, holding every lit point. (0, 2) when no cut keeps
        them all (lit points on both sides of the robot: clear_runs splits such a group first)."""
        if not self.meets(polygon):
            return polygon
        nearest_m = float(np.min(shapely.distance(self.body, shapely.points(lit)))) if len(lit) else np.inf
        widest_m = max(min(self.clearance_m, nearest_m - 3 * CUT_GAP_M), 0.0)
        for clearance_m in widest_m * np.array([1.0, 0.5, 0.0]):  # narrower only when no cut keeps the points
            piece = self._cut_at(polygon, lit, float(clearance_m))
            if len(piece):
                return piece
        return piece

    def _cut_at(self, polygon: np.ndarray, lit: np.ndarray, clearance_m: float) -> np.ndarray:
        zone = self.body.buffer(clearance_m, quad_segs=2) if clearance_m > 0 else self.body
        normals = self._directions(lit)
        offsets = _support(np.asarray(zone.exterior.coords), normals) + CUT_GAP_M
        lit_near = (lit @ normals.T).min(axis=0) if len(lit) else np.full(len(normals), np.inf)
        usable = lit_near >= offsets + CUT_GAP_M
        if not usable.any():
            return np.empty((0, 2))
        kept = shapely.intersection(shapely.Polygon(polygon), _half_planes(normals[usable], offsets[usable]))
        piece = kept[int(np.argmax(shapely.area(kept)))]
        if not isinstance(piece, shapely.Polygon) or piece.is_empty:
            return np.empty((0, 2))
        return np.asarray(orient(piece, 1.0).exterior.coords)[:-1]

    def _directions(self, lit: np.ndarray) -> np.ndarray:
        """Unit candidate normals, both ways: the body's, the zone's and the lit hull's edges (two
        disjoint convex sets are parted by a line along an edge of one), bearings to the lit points,
        and a fan."""
        rings = [np.asarray(self.body.exterior.coords), np.asarray(self.zone.exterior.coords)]
        hull = shapely.MultiPoint(lit).convex_hull if len(lit) else shapely.Polygon()
        if isinstance(hull, shapely.Polygon) and not hull.is_empty:
            rings.append(np.asarray(hull.exterior.coords))
        edges = np.vstack([np.diff(ring, axis=0) for ring in rings])
        angles = np.linspace(0.0, 2 * np.pi, FAN_DIRECTIONS, endpoint=False)
        fan = np.column_stack([np.cos(angles), np.sin(angles)])
        bearings = lit - np.asarray(self.body.centroid.coords[0])
        one_way = np.vstack([np.column_stack([edges[:, 1], -edges[:, 0]]), fan, bearings])
        both = np.vstack([one_way, -one_way])
        lengths = np.linalg.norm(both, axis=1)
        return both[lengths > 1e-12] / lengths[lengths > 1e-12, None]


def _support(ring: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """How far along each unit normal the ring reaches."""
    return (ring @ normals.T).max(axis=0)


def _half_planes(normals: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Boxes standing for {x : n·x >= offset}, one per normal."""
    along = np.column_stack([-normals[:, 1], normals[:, 0]])
    base = normals * offsets[:, None]
    corners = np.stack([base - FAR_M * along, base + FAR_M * along,
                        base + FAR_M * along + FAR_M * normals, base - FAR_M * along + FAR_M * normals], axis=1)
    return shapely.polygons(corners)


def robot_keep_out(footprint: np.ndarray, poses: np.ndarray, clearance_m: float) -> KeepOut:
    """The convex hull of the footprint at `poses` (k, 3), and that grown by clearance_m."""
    body = orient(shapely.MultiPoint(footprints_at(footprint, poses).reshape(-1, 2)).convex_hull, 1.0)
    return KeepOut(body, clearance_m)


def clear_of(keep_out: KeepOut, polygon: np.ndarray, lit: np.ndarray) -> np.ndarray:
    """`polygon` itself when it is clear of the keep-out, else its cut, as Point32 carries it."""
    if not keep_out.meets(polygon):
        return polygon
    piece = keep_out.cut(polygon, lit)
    return float32_hull(piece) if len(piece) else piece
