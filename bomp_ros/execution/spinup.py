"""The wheels' spin-up as the robot model has it: each wheel's rim speed moves toward its command
at most r·α_max (`UnicycleModel.wheel_accel_max_radps2`, the limit the planner plans with, which
the simulated TurtleBot3 applies too). A command held open loop for a period therefore integrates
to less than command × period whenever it changes; these functions say how much, and which
command integrates to a wanted amount. All arrays are per wheel; accel_mps2 may be inf (no
spin-up: the plain hold)."""

from __future__ import annotations

import numpy as np


def rims(signals: np.ndarray, half_track_m: float) -> np.ndarray:
    """(v, ω) → the two rim speeds (v + ω·L/2, v − ω·L/2); also for integrals of them."""
    return np.array([signals[0] + half_track_m * signals[1], signals[0] - half_track_m * signals[1]])


def unicycle(rim_values: np.ndarray, half_track_m: float) -> np.ndarray:
    """The inverse of `rims`."""
    return np.array([0.5 * (rim_values[0] + rim_values[1]), 0.5 * (rim_values[0] - rim_values[1]) / half_track_m])


def held(start: np.ndarray, command: np.ndarray, span_s: float, accel_mps2: float) -> tuple[np.ndarray, np.ndarray]:
    """(∫ rim speed dt, rim speed at the end) of command held for span_s from rim speed start:
    a ramp at accel_mps2 until it reaches the command, then the command."""
    if np.isinf(accel_mps2):
        return command * span_s, command.copy()
    gap = command - start
    reached = np.abs(gap) <= accel_mps2 * span_s
    ramp = np.sign(gap) * accel_mps2
    integral = np.where(reached, command * span_s - gap * np.abs(gap) / (2.0 * accel_mps2),
                        start * span_s + 0.5 * ramp * span_s**2)
    return integral, np.where(reached, command, start + ramp * span_s)


def command_for(start: np.ndarray, wanted: np.ndarray, period_s: float, accel_mps2: float) -> np.ndarray:
    """The command whose `held` integral over period_s from rim speed start is `wanted` (the
    nearest one when the spin-up cannot reach it: the ramp that ends the period at full slope).
    With gap d = command − start, the integral is start·T + d·T − d|d|/(2α) for |d| ≤ αT."""
    if np.isinf(accel_mps2):
        return wanted / period_s
    reach = accel_mps2 * period_s
    excess = np.clip(wanted - start * period_s, -0.5 * reach * period_s, 0.5 * reach * period_s)
    gap = np.sign(excess) * (reach - np.sqrt(np.maximum(reach**2 - 2.0 * accel_mps2 * np.abs(excess), 0.0)))
    return start + gap


def command_then_stop_for(start: np.ndarray, wanted: np.ndarray, period_s: float, accel_mps2: float) -> np.ndarray:
    """The command whose `held` integral over period_s, followed by the wheels' spin-down to
    rest (e·|e|/(2α) from end speed e), is `wanted`: a plan's last command, after which the node
    sends zero. The integral grows monotonically with the command; solved by bisection."""
    if np.isinf(accel_mps2):
        return wanted / period_s

    def total(command: np.ndarray) -> np.ndarray:
        integral, end = held(start, command, period_s, accel_mps2)
        return integral + end * np.abs(end) / (2.0 * accel_mps2)

    span = np.abs(start) + accel_mps2 * period_s + 2.0 * np.abs(wanted) / period_s + 1.0
    low, high = start - span, start + span
    for _ in range(60):
        mid = 0.5 * (low + high)
        below = total(mid) < wanted
        low, high = np.where(below, mid, low), np.where(below, high, mid)
    return 0.5 * (low + high)
