"""The node's transition table (`bomp_ros.decisions.transitions`): every pair it allows is made by the
supervisor from real inputs (a test per row), every other pair is refused, and the decision
between a replan in motion and a stop is the pure function it says it is."""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
import pytest

from bomp_core.model.problem import Pose
from bomp_core.model.vehicles import BURGER
from bomp_ros.execution.handover import STOP_MARGIN_S
from bomp_ros.world.odometry import Odometry
from bomp_ros.params import ExecutionConfig
from bomp_ros.planning.requests import PlanCause
from bomp_ros.status import State
from bomp_ros.decisions.supervisor import Supervisor
from bomp_ros.decisions.transitions import (TABLE, Ask, Decision, Event, IllegalTransition, Move, NoHandover, NoHandoverWhy,
                                  Phase, decide, in_time, next_phase)
from plans import accepted, at_rest, drifted, in_motion_plan, line, outcome_for, quick_outcome

PLAN = line(lambda t: 0.1 + 0.0 * t, t_final=6.0, n=31)
NEAR_POST = ((2, np.array([(0.12, -0.1), (0.24, -0.1), (0.24, 0.1), (0.12, 0.1)])),)  # contact within a second


class Recorded(Supervisor):
    """A supervisor that records each transition it makes as (from, event, to)."""

    def __init__(self, config: ExecutionConfig) -> None:
        super().__init__(config)
        self.made: list[tuple[Phase, Event, Phase]] = []

    def _enter(self, event: Event, reason: str | None = None) -> None:
        before = self.phase
        super()._enter(event, reason)
        self.made.append((before, event, self.phase))


def moving(t_plan: float, y: float = 0.0) -> Odometry:
    return drifted(PLAN, 0.1, t_plan, y)


# ---------------------------------------------------------------- a supervisor in each phase
def idle() -> tuple[Recorded, float]:
    return Recorded(ExecutionConfig(vehicle=BURGER, quick_start=False, max_replans=3)), 0.0


def planning() -> tuple[Recorded, float]:
    sup, _ = idle()
    sup.new_goal(Pose(float(PLAN.states[0, -1]), 0.0, 0.0), 0.0, at_rest(0.0, 0.0))
    return sup, 0.0


def executing() -> tuple[Recorded, float]:
    sup, _ = planning()
    sup.plan_finished(outcome_for(sup._requests._pending, PLAN), 0.1, at_rest(0.0, 0.1))
    sup.tick(0.1, at_rest(0.0, 0.1))
    return sup, 0.1


def replanning_in_motion() -> tuple[Recorded, float]:
    """Driving the search's path (quick start) while its optimum is computed in motion: drift
    and contact are still watched (the replan in flight is optional)."""
    sup = Recorded(ExecutionConfig(vehicle=BURGER, quick_start=True, max_replans=3))
    fx = sup.new_goal(Pose(float(PLAN.states[0, -1]), 0.0, 0.0), 0.0, at_rest(0.0, 0.0))
    sup.plan_finished(quick_outcome(fx.request, PLAN), 0.05, at_rest(0.0, 0.05))
    sup.tick(0.1, at_rest(0.0, 0.1))
    sup.after_command(0.1, at_rest(0.0, 0.1))
    return sup, 0.1


def handing_over() -> tuple[Recorded, float]:
    sup, now = replanning_in_motion()
    request = sup._requests._pending
    sup.plan_finished(accepted(request, in_motion_plan(request)), now + 0.2, moving(0.2))
    return sup, now + 0.2


def stopping() -> tuple[Recorded, float]:
    sup, now = executing()
    sup.set_obstacles(NEAR_POST, 2, now + 0.5, Odometry(Pose(0.05, 0.0, 0.0), now + 0.5, now + 0.5, 0.1, 0.0))
    return sup, now + 0.5


def replanning_at_rest() -> tuple[Recorded, float]:
    sup, now = stopping()
    sup.tick(now + 0.1, at_rest(0.05, now + 0.1))
    return sup, now + 0.1


