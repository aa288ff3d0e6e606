"""The dense check finds what node-only checks miss."""

import numpy as np

from bomp_core.collocation import lgl_nodes
from bomp_core.problem import Goal, PlanningProblem, Pose, Start
from bomp_core.trajectory import Trajectory
from bomp_core.validation import validate
from bomp_core.vehicles import BURGER, footprint_array
from bomp_core.geometry import footprints_at
import shapely


def _straight(n=5, length=1.0, t_f=5.0):
    s = 0.5 * (lgl_nodes(n) + 1.0)
    states = np.vstack([s * length, np.zeros(n), np.zeros(n)])
    controls = np.vstack([np.full(n, length / t_f), np.zeros(n)])
    controls[0, [0, -1]] = 0.0
    return Trajectory(("x", "y", "theta"), ("v", "omega"), states, controls, t_f)


def test_obstacle_between_nodes_is_found():
    traj = _straight()
    # a thin obstacle right between the two middle nodes (x = 0.5 and x = 0.83)
    gap_x = 0.5 * (traj.states[0, 2] + traj.states[0, 3])
    obstacle = np.array([[gap_x, 0.0], [gap_x + 0.01, 0.0], [gap_x + 0.01, 0.5], [gap_x, 0.5]])
    problem = PlanningProblem(BURGER, Start(Pose(0, 0, 0)), Goal(Pose(1.0, 0, 0)), (obstacle,))
    feet = footprints_at(footprint_array(BURGER), traj.states.T)
    assert not any(shapely.Polygon(f).intersects(shapely.Polygon(obstacle)) for f in feet)  # nodes clear
    report = validate(problem, traj)
    assert not report.ok and report.collisions
    assert report.max_vertex_step_m <= 0.01


def test_terminal_and_bound_violations_are_reported():
    traj = _straight()
    problem = PlanningProblem(BURGER, Start(Pose(0, 0, 0)), Goal(Pose(1.5, 0, 0), 0.05, 0.1))
    report = validate(problem, traj)
    assert not report.ok and any("final position" in r for r in report.reasons)
    fast = _straight(length=3.0, t_f=5.0)  # 0.6 m/s > 0.22 m/s
    report = validate(PlanningProblem(BURGER, Start(Pose(0, 0, 0)), Goal(Pose(3.0, 0, 0))), fast)
    assert not report.ok and any("bounds" in r for r in report.reasons)


def test_clean_trajectory_passes():
    traj = _straight(length=1.0, t_f=5.0)
    problem = PlanningProblem(BURGER, Start(Pose(0, 0, 0)), Goal(Pose(1.0, 0, 0), 0.01, 0.01))
    report = validate(problem, traj)
    assert report.ok, report.reasons


def test_contact_between_samples_is_found_even_when_no_sample_overlaps():
    """Samples spaced wider than the footprint leave gaps; a post in a gap touches no sampled
    footprint, but the interval test (d_i + d_(i+1) > vertex travel) does not prove the motion
    past it free, so it is reported, as a contact that is not a sampled overlap."""
    from bomp_core.validation import dense_times
    from bomp_core.vehicles import footprint_radius

    traj = _straight(n=5, length=100.0, t_f=5.0)
    times = dense_times(traj, footprint_radius(BURGER), 0.45, 0.01)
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


def test_bound_excess_between_nodes_is_located_in_time():
    """Validation says when the bounds are exceeded, so that refinement can put points there."""
    fast = _straight(length=3.0, t_f=5.0)  # 0.6 m/s at the inner nodes, 0 at the ends
    report = validate(PlanningProblem(BURGER, Start(Pose(0, 0, 0)), Goal(Pose(3.0, 0, 0))), fast)
    times = np.array(report.bound_violation_times_s)
    assert len(times) and np.all((times > 0.0) & (times < 5.0))
    _, controls = fast.at(times)
    assert np.all(np.abs(controls[0]) > 1.02 * BURGER.v_max_mps)  # each reported time exceeds the bound
    assert not validate(PlanningProblem(BURGER, Start(Pose(0, 0, 0)), Goal(Pose(1.0, 0, 0))),
                        _straight(length=1.0, t_f=5.0)).bound_violation_times_s
