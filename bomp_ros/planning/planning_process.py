"""The planner in a process of its own, so that planning never holds the node's GIL.

A BompPlanner in the node's process shares the interpreter lock with the executor: the search
and the Python around IPOPT ran 1.4-2.7x slower there than alone, and the control ticks that
publish the open-loop commands came late while a plan was computed (docs/decisions.md,
"The planner in its own process"). `ProcessPlanner` has BompPlanner's interface (`plan`, `plan_quick`, `prebuild_steps`)
and forwards each call over a pipe to a child process that holds the planner and its NLP cache.
The child is spawned, not forked (the node's DDS threads must not be copied), runs at
PLANNING_NICENESS and dies with the node. Calls come from one thread at a time (`PlanWorker`'s);
a child that dies is started again by the next call, which fails. A plan call can be cancelled
while it runs (its `cancelled`, polled here every CANCEL_POLL_S): the child then gives it up at its
next solver iteration, so that a superseded request does not keep the next one waiting. As for
any spawned process, a script that creates the node must guard its entry point
(`if __name__ == "__main__":`): the child imports the script's main module (`ros2 run` entry
points and `python -m` modules with a guard are fine).
"""

from __future__ import annotations

import multiprocessing
import os
import signal
import threading
import traceback
from pathlib import Path
from enum import Enum
from typing import Any, Callable

from bomp_core.model.problem import PlanningProblem
from bomp_core.model.vehicles import VehicleModel
from bomp_core.ocp.nlp import never
from bomp_core.ocp.nlp_store import NlpStore
from bomp_core.ocp.rollout import Motion
from bomp_core.library import PlanLibrary, default_library_path, plan_from_entry, plan_with_library
from bomp_core.planner import BompPlanner, PlannerConfig, PlanResult

# How often the node's side looks whether the call it waits for has been cancelled.
CANCEL_POLL_S = 0.01
# Niceness of planning: on a loaded machine the control loop (odometry in, cmd_vel out) and the
# robot's drivers must keep their CPU while a plan is computed, or odometry goes stale and the
# robot stops (seen in the end-to-end runs with the simulator on the same 2 cores).
PLANNING_NICENESS = 10
DEFAULT_LIBRARY = "default"  # the plan_library parameter's word for the default path


class Call(Enum):
    """What the node asks of the planning process."""

    PLAN = "plan"
    PLAN_QUICK = "plan_quick"
    PREBUILD_COUNT = "prebuild_count"
    PREBUILD_STEP = "prebuild_step"
    CACHE_COUNTS = "cache_counts"
    WANTED_COUNT = "wanted_count"
    WANTED_STEP = "wanted_step"


class PlannerProcessError(RuntimeError):
    """The planning process died or could not be reached."""


def _serve(conn: Any, store_dir: str | None, config: PlannerConfig, library_path: str, cancelled_upto: Any) -> None:
    """The child: one BompPlanner, answering (Call, args, number) requests until the pipe closes; a
    failure is answered with the PlannerProcessError that the parent raises. A plan whose number
    the parent has put in cancelled_upto (a shared counter) gives up as at its time limit."""
    # Ctrl+C at the node's terminal reaches its whole process group: the node stops the child.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        os.nice(PLANNING_NICENESS)
    except OSError:
        pass  # planning at the node's priority
    planner = BompPlanner(config, NlpStore(Path(store_dir)) if store_dir else None)
    library = _library(library_path)
    steps: dict[tuple[VehicleModel, float], list[Callable[[], object]]] = {}
    while True:
        try:
            call, args, number = conn.recv()
        except (EOFError, OSError):
            return
        try:
            conn.send(_answer(planner, library, steps, call, args, lambda: cancelled_upto.value >= number))
        except Exception as exc:  # noqa: BLE001 - the parent turns it into a failed plan
            conn.send(PlannerProcessError(f"{type(exc).__name__}: {exc} ({_where(exc)})"))


def _where(exc: BaseException, frames: int = 3) -> str:
    """The innermost frames of an exception raised in the child, for the node's log line: the
    traceback itself stays in the child."""
    stack = traceback.extract_tb(exc.__traceback__)[-frames:]
    return "raised at " + " < ".join(f"{Path(f.filename).name}:{f.lineno} {f.name}" for f in reversed(stack))


def _library(path: str) -> PlanLibrary | None:
    if not path:
        return None
    return PlanLibrary(default_library_path() if path == DEFAULT_LIBRARY else Path(path))


