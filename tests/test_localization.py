"""The map frame without tf2: map -> odom composed from a localisation pose and the odometry at its
stamp; inputs brought into the planning frame."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bomp_core.model.problem import Pose
from bomp_ros.world.localization import (IDENTITY, FrameError, Frames, MapOdom, compose, inverse,
                                         transform_points)

MAP_ODOM = Pose(1.5, -0.7, 0.6)  # odom's pose in map


def close(a: Pose, b: Pose, tol: float = 1e-9) -> bool:
    return (abs(a.x - b.x) < tol and abs(a.y - b.y) < tol
            and abs(math.remainder(a.theta - b.theta, 2 * math.pi)) < tol)


def odom_at(t_s: float) -> Pose:
    """A robot turning while it drives, in odom."""
    return Pose(0.2 * t_s, 0.05 * t_s**2, 0.3 * t_s)


def test_compose_and_inverse_are_se2() -> None:
    a, b = Pose(1.0, 2.0, 0.5), Pose(-0.3, 0.4, 2.9)
    assert close(compose(a, inverse(a)), IDENTITY) and close(compose(inverse(a), a), IDENTITY)
    assert close(compose(compose(a, b), inverse(b)), a)
    # A point at (1, 0) in a frame at (1, 2) turned 90 degrees is at (1, 3).
    np.testing.assert_allclose(transform_points(Pose(1.0, 2.0, math.pi / 2), [(1.0, 0.0)]), [(1.0, 3.0)], atol=1e-12)
    assert close(compose(Pose(0.0, 0.0, 3.0), Pose(0.0, 0.0, 3.0)), Pose(0.0, 0.0, 6.0 - 2 * math.pi))


def test_map_odom_comes_from_the_localisation_pose_and_the_odometry_at_its_stamp() -> None:
    frames = MapOdom()
    for t in np.arange(0.0, 2.0, 0.02):
        frames.add_odometry(float(t), odom_at(float(t)))
    # AMCL's pose is stamped with its scan's time, between two odometry samples.
    stamp = 1.234
    correction = frames.add_localization(stamp, compose(MAP_ODOM, odom_at(stamp)))
    assert correction is not None and correction.first and correction.shift_m == 0.0
    # Odometry is linear between samples; the curve is not, so the interpolation costs a little.
    assert close(frames.map_odom, MAP_ODOM, 1e-3)


def test_a_correction_says_how_far_it_moved_the_robot_and_a_later_stamp_waits_for_odometry() -> None:
    frames = MapOdom()
    for t in np.arange(0.0, 1.0, 0.02):
        frames.add_odometry(float(t), odom_at(float(t)))
    frames.add_localization(0.5, compose(MAP_ODOM, odom_at(0.5)))
    jumped = Pose(MAP_ODOM.x + 0.05, MAP_ODOM.y, MAP_ODOM.theta)
    # Stamped ahead of the odometry held: nothing yet, then the odometry that covers it applies it.
    assert frames.add_localization(1.1, compose(jumped, odom_at(1.1))) is None
    assert frames.add_odometry(1.0, odom_at(1.0)) is None
    correction = frames.add_odometry(1.12, odom_at(1.12))
    assert correction is not None and not correction.first and correction.shift_m == pytest.approx(0.05, abs=2e-3)
    assert correction.turn_rad == pytest.approx(0.0, abs=1e-3)
    assert close(frames.map_odom, jumped, 2e-3)
    with pytest.raises(FrameError, match="older than the odometry"):
        frames.add_localization(-5.0, IDENTITY)


def test_without_localisation_everything_must_be_in_the_planning_frame_as_before() -> None:
    frames = Frames("odom", "odom", localized=False)
    pose = Pose(1.0, 2.0, 0.3)
    assert frames.odometry("odom", 0.0, pose) == pose
    assert frames.into_plan("odom", "goal_pose") == IDENTITY
    with pytest.raises(FrameError, match="goal_pose is in frame 'map', not the planning frame 'odom'"):
        frames.into_plan("map", "goal_pose")
    with pytest.raises(FrameError, match="odom is in frame 'map'"):
        frames.odometry("map", 0.0, pose)


def test_with_localisation_odometry_becomes_a_map_pose_and_odom_inputs_come_along() -> None:
    frames = Frames("map", "odom", localized=True)
    assert frames.odometry("odom", 0.0, odom_at(0.0)) is None, "not localised yet"
    with pytest.raises(FrameError, match="no localisation yet"):
        frames.into_plan("odom", "obstacles")
    for t in np.arange(0.02, 1.0, 0.02):
        frames.odometry("odom", float(t), odom_at(float(t)))
    frames.localization("map", 0.6, compose(MAP_ODOM, odom_at(0.6)))
    pose = frames.odometry("odom", 1.0, odom_at(1.0))
    assert close(pose, compose(MAP_ODOM, odom_at(1.0)), 2e-3)
    assert frames.into_plan("map", "goal_pose") == IDENTITY
    assert close(frames.into_plan("odom", "obstacles"), MAP_ODOM, 2e-3)
    with pytest.raises(FrameError, match="odom is in frame 'map', not odometry's frame 'odom'"):
        frames.odometry("map", 1.1, pose)
    with pytest.raises(FrameError, match="localization pose is in frame 'odom'"):
        frames.localization("odom", 1.0, pose)
    with pytest.raises(FrameError, match="'base_link'"):
        frames.into_plan("base_link", "goal_pose")
