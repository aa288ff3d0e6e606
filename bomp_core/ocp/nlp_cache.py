"""Built NLPs kept by problem structure, in memory and on disk (`bomp_core.ocp.nlp_store`): a
CasADi build costs a second, a stored entry a fraction of that, a call on a built one only its
solve. A stored entry the caller will want soon can be loaded on a background thread meanwhile
(`NlpCache.prefetch`).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Hashable
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field

from bomp_core.ocp.nlp import DERIVATIVES, Block, BuiltNlp, Deadline, solver_over
from bomp_core.ocp.nlp_store import NlpStore


def _blocks_json(blocks: dict[str, Block]) -> dict[str, list[int]]:
    return {name: [b.start, b.rows, b.cols] for name, b in blocks.items()}


def _blocks_of(doc: dict[str, list[int]]) -> dict[str, Block]:
    return {name: Block(int(a), int(b), int(c)) for name, (a, b, c) in doc.items()}


def save_nlp(store: NlpStore, key_text: str, nlp: BuiltNlp) -> bool:
    """Put a built NLP in the store (False when its options or the directory do not allow it)."""
    try:
        functions = nlp.functions()
        header = {
            "solver": nlp.solver_name, "options": json.loads(json.dumps(nlp.options)),
            "var_blocks": _blocks_json(nlp.var_blocks), "par_blocks": _blocks_json(nlp.par_blocks),
            "con_blocks": _blocks_json(nlp.con_blocks), "nx": nlp.nx, "np": nlp.np_, "ng": nlp.ng,
        }
        return store.save(key_text, header, functions)
    except (RuntimeError, TypeError, ValueError):  # e.g. an option JSON cannot hold
        return False


def load_nlp(store: NlpStore, key_text: str) -> BuiltNlp | None:
    """The stored NLP for key_text as a ready solver, or None (missing, unreadable, or refused by nlpsol)."""
    entry = store.load(key_text)
    if entry is None or len(entry.functions) != 1 + len(DERIVATIVES):
        return None
    h = entry.header
    try:
        nx, np_, ng = int(h["nx"]), int(h["np"]), int(h["ng"])
        deadline = Deadline(nx, ng, np_)
        options = dict(h["options"])
        solver = solver_over(h["solver"], tuple(entry.functions), options, deadline)
        return BuiltNlp(solver, deadline, _blocks_of(h["var_blocks"]), _blocks_of(h["par_blocks"]),
                        _blocks_of(h["con_blocks"]), nx, np_, ng, h["solver"], options)
    except (RuntimeError, KeyError, TypeError, ValueError):
        return None


# What making an NLP ready costs before this process has measured it: loading a stored entry
# (CasADi's deserialization and IPOPT's set-up: about 115 MB/s here, and a sixth of that assumed,
# since a slower or busier computer must not overrun a plan's deadline), or its compiled library,
# or building one.
LOAD_BYTES_PER_S = 20e6
BUILD_GUESS_S = 3.0
COMPILED_LOAD_S = 0.05  # a compiled entry's library (`bomp_core.ocp.nlp_compiled`), with nlpsol's set-up


class NlpUnaffordable(RuntimeError):
    """An NLP that is not in memory, and would take longer to load or build than the time left."""


@dataclass(frozen=True)
class _Loaded:
    """A stored NLP made ready, on the owner's thread or the prefetch thread (None: missing or
    unreadable), and the seconds that took."""

    nlp: BuiltNlp | None
    compiled: bool
    seconds: float
    size_bytes: int


@dataclass
class NlpCache:
    """Built NLPs by problem structure: a CasADi build (symbolic graph, IPOPT's sparsity analysis)
    costs a second, a call on a built one only its solve. Not thread-safe: one owner thread calls
    it (its prefetch thread only loads entries and hands them over through futures).

    With a store, an NLP not yet in memory is loaded from disk when an earlier process built it,
    and saved there when built. Its entry is named by `context` (what the owner's builds depend on
    besides the key: its configuration) and the key, by their reprs: every key component must
    have a repr that is stable across processes and says everything the build depends on."""

    store: NlpStore | None = None
    context: str = ""
    _built: dict[Hashable, BuiltNlp] = field(default_factory=dict)
    loaded: int = 0  # NLPs this cache took from its store, and the seconds its owner waited for them
    loaded_s: float = 0.0
    compiled: int = 0  # those of them from their compiled library; the others' unpacking took:
    unpacked_s: float = 0.0
    prefetched: int = 0  # of the loaded, those a prefetch had started
    built: int = 0  # NLPs this cache built, and the seconds that took (with saving them)
    built_s: float = 0.0
    unpacked_bytes: int = 0
    # Keys a call could not afford, and their builds: what `wanted_steps` makes ready later.
    wanted: dict[Hashable, Callable[[], BuiltNlp]] = field(default_factory=dict)
    _pending: dict[Hashable, tuple[Future[_Loaded], float]] = field(default_factory=dict)
    _loader: ThreadPoolExecutor | None = None
    _loader_pid: int = 0  # the process whose thread the loader's is

    def get(self, key: Hashable, build: Callable[[], BuiltNlp],
            affordable_s: float | None = None) -> tuple[BuiltNlp, float]:
        """The NLP for key and the seconds spent building or loading it now (0 when it was in
        memory). affordable_s: the time there is for that (None: any); an NLP whose estimated
        cost (`cost_s`) exceeds it raises `NlpUnaffordable` and is kept in `wanted`."""
        if key in self._built:
            return self._built[key], 0.0
        cost_s = self.cost_s(key) if affordable_s is not None else 0.0
        if affordable_s is not None and cost_s > affordable_s:
            self.wanted[key] = build
            raise NlpUnaffordable(f"making an NLP ready would take about {cost_s:.1f} s, {affordable_s:.2f} s were left")
        t = time.perf_counter()
        key_text = self._key_text(key)
        self._drop_inherited_loader()
        pending = self._pending.pop(key, None)
        if pending is not None and pending[0].cancel():
            pending = None  # still queued behind another load: this thread loads it now instead
        loaded = pending[0].result() if pending is not None else self._load(key_text)
        self.wanted.pop(key, None)
        nlp = loaded.nlp
        if nlp is not None:
            self.loaded += 1
            self.loaded_s += time.perf_counter() - t
            self.compiled += loaded.compiled
            self.prefetched += pending is not None
            if not loaded.compiled:  # the load rate of `cost_s` is the unpacking's
                self.unpacked_s += loaded.seconds
                self.unpacked_bytes += loaded.size_bytes
        else:
            nlp = build()
            if self.store is not None:
                save_nlp(self.store, key_text, nlp)
            self.built += 1
            self.built_s += time.perf_counter() - t
        self._built[key] = nlp
        return nlp, time.perf_counter() - t

    def prefetch(self, key: Hashable) -> bool:
        """Start making key's stored NLP ready on a background thread, for a `get` of it later:
        CasADi unpacks without holding Python's GIL, and its symbolics are thread-safe
        (`CASADI_WITH_THREADSAFE_SYMBOLICS`), so the load runs beside the owner's solves. False
        when the NLP is in memory or loading, or not stored."""
        self._drop_inherited_loader()
        if self.store is None or key in self._built or key in self._pending:
            return False
        key_text = self._key_text(key)
        if self._stored_bytes(key_text) is None:
            return False
        if self._loader is None:
            self._loader = ThreadPoolExecutor(max_workers=1, thread_name_prefix="bomp-nlp-prefetch")
            self._loader_pid = os.getpid()
        self._pending[key] = (self._loader.submit(self._load, key_text), time.perf_counter())
        return True

    def cancel_prefetches(self) -> None:
        """Drop the prefetches that have not started (the loading one runs on, for a later
        `get`): for an owner whose plan has ended, so that a process can exit without loading
        what it no longer wants."""
        for key, (future, _) in list(self._pending.items()):
            if future.cancel():
                del self._pending[key]

    def _drop_inherited_loader(self) -> None:
        """In a process forked from the one that made the loader, its thread is not there: its
        futures would never finish."""
        if self._loader is not None and self._loader_pid != os.getpid():
            self._loader, self._pending = None, {}

    def _load(self, key_text: str) -> _Loaded:
        t = time.perf_counter()
        if self.store is None:
            return _Loaded(None, False, 0.0, 0)
        compiled = self.store.compiled(key_text)
        nlp = load_nlp(self.store, key_text)
        return _Loaded(nlp, compiled, time.perf_counter() - t, self._stored_bytes(key_text) or 0)

    def cost_s(self, key: Hashable) -> float:
        """Estimated seconds to make key's NLP ready: 0 in memory; a stored entry's size at this
        process's measured load rate, less the time its prefetch has run; else the mean of its
        builds so far."""
        if key in self._built:
            return 0.0
        key_text = self._key_text(key)
        size = self._stored_bytes(key_text) if self.store is not None else None
        if size is not None and self.store.compiled(key_text):
            return COMPILED_LOAD_S
        if size is not None:
            rate = self.unpacked_bytes / self.unpacked_s if self.unpacked_s > 0 else LOAD_BYTES_PER_S
            pending = self._pending.get(key)
            loading_s = time.perf_counter() - pending[1] if pending is not None else 0.0
            return max(size / rate - loading_s, 0.0)
        return self.built_s / self.built if self.built else BUILD_GUESS_S

    def keys(self) -> list[Hashable]:
        """The keys of the NLPs in memory."""
        return list(self._built)

    def wanted_steps(self) -> list[Callable[[], object]]:
        """One call each that makes a wanted NLP ready (for a caller's idle time)."""
        return [lambda key=key, build=build: self.get(key, build) for key, build in list(self.wanted.items())]

    def _key_text(self, key: Hashable) -> str:
        return f"{self.context!r}|{key!r}"

    def _stored_bytes(self, key_text: str) -> int | None:
        try:
            return self.store.path_for(key_text).stat().st_size
        except OSError:
            return None

    def __len__(self) -> int:
        return len(self._built)
