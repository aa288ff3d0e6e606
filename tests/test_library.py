"""The plan library: a close entry starts the plan, a far or mismatched one does not, a corrupt
store is ignored with a warning, the store stays bounded, and every plan is validated as without it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from bomp_core.cli.main import main as bomp
from bomp_core.geometry.motion import ConstantVelocity
from bomp_core.library import PlanLibrary, plan_with_library
from bomp_core.model.problem import Goal, PlanningProblem, Pose, Start
from bomp_core.model.vehicles import BURGER, WAFFLE_PI
from bomp_core.planner import BompPlanner, PlannerConfig, Stage2Config
from bomp_core.validation import validate

BOX = np.array([[0.4, -0.1], [0.6, -0.1], [0.6, 0.1], [0.4, 0.1]])


def scene(start=(0.0, 0.0), goal=(1.0, 0.3), box=BOX, vehicle=BURGER) -> PlanningProblem:
    return PlanningProblem(vehicle, Start(Pose(*start, 0.0)), Goal(Pose(*goal, 0.0)), [box])


@pytest.fixture(scope="module")
def planner() -> BompPlanner:
    return BompPlanner()


@pytest.fixture
def library(tmp_path, planner) -> PlanLibrary:
    lib = PlanLibrary(tmp_path / "plans.sqlite")
    result, hit = plan_with_library(planner, lib, scene())
    assert result.ok and hit is None and len(lib) == 1
    return lib


def test_a_close_entry_starts_the_plan_and_the_plan_is_validated(library, planner):
    moved = scene(start=(0.03, -0.04), goal=(0.98, 0.35))
    result, hit = plan_with_library(planner, library, moved)
    assert hit is not None and hit.end_shift_m == pytest.approx(0.05 + np.hypot(0.02, 0.05))
    assert result.ok and validate(moved, result.trajectory).ok
    assert not any(s.name == "search" for s in result.stages)  # stage 2 from the entry: no search, no stage 1
    without = planner.plan(moved)
    assert result.trajectory.t_final_s <= 1.02 * without.trajectory.t_final_s
    assert len(library) == 2  # the new optimum is kept too


@pytest.mark.parametrize("other", [
    scene(start=(0.3, 0.0)),  # start moved by 30 % of the distance
    scene(goal=(1.0, 0.6)),
    scene(box=BOX + [0.05, 0.0]),  # the box moved by 5 cm
    scene(vehicle=WAFFLE_PI),
    replace(scene(), safety_margin=0.2),
    replace(scene(), start=Start(Pose(0.0, 0.0, 1.2))),  # turned
])
def test_a_far_or_mismatched_entry_is_not_used(library, other):
    assert library.lookup(other) is None


def test_moving_scenes_and_starts_in_motion_are_neither_kept_nor_looked_up(library):
    dynamic = replace(scene(), motions=(ConstantVelocity((0.0, 0.1)),))
    in_motion = replace(scene(), start=Start(Pose(0.0, 0.0, 0.0), v_mps=0.1))
    for problem in (dynamic, in_motion):
        assert library.lookup(problem) is None
        library.add(problem, library.lookup(scene()).guess, 1.0)
    assert len(library) == 1


def test_a_corrupt_store_is_ignored_with_a_warning(tmp_path, planner):
    path = tmp_path / "plans.sqlite"
    path.write_bytes(b"this is not a database" * 100)
    with pytest.warns(RuntimeWarning, match="plan library"):
        lib = PlanLibrary(path)
        result, hit = plan_with_library(planner, lib, scene())
    assert result.ok and hit is None and len(lib) == 0


def test_a_row_that_does_not_decode_is_skipped_with_a_warning(library):
    library._execute("UPDATE plans SET trajectory = ?", ("{not json",))
    with pytest.warns(RuntimeWarning, match="skipped"):
        assert library.lookup(scene(start=(0.01, 0.0))) is None


def test_the_store_is_bounded_least_recently_used_first(tmp_path, library):
    small = PlanLibrary(tmp_path / "small.sqlite", max_entries=3)
    guess = library.lookup(scene()).guess
    for k in range(5):
        small.add(scene(goal=(1.0 + 0.01 * k, 0.3)), guess, 1.0)
    assert len(small) == 3
    assert small.lookup(scene(goal=(1.0, 0.3))).end_shift_m == pytest.approx(0.02)  # the two oldest are gone


def test_the_cli_builds_the_library_and_plans_from_it(tmp_path, capsys):
    from bomp_core.model.scenario import bundled_scenarios

    path = str(tmp_path / "plans.sqlite")
    case = str(bundled_scenarios("S1C1")[0])
    assert bomp(["library", "build", case, "--library", path]) == 0
    assert "1 plans" in capsys.readouterr().out
    assert bomp(["plan", case, "--library", path, "--verbose"]) == 0
    assert "started from entry 1" in capsys.readouterr().out


def test_an_entry_that_leads_nowhere_costs_no_plan(tmp_path, planner, library):
    """A stored plan driven through the box and back: its stage 2 may fail, the plan never does."""
    bad = library.lookup(scene()).guess
    states = bad.states.copy()
    states[1] = 0.0  # straight through the box
    states[0] = np.linspace(0.0, 1.0, states.shape[1]) * (1.0 - np.abs(np.linspace(-1.0, 1.0, states.shape[1])))
    stale = PlanLibrary(tmp_path / "stale.sqlite")
    stale.add(scene(), replace(bad, states=states), 0.5)
    moved = scene(start=(0.02, 0.0))
    result, hit = plan_with_library(planner, stale, moved)
    assert result.ok and validate(moved, result.trajectory).ok
    if hit is None:  # the entry did not validate: the plan came from the planner's own guess
        assert any(s.name == "search" for s in result.stages)


def test_stage_2_from_an_entry_runs_on_the_direct_solvers_options(library, planner):
    """Capped at one iteration there, it stops after one and the plan is made from the
    planner's own guess; on the default tolerance it stops no later than at IPOPT's own, with
    the same t_f to 0.5 %."""
    moved = scene(start=(0.03, -0.04), goal=(0.98, 0.35))
    guess = library.lookup(moved).guess
    capped = BompPlanner(PlannerConfig(stage2=Stage2Config(direct_solver_options=(("ipopt.max_iter", 1),))))
    result = capped.plan(moved, guess)
    first = result.stages[0]
    assert (first.name, first.iterations, first.status) == ("stage2-direct", 1, "Maximum_Iterations_Exceeded")
    assert result.ok and any(s.name == "search" for s in result.stages)
    tight = BompPlanner(PlannerConfig(stage2=Stage2Config(direct_solver_options=())))
    loose, exact = planner.plan(moved, guess), tight.plan(moved, guess)
    assert [s.name for s in loose.stages] == [s.name for s in exact.stages] == ["stage2-direct"]
    assert loose.stages[0].iterations <= exact.stages[0].iterations
    assert loose.trajectory.t_final_s == pytest.approx(exact.trajectory.t_final_s, rel=0.005)


def test_a_plan_from_an_entry_that_makes_a_detour_is_checked_against_one_without_it(tmp_path, planner, library):
    """An entry whose plan takes far longer per metre than the entry's own: the plan without the
    library is made too, and the shorter of the two is the plan."""
    moved = scene(start=(0.03, -0.04), goal=(0.98, 0.35))
    normal, _ = plan_with_library(planner, library, moved)
    assert not any(s.name == "search" for s in normal.stages)  # in line with its entry: no second plan
    hasty = PlanLibrary(tmp_path / "hasty.sqlite")
    hasty.add(scene(), library.lookup(scene()).guess, 0.5)
    hasty._execute("UPDATE plans SET t_final_s = t_final_s / 2", ())  # an entry twice as fast per metre
    result, hit = plan_with_library(planner, hasty, moved)
    names = [s.name for s in result.stages]
    assert names[0] == "stage2-direct" and "search" in names  # the entry's plan, then the plan without it
    without = planner.plan(moved)
    assert result.ok and result.trajectory.t_final_s <= without.trajectory.t_final_s + 1e-6
    assert (hit is None) == (without.trajectory.t_final_s < normal.trajectory.t_final_s)


def test_a_detour_is_time_per_metre_against_the_entry():
    from bomp_core.library import LibraryHit, detoured

    hit = LibraryHit(1, guess=None, end_shift_m=0.1, stored_t_final_s=10.0, stored_plan_s=1.0, stored_span_m=5.0)
    far, near = scene(goal=(6.0, 0.0)), scene(goal=(4.0, 0.0))  # 6 m and 4 m from the start
    assert not detoured(hit, 12.0 * 1.2, far) and detoured(hit, 12.0 * 1.3, far)
    assert detoured(hit, 12.0, near)  # 3 s a metre against the entry's 2
    spin = scene(goal=(0.0, 0.0))
    assert detoured(hit, 1.0, spin) and not detoured(replace(hit, stored_span_m=0.0), 1.0, spin)
