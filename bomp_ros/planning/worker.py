"""Runs planning requests off the executor thread, one at a time, with one planner.

One planner lives as long as the worker (the node's: a `ProcessPlanner`, whose child process
holds the BompPlanner): it caches its CasADi NLPs per problem structure, so only the first plan
of a structure pays for building them. It is called from the worker thread only (the cache is
not thread-safe). A request superseded while it runs is cancelled: the planner gives it up at its
next solver iteration or search expansion (`bomp_core.planner.context.Budget`), and the caller
ignores its outcome. Requests still queued when superseded are skipped.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from collections import deque
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Callable

from bomp_core.model.problem import PlanningProblem
from bomp_core.model.vehicles import VehicleModel
from bomp_core.ocp.nlp import never
from bomp_core.ocp.nlp_store import default_directory
from bomp_core.ocp.rollout import Motion
from bomp_core.planner import BompPlanner, PlanResult
from bomp_ros.planning.requests import PlanOutcome, PlanRequest
from bomp_ros.planning.planning_process import PLANNING_NICENESS, ProcessPlanner
from bomp_ros.status import Severity


PLANNING_SWITCH_INTERVAL_S = 1e-4
RATE_WINDOW_S = 1.0


NO_NLP_CACHE = "none"


def nlp_cache_directory(setting: str) -> Path | None:
    """The planner's on-disk NLP cache for the nlp_cache_dir parameter: "" the bomp CLI's
    directory, NO_NLP_CACHE none."""
    if setting == NO_NLP_CACHE:
        return None
    return Path(setting).expanduser() if setting else default_directory()


def prebuild_report(seconds: float, error: str, planner: ProcessPlanner, directory: Path | None) -> tuple[Severity, str]:
    """The log line of the NLP prebuild (error "" when it succeeded)."""
    if error:
        return Severity.WARN, f"building the planner's NLPs failed ({error}); they are built per plan instead"
    loaded, built = planner.cache_counts()
    where = f"from {directory}" if directory is not None else "(no disk cache)"
    return Severity.INFO, (f"planner NLPs ready in {seconds:.1f} s ({loaded} loaded {where}, {built} built): "
                           "goals are planned warm")


class ClockRate:
    """How fast the node's clock runs: node seconds per wall second over the last RATE_WINDOW_S
    of wall time (sim time under `use_sim_time` may run faster or slower than real time), 1 until
    that much has been seen. Budgets are node seconds; the planner counts its own in wall seconds,
    so this is the one conversion between the two."""

    def __init__(self) -> None:
        self._samples: deque[tuple[float, float]] = deque()  # (wall s, node s)
        self._lock = threading.Lock()  # sampled on the executor, read on the planning thread

    def sample(self, node_s: float, wall_s: float | None = None) -> None:
        wall_s = time.monotonic() if wall_s is None else wall_s
        with self._lock:
            if self._samples and node_s < self._samples[-1][1]:
                self._samples.clear()  # the clock jumped back (a restarted simulation)
            self._samples.append((wall_s, node_s))
            while len(self._samples) > 2 and wall_s - self._samples[1][0] >= RATE_WINDOW_S:
                self._samples.popleft()

    def rate(self) -> float:
        with self._lock:
            if len(self._samples) < 2:
                return 1.0
            (w0, n0), (w1, n1) = self._samples[0], self._samples[-1]
        if w1 - w0 < RATE_WINDOW_S or n1 <= n0:
            return 1.0
        return (n1 - n0) / (w1 - w0)


class TimeLimitedPlanner:
    """A BompPlanner whose calls get the current time budget (`time_limit_s()`, node seconds, 0 =
    none), spent as wall seconds at the node clock's `rate()`.

    PlanWorker calls `plan(problem, initial_guess)` or `plan_quick(problem)`; the budget is read
    when the call starts, so a parameter change applies from the next planner call."""

    def __init__(self, planner: BompPlanner | ProcessPlanner, time_limit_s: Callable[[], float],
                 rate: Callable[[], float] = lambda: 1.0) -> None:
        self._planner = planner
        self._time_limit_s = time_limit_s
        self._rate = rate

    def _wall_s(self, limits: list[float | None]) -> float | None:
        given = [x for x in limits if x is not None and x > 0]
        return min(given) / self._rate() if given else None

    def plan(self, problem: PlanningProblem, initial_guess: Motion | None = None,
             time_limit_s: float | None = None, cancelled: Callable[[], bool] = never) -> PlanResult:
        """time_limit_s: the request's own limit (node seconds), if tighter than the budget."""
        return self._planner.plan(problem, initial_guess, time_limit_s=self._wall_s([self._time_limit_s(), time_limit_s]),
                                  cancelled=cancelled)

    def plan_quick(self, problem: PlanningProblem, cancelled: Callable[[], bool] = never) -> PlanResult:
        return self._planner.plan_quick(problem, time_limit_s=self._wall_s([self._time_limit_s()]), cancelled=cancelled)

    def prebuild_steps(self, vehicle: VehicleModel, beta: float) -> list[Callable[[], object]]:
        return self._planner.prebuild_steps(vehicle, beta)

    def wanted_steps(self) -> list[Callable[[], object]]:
        return self._planner.wanted_steps()


