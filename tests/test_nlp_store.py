"""The on-disk NLP store: a loaded NLP solves as the built one did, entries of another key or
code version are not loaded, a damaged entry is rebuilt, concurrent writers leave a whole entry,
and `bomp plan` keeps its entries where BOMP_NLP_CACHE_DIR says."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from bomp_core.cli.main import main as bomp_main
from bomp_core.ocp.nlp import BuiltNlp, NlpBuilder, NlpOutcome
from bomp_core.ocp.nlp_cache import BUILD_GUESS_S, LOAD_BYTES_PER_S, NlpCache, NlpUnaffordable, load_nlp
from bomp_core.ocp import nlp_store
from bomp_core.ocp.nlp_store import ENV_DIR, SUFFIX, NlpStore, default_directory, source_digest
from bomp_core.planner.config import DEFAULT_IPOPT

ROOT = Path(__file__).resolve().parents[1]
KEY = ("toy", 3, ("a", 1.5))


def toy_nlp() -> BuiltNlp:
    """A small nonconvex NLP with a parameter, a constraint group and several iterations."""
    b = NlpBuilder()
    x = b.var("x", 3)
    p = b.par("p", 2)
    b.con("ring", x[0] ** 2 + x[1] ** 2 - p[0])
    objective = (x[0] - p[1]) ** 2 + 10.0 * (x[1] - x[0] ** 2) ** 2 + ca.sin(3.0 * x[2]) + 0.1 * x[2] ** 2
    return b.build(objective, "ipopt", dict(DEFAULT_IPOPT))


def solve(nlp: BuiltNlp, deadline_s: float = np.inf) -> NlpOutcome:
    call = nlp.new_call()
    call.set_x0("x", [0.5, 0.5, 1.0])
    call.set_par("p", [2.0, 1.2])
    call.set_con_bounds("ring", -np.inf, 0.0)
    call.set_var_bounds("x", -3.0, 3.0)
    return call.run(deadline_s)


def no_build() -> BuiltNlp:
    raise AssertionError("built, although the store holds the entry")


def entries(directory: Path) -> list[Path]:
    return sorted(directory.glob(f"*{SUFFIX}"))


def stored_pair(tmp_path: Path) -> tuple[NlpStore, tuple]:
    """A store that holds KEY and one other key (as another process left them), and that key."""
    store, other = NlpStore(tmp_path), ("toy", 4)
    for key in (KEY, other):
        NlpCache(store, "context").get(key, toy_nlp)
    return store, other


def hold_first_load(monkeypatch) -> tuple[threading.Event, threading.Event, Callable[[], None]]:
    """Make the next prefetch thread's load wait until released: (started, release, and a call
    that puts the real load back for the loads after it)."""
    started, release = threading.Event(), threading.Event()
    load = NlpCache._load

    def held(self, key_text):
        started.set()
        release.wait(10.0)
        return load(self, key_text)

    monkeypatch.setattr(NlpCache, "_load", held)
    return started, release, lambda: monkeypatch.setattr(NlpCache, "_load", load)


def test_a_loaded_nlp_solves_exactly_as_the_built_one(tmp_path):
    store = NlpStore(tmp_path)
    first = NlpCache(store, "context")
    built, _ = first.get(KEY, toy_nlp)
    assert (first.built, first.loaded) == (1, 0) and len(entries(tmp_path)) == 1
    second = NlpCache(store, "context")
    loaded, _ = second.get(KEY, no_build)
    assert (second.built, second.loaded) == (0, 1)
    assert second.get(KEY, no_build)[1] == 0.0  # in memory now
    assert (loaded.var_blocks, loaded.par_blocks, loaded.con_blocks) == (built.var_blocks, built.par_blocks, built.con_blocks)
    assert (loaded.nx, loaded.np_, loaded.ng, loaded.options) == (built.nx, built.np_, built.ng, built.options)
    a, b = solve(built), solve(loaded)
    assert a.converged and a.iterations > 3
    assert (b.status, b.iterations) == (a.status, a.iterations)
    assert np.allclose(b.x, a.x, rtol=0.0, atol=1e-9) and np.allclose(b.lam_g, a.lam_g, rtol=0.0, atol=1e-9)
    # The loaded solver carries its own deadline callback.
    assert solve(loaded, deadline_s=0.0).status == "User_Requested_Stop"
    assert solve(loaded).status == a.status


def test_a_solver_with_other_options_shares_the_nlp_and_is_made_once(tmp_path):
    """`BuiltNlp.with_options`: the same functions on a solver of its own options and deadline,
    for a built NLP and a loaded one alike."""
    built, _ = NlpCache(NlpStore(tmp_path), "context").get(KEY, toy_nlp)
    loaded, _ = NlpCache(NlpStore(tmp_path), "context").get(KEY, no_build)
    for nlp in (built, loaded):
        full = solve(nlp)
        capped = nlp.with_options((("ipopt.max_iter", 2),))
        assert capped is nlp.with_options((("ipopt.max_iter", 2),)) and nlp.with_options(()) is nlp
        assert capped.options == nlp.options | {"ipopt.max_iter": 2} and capped.var_blocks == nlp.var_blocks
        short = solve(capped)
        assert (short.status, short.iterations) == ("Maximum_Iterations_Exceeded", 2) and full.iterations > 2
        assert solve(capped, deadline_s=0.0).status == "User_Requested_Stop"  # its own deadline callback
        again = solve(nlp)  # the original keeps its options
        assert (again.status, again.iterations) == (full.status, full.iterations)


def test_another_key_context_or_code_version_is_not_loaded(tmp_path):
    store = NlpStore(tmp_path, code_digest="v1")
    NlpCache(store, "context").get(KEY, toy_nlp)
    for cache, key in ((NlpCache(store, "context"), KEY + (0,)), (NlpCache(store, "other context"), KEY),
                       (NlpCache(NlpStore(tmp_path, code_digest="v2"), "context"), KEY)):
        cache.get(key, toy_nlp)
        assert (cache.built, cache.loaded) == (1, 0)
    assert len(entries(tmp_path)) == 4


def test_the_code_digest_follows_the_nlp_building_source(tmp_path):
    (tmp_path / "ocp").mkdir()
    (tmp_path / "cli").mkdir()
    module = tmp_path / "ocp" / "x.py"
    module.write_text("A = 1\n")
    before = source_digest(tmp_path)
    (tmp_path / "cli" / "y.py").write_text("B = 2\n")  # not a package that builds NLPs
    assert source_digest(tmp_path) == before
    module.write_text("A = 2\n")
    assert source_digest(tmp_path) != before
    assert NlpStore(tmp_path, "a").path_for("k") != NlpStore(tmp_path, "b").path_for("k")


@pytest.mark.parametrize("damage", ["truncate", "flip", "header", "not-an-object", "empty"])
def test_a_damaged_entry_is_rebuilt_and_replaced(tmp_path, damage):
    store = NlpStore(tmp_path)
    NlpCache(store, "context").get(KEY, toy_nlp)
    (path,) = entries(tmp_path)
    data = bytearray(path.read_bytes())
    trailer = nlp_store.TRAILER_DIGITS + 1
    header_at = int(data[-trailer:])
    if damage == "truncate":
        data = data[: len(data) // 2]
    elif damage == "flip":  # a byte of the payload
        i = header_at // 2
        data[i] = ord("a") if data[i] != ord("a") else ord("b")
    elif damage == "header":
        data[header_at : header_at + 10] = b"\x00garbage\xff!"
    elif damage == "not-an-object":
        data = data[:header_at] + b"[1, 2]\n" + b"%0*d\n" % (trailer - 1, header_at)
    else:
        data = bytearray()
    path.write_bytes(bytes(data))
    rebuilt = NlpCache(store, "context")
    assert solve(rebuilt.get(KEY, toy_nlp)[0]).converged
    assert (rebuilt.built, rebuilt.loaded) == (1, 0)
    again = NlpCache(store, "context")
    again.get(KEY, no_build)
    assert again.loaded == 1


def test_an_unwritable_directory_only_means_no_cache(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    cache = NlpCache(NlpStore(blocker / "nlp"), "context")
    assert solve(cache.get(KEY, toy_nlp)[0]).converged and cache.built == 1


# Each writer builds the toy NLP itself (the same graph as toy_nlp) and saves it over and over.
WRITER = """
import casadi as ca
from pathlib import Path
from bomp_core.ocp.nlp import NlpBuilder
from bomp_core.ocp.nlp_cache import save_nlp
from bomp_core.ocp.nlp_store import NlpStore
b = NlpBuilder()
x, p = b.var("x", 3), b.par("p", 2)
b.con("ring", x[0] ** 2 + x[1] ** 2 - p[0])
nlp = b.build((x[0] - p[1]) ** 2 + 10.0 * (x[1] - x[0] ** 2) ** 2 + ca.sin(3.0 * x[2]) + 0.1 * x[2] ** 2,
              "ipopt", {options!r})
