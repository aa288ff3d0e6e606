"""scripts/bench_fresh.py: it refuses a checker it cannot run, naming the option, before any plan; and
its time table splits each set's planning time by the plans' own stage lists."""

from __future__ import annotations

import importlib.util
import re
import shutil
import subprocess
import sys
from pathlib import Path

from bomp_core.model.scenario import bundled_scenarios

SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "bench_fresh.py"


def test_a_checker_that_is_not_a_file_is_refused_naming_the_option(tmp_path: Path) -> None:
    given = f"python {tmp_path / 'check_plan.py'}"  # a command line, where the path is asked for
    proc = subprocess.run([sys.executable, str(SCRIPT), "--sets", "paper", "--checker", given],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "--checker: no file" in proc.stderr and "Traceback" not in proc.stderr
    assert "bomp plan" not in proc.stdout  # nothing was planned


def _script():
    spec = importlib.util.spec_from_file_location("bench_fresh", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # its dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


def test_a_plans_time_is_split_by_its_stage_list() -> None:
    plan = {"stats": {"total_s": 2.0, "stages": [
        {"kind": "search", "solve_s": 0.25, "build_s": 0.0},
        {"kind": "stage1", "solve_s": 0.5, "build_s": 0.125},
        {"kind": "stage1", "solve_s": 0.25, "build_s": 0.0},
        {"kind": "stage2", "solve_s": 0.5, "build_s": 0.25},
    ]}}
    parts = _script().time_parts(plan)
    assert parts == {"search": 0.25, "stage1": 0.75, "stage2": 0.5, "nlp_waits": 0.375, "rest": 0.125}


def test_the_time_table_adds_up_to_what_the_planner_reports(tmp_path: Path) -> None:
    scenes = tmp_path / "scenes"
    scenes.mkdir()
    shutil.copy(bundled_scenarios("tb3_experiment")[0], scenes / "tb3_experiment.yaml")
    proc = subprocess.run([sys.executable, str(SCRIPT), "--sets", str(scenes), "--passes", "1"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    solved = float(re.search(r"solved in (\d+\.\d+) s", proc.stdout).group(1))
    row = next(line for line in proc.stdout.splitlines() if line.startswith(f"| {scenes} | 1 |"))
    cells = [float(c.strip().removesuffix(" s")) for c in row.strip("|").split("|")[2:]]
    search, stage1, stage2, waits, rest, total = cells
    assert search > 0 and stage1 > 0 and stage2 > 0 and waits >= 0
    assert abs(search + stage1 + stage2 + waits + rest - total) < 0.035  # six cells rounded to 0.01 s
    assert abs(total - solved) < 0.02


def test_a_written_file_without_a_stage_list_has_no_time_parts() -> None:
    assert _script().time_parts({"status": "failed", "reason": "start pose overlaps an obstacle"}) is None


def test_a_set_that_is_no_directory_is_refused_naming_the_option(tmp_path: Path) -> None:
    proc = subprocess.run([sys.executable, str(SCRIPT), "--sets", f"paper,tpcap={tmp_path / 'missing'}"],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "--sets:" in proc.stderr and "missing" in proc.stderr and "Traceback" not in proc.stderr
    assert "bomp plan" not in proc.stdout  # nothing was planned
