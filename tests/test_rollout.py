"""The executed motion: the integration of the commanded signals, against analytic answers."""

import numpy as np
import pytest

from bomp_core.ocp.mesh import Mesh, Scheme
from bomp_core.ocp.rollout import commanded_signals, motion_of, rollout, sample_times
from bomp_core.ocp.trajectory import Trajectory
from bomp_core.model.vehicles import BURGER, PAPER_CAR


def test_constant_turn_of_a_differential_drive_is_a_circle():
    times = sample_times(2.0, np.array([0.0, 1.0]))
    v, w = 0.2, 0.8
    motion = rollout(BURGER, times, np.array([0.0, 0.0, 0.0]), np.vstack([np.full_like(times, v), np.full_like(times, w)]))
    r = v / w
    t = np.linspace(0.0, 2.0, 37)
    states, controls = motion.at(t)
    assert np.allclose(states[0], r * np.sin(w * t), atol=1e-9)
    assert np.allclose(states[1], r * (1 - np.cos(w * t)), atol=1e-9)
    assert np.allclose(states[2], w * t, atol=1e-12)
    assert np.allclose(controls, [[v], [w]])


def test_linear_yaw_rate_gives_a_quadratic_heading_and_the_samples_are_the_integration():
    """ω ramping linearly: θ = a t² / 2 exactly; x, y against a fine numerical quadrature."""
    times = sample_times(3.0, np.array([0.0, 1.0]))
    a = 0.4
    v = np.full_like(times, 0.15)
    motion = rollout(BURGER, times, np.array([1.0, -2.0, 0.3]), np.vstack([v, a * times]))
    assert np.allclose(motion.states[2], 0.3 + 0.5 * a * times**2, atol=1e-12)
    fine = np.linspace(0.0, 3.0, 200001)
    theta = 0.3 + 0.5 * a * fine**2
    x = 1.0 + np.concatenate([[0.0], np.cumsum(0.5 * np.diff(fine) * (0.15 * np.cos(theta[1:]) + 0.15 * np.cos(theta[:-1])))])
    assert motion.states[0, -1] == pytest.approx(x[-1], abs=1e-8)
    mid = motion.at(np.array([1.2345]))[0]
    assert mid[2, 0] == pytest.approx(0.3 + 0.5 * a * 1.2345**2, abs=1e-9)


def test_bicycle_steer_is_held_linearly_and_its_rate_is_the_slope():
    times = sample_times(2.0, np.array([0.0, 1.0]))
    steer = np.interp(times, [0.0, 1.0, 2.0], [0.0, 0.5, 0.2])
    v = np.full_like(times, 1.5)
    motion = rollout(PAPER_CAR, times, np.zeros(3), np.vstack([v, steer]))
    assert np.allclose(motion.states[3], steer)
    assert np.allclose(motion.controls[1, :-1], np.diff(steer) / np.diff(times))
    # heading: θ̇ = v tan(steer) / l integrated with steer linear in between
    fine = np.linspace(0.0, 2.0, 400001)
    rate = 1.5 * np.tan(np.interp(fine, times, steer)) / PAPER_CAR.wheelbase_m
    theta = np.sum(0.5 * np.diff(fine) * (rate[1:] + rate[:-1]))
    assert motion.states[2, -1] == pytest.approx(theta, abs=1e-8)


def test_remainder_is_the_same_motion_from_a_later_time():
    times = sample_times(4.0, np.array([0.0, 1.0]))
    signals = np.vstack([0.2 * np.sin(times) ** 2, 0.5 * np.cos(times)])
    motion = rollout(BURGER, times, np.zeros(3), signals)
    rest = motion.remainder(1.37)
    t = np.linspace(0.0, rest.t_final_s, 50)
    assert np.allclose(rest.at(t)[0], motion.at(1.37 + t)[0], atol=1e-9)
    assert rest.t_final_s == pytest.approx(4.0 - 1.37)


def test_commanded_steer_is_the_integral_of_the_steer_rate_and_never_beyond_its_limit():
    """A collocated bicycle trajectory whose steer polynomial overshoots between nodes: the
    commanded steer is the integral of its (node-linear) rate, saturated at the limit."""
    mesh = Mesh.uniform(2, 3, Scheme.LGR)
    n = mesh.n_nodes
    rate = np.array([1.0, 1.0, 1.0, 1.0, 1.0])[:n]
    states = np.zeros((4, n))
    states[3] = 0.6 + 0.2 * mesh.node_s  # not the integral of the rate on purpose
    traj = Trajectory(PAPER_CAR.state_names, PAPER_CAR.control_names, states, np.vstack([np.ones(n), rate]), 1.0, mesh)
    times = sample_times(1.0, mesh.control_knots())
    _, steer = commanded_signals(traj, PAPER_CAR, times)
    assert steer[0] == pytest.approx(0.6)
    assert np.max(steer) == pytest.approx(PAPER_CAR.steer_max_rad)  # 0.6 + 1.0 t saturates at 0.714
    assert np.allclose(steer[times < 0.1], 0.6 + times[times < 0.1])
    motion = motion_of(traj, PAPER_CAR)
    assert np.max(np.abs(motion.states[3])) <= PAPER_CAR.steer_max_rad
    assert np.max(np.abs(motion.controls[1])) <= PAPER_CAR.steer_rate_max_radps + 1e-12