def succeeded() -> tuple[Recorded, float]:
    sup, now = executing()
    end = now + PLAN.t_final_s + 0.1
    sup.tick(end, at_rest(float(PLAN.states[0, -1]), end))
    return sup, end


def failed() -> tuple[Recorded, float]:
    sup, _ = idle()
    sup.reject_goal(0.0, "a test")
    return sup, 0.0


IN = {Phase.IDLE: idle, Phase.PLANNING: planning, Phase.EXECUTING: executing,
      Phase.REPLANNING_IN_MOTION: replanning_in_motion, Phase.HANDING_OVER: handing_over, Phase.STOPPING: stopping,
      Phase.REPLANNING_AT_REST: replanning_at_rest, Phase.SUCCEEDED: succeeded, Phase.FAILED: failed}


@pytest.mark.parametrize("phase", list(Phase))
def test_each_phase_is_reached_from_real_inputs(phase):
    sup, _ = IN[phase]()
    assert sup.phase is phase and sup.state is phase.state


# ---------------------------------------------------------------- one test per row
def _goal_from_rest(sup: Recorded, now: float) -> None:
    if sup.phase.driving:  # no handover while planning waits for a map: the plan is dropped
        sup.hold_planning("a map")
        sup.new_goal(Pose(0.3, 0.3, 0.0), now + 0.05, moving(now + 0.05 - 0.1))
    else:
        sup.new_goal(Pose(0.3, 0.3, 0.0), now + 0.05, at_rest(0.0, now + 0.05))


def _stop_to_replan(sup: Recorded, now: float) -> None:
    if sup.phase is Phase.EXECUTING:  # an obstacle just ahead: too close for a handover
        t = now + 0.05
        x = float(PLAN.at(np.array([t - 0.1]))[0][0, 0])
        sup.set_obstacles(((2, np.array([(x + 0.06, -0.1), (x + 0.2, -0.1), (x + 0.2, 0.1), (x + 0.06, 0.1)])),),
                          9, t, Odometry(Pose(x, 0.0, 0.0), t, t, 0.1, 0.0))
    elif sup.phase.driving:  # drift while no handover can come (planning waits for a map)
        sup.hold_planning("a map")
        sup.tick(now + 0.5, moving(now + 0.4, 0.05))
    else:  # planning from rest fails: the retry stops (and waits for rest) first
        sup.plan_finished(outcome_for(sup._requests._pending, PLAN, ok=False), now + 0.05, at_rest(0.05, now + 0.05))


def _request_from_rest(sup: Recorded, now: float) -> None:
    if sup.phase is Phase.PLANNING:  # a goal's first plan waits for the robot to rest
        sup.new_goal(Pose(0.3, 0.3, 0.0), now, Odometry(Pose(0.0, 0.0, 0.0), now, now, 0.1, 0.0))
        assert sup._requests.deferred is not None
    sup.odometry(now + 0.1, at_rest(0.0, now + 0.1))


def _request_in_motion(sup: Recorded, now: float) -> None:
    sup.tick(now + 0.5, moving(now + 0.4, 0.05))  # drift


def _replan_ended(sup: Recorded, now: float) -> None:
    if sup.phase is Phase.REPLANNING_IN_MOTION:  # its plan failed: the running one drives on meanwhile
        sup.plan_finished(outcome_for(sup._requests._pending, PLAN, ok=False), now + 0.1, moving(now + 0.1 - 0.1, 0.05))
    elif sup.phase is Phase.HANDING_OVER:  # the plan waiting to take over now meets an obstacle
        post = np.array([(0.4, 0.0), (0.45, 0.0), (0.45, 0.1), (0.4, 0.1)])
        sup.set_obstacles(((5, post),), 9, now + 0.05, moving(now + 0.05 - 0.1, 0.05))
    else:  # a new goal forgets what the running plan was doing
        sup.new_goal(Pose(0.3, 0.3, 1.0), now + 0.05, moving(now + 0.05 - 0.1))


