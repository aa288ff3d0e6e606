"""`bomp bench` on Dask: the same rows as a serial run, in the same order, on a LocalCluster of
worker processes (`--workers`) and on an existing cluster (`--scheduler`); the serial run never
loads Dask. Each run is a `bomp` process of its own, as a user starts it.

The cases share no NLP structure: a built solver reused for another case can carry its history
into that case's plan (docs/benchmarks.md, the bench on Dask), so cases that share one may differ
by the order they ran in, in a serial run as well."""

from __future__ import annotations

import csv
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest
from distributed import LocalCluster

from bomp_core.model.scenario import SCENARIO_DIR

ROOT = Path(__file__).resolve().parents[1]
# The slowest of the few first, so that on two workers a later case ends before it: the rows must
# still come back in case order. OBCA-15 fails on S1C1 (a row with a reason).
NAMES = ("S1C1", "S4C1", "tb3_experiment")
CASES = ",".join(str(SCENARIO_DIR / f"{name}.yaml") for name in NAMES)
METHODS = "bomp,obca15"
EXACT = ("case", "method", "ok", "solved", "reason", "iterations", "rounds", "n_variables", "n_constraints")
CLOSE = ("t_final_s", "v_star")
# The serial run in-process, then whether it loaded dask (or distributed) at all.
SERIAL = """
import sys
from bomp_core.cli.main import main
rc = main(sys.argv[1:])
print("dask loaded:", sorted(m for m in sys.modules if m.split(".")[0] in ("dask", "distributed")))
sys.exit(rc)
"""


def bench(out: Path, *engine: str, serial: bool = False) -> tuple[list[dict], str]:
    """The CSV rows and stdout of one `bomp bench` run on CASES."""
    args = ["bench", "--cases", CASES, "--methods", METHODS, "--csv", str(out), *engine]
    command = [sys.executable, "-c", SERIAL, *args] if serial else [sys.executable, "-m", "bomp_core.cli.main", *args]
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode in (0, 1), done.stdout + done.stderr  # 1: a method other than BOMP failed a case
    with open(out, newline="") as fh:
        return list(csv.DictReader(fh)), done.stdout


def assert_same_rows(rows: list[dict], reference: list[dict]) -> None:
    assert [(r["case"], r["method"]) for r in rows] == [(r["case"], r["method"]) for r in reference]
    for got, want in zip(rows, reference):
        for key in EXACT:
            assert got[key] == want[key], (got["case"], got["method"], key)
        for key in CLOSE:
            a, b = float(got[key]), float(want[key])
            assert (math.isnan(a) and math.isnan(b)) or a == pytest.approx(b, rel=1e-9, abs=1e-9), (got["case"], key)


@pytest.fixture(scope="module")
def serial(tmp_path_factory: pytest.TempPathFactory) -> tuple[list[dict], str]:
    return bench(tmp_path_factory.mktemp("serial") / "rows.csv", serial=True)


def test_the_serial_run_plans_every_case_without_dask(serial):
    rows, stdout = serial
    assert [(r["case"], r["method"]) for r in rows] == [
        (c, m) for c in NAMES for m in METHODS.split(",")]
    assert all(r["ok"] == "True" for r in rows if r["method"] == "bomp")
    assert any(r["ok"] == "False" and r["reason"] for r in rows)  # a failure, compared by its reason too
    assert "dask loaded: []" in stdout
    assert "engine:" not in stdout


def test_two_workers_give_the_serial_rows_in_the_serial_order(serial, tmp_path):
    rows, stdout = bench(tmp_path / "rows.csv", "--workers", "2")
    assert "a Dask LocalCluster of 2 worker processes" in stdout
    assert_same_rows(rows, serial[0])
    lines = [line.split()[:2] for line in stdout.splitlines() if line.startswith("  ") and line.split()[0] in NAMES]
    assert lines == [[r["case"], r["method"]] for r in serial[0]]  # each case's progress lines, in case order


def test_an_existing_cluster_gives_the_serial_rows(serial, tmp_path):
    # One worker of two threads: its runner plans one case at a time all the same.
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=True, dashboard_address=None,
                      host="127.0.0.1") as cluster:
        rows, stdout = bench(tmp_path / "rows.csv", "--scheduler", cluster.scheduler_address)
    assert f"the Dask cluster at {cluster.scheduler_address}" in stdout
    assert_same_rows(rows, serial[0])


def test_no_scheduler_at_the_address_is_a_message(tmp_path):
    done = subprocess.run([sys.executable, "-m", "bomp_core.cli.main", "bench", "--cases", CASES, "--scheduler",
                           "tcp://127.0.0.1:9"], cwd=ROOT, capture_output=True, text=True, timeout=120,
                          env={**os.environ, "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "1s"})
    assert done.returncode == 2, done.stdout + done.stderr
    assert "bomp bench: no Dask scheduler at 'tcp://127.0.0.1:9'" in done.stdout
    assert "Traceback" not in done.stderr