def _lower_priority() -> None:
    """Run the calling thread at PLANNING_NICENESS, or lower if it already is (Linux: per-thread
    niceness by thread id)."""
    try:
        tid = threading.get_native_id()
        os.setpriority(os.PRIO_PROCESS, tid, max(os.getpriority(os.PRIO_PROCESS, tid), PLANNING_NICENESS))
    except (AttributeError, OSError):
        pass  # no per-thread priorities here: planning runs at the node's priority


class PlanWorker:
    def __init__(self, planner: BompPlanner | TimeLimitedPlanner, on_done: Callable[[PlanOutcome], None],
                 is_current: Callable[[int], bool], now_s: Callable[[], float] = time.monotonic) -> None:
        """now_s: the node's clock, on which each outcome's latency is measured too."""
        self._planner = planner
        self._now_s = now_s
        self._on_done = on_done  # called on the worker thread
        self._is_current = is_current
        self._pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="bomp_planning", initializer=_lower_priority)
        self._lock = threading.Lock()
        self._waiting = 0  # requests submitted and not yet started
        self._steps: deque[Callable[[], object]] = deque()  # NLP builds still to do (`prebuild`)
        self._prebuilt: Callable[[float, str], None] = lambda seconds, error: None
        self._may_build: Callable[[], bool] = lambda: True
        self._idle_loads = False  # with prebuilds on: also what plans wanted, while idle
        self._build_s = 0.0
        self._reported = False
        self._closed = False
        # With other threads busy in Python (the simulator shares the node's process in the demo
        # and the tests; an in-process planner), the default 5 ms GIL switch interval made the
        # control ticks late and the robot drift off its plans (`sim.bench_episodes --runs 3`
        # without it: 1 of 3 reached, one contact). A short interval lets the executor back in.
        sys.setswitchinterval(min(sys.getswitchinterval(), PLANNING_SWITCH_INTERVAL_S))

    def submit(self, request: PlanRequest) -> None:
        with self._lock:
            self._waiting += 1
        self._pool.submit(self._run, request)

    def prebuild(self, vehicle: VehicleModel, beta: float, on_done: Callable[[float, str], None],
                 may_build: Callable[[], bool]) -> None:
        """Build the planner's NLPs for vehicle one at a time, only while may_build() (the node:
        no goal active) and no request waits: a goal goes first and builds what it needs itself,
        and no build delays a replan while the robot drives. on_done(seconds of building, error)
        is called on the worker thread once all are built (error "" on success)."""
        self._steps = deque(self._planner.prebuild_steps(vehicle, beta))
        self._prebuilt = on_done
        self._may_build = may_build
        self._idle_loads = True
        self.resume_prebuild()

    def resume_prebuild(self) -> None:
        """Go on building (the node calls this when it becomes idle): the builds left, then the
        NLPs that a plan could not wait for in its time (`NlpCache.wanted`)."""
        if (self._steps or self._idle_loads) and not self._closed:
            self._pool.submit(self._prebuild)

    def _prebuild(self) -> None:
        t0 = time.perf_counter()
        try:
            while not self._waiting and not self._closed and self._may_build():
                if not self._steps:
                    self._steps.extend(self._planner.wanted_steps() if self._idle_loads else ())
                    if not self._steps:
                        break
                self._steps.popleft()()
        except Exception as exc:  # noqa: BLE001 - planning still works without prebuilt NLPs
            self._steps.clear()
            if not self._closed:  # a build that shutdown cut short is no failure
                self._prebuilt(self._build_s + time.perf_counter() - t0, f"{type(exc).__name__}: {exc}")
            return
        self._build_s += time.perf_counter() - t0
        if not self._steps and not self._reported and not self._closed:
            self._reported = True
            self._prebuilt(self._build_s, "")

    def _run(self, request: PlanRequest) -> None:
        with self._lock:
            self._waiting -= 1
        if not self._is_current(request.seq):
            return
        t0, node_t0 = time.perf_counter(), self._now_s()

        def superseded() -> bool:
            return not self._is_current(request.seq)

        try:
            result = (self._planner.plan_quick(request.problem, cancelled=superseded) if request.quick
                      else self._planner.plan(request.problem, request.initial_guess, time_limit_s=request.time_limit_s,
                                              cancelled=superseded))
            outcome = PlanOutcome(request, result, compute_s=time.perf_counter() - t0,
                                  node_compute_s=self._now_s() - node_t0)
        except Exception as exc:  # noqa: BLE001 - any planner fault must become a failed plan, not a dead thread
            outcome = PlanOutcome(request, None, f"planner raised {type(exc).__name__}: {exc}",
                                  time.perf_counter() - t0, self._now_s() - node_t0)
        self._on_done(outcome)
        self.resume_prebuild()

    def shutdown(self) -> None:
        """Skip queued requests and the builds not started; a solve or build in progress finishes
        in the background (the process waits for it at exit)."""
        self._closed = True
        self._steps.clear()
        self._pool.shutdown(wait=False, cancel_futures=True)
