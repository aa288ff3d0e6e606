"""`bomp nlp list`: the NLPs earlier runs stored, and how fast this computer makes each ready;
`bomp nlp compile`: those NLPs compiled to machine code, so that a fresh process makes each ready
in milliseconds (`bomp_core.ocp.nlp_compiled`)."""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

from bomp_core.ocp.nlp_cache import load_nlp
from bomp_core.ocp.nlp_compiled import DEFAULT_COMPILER, ENV_COMPILER, CompileError
from bomp_core.ocp.nlp_store import ENV_DIR, NlpStore, default_directory, has_library


def _list(args: argparse.Namespace) -> int:
    store = NlpStore(default_directory())
    found = store.entries()
    print(f"bomp nlp list: {len(found)} NLPs of this version in {store.directory}")
    if not found:
        return 0
    print("| MB | variables | constraints | compiled | ready in |")
    print("| --- | --- | --- | --- | --- |")
    total_mb = total_s = 0.0
    for path, header in found:
        mb = path.stat().st_size / 1e6
        compiled = has_library(path, header)
        ready = "not timed"
        if args.time:
            t = time.perf_counter()
            nlp = load_nlp(store, header["key"])
            seconds = time.perf_counter() - t
            ready = f"{seconds:.3f} s ({mb / seconds:.0f} MB/s)" if nlp is not None else "does not load"
            total_mb, total_s = total_mb + mb, total_s + (seconds if nlp is not None else 0.0)
        print(f"| {mb:.1f} | {header['nx']} | {header['ng']} | {'yes' if compiled else 'no'} | {ready} |")
    if total_s > 0:
        print(f"bomp nlp list: {total_mb:.0f} MB made ready in {total_s:.2f} s ({total_mb / total_s:.0f} MB/s)")
    return 0


def _timed_compile(store: NlpStore, path: Path) -> float:
    t = time.perf_counter()
    store.compile(path)
    return time.perf_counter() - t


def _compile(args: argparse.Namespace) -> int:
    store = NlpStore(default_directory())
    todo = store.uncompiled() if store.directory.is_dir() else []
    if not todo:
        print(f"bomp nlp compile: nothing to compile in {store.directory} (every NLP this version stored has its library)")
        return 0
    total_mb = sum(path.stat().st_size for path in todo) / 1e6
    print(f"bomp nlp compile: {len(todo)} NLPs ({total_mb:.0f} MB) in {store.directory}, {args.jobs} at a time; "
          "the largest take a minute or two each")
    failures = 0
    with ThreadPoolExecutor(max_workers=args.jobs) as pool:
        jobs = {pool.submit(_timed_compile, store, path): path for path in todo}
        for job in as_completed(jobs):
            path = jobs[job]
            try:
                print(f"  {path.name}: {path.stat().st_size / 1e6:.1f} MB compiled in {job.result():.0f} s", flush=True)
            except (CompileError, OSError, ValueError) as exc:
                failures += 1
                print(f"  {path.name}: not compiled: {exc}", flush=True)
    print(f"bomp nlp compile: {len(todo) - failures} of {len(todo)} compiled")
    return 1 if failures else 0


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def add_nlp_parser(sub: argparse._SubParsersAction) -> None:
    nlp = sub.add_parser("nlp", help="the stored NLPs")
    commands = nlp.add_subparsers(dest="nlp_command", required=True)
    ls = commands.add_parser(
        "list", help="the stored NLPs of this version (--time: how long each takes to make ready)",
        description=f"Lists the NLPs that earlier runs stored in ${ENV_DIR} (else $XDG_CACHE_HOME/bomp/nlp) "
                    "for this version of the code and libraries.")
    ls.add_argument("--time", action="store_true",
                    help="load each, as a fresh process would, and print how long that took")
    ls.set_defaults(func=_list)
    c = commands.add_parser(
        "compile", help="compile the stored NLPs of this version to machine code (fresh processes load them at once)",
        description=f"Compiles every NLP that earlier runs stored in ${ENV_DIR} (else $XDG_CACHE_HOME/bomp/nlp) "
                    f"and that has no library yet, with ${ENV_COMPILER} (default {DEFAULT_COMPILER}) at -O0.")
    c.add_argument("--jobs", type=_positive_int, default=1, help="compilers to run at once (default 1)")
    c.set_defaults(func=_compile)
