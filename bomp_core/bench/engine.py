"""How `bomp bench` runs its cases: one after the other in this process, or on Dask
(`bomp_core.bench.dask_engine`), each case's rows and printed lines kept together and handed back
in case order, so that the output reads as a serial run's whatever ran where; and the progress
bar on stderr.

A case runs on a `CaseRunner` made once per process by a factory (the bench's methods and their
NLP caches, `bomp_core.bench.suite.Lineup`); the factory is what travels to a worker, never a
runner with its built NLPs.
"""

from __future__ import annotations

import contextlib
import io
import sys
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Protocol

from bomp_core.model.problem import PlanningProblem

Case = tuple[PlanningProblem, bool]  # a problem and whether it is of the hard set


class EngineError(RuntimeError):
    """The engine asked for cannot run (no scheduler at the address given, say)."""


class CaseRunner(Protocol):
    def run(self, problem: PlanningProblem, hard: bool) -> list[dict]: ...


@dataclass(frozen=True)
class CaseOutput:
    rows: tuple[dict, ...]
    text: str  # what the case printed


def run_captured(runner: CaseRunner, problem: PlanningProblem, hard: bool) -> CaseOutput:
    """One case, its printed progress lines kept instead of printed."""
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        rows = runner.run(problem, hard)
    return CaseOutput(tuple(rows), out.getvalue())


def serial_outputs(factory: Callable[[], CaseRunner], cases: list[Case], done: Callable[[], None]) -> Iterator[CaseOutput]:
    """Every case in this process, on one runner, in order."""
    runner = factory()
    for problem, hard in cases:
        output = run_captured(runner, problem, hard)
        done()
        yield output


class Progress:
    """Cases done out of all, as a tqdm bar on stderr when it is a terminal (and tqdm, of the
    `bench` extra, is installed); the cases' lines go to stdout around it."""

    def __init__(self, total: int, enabled: bool) -> None:
        self._bar = None
        if enabled and sys.stderr.isatty():
            try:
                from tqdm import tqdm
            except ImportError:
                print("bomp bench: no progress bar without tqdm (the bench extra)", file=sys.stderr)
            else:
                self._bar = tqdm(total=total, unit="case", file=sys.stderr, dynamic_ncols=True, leave=False)

    def done(self) -> None:
        if self._bar is not None:
            self._bar.update(1)

    def write(self, text: str) -> None:
        if self._bar is None:
            print(text, end="", flush=True)
        elif text:
            self._bar.write(text, file=sys.stdout, end="")

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
