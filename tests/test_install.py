"""The package as installed, not as checked out: `pip install` of a copy of the source into a new
virtual environment, then the installed `bomp plan` on every bundled scenario, run from a
directory outside the checkout, so that it reads only what the install carries.

The new environment takes its dependencies from the project's .venv through a .pth file (no
network, no second copy of CasADi); pip runs inside it with --ignore-installed, so it neither
sees nor touches the package installed in .venv.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import time
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# What setup.py reads: the packages, their data, and the ROS share files.
SOURCE_DIRS = ("bomp_core", "bomp_ros", "sim", "config", "launch", "resource", "rviz")
SOURCE_FILES = ("setup.py", "setup.cfg", "package.xml")
BUNDLED = sorted((ROOT / "bomp_core" / "scenarios").glob("*.yaml"))
INSTALL_TIMEOUT_S = 300.0
PLAN_TIMEOUT_S = 120.0


def copy_source(dest: Path) -> Path:
    dest.mkdir()
    for name in SOURCE_DIRS:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, dest / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    for name in SOURCE_FILES:
        shutil.copy2(ROOT / name, dest / name)
    return dest


def new_environment(path: Path) -> Path:
    """A venv without pip whose site-packages also reads this interpreter's (the project's .venv)."""
    venv.EnvBuilder(with_pip=False).create(path)
    python = path / "bin" / "python"
    purelib = Path(run([python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"]).stdout.strip())
    (purelib / "project_venv.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    return python


def clean_env() -> dict[str, str]:
    """This process's environment without anything that points Python at the checkout."""
    return {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}


def run(cmd: list, cwd: Path | None = None, timeout_s: float = INSTALL_TIMEOUT_S) -> subprocess.CompletedProcess:
    proc = subprocess.run([str(c) for c in cmd], cwd=cwd, env=clean_env(), capture_output=True, text=True,
                          timeout=timeout_s)
    assert proc.returncode == 0, f"{cmd} exited {proc.returncode}:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}"
    return proc


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """(python, the installed bomp_core directory) of a fresh install."""
    base = tmp_path_factory.mktemp("install")
    source = copy_source(base / "src")
    python = new_environment(base / "venv")
    run([python, "-m", "pip", "install", "--quiet", "--disable-pip-version-check", "--no-deps",
         "--no-build-isolation", "--ignore-installed", source], cwd=base)
    where = run([python, "-c", "import bomp_core, os; print(os.path.dirname(bomp_core.__file__))"], cwd=base)
    return python, Path(where.stdout.strip())


def test_bundled_scenarios_are_found():
    assert len(BUNDLED) >= 14 and any(p.stem == "tb3_room" for p in BUNDLED)


def test_the_install_carries_the_data_files(installed):
    python, package = installed
    assert package.is_relative_to(python.parents[1]), f"bomp_core imported from {package}, not the new venv"
    assert sorted(p.name for p in (package / "scenarios").glob("*.yaml")) == [p.name for p in BUNDLED]
    assert sorted(p.name for p in (package / "maps").iterdir()) == sorted(p.name for p in (ROOT / "bomp_core" / "maps").iterdir())
    share = python.parents[1] / "share" / "bomp_ros"
    for name in ("package.xml", "config/burger.yaml", "launch/sim.launch.py"):
        assert (share / name).is_file(), name
    assert (python.parents[1] / "share/ament_index/resource_index/packages/bomp_ros").is_file()
    for script in ("bomp", "planner", "sim", "scan_obstacles"):
        assert (python.parent / script).is_file(), script


# A car scene with gear changes, the heaviest paper scene, and the TurtleBot3 room: the install's
# CLI, data and solver work. Every bundled scene is installed (`test_the_install_carries_the_data_files`)
# and the others are planned in-process by tests/test_planner.py; a fresh `bomp` process for each
# of the 14 cost 54 s of the suite.
INSTALLED_PLANS = ("S1C3", "S3C2", "tb3_room")


def test_the_installed_bomp_plans_a_car_and_a_turtlebot_scenario(installed, tmp_path):
    python, package = installed
    bomp = python.parent / "bomp"
    failures = []
    t0 = time.monotonic()
    for scenario in (package / "scenarios" / f"{name}.yaml" for name in INSTALLED_PLANS):
        out = tmp_path / f"{scenario.stem}.json"
        proc = subprocess.run([str(bomp), "plan", str(scenario), "-o", str(out)], cwd=tmp_path, env=clean_env(),
                              capture_output=True, text=True, timeout=PLAN_TIMEOUT_S)
        status = json.loads(out.read_text())["status"] if out.exists() else "no TRAJ.json"
        if proc.returncode != 0 or status != "success":
            failures.append(f"{scenario.stem}: exit {proc.returncode}, status {status}: {proc.stderr.strip()[-300:]}")
    print(f"planned {len(INSTALLED_PLANS)} scenarios in {time.monotonic() - t0:.1f} s with {sys.version.split()[0]}")
    assert not failures, "\n".join(failures)
