"""What one call of the supervisor asks the node to do: `Effects`."""

from __future__ import annotations

from dataclasses import dataclass, field

from bomp_core.ocp.rollout import Motion
from bomp_ros.planning.requests import PlanRequest
from bomp_ros.status import Severity

ZERO = (0.0, 0.0)


@dataclass
class Effects:
    command: tuple[float, float] | None = None  # (v m/s, omega rad/s); None: publish nothing
    request: PlanRequest | None = None
    plan: Motion | None = None  # a newly accepted plan to publish
    clear_plan: bool = False  # the published plan no longer holds
    logs: list[tuple[Severity, str]] = field(default_factory=list)
    status_changed: bool = False
