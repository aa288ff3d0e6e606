"""Obstacle ids' velocities from their stamped polygons: the store estimates a noisy walker's velocity
despite an outlier, keeps a jittering box still, restarts on an unbelievable jump, and the
obstacles in force are predicted and checked at the same instants."""

from __future__ import annotations

import numpy as np
import pytest

from bomp_core.geometry.motion import ConstantVelocity
from bomp_core.model.vehicles import preset
from bomp_ros.world.obstacles import ObstacleStore, UpdateKind
from bomp_ros.world.plan_check import ObstaclesInForce, renews
from bomp_ros.world.tracks import TrackingConfig
from plans import line_plan

SQUARE = np.array([[-0.15, -0.15], [0.15, -0.15], [0.15, 0.15], [-0.15, 0.15]])
NOISE_M = 0.01


def feed(store: ObstacleStore, velocity, seconds: float = 2.0, outlier_at: int | None = None, seed: int = 0,
         obstacle_id: int = 7, noise_m: float = NOISE_M) -> None:
    """A box at 10 Hz, its stamped polygons translated by velocity, every vertex noisy."""
    rng = np.random.default_rng(seed)
    for k in range(int(seconds * 10)):
        t = 100.0 + 0.1 * k
        centre = np.array([1.0, 0.5]) + np.asarray(velocity) * (t - 100.0)
        if k == outlier_at:
            centre = centre + np.array([0.8, -0.6])
        points = SQUARE + centre + rng.normal(0.0, noise_m, SQUARE.shape)
        store.update(obstacle_id, points.tolist(), t)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_walkers_velocity_is_estimated_through_noise_and_an_outlier(seed: int) -> None:
    store = ObstacleStore(TrackingConfig(window_s=1.0, max_speed_mps=3.0))
    feed(store, (0.5, -0.3), outlier_at=14, seed=seed)
    track = store.track(7)
    assert track.moving
    assert np.linalg.norm(np.array(track.velocity_mps) - (0.5, -0.3)) < 0.08
    (predicted,) = store.predicted(track.stamp_s + 1.0)
    truth = np.array([1.0, 0.5]) + np.array([0.5, -0.3]) * (track.stamp_s + 1.0 - 100.0)
    assert np.linalg.norm(predicted.polygon.mean(axis=0) - truth) < 0.1


def test_a_jittering_box_stays_still() -> None:
    store = ObstacleStore()
    feed(store, (0.0, 0.0), seed=4)
    assert not store.track(7).moving
    assert store.predicted(200.0)[0].velocity_mps == (0.0, 0.0)


def test_a_slow_walker_moves() -> None:
    store = ObstacleStore()
    feed(store, (0.1, 0.0), seed=5)
    assert store.track(7).moving
    assert abs(store.track(7).velocity_mps[0] - 0.1) < 0.03


def test_a_box_overtaken_at_five_centimetres_a_second_moves() -> None:
    """Passed within centimetres, such a box moves into the robot unless it is predicted; seen
    exactly (as the sim publishes it), only the filter's own uncertainty can hide its motion."""
    store = ObstacleStore()
    feed(store, (0.05, 0.0), noise_m=0.0)
    assert store.track(7).moving
    assert abs(store.track(7).velocity_mps[0] - 0.05) < 0.015


def test_an_unbelievable_speed_is_a_jump_not_a_motion() -> None:
    store = ObstacleStore(TrackingConfig(window_s=1.0, max_speed_mps=1.0))
    feed(store, (2.0, 0.0), seconds=1.0)
    assert not store.track(7).moving


def test_a_motion_older_than_the_window_is_forgotten() -> None:
    store = ObstacleStore(TrackingConfig(window_s=0.5))
    feed(store, (0.6, 0.0), seconds=1.5)
    assert store.track(7).moving
    t_end = store.track(7).stamp_s
    last = SQUARE + np.array([1.0 + 0.6 * (t_end - 100.0), 0.5])
    for k in range(1, 11):
        store.update(7, last.tolist(), t_end + 0.1 * k)
    assert not store.track(7).moving