store = NlpStore(Path({directory!r}))
for _ in range(6):
    assert save_nlp(store, "the key", nlp)
"""


def test_concurrent_writers_leave_a_whole_entry(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    script = WRITER.format(directory=str(tmp_path), options=dict(DEFAULT_IPOPT))
    writers = [subprocess.Popen([sys.executable, "-c", script], env=env) for _ in range(2)]
    store = NlpStore(tmp_path)
    while any(w.poll() is None for w in writers):
        nlp = load_nlp(store, "the key")  # a whole entry or none, never a torn one
        assert nlp is None or solve(nlp).converged
        time.sleep(0.01)
    assert [w.wait() for w in writers] == [0, 0]
    assert [p.suffix for p in tmp_path.iterdir()] == [SUFFIX]  # no temporary file left
    nlp = load_nlp(store, "the key")
    assert nlp is not None and solve(nlp).iterations == solve(toy_nlp()).iterations


def test_the_default_directory_follows_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv(ENV_DIR, str(tmp_path / "given"))
    assert default_directory() == tmp_path / "given"
    monkeypatch.delenv(ENV_DIR)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert default_directory() == tmp_path / "xdg" / "bomp" / "nlp"


SCENE = """
name: box
vehicle: {model: unicycle, preset: burger}
start: {x: 0.0, y: 0.0, theta: 0.0}
goal: {x: 0.6, y: 0.0, theta: 0.0}
obstacles:
  - [[0.25, 0.12], [0.4, 0.12], [0.4, 0.3], [0.25, 0.3]]
