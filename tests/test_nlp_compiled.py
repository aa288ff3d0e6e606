"""Stored NLPs compiled to machine code (`bomp nlp compile`): a compiled entry loads from its
library and solves as the unpacked one does; a library that is stale, broken or orphaned is
never used; the command compiles what is missing and nothing twice; `bomp nlp list` shows and
times what is stored."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np

from bomp_core.cli.main import main as bomp_main
from bomp_core.ocp.nlp_cache import COMPILED_LOAD_S, NlpCache
from bomp_core.ocp.nlp_compiled import LIBRARY_SUFFIX
from bomp_core.ocp.nlp_store import ENV_DIR, NlpStore
from test_nlp_store import KEY, entries, no_build, solve, toy_nlp


def libraries(store: NlpStore) -> list:
    return sorted(store.directory.glob(f"*{LIBRARY_SUFFIX}"))


def stored(tmp_path) -> NlpStore:
    store = NlpStore(tmp_path)
    NlpCache(store, "context").get(KEY, toy_nlp)
    return store


def test_a_compiled_entry_loads_from_its_library_and_solves_as_the_unpacked_one(tmp_path):
    store = stored(tmp_path)
    unpacked = NlpCache(store, "context")
    a = solve(unpacked.get(KEY, no_build)[0])
    assert unpacked.compiled == 0 and unpacked.cost_s(("other",)) > 0
    assert store.uncompiled() == entries(tmp_path)
    store.compile(entries(tmp_path)[0])
    assert store.uncompiled() == [] and len(libraries(store)) == 1
    cache = NlpCache(store, "context")
    assert cache.cost_s(KEY) == COMPILED_LOAD_S
    b = solve(cache.get(KEY, no_build)[0])
    assert (cache.loaded, cache.compiled, cache.built) == (1, 1, 0)
    assert a.converged and (b.status, b.iterations) == (a.status, a.iterations)
    assert np.array_equal(b.x, a.x) and np.array_equal(b.lam_g, a.lam_g)
    assert solve(cache.get(KEY, no_build)[0], deadline_s=0.0).status == "User_Requested_Stop"


def test_a_broken_library_means_the_payload_and_an_entry_written_again_drops_its_library(tmp_path):
    store = stored(tmp_path)
    entry = entries(tmp_path)[0]
    library = store.compile(entry)
    library.write_bytes(b"not a shared library")
    cache = NlpCache(store, "context")
    out = solve(cache.get(KEY, no_build)[0])
    assert out.converged and cache.built == 0
    store.compile(entry)
    entry.write_bytes(entry.read_bytes()[:5])  # its header damaged: rebuilt, saved again, its library gone
    rebuilt = NlpCache(store, "context")
    rebuilt.get(KEY, toy_nlp)
    assert rebuilt.built == 1 and libraries(store) == []


def test_saving_prunes_a_library_whose_entry_is_gone(tmp_path):
    store = stored(tmp_path)
    orphan = tmp_path / f"{store.stamp}-{'f' * 32}-0000abcd{LIBRARY_SUFFIX}"
    orphan.write_bytes(b"x")
    library = store.compile(entries(tmp_path)[0])
    NlpCache(store, "context").get(("another",) + KEY, toy_nlp)  # a save, which prunes
    assert not orphan.exists() and library.exists()


def test_bomp_nlp_compile_compiles_what_is_missing_once(tmp_path, monkeypatch, capsys):
    store = stored(tmp_path)
    monkeypatch.setenv(ENV_DIR, str(tmp_path))
    assert bomp_main(["nlp", "compile", "--jobs", "2"]) == 0
    assert "1 of 1 compiled" in capsys.readouterr().out
    assert store.uncompiled() == [] and len(libraries(store)) == 1
    assert bomp_main(["nlp", "compile"]) == 0
    assert "nothing to compile" in capsys.readouterr().out
    monkeypatch.setenv("CC", "no-such-compiler")
    NlpCache(store, "context").get(("another",) + KEY, toy_nlp)
    assert bomp_main(["nlp", "compile"]) == 1
    assert "not compiled: cannot run 'no-such-compiler'" in capsys.readouterr().out


def test_bomp_nlp_list_shows_each_entry_and_times_it(tmp_path, monkeypatch, capsys):
    store = stored(tmp_path)
    monkeypatch.setenv(ENV_DIR, str(tmp_path))
    assert bomp_main(["nlp", "list"]) == 0
    out = capsys.readouterr().out
    assert "1 NLPs of this version" in out and "| 3 | 1 | no | not timed |" in out
    store.compile(entries(tmp_path)[0])
    entries(tmp_path)[0].with_name("unrelated.nlp").write_bytes(b"not an entry")
    assert bomp_main(["nlp", "list", "--time"]) == 0
    out = capsys.readouterr().out
    assert "1 NLPs of this version" in out and "| 3 | 1 | yes | " in out and "MB/s)" in out
    assert "does not load" not in out and "made ready in" in out


def test_a_closed_stdout_ends_a_command_without_a_traceback(tmp_path):
    stored(tmp_path)
    env = dict(os.environ, **{ENV_DIR: str(tmp_path)})
    child = subprocess.Popen([sys.executable, "-m", "bomp_core.cli.main", "nlp", "list"], env=env,
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    child.stdout.close()  # before the child writes: its first write meets a closed pipe
    _, err = child.communicate(timeout=60)
    assert child.returncode == 1 and b"Traceback" not in err and b"BrokenPipe" not in err
