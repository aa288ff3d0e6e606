"""The suite's markers, its ROS domain pool and the planner-node harness fixture.

Markers (registered in setup.cfg) are assigned here, by module, and nowhere else:
`ros` starts DDS participants, `e2e` drives the simulator with the planner over DDS, `slow`
takes more than a few seconds (planning many scenes, installing, building); every other test is
`unit`, which is what `make test-fast` runs.

Each test that touches DDS gets its own ROS_DOMAIN_ID with discovery restricted to localhost. A
module's ids come from its DOMAIN_IDS (default DEFAULT_DOMAIN_IDS: 160–219; other developers use
other ranges on this machine at the same time), one range per module that runs DDS next to other
processes, so that modules (and a concurrent `make demo`) never share a domain; the ranges may
not overlap (`check_domain_ranges`, at collection). Every DDS test takes its domain from the
`ros_domain` fixture, never a number of its own. `make test` and `make test-fast` run the modules
on two pytest-xdist workers (`--dist loadfile`, a module on one worker): each takes every other
id of a range (`_rotated`), and both share one on-disk NLP cache. `make test` runs the `ros`
modules after the rest, in one process of their own.

Helpers live beside this file: `ros_harness` (the in-process planner node and fake robot),
`spinning` (the one `spin_until`), `plans` (straight plans and outcomes for the supervisor),
`domains` (the domain ranges), `replay` (open-loop replays of commands), `plan_checks` (a plan's
limits, rest and clearance, checked independently of the planner) and `docs_blocks` (the fenced
blocks of the README and the docs). Test modules import those, never this file.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Callable, Iterator

import pytest

from bomp_core.ocp.nlp_store import ENV_DIR
from domains import DEFAULT_DOMAIN_IDS, check_domain_ranges

UNIT, ROS, E2E, SLOW = "unit", "ros", "e2e", "slow"
# Test module (or module::test function) -> its markers; UNIT for everything not named here.
MARKS: dict[str, tuple[str, ...]] = {
    "test_e2e_sim": (ROS, E2E, SLOW),
    "test_e2e_lidar": (ROS, E2E, SLOW),
    "test_e2e_localization": (ROS, E2E, SLOW),
    "test_sim_moving": (ROS, E2E, SLOW),
    "test_sim_moving::test_the_sim_moves_a_box_and_its_contact_counts": (UNIT,),
    "test_ros2_run_layout": (ROS, SLOW),
    "test_node_goal": (ROS,),
    "test_node_map": (ROS,),
    "test_node_params": (ROS,),
    "test_node_replan": (ROS,),
    "test_node_safety": (ROS,),
    "test_node_moving": (ROS,),
    "test_sim_node": (ROS,),
    "test_scan_obstacles_node": (ROS,),
    "test_bag": (ROS,),
    "test_install": (SLOW,),
    "test_planner": (SLOW,),
    "test_moving_planner": (SLOW,),
    "test_executable": (SLOW,),
    "test_hard_scenes": (SLOW,),
    "test_methods": (SLOW,),
    "test_ompl": (SLOW,),
    "test_bench_moving_ompl": (SLOW,),
    "test_bench_moving_ompl::test_the_straight_drive_of_the_crossing_scene_is_hit_by_the_person": (UNIT,),
    "test_bench_moving_ompl::test_an_edge_must_go_forward_in_time_and_leave_time_for_its_drive": (UNIT,),
    "test_bench_moving_ompl::test_an_edge_is_checked_where_the_person_is_when_the_robot_gets_there": (UNIT,),
    "test_bench_moving_ompl::test_the_driven_motion_keeps_to_the_times_that_were_checked": (UNIT,),
    "test_bench_moving_ompl::test_the_moving_bench_names_an_unknown_method": (UNIT,),
    "test_bench_moving_ompl::test_the_moving_table_leaves_out_a_family_a_method_does_not_run_on": (UNIT,),
    "test_bench_drift": (SLOW,),
    "test_bench_dask": (SLOW,),
    "test_readme::test_the_bomp_commands_run_in_order": (SLOW,),
    "test_gridmap::test_plan_on_sample_map_is_free_of_raw_cells": (SLOW,),
    "test_j2::test_lp_agrees_with_closed_form_and_shapely_on_random_pairs": (SLOW,),
    "test_node_logic::test_the_worker_prebuilds_the_nlps_between_requests": (SLOW,),
}


def marks_of(item: pytest.Item) -> tuple[str, ...]:
    module = Path(str(item.fspath)).stem
    function = getattr(item, "originalname", item.name)
    return MARKS.get(f"{module}::{function}") or MARKS.get(module) or (UNIT,)


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        for name in marks_of(item):
            item.add_marker(name)
    check_domain_ranges({item.module.__name__: getattr(item.module, "DOMAIN_IDS", DEFAULT_DOMAIN_IDS)
                         for item in items if getattr(item, "module", None) is not None})


@pytest.fixture(scope="package", autouse=True)
def _nlp_cache_dir(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """Every planner of the test run (in-process nodes, `bomp` subprocesses, the installed package's)
    shares one on-disk NLP cache of its own, never the user's ~/.cache: a structure is built once
    per run and loaded by every later process."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv(ENV_DIR, str(_shared_dir(tmp_path_factory, "nlp_cache")))
        yield


def _shared_dir(factory: pytest.TempPathFactory, name: str) -> Path:
    """A directory of this test run; under pytest-xdist one that all its workers share (the parent
    of each worker's own base directory), so that a structure is built once for all of them."""
    if os.environ.get("PYTEST_XDIST_WORKER") is None:
        return factory.mktemp(name)
    shared = factory.getbasetemp().parent / name
    shared.mkdir(exist_ok=True)
    return shared


@pytest.fixture(scope="package")
def _domain_pools() -> dict[range, Iterator[int]]:
    return {}


@pytest.fixture
def claim_domain(monkeypatch: pytest.MonkeyPatch) -> Callable[[Iterator[int], range], int]:
    """claim(pool, ids): the next ROS domain of a pool, with this test's DDS pointed at it and
    kept on this machine."""

    def claim(pool: Iterator[int], ids: range) -> int:
        domain = next(pool, None)
        if domain is None:
            pytest.fail(f"more DDS tests than ROS domains {ids.start}-{ids.stop - 1}")
        monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
        monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        return domain

    return claim


@pytest.fixture
def ros_domain(request: pytest.FixtureRequest, _domain_pools: dict[range, Iterator[int]],
               claim_domain: Callable[[Iterator[int], range], int]) -> int:
    """This test's ROS domain, from its module's DOMAIN_IDS (or DEFAULT_DOMAIN_IDS)."""
    ids = getattr(request.module, "DOMAIN_IDS", DEFAULT_DOMAIN_IDS)
    return claim_domain(_domain_pools.setdefault(ids, _rotated(ids)), ids)


def _rotated(ids: range) -> Iterator[int]:
    """The range from a place set by the PID, so that a concurrent `make demo` (which picks its
    domain in 80-99 by PID as well) is unlikely to share one. Under pytest-xdist each worker
    takes every n-th id of it only: modules that share a range (the default one, or one named by
    several modules) may run on both workers at once."""
    worker = os.environ.get("PYTEST_XDIST_WORKER")
    if worker is not None:
        ids = ids[int(worker.removeprefix("gw")) :: int(os.environ["PYTEST_XDIST_WORKER_COUNT"])]
    first = os.getpid() % len(ids)
    return iter([ids[(first + k) % len(ids)] for k in range(len(ids))])


@pytest.fixture
def harness(ros_domain: int):
    # Imported here, not at the top, so that the unit tests neither load rclpy nor depend on the node.
    from ros_harness import Harness

    h = Harness(ros_domain)
    try:
        yield h
    finally:
        h.close()
