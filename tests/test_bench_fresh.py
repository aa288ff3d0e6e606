"""scripts/bench_fresh.py refuses a checker it cannot run, naming the option, before any plan."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "bench_fresh.py"


def test_a_checker_that_is_not_a_file_is_refused_naming_the_option(tmp_path: Path) -> None:
    given = f"python {tmp_path / 'check_plan.py'}"  # a command line, where the path is asked for
    proc = subprocess.run([sys.executable, str(SCRIPT), "--sets", "paper", "--checker", given],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "--checker: no file" in proc.stderr and "Traceback" not in proc.stderr
    assert "bomp plan" not in proc.stdout  # nothing was planned
