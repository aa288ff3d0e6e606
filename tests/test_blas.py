"""CasADi's OpenBLAS on one thread once this project makes a solver, unless the user says how many
(OPENBLAS_NUM_THREADS). Each case runs in a process of its own: the thread count is the process's."""

from __future__ import annotations

import os
import subprocess
import sys

from bomp_core.ocp.blas import ENV_THREADS

# The default count comes from the first IPOPT solver made the way anyone would (OpenBLAS loads
# with the plugin, on as many threads as there are CPUs), then one from this project.
PROBE = """
import casadi as ca
from bomp_core.ocp.blas import blas_threads
from bomp_core.ocp.nlp import NlpBuilder
from bomp_core.planner.config import DEFAULT_IPOPT

before = blas_threads()
x = ca.SX.sym("x")
quiet = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes"}
ca.nlpsol("plain", "ipopt", {"x": x, "f": (x - 1) ** 2}, quiet)
default = blas_threads()
b = NlpBuilder()
y = b.var("y", 2)
b.build((y[0] - 1) ** 2 + (y[1] + y[0]) ** 2, "ipopt", dict(DEFAULT_IPOPT))
print(before, default, blas_threads())
"""


def probe(env_threads: str | None) -> list[str]:
    env = {k: v for k, v in os.environ.items() if k != ENV_THREADS}
    if env_threads is not None:
        env[ENV_THREADS] = env_threads
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=120,
                         check=True)
    return out.stdout.split()


def test_the_projects_solvers_put_casadis_openblas_on_one_thread():
    before, default, after = probe(None)
    assert before == "None"  # not loaded until an IPOPT solver is made
    assert int(default) >= 1 and after == "1"  # OpenBLAS's own default: a thread per CPU


def test_a_users_openblas_num_threads_is_kept():
    assert probe("2")[1:] == ["2", "2"]
