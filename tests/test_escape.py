"""Escape from contact: a start that overlaps an obstacle is driven out of it, moving only away
from it, and then planned on to the goal; the one departure rule in validation and the node."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import shapely

from bomp_core.geometry.footprint import ObstacleSet, sweep
from bomp_core.geometry.polygons import footprints_at
from bomp_core.model.problem import Goal, PlanningProblem, Pose, Start
from bomp_core.model.vehicles import BURGER, PAPER_CAR, footprint_array
from bomp_core.planner import BompPlanner, PlannerConfig, PlanStatus
from bomp_core.search.drive import drive
from bomp_core.search.pieces import Piece
from bomp_core.validation import validate
from bomp_ros.world.plan_check import ObstaclesInForce
from replay import replay_drift_m

BURGER_NOSE_M = float(footprint_array(BURGER)[:, 0].max())


def box(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)


def burger_in_box(depth_m: float = 0.005, offset: float = 0.0) -> PlanningProblem:
    """The burger's nose depth_m into a box ahead of it; the goal behind it, to the left."""
    wall = box(BURGER_NOSE_M - depth_m, -0.3, BURGER_NOSE_M + 0.3, 0.3) + [offset, 0.0]
    return PlanningProblem(BURGER, Start(Pose(offset, 0.0, 0.0)), Goal(Pose(offset - 0.6, 0.5, math.pi / 2)),
                           (wall,), 0.2, name="burger-in-box")


def signed_gaps(problem: PlanningProblem, motion, obstacle: int = 0) -> np.ndarray:
    local = problem.translated(-problem.start.pose.x, -problem.start.pose.y)
    swept = sweep(motion.translated(-problem.start.pose.x, -problem.start.pose.y), footprint_array(problem.vehicle))
    return local.obstacle_set().signed_distances(swept.poses, obstacle)


def test_signed_distance_is_the_penetration_depth_on_overlap_and_the_gap_apart():
    obstacles = ObstacleSet(footprint_array(BURGER), [box(BURGER_NOSE_M - 0.005, -0.3, 1.0, 0.3)])
    poses = np.array([[0.0, 0.0, 0.0], [-0.005, 0.0, 0.0], [-0.02, 0.0, 0.0], [0.0, 0.0, 0.3]])
    gaps = obstacles.signed_distances(poses, 0)
    assert gaps[0] == pytest.approx(-0.005, abs=1e-12)
    assert gaps[1] == pytest.approx(0.0, abs=1e-12)
    assert gaps[2] == pytest.approx(0.015, abs=1e-12)
    # Rotated: the depth is the shortest separating translation, which shapely confirms: moving the
    # footprint back by it along the box's normal leaves them just touching.
    foot = shapely.Polygon(footprints_at(footprint_array(BURGER), poses[3:] - [[-gaps[3] + 1e-9, 0, 0]])[0])
    assert gaps[3] < -0.005 and not foot.intersects(shapely.Polygon(obstacles.obstacles[0]))


def test_a_burger_5mm_inside_a_box_backs_out_and_reaches_the_goal():
    problem = burger_in_box()
    result = BompPlanner().plan(problem)
    assert result.status is PlanStatus.SUCCESS and result.validation.ok, result.reason
    escape = result.escape
    assert escape is not None and escape.obstacles == (0,) and escape.depth_m == pytest.approx(0.005, abs=1e-9)
    assert "reversing" in escape.description and "escaped" in result.reason
    motion = result.trajectory
    assert result.validation.departed == (0,)
    # It moves only away from the box until it is clear, and never touches it again.
    gaps = signed_gaps(problem, motion)
    leave = int(np.argmax(gaps > 0.0))
    assert gaps[0] < 0 and leave > 0 and np.all(np.diff(gaps[:leave + 1]) >= -1e-9)
    assert np.all(gaps[leave:] > 0.0)
    # What is commanded is what is validated: the samples replay to themselves.
    assert replay_drift_m(motion, BURGER) < 1e-3
    assert motion.commanded[0, 0] == 0.0 and np.all(np.abs(motion.commanded[:, -1]) < 1e-9)
    end = motion.states[:, -1]
    assert math.hypot(end[0] + 0.6, end[1] - 0.5) <= problem.goal.position_tolerance_m


def test_the_escape_plans_the_same_4_5e9_m_from_the_origin():
    near, far = (BompPlanner().plan(burger_in_box(offset=o)) for o in (0.0, 4.5e9))
    assert near.ok and far.ok
    assert far.escape.description == near.escape.description
    assert far.trajectory.t_final_s == pytest.approx(near.trajectory.t_final_s, rel=1e-6)


def test_a_car_with_its_rear_in_a_wall_drives_forward_out_of_it():
    rear = float(footprint_array(PAPER_CAR)[:, 0].min())
    wall = box(rear - 2.0, -1.5, rear + 0.005, 1.5)
    problem = PlanningProblem(PAPER_CAR, Start(Pose(0.0, 0.0, 0.0), 0.0), Goal(Pose(8.0, 2.0, 0.0)), (wall,), 0.05)
    result = BompPlanner().plan(problem)
    assert result.ok and result.escape is not None, result.reason
    assert result.escape.description.startswith("driving forward")
    assert replay_drift_m(result.trajectory, PAPER_CAR) < 0.01  # the replay holds yaw rate, not steer, linear
    assert np.max(np.abs(result.trajectory.states[3])) <= PAPER_CAR.steer_max_rad * (1 + 1e-6)


def test_without_escape_or_without_a_way_out_the_start_is_refused_as_infeasible():
    refused = BompPlanner(PlannerConfig(escape=False)).plan(burger_in_box())
    assert refused.status is PlanStatus.FAILED and refused.infeasible and refused.escape is None
    # Boxed in: every candidate way out meets another obstacle.
    walls = (box(BURGER_NOSE_M - 0.005, -0.3, 0.3, 0.3), box(-0.3, -0.3, -0.107, 0.3),
             box(-0.3, 0.093, 0.3, 0.3), box(-0.3, -0.3, 0.3, -0.093))
    trapped = replace(burger_in_box(), obstacles=walls)
    result = BompPlanner().plan(trapped)
    assert result.status is PlanStatus.FAILED and result.infeasible and "no escape" in result.reason


def test_validation_rejects_a_motion_deeper_into_the_obstacle_it_starts_in():
    problem = burger_in_box()
    forward = drive(BURGER, np.zeros(3), [Piece(0.0, 0.003)])
    end = forward.states[:3, -1]
    report = validate(replace(problem, goal=Goal(Pose(*end), 1e-6, 1e-6)), forward)
    assert not report.ok and any("further into obstacle 0" in r for r in report.reasons)
    # The same departure rule in the node's check of the plan being driven.
    obstacles = ObstaclesInForce(((7, problem.obstacles[0]),))
    assert obstacles.first_collision(forward, BURGER) == (7, 0.0)
    escape = BompPlanner().plan(problem).trajectory
    assert obstacles.first_collision(escape, BURGER) is None
    # A second obstacle on the way out is still a collision.
    behind = box(-0.3, -0.3, -0.11, 0.3)
    both = ObstaclesInForce(((7, problem.obstacles[0]), (8, behind)))
    hit = both.first_collision(escape, BURGER)
    assert hit is not None and hit[0] == 8
