"""The planner node's states and transitions, in one place, without ROS.

`Phase` is what the supervisor is doing; bomp/status reports its coarser `State` (`Phase.state`).
`TABLE` is every transition the supervisor makes: (phase, event) → phase. A pair not in it is
illegal, and `next_phase` refuses it (`IllegalTransition`): the supervisor never makes it.

    phase                  state        what it means
    idle                   idle         no goal (or shut down)
    planning               planning     a goal's first plan from rest: waiting for rest, or in flight
    executing              executing    driving a plan (or an evasive motion out of a moving obstacle's way)
    replanning in motion   replanning   a replan in flight; the running plan drives on
    handing over           replanning   the replan is ready; it takes over at its handover time
    stopping               stopping     stopped to plan from rest; waiting for odometry to show rest
    replanning at rest     replanning   a replan in flight from rest
    succeeded, failed      (the same)   stopped for good

Whether a replan goes in motion or the robot stops for it is decided once, by `decide`: a pure
function of the phase, why the plan is asked for, the handover it could have (or why it has none)
and the predicted contact of the rest of the plan; where it comes to a stop, `stop_or_evade`
drives out of a moving obstacle's way first when standing there would meet it. `in_time` is the
one test of a handover against that contact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum, StrEnum

from bomp_ros.execution.handover import STOP_MARGIN_S
from bomp_ros.planning.requests import PlanCause
from bomp_ros.status import State


class Phase(StrEnum):
    IDLE = "idle"
    PLANNING = "planning"
    EXECUTING = "executing"
    REPLANNING_IN_MOTION = "replanning in motion"
    HANDING_OVER = "handing over"
    STOPPING = "stopping"
    REPLANNING_AT_REST = "replanning at rest"
    SUCCEEDED = "succeeded"
    FAILED = "failed"

    @property
    def state(self) -> State:
        """The bomp/status state of this phase."""
        return _STATE_OF[self]

    @property
    def driving(self) -> bool:
        """A plan is being driven: executing, or replanning in motion."""
        return self in (Phase.EXECUTING, Phase.REPLANNING_IN_MOTION, Phase.HANDING_OVER)


_STATE_OF = {
    Phase.IDLE: State.IDLE, Phase.PLANNING: State.PLANNING, Phase.EXECUTING: State.EXECUTING,
    Phase.REPLANNING_IN_MOTION: State.REPLANNING, Phase.HANDING_OVER: State.REPLANNING,
    Phase.STOPPING: State.STOPPING, Phase.REPLANNING_AT_REST: State.REPLANNING,
    Phase.SUCCEEDED: State.SUCCEEDED, Phase.FAILED: State.FAILED,
}


class Event(Enum):
    """What moves the supervisor from one phase to the next."""

    GOAL_FROM_REST = "a goal is planned from rest"
    STOP_TO_REPLAN = "the robot stops to replan from rest"
    REQUEST_FROM_REST = "the robot is at rest: the request goes out"
    REQUEST_IN_MOTION = "a replan is asked for from the handover's state"
    REPLAN_ENDED = "the replan in motion is answered or given up: the running plan drives on"
    PLAN_ACCEPTED = "a plan from rest is accepted and driven"
    PLAN_READY_IN_MOTION = "a replan in motion is accepted, to take over at its handover"
    TAKE_OVER = "the handover time has come: the new plan drives"
    GOAL_REACHED = "the robot rests on the goal"
    FAILURE = "the goal fails"
    SHUTDOWN = "the node shuts down"
    EVADE = "stopped, the robot would stand in a moving obstacle's way: it drives out of it, to stop there"


_ALL = tuple(Phase)
_DRIVING = (Phase.EXECUTING, Phase.REPLANNING_IN_MOTION, Phase.HANDING_OVER)
_PLANNING_FROM_REST = (Phase.PLANNING, Phase.REPLANNING_AT_REST)
_IN_FLIGHT = (Phase.REPLANNING_IN_MOTION, Phase.HANDING_OVER)


def _rows(event: Event, sources: tuple[Phase, ...], target: Phase | dict[Phase, Phase]) -> dict:
    return {(s, event): target[s] if isinstance(target, dict) else target for s in sources}


TABLE: dict[tuple[Phase, Event], Phase] = {
    # A new goal preempts whatever runs (a replan in motion is forgotten first: REPLAN_ENDED); a
    # goal the node cannot use fails it, from any phase.
    **_rows(Event.GOAL_FROM_REST, tuple(p for p in _ALL if p not in _IN_FLIGHT), Phase.PLANNING),
    **_rows(Event.FAILURE, _ALL, Phase.FAILED),
    **_rows(Event.SHUTDOWN, _ALL, Phase.IDLE),
    # From a replan in flight: an optional one (the optimum of the search's path) while drift or
    # a near contact calls for a stop; any other is forgotten first (REPLAN_ENDED).
    **_rows(Event.STOP_TO_REPLAN, _DRIVING + _PLANNING_FROM_REST, Phase.STOPPING),
    **_rows(Event.REQUEST_FROM_REST, (Phase.PLANNING, Phase.STOPPING),
            {Phase.PLANNING: Phase.PLANNING, Phase.STOPPING: Phase.REPLANNING_AT_REST}),
    **_rows(Event.REQUEST_IN_MOTION, _DRIVING, Phase.REPLANNING_IN_MOTION),
    **_rows(Event.REPLAN_ENDED, _DRIVING, Phase.EXECUTING),
    **_rows(Event.PLAN_ACCEPTED, _PLANNING_FROM_REST, Phase.EXECUTING),
    **_rows(Event.PLAN_READY_IN_MOTION, (Phase.EXECUTING,), Phase.HANDING_OVER),
    **_rows(Event.TAKE_OVER, (Phase.HANDING_OVER,), Phase.EXECUTING),
    **_rows(Event.GOAL_REACHED, (Phase.EXECUTING,), Phase.SUCCEEDED),
    # Out of the way: the evasive motion is driven as a plan, to its end, where the robot stops (a
    # replan in flight is forgotten first: REPLAN_ENDED).
    **_rows(Event.EVADE, (Phase.EXECUTING, Phase.STOPPING) + _PLANNING_FROM_REST, Phase.EXECUTING),
}


class IllegalTransition(RuntimeError):
    """The supervisor asked for a transition the table does not have."""


def next_phase(phase: Phase, event: Event) -> Phase:
    """The phase that event leads to from phase (`TABLE`); IllegalTransition when there is none."""
    try:
        return TABLE[(phase, event)]
    except KeyError:
        raise IllegalTransition(f"no transition from {phase} on '{event.value}'") from None


def in_time(handover_plan_time_s: float, contact_s: float) -> bool:
    """Whether a handover at this plan time comes STOP_MARGIN_S before a contact at contact_s
    (plan time; inf: none), so that the plan taking over there can still stop short of it."""
    return handover_plan_time_s + STOP_MARGIN_S <= contact_s


class NoHandoverWhy(Enum):
    """Why a replan cannot go in motion."""

    NOT_DRIVING = "no plan being driven"
    HELD = "planning waits for an obstacle update"
    ENDS_FIRST = "the plan ends before a new one could take over"
    CONTACT_FIRST = "the rest of the plan meets an obstacle before a handover could come"
    BAD_START = "the state predicted at the handover cannot be planned from"


@dataclass(frozen=True)
class NoHandover:
    why: NoHandoverWhy
    detail: str  # the log's words for it
    ends_first: bool = False  # whatever the why: the plan ends before any handover could come


class Move(Enum):
    """How a replan is made (`decide`)."""

    IN_MOTION = "in motion"  # planned from the handover's state while the running plan drives on
    DRIVE_ON = "drive on"  # none: the running plan is validated and goes on to the goal
    SETTLE = "settle"  # none now: the plan is driven to its end and judged where the robot rests
    STOP_AHEAD = "stop ahead"  # drive on, then stop to plan from rest STOP_MARGIN_S before the contact
    STOP_NOW = "stop now"  # stop, and plan from rest
    EVADE = "evade"  # a stop here would stand in a moving obstacle's way: out of it first, then STOP_NOW


@dataclass(frozen=True)
class Decision:
    move: Move
    stop_at_s: float = math.nan  # STOP_AHEAD: the plan time of the stop


@dataclass(frozen=True)
class Ask:
    """Why a new plan is wanted: its cause, and whether it is a new goal (which drops the running
    plan when it cannot take over in motion: nothing drives on toward an old goal)."""

    cause: PlanCause
    new_goal: bool = False


def stop_or_evade(rest_clear: bool) -> Decision:
    """Where the robot must plan from rest: a stop, unless the robot stopped where it is would
    stand in a moving obstacle's way (rest_clear False) while it plans."""
    return Decision(Move.STOP_NOW if rest_clear else Move.EVADE)