def _answer(planner: BompPlanner, library: PlanLibrary | None, steps: dict, call: Call, args: tuple,
            cancelled: Callable[[], bool]) -> Any:
    if call is Call.PLAN:
        problem, guess, limit = args
        if library is not None and guess is None:
            return plan_with_library(planner, library, problem, limit, cancelled)[0]
        return planner.plan(problem, guess, time_limit_s=limit, cancelled=cancelled)
    if call is Call.PLAN_QUICK:
        problem, limit = args
        if library is not None:
            # A solved plan of this scene: its optimum at once, rather than the search's path first.
            _, result = plan_from_entry(planner, library, problem, limit, cancelled)
            if result is not None and result.ok:
                return result
        return planner.plan_quick(problem, time_limit_s=limit, cancelled=cancelled)
    if call in (Call.PREBUILD_COUNT, Call.PREBUILD_STEP):
        vehicle, beta, *index = args
        if (vehicle, beta) not in steps:
            steps[(vehicle, beta)] = planner.prebuild_steps(vehicle, beta)
        if call is Call.PREBUILD_COUNT:
            return len(steps[(vehicle, beta)])
        steps[(vehicle, beta)][index[0]]()
        return None
    cache = planner.cache
    if call is Call.WANTED_COUNT:
        return len(cache.wanted)
    if call is Call.WANTED_STEP:
        for step in cache.wanted_steps()[:1]:
            step()
        return None
    return cache.loaded, cache.built  # Call.CACHE_COUNTS


class ProcessPlanner:
    """BompPlanner's interface, served by a child process (see the module docstring)."""

    def __init__(self, store_dir: Path | None, config: PlannerConfig | None = None, library: str = "") -> None:
        self._store_dir = str(store_dir) if store_dir is not None else None
        self._config = config or PlannerConfig()
        self._library = library  # a path, DEFAULT_LIBRARY or "" (none)
        self._context = multiprocessing.get_context("spawn")
        self._lock = threading.Lock()
        self._conn: Any = None
        self._process: Any = None
        self._calls = 0
        self._cancelled_upto: Any = None
        self._closed = False
        self._start()

    def _start(self) -> None:
        parent, child = self._context.Pipe()
        self._cancelled_upto = self._context.Value("q", self._calls, lock=False)
        self._process = self._context.Process(target=_serve, args=(child, self._store_dir, self._config, self._library, self._cancelled_upto),
                                              name="bomp_planning", daemon=True)
        self._process.start()
        child.close()
        self._conn = parent

    def _call(self, call: Call, *args: Any, cancelled: Callable[[], bool] = never) -> Any:
        with self._lock:
            if self._closed:
                raise PlannerProcessError("the planning process was stopped")
            if not self._process.is_alive():
                self._start()
            self._calls += 1
            conn = self._conn
            try:
                conn.send((call, args, self._calls))
                self._wait(conn, cancelled)
                value = conn.recv()
            except (EOFError, OSError) as exc:
                if self._closed:
                    raise PlannerProcessError("the planning process was stopped") from exc
                self._process.kill()  # so that the next call finds it dead and starts another
                self._process.join(timeout=2.0)
                raise PlannerProcessError(f"the planning process exited ({self._process.exitcode})") from exc
        if isinstance(value, PlannerProcessError):
            raise value
        return value

    def _wait(self, conn: Any, cancelled: Callable[[], bool]) -> None:
        """Until the answer is there; once cancelled(), the child is told to give the call up."""
        told = False
        while not conn.poll(CANCEL_POLL_S):
            if not told and cancelled():
                self._cancelled_upto.value = self._calls  # one 8-byte store: no lock needed
                told = True

    def plan(self, problem: PlanningProblem, initial_guess: Motion | None = None,
             time_limit_s: float | None = None, cancelled: Callable[[], bool] = never) -> PlanResult:
        return self._call(Call.PLAN, problem, initial_guess, time_limit_s, cancelled=cancelled)

    def plan_quick(self, problem: PlanningProblem, time_limit_s: float | None = None,
                   cancelled: Callable[[], bool] = never) -> PlanResult:
        return self._call(Call.PLAN_QUICK, problem, time_limit_s, cancelled=cancelled)

    def prebuild_steps(self, vehicle: VehicleModel, beta: float) -> list[Callable[[], object]]:
        """The child's builds, one call each."""
        count = self._call(Call.PREBUILD_COUNT, vehicle, beta)
        return [lambda i=i: self._call(Call.PREBUILD_STEP, vehicle, beta, i) for i in range(count)]

    def wanted_steps(self) -> list[Callable[[], object]]:
        """The child's NLPs that a plan could not wait for (`NlpCache.wanted`), one call each."""
        return [lambda: self._call(Call.WANTED_STEP) for _ in range(self._call(Call.WANTED_COUNT))]

    @property
    def pid(self) -> int:
        """The planning process's id."""
        return int(self._process.pid)

    def cache_counts(self) -> tuple[int, int]:
        """(NLPs loaded from the store, NLPs built) in the child so far."""
        return self._call(Call.CACHE_COUNTS)

    def close(self) -> None:
        """Stop the child; a call in progress ends with PlannerProcessError, and no call starts
        another child. The pipe is closed only once no call uses it: a call in progress holds the
        lock, and ends (EOF) when the child is gone."""
        self._closed = True
        if self._process.is_alive():
            self._process.terminate()
            self._process.join(timeout=2.0)
        with self._lock:
            self._conn.close()
