"""Validation of the executed motion finds what node-only checks miss, and holds every bound
at every sample."""

import numpy as np
import shapely

from bomp_core.geometry.polygons import footprints_at
from bomp_core.model.problem import Goal, PlanningProblem, Pose, Start
from bomp_core.ocp.rollout import rollout, sample_times
from bomp_core.validation import validate
from bomp_core.model.vehicles import BURGER, PAPER_CAR, footprint_array
from plan_checks import straight_motion


def test_obstacle_between_nodes_is_found():
    traj = straight_motion()
    # a thin obstacle right between two of the coarse check points (x = 0.5 and x = 0.75)
    node_x = np.linspace(0.0, 1.0, 5)  # where a coarse node-only check would look
    gap_x = 0.5 * (node_x[2] + node_x[3])
    obstacle = np.array([[gap_x, 0.0], [gap_x + 0.01, 0.0], [gap_x + 0.01, 0.5], [gap_x, 0.5]])
    problem = PlanningProblem(BURGER, Start(Pose(0, 0, 0)), Goal(Pose(1.0, 0, 0)), (obstacle,))
    poses = np.column_stack([node_x, np.zeros(5), np.zeros(5)])
    feet = footprints_at(footprint_array(BURGER), poses)
    assert not any(shapely.Polygon(f).intersects(shapely.Polygon(obstacle)) for f in feet)  # nodes clear
    report = validate(problem, traj)
    assert not report.ok and report.collisions
    assert report.max_vertex_step_m <= 0.01


def test_terminal_and_bound_violations_are_reported():
    traj = straight_motion()
    problem = PlanningProblem(BURGER, Start(Pose(0, 0, 0)), Goal(Pose(1.5, 0, 0), 0.05, 0.1))
    report = validate(problem, traj)
    assert not report.ok and any("final position" in r for r in report.reasons)
    fast = straight_motion(3.0, 5.0)  # 0.75 m/s > 0.22 m/s
    report = validate(PlanningProblem(BURGER, Start(Pose(0, 0, 0)), Goal(Pose(3.0, 0, 0))), fast)
    assert not report.ok and any("bounds" in r for r in report.reasons)


def test_clean_trajectory_passes():
    traj = straight_motion(1.0, 6.0)
    problem = PlanningProblem(BURGER, Start(Pose(0, 0, 0)), Goal(Pose(1.0, 0, 0), 0.01, 0.01))
    report = validate(problem, traj)
    assert report.ok, report.reasons


def test_contact_between_samples_is_found_even_when_no_sample_overlaps():
    """Samples spaced wider than the footprint leave gaps; a post in a gap touches no sampled
    footprint, but the interval test (d_i + d_(i+1) > vertex travel) does not prove the motion
    past it free, so it is reported, as a contact that is not a sampled overlap."""
    from bomp_core.geometry.footprint import sweep_times
    from bomp_core.model.vehicles import footprint_radius

    traj = straight_motion(100.0, 5.0)
    times = sweep_times(traj, footprint_radius(BURGER), 0.45, 0.01)
    states, _ = traj.at(times)
    feet = footprints_at(footprint_array(BURGER), states.T)
    i = len(times) // 2
    gap_x = 0.5 * (feet[i][:, 0].max() + feet[i + 1][:, 0].min())
    assert feet[i + 1][:, 0].min() - feet[i][:, 0].max() > 0.05  # the samples leave a gap
    post = np.array([[gap_x - 0.01, -0.01], [gap_x + 0.01, -0.01], [gap_x + 0.01, 0.01], [gap_x - 0.01, 0.01]])
    problem = PlanningProblem(BURGER, Start(Pose(0, 0, 0)), Goal(Pose(100.0, 0, 0)), (post,))
    assert not any(shapely.Polygon(f).intersects(shapely.Polygon(post)) for f in feet)
    report = validate(problem, traj, max_step_m=0.45)
    assert report.collisions and not any(c.overlap for c in report.collisions)
    assert any("not proved clear of obstacle 0" in r for r in report.reasons)
    # A post beside the path, farther than the footprint can reach, is not reported.
    aside = post + np.array([0.0, 0.5])
    report = validate(PlanningProblem(BURGER, Start(Pose(0, 0, 0)), Goal(Pose(100.0, 0, 0)), (aside,)), traj,
                      max_step_m=0.45)
    assert not report.collisions


def test_bound_excess_is_located_in_time():
    """Validation says when the bounds are exceeded, so that refinement can put points there."""
    fast = straight_motion(3.0, 5.0)  # 0.75 m/s cruising, 0 at the ends
    report = validate(PlanningProblem(BURGER, Start(Pose(0, 0, 0)), Goal(Pose(3.0, 0, 0))), fast)
    times = np.array(report.bound_violation_times_s)
    assert len(times) and np.all((times > 0.0) & (times < 5.0))
    _, controls = fast.at(times)
    assert np.all(np.abs(controls[0]) > BURGER.v_max_mps)  # each reported time exceeds the bound
    assert not validate(PlanningProblem(BURGER, Start(Pose(0, 0, 0)), Goal(Pose(1.0, 0, 0))),
                        straight_motion(1.0, 6.0)).bound_violation_times_s


def test_no_overshoot_allowance_on_any_bound():
    """A steering angle 0.1 % over its limit at a single sample fails: no 2 % allowance any more."""
    times = sample_times(4.0, np.array([0.0, 1.0]))
    v = np.interp(times, [0.0, 1.0, 3.0, 4.0], [0.0, 1.0, 1.0, 0.0])
    steer = np.interp(times, [0.0, 2.0, 4.0], [0.0, PAPER_CAR.steer_max_rad * 1.001, 0.0])
    motion = rollout(PAPER_CAR, times, np.zeros(3), np.vstack([v, steer]))
    end = motion.states[:, -1]
    problem = PlanningProblem(PAPER_CAR, Start(Pose(0, 0, 0)), Goal(Pose(end[0], end[1], end[2]), 0.01, 0.01))
    report = validate(problem, motion)
    assert not report.ok and any("exceed their bounds" in r for r in report.reasons)
    assert report.max_bound_violation > 0.0
    within = rollout(PAPER_CAR, times, np.zeros(3), np.vstack([v, steer / 1.001]))
    end = within.states[:, -1]
    problem = PlanningProblem(PAPER_CAR, Start(Pose(0, 0, 0)), Goal(Pose(end[0], end[1], end[2]), 0.01, 0.01))
    assert validate(problem, within).ok