def stop_ahead_s(contact_s: float) -> float:
    """The plan time of a stop ahead of a contact at plan time contact_s."""
    return contact_s - STOP_MARGIN_S


def decide(phase: Phase, ask: Ask, no_handover: NoHandover | None, contact_s: float, elapsed_s: float,
           control_period_s: float, rest_clear: bool = True, ahead_clear: bool = True) -> Decision:
    """Replan in motion, or how else: no_handover is None when a handover can come (in time for
    contact_s, the plan time at which the rest of the plan as driven first meets an obstacle; inf
    when it does not), else why not; elapsed_s is the running plan's time now. Not driving, or
    for a new goal without a handover, the plan is made from rest (`stop_or_evade`: rest_clear
    says whether the robot stopped where it is stays clear of every moving obstacle meanwhile,
    ahead_clear the same of it stopped ahead, at `stop_ahead_s`)."""
    if no_handover is None and phase.driving:
        return Decision(Move.IN_MOTION)
    if ask.new_goal or not phase.driving:
        return stop_or_evade(rest_clear)
    if ask.cause.optional:
        return Decision(Move.DRIVE_ON)
    if math.isinf(contact_s) and no_handover.ends_first:
        # A plan taking over at a predicted rest pose would start off a robot still settling.
        return Decision(Move.SETTLE)
    stop_s = stop_ahead_s(contact_s)
    # Stopping now would plan from where the robot stands, as the plan did (at its start, the same
    # plan again): for anything but an obstacle it drives on and stops when the contact comes near,
    # unless it would stand there in a moving obstacle's way.
    if (ask.cause is not PlanCause.OBSTACLE and math.isfinite(contact_s)
            and stop_s - elapsed_s > 2.0 * control_period_s and ahead_clear):
        return Decision(Move.STOP_AHEAD, stop_s)
    return stop_or_evade(rest_clear)