"""


def test_bomp_plan_keeps_its_nlps_in_the_given_directory_and_plans_the_same(monkeypatch, tmp_path, capsys):
    cache_dir = tmp_path / "nlp"
    monkeypatch.setenv(ENV_DIR, str(cache_dir))
    scenario = tmp_path / "box.yaml"  # small NLPs: a short drive past one box
    scenario.write_text(SCENE)
    scenario = str(scenario)
    docs = []
    for run in ("cold", "warm"):
        out = tmp_path / f"{run}.json"
        assert bomp_main(["plan", scenario, "-o", str(out), "--verbose"]) == 0
        docs.append(json.loads(out.read_text()))
        said = capsys.readouterr().out
        if run == "cold":
            assert " 0 loaded" in said and entries(cache_dir)
            stored = entries(cache_dir)
        else:
            assert " 0 built" in said and entries(cache_dir) == stored
    cold, warm = docs
    assert [s["iterations"] for s in warm["stats"]["stages"]] == [s["iterations"] for s in cold["stats"]["stages"]]
    for key in ("t", "x", "y", "theta", "v", "omega"):
        assert np.allclose(warm["samples"][key], cold["samples"][key], rtol=0.0, atol=1e-9), key
    monkeypatch.setenv(ENV_DIR, str(tmp_path / "unused"))
    assert bomp_main(["plan", scenario, "-o", str(tmp_path / "none.json"), "--no-nlp-cache"]) == 0
    assert not (tmp_path / "unused").exists()


@pytest.mark.parametrize("library", ["casadi", "numpy", "format"])
def test_the_stamp_follows_the_libraries_and_the_format_and_another_stamp_is_not_loaded(tmp_path, monkeypatch,
                                                                                          library):
    store = NlpStore(tmp_path, code_digest="v1")
    NlpCache(store, "context").get(KEY, toy_nlp)
    before = store.stamp
    if library == "casadi":
        monkeypatch.setattr(ca, "__version__", ca.__version__ + ".post1")
    elif library == "numpy":
        monkeypatch.setattr(np, "__version__", np.__version__ + ".post1")
    else:
        monkeypatch.setattr(nlp_store, "FORMAT", nlp_store.FORMAT + 1)
    assert store.stamp != before and store.path_for("k").name.startswith(store.stamp + "-")
    cache = NlpCache(store, "context")
    cache.get(KEY, toy_nlp)
    assert (cache.built, cache.loaded) == (1, 0)


def test_saving_prunes_other_versions_and_abandoned_files_once_they_are_old(tmp_path):
    store = NlpStore(tmp_path, code_digest="v1")
    now = time.time()

    def aged(name: str, age_s: float) -> Path:
        path = tmp_path / name
        path.write_bytes(b"x")
        os.utime(path, (now - age_s, now - age_s))
        return path

    week = nlp_store.STALE_AFTER_S
    other_old = aged(f"{'0' * 16}-old{SUFFIX}", week + 60.0)
    other_new = aged(f"{'0' * 16}-new{SUFFIX}", week - 60.0)
    ours_old = aged(f"{store.stamp}-ours{SUFFIX}", week + 60.0)
    tmp_old, tmp_new = aged("a.nlp.1.tmp", 3600.0 + 60.0), aged("b.nlp.2.tmp", 60.0)
    unrelated = aged("notes.txt", week + 60.0)
    NlpCache(store, "context").get(KEY, toy_nlp)  # a save, which prunes
    assert not other_old.exists() and not tmp_old.exists()
    assert other_new.exists() and ours_old.exists() and tmp_new.exists() and unrelated.exists()
    assert len([p for p in entries(tmp_path) if p.name.startswith(store.stamp)]) == 2


def test_an_nlp_that_would_not_be_ready_in_the_time_left_is_not_loaded_but_wanted(tmp_path):
    store = NlpStore(tmp_path)
    NlpCache(store, "context").get(KEY, toy_nlp)  # stored by another process
    cache = NlpCache(store, "context")
    size = store.path_for(f"{'context'!r}|{KEY!r}").stat().st_size
    assert cache.cost_s(KEY) == pytest.approx(size / LOAD_BYTES_PER_S)
    with pytest.raises(NlpUnaffordable):
        cache.get(KEY, no_build, affordable_s=0.5 * cache.cost_s(KEY))
    assert (cache.loaded, cache.built) == (0, 0) and list(cache.wanted) == [KEY]
    for step in cache.wanted_steps():  # the caller's idle time
        step()
    assert cache.loaded == 1 and not cache.wanted and cache.cost_s(KEY) == 0.0
    assert cache.get(KEY, no_build, affordable_s=0.0)[1] == 0.0  # in memory: always affordable
    other = ("toy", 4)
    assert cache.cost_s(other) == BUILD_GUESS_S  # nothing stored, nothing built yet
    with pytest.raises(NlpUnaffordable):
        cache.get(other, toy_nlp, affordable_s=1.0)


def test_other_versions_go_oldest_first_while_the_directory_is_over_its_bound(tmp_path):
    probe = NlpStore(tmp_path / "probe", code_digest="v1")
    NlpCache(probe, "context").get(KEY, toy_nlp)
    toy_bytes = sum(p.stat().st_size for p in entries(tmp_path / "probe"))
    # Room for the new entry, our older one and one other version's.
    store = NlpStore(tmp_path / "cache", code_digest="v1", max_bytes=toy_bytes + 2500)
    store.directory.mkdir()
    now = time.time()

    def aged(name: str, age_s: float) -> Path:
        path = tmp_path / "cache" / name
        path.write_bytes(b"x" * 1000)
        os.utime(path, (now - age_s, now - age_s))
        return path

    oldest = aged(f"{'0' * 16}-a{SUFFIX}", 300.0)
    older = aged(f"{'1' * 16}-b{SUFFIX}", 200.0)
    newest = aged(f"{'2' * 16}-c{SUFFIX}", 100.0)
    ours = aged(f"{store.stamp}-ours{SUFFIX}", 400.0)  # the oldest, but this version's
    NlpCache(store, "context").get(KEY, toy_nlp)  # a save, which prunes
    assert not oldest.exists() and not older.exists()
    assert newest.exists() and ours.exists()


def test_a_prefetched_nlp_loads_on_its_own_thread_and_solves_as_the_built_one(tmp_path):
    store = NlpStore(tmp_path)
    built, _ = NlpCache(store, "context").get(KEY, toy_nlp)  # stored by another process
    cache = NlpCache(store, "context")
    assert not cache.prefetch(("toy", 4))  # nothing stored for it: the caller builds it when it asks
    assert cache.prefetch(KEY)
    assert not cache.prefetch(KEY)  # already loading
    loaded, _ = cache.get(KEY, no_build)
    assert (cache.loaded, cache.prefetched, cache.built) == (1, 1, 0)
    assert not cache.prefetch(KEY) and cache.get(KEY, no_build)[1] == 0.0  # in memory
    a, b = solve(built), solve(loaded)
    assert (b.status, b.iterations) == (a.status, a.iterations)
    assert np.allclose(b.x, a.x, rtol=0.0, atol=1e-9)
    assert solve(loaded, deadline_s=0.0).status == "User_Requested_Stop"


def test_a_prefetch_whose_entry_turns_out_damaged_means_a_build(tmp_path):
    store = NlpStore(tmp_path)
    NlpCache(store, "context").get(KEY, toy_nlp)
    (path,) = entries(tmp_path)
    path.write_bytes(path.read_bytes()[:100])
    cache = NlpCache(store, "context")
    assert cache.prefetch(KEY)  # the file is there; whether it reads shows on the thread
    assert solve(cache.get(KEY, toy_nlp)[0]).converged
    assert (cache.loaded, cache.prefetched, cache.built) == (0, 0, 1)


def queued_behind_a_held_load(tmp_path, monkeypatch):
    """A cache loading KEY on its thread (held until `release` is set) with `other` queued behind
    it; `restore` puts the real loader back for what comes next."""
    store, other = stored_pair(tmp_path)
    cache = NlpCache(store, "context")
    started, release, restore = hold_first_load(monkeypatch)
    assert cache.prefetch(KEY) and started.wait(10.0)
    assert cache.prefetch(other)  # e.g. a stage-1 result's mesh after the guess's
    return cache, other, release, restore


def test_prefetches_not_started_are_dropped_once_the_owner_cancels_them(tmp_path, monkeypatch):
    cache, other, release, restore = queued_behind_a_held_load(tmp_path, monkeypatch)
    cache.cancel_prefetches()
    restore()
    release.set()
    assert solve(cache.get(KEY, no_build)[0]).converged
    assert solve(cache.get(other, no_build)[0]).converged  # loaded when asked, on the owner's thread
    assert (cache.loaded, cache.prefetched, cache.built) == (2, 1, 0)


def test_a_get_of_a_prefetch_still_queued_loads_at_once_instead_of_waiting_behind_another(tmp_path, monkeypatch):
    cache, other, release, restore = queued_behind_a_held_load(tmp_path, monkeypatch)
    restore()
    assert solve(cache.get(other, no_build)[0]).converged
    assert not release.is_set() and (cache.loaded, cache.prefetched) == (1, 0)  # loaded here, not queued
    release.set()
    assert solve(cache.get(KEY, no_build)[0]).converged
    assert (cache.loaded, cache.prefetched, cache.built) == (2, 1, 0)


def _plan_in_fork(cache: NlpCache, done) -> None:
    done.put(solve(cache.get(KEY, no_build)[0]).converged)


def test_a_cache_forked_with_a_prefetch_loads_in_the_child_instead_of_waiting_for_a_thread_it_has_not(
        tmp_path, monkeypatch):
    import multiprocessing

    store, _ = stored_pair(tmp_path)
    cache = NlpCache(store, "context")
    started, release, restore = hold_first_load(monkeypatch)
    assert cache.prefetch(KEY) and started.wait(10.0)  # loading at the fork: the child asks for it
    restore()
    fork = multiprocessing.get_context("fork")
    done = fork.Queue()
    child = fork.Process(target=_plan_in_fork, args=(cache, done))
    child.start()
    child.join(60.0)
    if child.is_alive():  # it waits for a load that no thread runs
        child.kill()
    release.set()
    assert child.exitcode == 0 and done.get(timeout=1.0) is True
    assert solve(cache.get(KEY, no_build)[0]).converged and cache.prefetched == 1  # the parent's own