WALL = np.array([[-1.0, -0.05], [1.0, -0.05], [1.0, 0.05], [-1.0, 0.05]])  # 2 m by 10 cm


def feed_wall(store: ObstacleStore, slide_mps, grow_mps: float = 0.0, seed: int = 6) -> None:
    """A wall piece along x at 10 Hz for 2 s: translated by slide_mps (x, y), its far end growing
    at grow_mps (the lit extent a driving lidar sees), every vertex noisy."""
    rng = np.random.default_rng(seed)
    for k in range(20):
        dt = 0.1 * k
        wall = WALL + np.array([0.5, 1.0]) + np.asarray(slide_mps) * dt
        wall[[1, 2], 0] += grow_mps * dt
        store.update(9, (wall + rng.normal(0.0, NOISE_M, wall.shape)).tolist(), 100.0 + dt)


@pytest.mark.parametrize("slide, grow", [((0.25, 0.0), 0.0), ((0.0, 0.0), 0.4), ((-0.2, 0.0), 0.2)])
def test_a_wall_piece_that_slides_or_grows_along_itself_stays_still(slide, grow) -> None:
    store = ObstacleStore()
    feed_wall(store, slide, grow)
    assert not store.track(9).moving, "motion along an elongated polygon is not seen"


def test_an_elongated_obstacle_moving_across_itself_keeps_that_motion() -> None:
    store = ObstacleStore()
    feed_wall(store, (0.3, 0.2))
    track = store.track(9)
    assert track.moving
    assert abs(track.velocity_mps[0]) < 0.05 and abs(track.velocity_mps[1] - 0.2) < 0.05


def crossing() -> ObstaclesInForce:
    """A box 1 m ahead of a robot at the origin, 2.5 m to its right, walking left at 0.5 m/s: on
    the path at 5 s."""
    return ObstaclesInForce(((3, SQUARE + (1.0, -2.5)),), 1, ((0.0, 0.5),), t0_s=10.0, horizon_s=8.0)


def test_the_plan_check_meets_a_moving_obstacle_where_it_is_at_the_same_instant() -> None:
    vehicle = preset("burger")
    in_force = crossing()
    plan = line_plan(2.0, 10.0)  # along x: 1 m ahead at 5 s
    assert in_force.motions == (ConstantVelocity((0.0, 0.5)),)
    frozen = ObstaclesInForce(in_force.items, 1)
    assert frozen.first_collision(plan, vehicle) is None, "where it stands now, it is off the path"
    hit = in_force.first_collision(plan, vehicle, start_s=10.0)
    assert hit is not None and hit[0] == 3
    assert 4.0 < hit[1] < 6.0
    assert in_force.first_collision(plan, vehicle, start_s=13.0) is None, "a later start: it has passed"
    short = ObstaclesInForce(in_force.items, 1, in_force.velocities, 10.0, horizon_s=3.0)  # of the plan
    assert short.first_collision(plan, vehicle, start_s=10.0) is None, "not believed beyond the horizon"
    polygons, motions = in_force.at(15.0)
    assert np.allclose(polygons[0].mean(axis=0), (1.0, 0.0)) and motions == in_force.motions


def test_an_obstacle_seen_off_its_prediction_renews_it() -> None:
    in_force = crossing()
    store = ObstacleStore()
    feed(store, (0.0, 0.5), obstacle_id=3)
    track = store.track(3)
    stamp = track.stamp_s
    update = store.update(3, (SQUARE + in_force.predicted_polygon(0, stamp + 0.1).mean(axis=0)).tolist(), stamp + 0.1)
    assert update.kind is UpdateKind.UPDATED
    assert renews(in_force, update, store.track(3), store.pieces(3), stamp + 0.1, 0.1) == (False, False)
    away = SQUARE + in_force.predicted_polygon(0, stamp + 0.2).mean(axis=0) + (0.0, 0.3)
    update = store.update(3, away.tolist(), stamp + 0.2)
    assert renews(in_force, update, store.track(3), store.pieces(3), stamp + 0.2, 0.1) == (True, True)
