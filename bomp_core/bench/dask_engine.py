"""`bomp bench --workers N` and `--scheduler ADDRESS`: the cases as Dask tasks, on a LocalCluster
of N worker processes of one thread each, or on an existing cluster.

Each worker process makes its own runner (the bench's methods, their NLP caches) with the run's
factory, given to it as a worker plugin, and keeps it for the cases it runs; a plugin runs one
case at a time, also on a worker of several threads (the NLP caches are not thread-safe).
The results come back in case order (`bomp_core.bench.engine`), whatever order they ran in.
"""

from __future__ import annotations

import contextlib
import threading
import uuid
from collections.abc import Callable, Iterator

from distributed import Client, LocalCluster, WorkerPlugin, as_completed, get_worker

from bomp_core.bench.engine import Case, CaseOutput, CaseRunner, EngineError, run_captured
from bomp_core.model.problem import PlanningProblem

class RunnerPlugin(WorkerPlugin):
    """The run's factory on a worker, and the runner it makes there at the first case."""

    def __init__(self, factory: Callable[[], CaseRunner]) -> None:
        self.factory = factory
        self._runner: CaseRunner | None = None
        self._lock: threading.Lock | None = None

    def setup(self, worker: object) -> None:
        self._lock = threading.Lock()

    def run(self, problem: PlanningProblem, hard: bool) -> CaseOutput:
        assert self._lock is not None, "run before setup"
        with self._lock:
            if self._runner is None:
                self._runner = self.factory()
            return run_captured(self._runner, problem, hard)


def _run_case(plugin_name: str, problem: PlanningProblem, hard: bool) -> CaseOutput:
    """The task: one case on this worker's runner."""
    return get_worker().plugins[plugin_name].run(problem, hard)


@contextlib.contextmanager
def _client(workers: int, scheduler: str | None) -> Iterator[Client]:
    if scheduler is not None:
        try:
            client = Client(scheduler)  # waits Dask's distributed.comm.timeouts.connect
        except (OSError, ValueError) as exc:  # refused, timed out (TimeoutError is an OSError), or not an address
            raise EngineError(f"no Dask scheduler at {scheduler!r}: {exc}") from None
        with client:
            yield client
        return
    # No dashboard: its fixed port would collide with another run on the same machine.
    with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                      host="127.0.0.1") as cluster, Client(cluster) as client:
        yield client


def describe(workers: int, scheduler: str | None) -> str:
    if scheduler is not None:
        return f"engine: the Dask cluster at {scheduler}"
    return f"engine: a Dask LocalCluster of {workers} worker processes, 1 thread each"


def _priority(problem: PlanningProblem, hard: bool) -> int:
    """Dask starts higher first: the cases likeliest to be long (the hard set, then the most
    obstacles), so that no long case starts last while the other workers have run dry."""
    return 10_000 * hard + len(problem.obstacles)


def dask_outputs(factory: Callable[[], CaseRunner], cases: list[Case], done: Callable[[], None],
                 workers: int, scheduler: str | None) -> Iterator[CaseOutput]:
    """Every case as a task; done() as each ends, the outputs in case order."""
    with _client(workers, scheduler) as client:
        name = f"bomp-bench-{uuid.uuid4().hex}"  # runs sharing a cluster keep their own runners
        client.register_plugin(RunnerPlugin(factory), name=name)
        try:
            futures = [client.submit(_run_case, name, problem, hard, pure=False, priority=_priority(problem, hard))
                       for problem, hard in cases]
            position = {f.key: i for i, f in enumerate(futures)}
            ready: dict[int, CaseOutput] = {}
            following = 0
            for future in as_completed(futures):
                ready[position[future.key]] = future.result()
                done()
                while following in ready:
                    yield ready.pop(following)
                    following += 1
        finally:
            client.unregister_worker_plugin(name)