def _plan_accepted(sup: Recorded, now: float) -> None:
    request = sup._requests._pending
    plan = PLAN if sup.phase is Phase.PLANNING else in_motion_plan(request, t_final=1.0)  # from rest: stays put
    sup.plan_finished(accepted(request, plan), now + 0.1, at_rest(request.problem.start.pose.x, now + 0.1))


def _plan_ready_in_motion(sup: Recorded, now: float) -> None:
    sup.tick(now + 0.5, moving(now + 0.4, 0.05))
    request = sup._requests._pending
    sup.plan_finished(accepted(request, in_motion_plan(request)), now + 0.7, moving(now + 0.6, 0.05))


def _take_over(sup: Recorded, now: float) -> None:
    at = sup._next.start_s
    sup.tick(at, moving(at - 0.1, 0.05))


def _goal_reached(sup: Recorded, now: float) -> None:
    end = now + PLAN.t_final_s + 0.1
    sup.tick(end, at_rest(float(PLAN.states[0, -1]), end))


def _failure(sup: Recorded, now: float) -> None:
    sup.reject_goal(now + 0.05, "a test")


def _shutdown(sup: Recorded, now: float) -> None:
    sup.shutdown(now + 0.05)


def _evade(sup: Recorded, now: float) -> None:
    """A box running at the robot at 0.4 m/s, 0.3 m off its front: stopped where it is, the robot
    would be hit while it plans."""
    t = now + 0.05
    odom = moving(t - 0.1) if sup.phase.driving else at_rest(0.05 if sup.phase is not Phase.PLANNING else 0.0, t)
    x = odom.pose.x + 0.34
    box = np.array([(x, -0.1), (x + 0.2, -0.1), (x + 0.2, 0.1), (x, 0.1)])
    sup.set_obstacles(((7, box),), 11, t, odom, velocities=((-0.4, 0.0),), horizon_s=5.0)
    if not sup.phase.driving:
        sup.tick(t + 0.05, at_rest(odom.pose.x, t + 0.05))


CAUSE: dict[Event, Callable[[Recorded, float], None]] = {
    Event.GOAL_FROM_REST: _goal_from_rest, Event.STOP_TO_REPLAN: _stop_to_replan,
    Event.REQUEST_FROM_REST: _request_from_rest, Event.REQUEST_IN_MOTION: _request_in_motion,
    Event.REPLAN_ENDED: _replan_ended, Event.PLAN_ACCEPTED: _plan_accepted,
    Event.PLAN_READY_IN_MOTION: _plan_ready_in_motion, Event.TAKE_OVER: _take_over,
    Event.GOAL_REACHED: _goal_reached, Event.FAILURE: _failure, Event.SHUTDOWN: _shutdown, Event.EVADE: _evade,
}


@pytest.mark.parametrize(("source", "event", "target"), [(s, e, t) for (s, e), t in TABLE.items()],
                         ids=[f"{s}-{e.name}" for s, e in TABLE])
def test_the_supervisor_makes_each_row_of_the_table(source, event, target):
    sup, now = IN[source]()
    before = len(sup.made)
    CAUSE[event](sup, now)
    assert (source, event, target) in sup.made[before:], sup.made[before:]


ILLEGAL = [(p, e) for p in Phase for e in Event if (p, e) not in TABLE]


@pytest.mark.parametrize(("phase", "event"), ILLEGAL, ids=[f"{p}-{e.name}" for p, e in ILLEGAL])
def test_a_pair_outside_the_table_is_refused(phase, event):
    with pytest.raises(IllegalTransition, match=phase.value):
        next_phase(phase, event)


