"""What the planner node reports: its state, the severities of its log lines, and the status text.

`State` values are the `state` key of bomp/status (documented in `bomp_ros.ros.planner_node`); the
simulator harness reads them back from there, so they are part of the node's interface.
"""

from __future__ import annotations

import math
from enum import StrEnum

from bomp_core.model.problem import Pose


class State(StrEnum):
    IDLE = "idle"
    PLANNING = "planning"
    EXECUTING = "executing"
    REPLANNING = "replanning"  # a plan in flight, the robot still driving the old one or at rest
    STOPPING = "stopping"  # stopped to plan from rest, waiting for odometry to show it
    SUCCEEDED = "succeeded"
    FAILED = "failed"


ACTIVE = (State.PLANNING, State.EXECUTING, State.REPLANNING, State.STOPPING)
TERMINAL = (State.SUCCEEDED, State.FAILED)


class Severity(StrEnum):
    """Of a log line the supervisor or the map layer asks the node to write."""

    INFO = "info"
    WARN = "warn"
    ERROR = "error"


def format_pose(pose: Pose) -> str:
    return f"({pose.x:.3f}, {pose.y:.3f}, {pose.theta:.3f})"


def format_number(value: float) -> str:
    """A status number: '' when not available (NaN, inf)."""
    return "" if not math.isfinite(value) else f"{value:.4f}"
