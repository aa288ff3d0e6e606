"""The node's planner in a process of its own (`bomp_ros.planning.planning_process`): the same plans as
in-process, at the planning niceness, NLPs from the on-disk cache, and a dead child replaced."""

from __future__ import annotations

import os
import signal
import threading
from pathlib import Path

import numpy as np
import pytest

from bomp_core.model.scenario import SCENARIO_DIR, load_scenario
from bomp_core.model.vehicles import BURGER
from bomp_core.ocp.nlp_store import ENV_DIR
from bomp_core.planner import BompPlanner, PlanStatus
from bomp_core.planner.result import StageKind
from bomp_core.validation import validate
from bomp_ros.planning.planning_process import PLANNING_NICENESS, PlannerProcessError, ProcessPlanner

SCENE = load_scenario(SCENARIO_DIR / "tb3_experiment.yaml")


@pytest.fixture
def planner(tmp_path):
    served = ProcessPlanner(tmp_path / "nlp")
    yield served
    served.close()


def test_the_child_plans_what_the_planner_plans_here(planner, tmp_path):
    there = planner.plan(SCENE, None, None)
    assert planner.pid != os.getpid()
    assert os.getpriority(os.PRIO_PROCESS, planner.pid) >= PLANNING_NICENESS
    here = BompPlanner().plan(SCENE)
    assert there.status is PlanStatus.SUCCESS and validate(SCENE, there.trajectory).ok
    assert there.trajectory.t_final_s == pytest.approx(here.trajectory.t_final_s, rel=1e-9)
    assert np.allclose(there.trajectory.states, here.trajectory.states, atol=1e-9)
    # Its builds went to the store: a second child loads them.
    assert planner.cache_counts()[1] > 0 and any((tmp_path / "nlp").iterdir())
    second = ProcessPlanner(tmp_path / "nlp")
    try:
        assert second.plan(SCENE, None, None).status is PlanStatus.SUCCESS
        loaded, built = second.cache_counts()
        assert loaded > 0 and built == 0
    finally:
        second.close()


def test_prebuild_steps_run_in_the_child(planner):
    steps = planner.prebuild_steps(BURGER, 0.5)
    assert len(steps) == len(BompPlanner().prebuild_steps(BURGER, 0.5))
    steps[0]()
    assert sum(planner.cache_counts()) == 1


def test_a_call_whose_child_dies_fails_and_the_next_call_starts_a_new_child(planner):
    first = planner.pid
    planner.cache_counts()  # the child is up
    killer = threading.Timer(0.3, os.kill, (first, signal.SIGKILL))
    killer.start()  # while it builds and solves its first plan (seconds)
    with pytest.raises(PlannerProcessError, match="exited"):
        planner.plan(SCENE, None, None)
    killer.join()
    assert planner.cache_counts() == (0, 0) and planner.pid != first
    planner.close()
    with pytest.raises(PlannerProcessError):
        planner.cache_counts()


def test_a_planner_fault_in_the_child_is_raised_here_and_the_child_serves_on(planner):
    with pytest.raises(PlannerProcessError, match=r"AttributeError: .* \(raised at \w+\.py:\d+ .*< core\.py:\d+ _?plan\)"):
        planner.plan(None)  # type: ignore[arg-type]
    assert planner.plan(SCENE, None, None).status is PlanStatus.SUCCESS


def test_a_cancelled_call_is_given_up_in_the_child_and_the_next_one_runs_in_full():
    """The node cancels a request that a newer one superseded: the child gives its plan up at
    the next solver iteration instead of keeping the newer request waiting."""
    planner = ProcessPlanner(Path(os.environ[ENV_DIR]))  # the run's NLP cache: loads, no builds
    scene = SCENE
    asked = []

    def cancelled() -> bool:
        asked.append(1)
        return True  # superseded as soon as it was sent

    try:
        counts = planner.cache_counts()
        given_up = planner.plan(scene, None, None, cancelled=cancelled)
        assert asked and given_up.status is PlanStatus.FAILED and given_up.out_of_time
        # At most the search (not cancellable) ran in full: with no time left, no NLP was even
        # loaded for it, so no solve ran.
        assert planner.cache_counts() == counts
        assert not [s for s in given_up.stages if s.kind is not StageKind.SEARCH], given_up.stages
        assert planner.plan(scene, None, None).status is PlanStatus.SUCCESS  # the counter cancels only that call
    finally:
        planner.close()


def test_closing_while_a_call_runs_ends_that_call_and_starts_no_other_child(tmp_path):
    """close() from another thread while the worker's call waits on the pipe: the call ends with
    PlannerProcessError (it used to find the pipe gone under it, an AttributeError, or, between its
    check and its start, spawn a new child after the close), and nothing is left running."""
    import multiprocessing

    planner = ProcessPlanner(tmp_path / "nlp")  # an empty cache: the first plan builds for seconds
    first = planner.pid
    raised: list[BaseException] = []
    started = threading.Event()

    def call() -> None:
        started.set()
        try:
            planner.plan(SCENE, None, None)
        except BaseException as exc:  # noqa: BLE001 - what it raised is the point
            raised.append(exc)

    worker = threading.Thread(target=call)
    worker.start()
    started.wait(5.0)
    closer = threading.Timer(0.3, planner.close)
    closer.start()
    worker.join(30.0)
    closer.join(10.0)
    assert not worker.is_alive() and len(raised) == 1 and isinstance(raised[0], PlannerProcessError), raised
    assert planner.pid == first and not multiprocessing.active_children()
    with pytest.raises(PlannerProcessError, match="stopped"):
        planner.cache_counts()