def test_the_table_covers_every_phase_and_event_and_states_map_onto_status():
    assert {p for p, _ in TABLE} == set(Phase) and {e for _, e in TABLE} == set(Event)
    assert {p.state for p in Phase} == set(State)
    assert [p for p in Phase if p.state is State.REPLANNING] == [
        Phase.REPLANNING_IN_MOTION, Phase.HANDING_OVER, Phase.REPLANNING_AT_REST]


def test_an_input_that_changes_nothing_makes_no_transition():
    """Inputs the table has no row for leave the phase: an obstacle far off the plan, odometry
    while executing, an outcome of a superseded request."""
    sup, now = executing()
    before = len(sup.made)
    far = ((1, np.array([(-0.5, -0.1), (-0.4, -0.1), (-0.4, 0.1), (-0.5, 0.1)])),)
    sup.set_obstacles(far, 1, now + 0.1, moving(0.1))
    sup.odometry(now + 0.1, moving(0.1))
    assert sup.made[before:] == [] and sup.phase is Phase.EXECUTING


# ---------------------------------------------------------------- the decision
def test_in_time_is_the_stop_margin_before_contact():
    assert in_time(1.0, 1.0 + STOP_MARGIN_S) and not in_time(1.0, 1.0 + STOP_MARGIN_S - 1e-9)
    assert in_time(100.0, math.inf)


WHY = {why: NoHandover(why, why.value) for why in NoHandoverWhy}
ENDS = NoHandover(NoHandoverWhy.ENDS_FIRST, "", ends_first=True)


@pytest.mark.parametrize(("phase", "ask", "no_handover", "contact_s", "expected"), [
    (Phase.EXECUTING, Ask(PlanCause.DRIFT), None, math.inf, Decision(Move.IN_MOTION)),
    (Phase.REPLANNING_IN_MOTION, Ask(PlanCause.OBSTACLE), None, 5.0, Decision(Move.IN_MOTION)),
    (Phase.EXECUTING, Ask(PlanCause.GOAL, new_goal=True), WHY[NoHandoverWhy.ENDS_FIRST], math.inf, Decision(Move.STOP_NOW)),
    (Phase.PLANNING, Ask(PlanCause.OBSTACLE), WHY[NoHandoverWhy.NOT_DRIVING], math.inf, Decision(Move.STOP_NOW)),
    (Phase.EXECUTING, Ask(PlanCause.OPTIMISE), WHY[NoHandoverWhy.HELD], math.inf, Decision(Move.DRIVE_ON)),
    (Phase.EXECUTING, Ask(PlanCause.DRIFT), ENDS, math.inf, Decision(Move.SETTLE)),
    (Phase.EXECUTING, Ask(PlanCause.DRIFT), ENDS, 4.0, Decision(Move.STOP_AHEAD, 4.0 - STOP_MARGIN_S)),
    (Phase.EXECUTING, Ask(PlanCause.DRIFT), WHY[NoHandoverWhy.CONTACT_FIRST], 4.0, Decision(Move.STOP_AHEAD, 3.5)),
    (Phase.EXECUTING, Ask(PlanCause.DRIFT), WHY[NoHandoverWhy.CONTACT_FIRST], 1.55, Decision(Move.STOP_NOW)),
    (Phase.EXECUTING, Ask(PlanCause.OBSTACLE), WHY[NoHandoverWhy.CONTACT_FIRST], 4.0, Decision(Move.STOP_NOW)),
    (Phase.EXECUTING, Ask(PlanCause.DRIFT), WHY[NoHandoverWhy.HELD], math.inf, Decision(Move.STOP_NOW)),
    (Phase.EXECUTING, Ask(PlanCause.RETRY), WHY[NoHandoverWhy.BAD_START], math.inf, Decision(Move.STOP_NOW)),
])
def test_the_decision_between_motion_and_a_stop(phase, ask, no_handover, contact_s, expected):
    """At plan time 1.0 with 50 ms control periods: a stop ahead needs two periods before it."""
    assert decide(phase, ask, no_handover, contact_s, 1.0, 0.05) == expected
