"""rviz2 markers for `plan_markers`: obstacles, map polygons, the planned path, footprints along it, the goal.

Namespaces: "obstacles" (one LINE_STRIP per convex piece of the `obstacles` topic, id = message id
mod 2^31), "map_polygons" (one LINE_LIST with the outlines of all convex pieces of the `map`),
"path", "footprints", "goal"; for moving obstacles, "obstacle_velocities" (an ARROW per id: where it
will be in VELOCITY_ARROW_S) and "predicted_obstacles" (one LINE_LIST: each moving obstacle where it
is predicted at the times of the footprints drawn along the plan)."""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from bomp_core.geometry.polygons import footprints_at
from bomp_core.model.problem import Pose
from bomp_core.ocp.rollout import Motion
from bomp_core.model.vehicles import VehicleModel, footprint_array
from bomp_ros.ros.conversions import time_msg, trajectory_samples

FOOTPRINT_EVERY_S = 0.5
LINE_WIDTH_M = 0.005
OBSTACLE_RGBA = (0.85, 0.2, 0.2, 1.0)
MAP_RGBA = (0.55, 0.3, 0.75, 1.0)
PATH_RGBA = (0.1, 0.4, 0.9, 1.0)
FOOTPRINT_RGBA = (0.1, 0.4, 0.9, 0.5)
GOAL_RGBA = (0.1, 0.7, 0.2, 1.0)
PREDICTED_RGBA = (0.85, 0.2, 0.2, 0.4)
VELOCITY_ARROW_S = 1.0
ARROW_SHAFT_M = 0.02


def _marker(ns: int | str, marker_id: int, kind: int, rgba: tuple, frame_id: str, stamp_ns: int) -> Marker:
    m = Marker(ns=ns, id=marker_id, type=kind, action=Marker.ADD)
    m.header.frame_id = frame_id
    m.header.stamp = time_msg(stamp_ns)
    m.pose.orientation.w = 1.0
    m.scale.x = LINE_WIDTH_M
    m.color = ColorRGBA(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3])
    return m


def _closed_loop(polygon: np.ndarray) -> list[Point]:
    return [Point(x=float(x), y=float(y)) for x, y in np.vstack([polygon, polygon[:1]])]


def _segments(polygons: np.ndarray) -> list[Point]:
    """LINE_LIST points for the outlines of many polygons ((k, n, 2) array)."""
    points = []
    for poly in polygons:
        for a, b in zip(poly, np.roll(poly, -1, axis=0)):
            points += [Point(x=float(a[0]), y=float(a[1])), Point(x=float(b[0]), y=float(b[1]))]
    return points


def map_marker(pieces: tuple[tuple[int, np.ndarray], ...], frame_id: str, stamp_ns: int) -> Marker | None:
    """The outlines of a map's convex pieces as one LINE_LIST; None for a map without obstacles.

    Thousands of points for a large map take tens of milliseconds to build, so the node builds
    this once per map, off the executor thread, and `plan_markers` re-stamps it."""
    if not pieces:
        return None
    m = _marker("map_polygons", 0, Marker.LINE_LIST, MAP_RGBA, frame_id, stamp_ns)
    m.points = [p for _, polygon in pieces for p in _segments(polygon[None, :, :])]
    return m


def _velocity_marker(obstacle_id: int, polygon: np.ndarray, velocity: tuple[float, float], frame_id: str,
                     stamp_ns: int) -> Marker:
    m = _marker("obstacle_velocities", int(obstacle_id) % 2**31, Marker.ARROW, OBSTACLE_RGBA, frame_id, stamp_ns)
    c = polygon.mean(axis=0)
    tip = c + np.asarray(velocity) * VELOCITY_ARROW_S
    m.points = [Point(x=float(c[0]), y=float(c[1])), Point(x=float(tip[0]), y=float(tip[1]))]
    m.scale.x, m.scale.y, m.scale.z = ARROW_SHAFT_M, 2 * ARROW_SHAFT_M, 2 * ARROW_SHAFT_M
    return m


def plan_markers(obstacles: tuple[tuple[int, np.ndarray], ...], plan: Motion | None, goal: Pose | None,
                 vehicle: VehicleModel, frame_id: str, stamp_ns: int,
                 map_polygons: Marker | None = None,
                 moving: tuple[tuple[int, np.ndarray, tuple[float, float]], ...] = ()) -> MarkerArray:
    """Everything at once, after a DELETEALL, so stale markers never linger in rviz2. moving:
    (id, polygon where it is at the plan's time 0, velocity) of each moving obstacle's piece."""
    markers = [Marker(action=Marker.DELETEALL)]
    for obstacle_id, polygon in obstacles:
        m = _marker("obstacles", int(obstacle_id) % 2**31, Marker.LINE_STRIP, OBSTACLE_RGBA, frame_id, stamp_ns)
        m.points = _closed_loop(polygon)
        markers.append(m)
    if map_polygons is not None:
        map_polygons.header.stamp = time_msg(stamp_ns)
        markers.append(map_polygons)
    foot = footprint_array(vehicle)
    if plan is not None:
        times, poses = trajectory_samples(plan)
        path = _marker("path", 0, Marker.LINE_STRIP, PATH_RGBA, frame_id, stamp_ns)
        path.points = [Point(x=float(x), y=float(y)) for x, y in poses[:2].T]
        every = max(1, int(round(FOOTPRINT_EVERY_S / max(times[1] - times[0], 1e-9))))
        picked = np.append(poses[:, ::every], poses[:, -1:], axis=1)
        feet = _marker("footprints", 0, Marker.LINE_LIST, FOOTPRINT_RGBA, frame_id, stamp_ns)
        feet.points = _segments(footprints_at(foot, picked.T))
        markers += [path, feet]
        if moving:
            picked_t = np.append(times[::every], times[-1:])
            ahead = _marker("predicted_obstacles", 0, Marker.LINE_LIST, PREDICTED_RGBA, frame_id, stamp_ns)
            ahead.points = [p for _, polygon, v in moving
                            for p in _segments(polygon[None] + picked_t[:, None, None] * np.asarray(v)[None, None])]
            markers.append(ahead)
    markers += [_velocity_marker(i, polygon, v, frame_id, stamp_ns) for i, polygon, v in moving]
    if goal is not None:
        g = _marker("goal", 0, Marker.LINE_STRIP, GOAL_RGBA, frame_id, stamp_ns)
        g.points = _closed_loop(footprints_at(foot, goal.as_array()[None, :])[0])
        markers.append(g)
    return MarkerArray(markers=markers)
