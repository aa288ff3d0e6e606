"""bomp_ros.execution.spinup: a held command under the wheels' spin-up limit, against the analytic ramp."""

import math

import numpy as np
import pytest

from bomp_ros.execution import spinup


def test_a_held_command_ramps_at_the_limit_then_holds():
    # From 0 to 0.1 m/s at 2 m/s²: 0.05 s of ramp (0.0025 m), then 0.05 s at 0.1 m/s (0.005 m).
    integral, end = spinup.held(np.array([0.0, 0.2]), np.array([0.1, 0.2]), 0.1, 2.0)
    assert integral == pytest.approx([0.0075, 0.02]) and end == pytest.approx([0.1, 0.2])
    # Out of reach within the span: the ramp all along.
    integral, end = spinup.held(np.array([0.0]), np.array([1.0]), 0.1, 2.0)
    assert integral == pytest.approx([0.01]) and end == pytest.approx([0.2])


def test_the_command_for_an_integral_is_the_inverse_of_holding_it():
    start = np.array([0.05, -0.1, 0.2])
    for wanted in (np.array([0.004, -0.003, 0.012]), np.array([0.0025, -0.005, 0.01])):
        command = spinup.command_for(start, wanted, 0.05, 2.475)
        integral, _ = spinup.held(start, command, 0.05, 2.475)
        assert integral == pytest.approx(wanted, abs=1e-12)
    # Beyond reach: the ramp that ends the period at full slope.
    command = spinup.command_for(np.array([0.0]), np.array([1.0]), 0.05, 2.0)
    assert command == pytest.approx([0.1])


def test_a_last_command_integrates_with_the_spin_down_after_it():
    # From rest at α = 1 over T = 1, a command c ≤ 1 ramps up for c seconds (c²/2), holds
    # (c − c²), and spins down (c²/2) once the node sends zero: c in all.
    assert spinup.command_then_stop_for(np.array([0.0, 0.0]), np.array([0.3, -0.8]), 1.0, 1.0) == pytest.approx(
        [0.3, -0.8], abs=1e-12)
    start = np.array([0.05, -0.1, 0.2])
    wanted = np.array([0.004, -0.003, 0.012])
    command = spinup.command_then_stop_for(start, wanted, 0.05, 2.475)
    integral, end = spinup.held(start, command, 0.05, 2.475)
    assert integral + end * np.abs(end) / (2 * 2.475) == pytest.approx(wanted, abs=1e-12)


def test_without_a_spin_up_limit_a_command_is_held_as_sent():
    integral, end = spinup.held(np.array([0.0]), np.array([0.3]), 0.05, math.inf)
    assert integral == pytest.approx([0.015]) and end == pytest.approx([0.3])
    assert spinup.command_for(np.array([0.0]), np.array([0.015]), 0.05, math.inf) == pytest.approx([0.3])


def test_rims_and_back():
    signals = np.array([0.2, 1.5])
    assert spinup.unicycle(spinup.rims(signals, 0.08), 0.08) == pytest.approx(signals)
    assert spinup.rims(signals, 0.08) == pytest.approx([0.32, 0.08])
