"""The public API: `from bomp_core import ...` names what a user needs, loads lightly, is typed
and versioned, and the Python examples of the README and the docs run and plan."""

from __future__ import annotations

import ast
import inspect
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

import pytest

import bomp_core
from bomp_core.cli.main import main as bomp
from docs_blocks import DOCS, README, ROOT, fenced

USER_NEEDS = {
    "load_scenario", "parse_scenario", "PlanningProblem", "Pose", "Start", "Goal", "PRESETS", "preset",
    "BompPlanner", "PlannerConfig", "PlanResult", "PlanStatus", "validate", "ValidationReport", "write_trajectory",
}


def test_every_public_name_resolves_and_the_user_needs_are_there():
    assert USER_NEEDS <= set(bomp_core.__all__)
    missing = [name for name in bomp_core.__all__ if getattr(bomp_core, name, None) is None]
    assert not missing
    with pytest.raises(AttributeError, match="no attribute 'plan_fast'"):
        bomp_core.plan_fast  # noqa: B018


def test_a_submodule_loads_without_casadi():
    """Names load on first use, so a light submodule does not pull in the NLP machinery."""
    code = "import sys, bomp_core.geometry.polygons, bomp_core; print('casadi' in sys.modules)"
    light = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert light.stdout.strip() == "False"
    code = "import sys; from bomp_core import BompPlanner; print('casadi' in sys.modules)"
    full = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert full.stdout.strip() == "True"


def test_the_cli_loads_without_scipy_optimize():
    """Every `bomp plan` imports the CLI; scipy.optimize alone would add a quarter second to it,
    and only a library lookup (and the bench's peers) use it."""
    code = "import sys, bomp_core.cli.main; print('scipy.optimize' in sys.modules)"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    assert done.stdout.strip() == "False"


def test_the_public_callables_are_fully_annotated():
    missing = []
    for name in bomp_core.__all__:
        obj = getattr(bomp_core, name)
        members = [(name, obj)] if inspect.isfunction(obj) else []
        if inspect.isclass(obj):
            members += [(f"{name}.{m}", getattr(obj, m)) for m, f in vars(obj).items()
                        if inspect.isfunction(f) and f.__module__.startswith("bomp_core")
                        and (not m.startswith("_") or m == "__init__")]
        for qual, fn in members:
            sig = inspect.signature(fn)
            missing += [f"{qual}({p})" for p, par in sig.parameters.items()
                        if p not in ("self", "cls") and par.annotation is inspect.Parameter.empty]
            if sig.return_annotation is inspect.Signature.empty and not qual.endswith("__init__"):
                missing.append(f"{qual} -> ?")
    assert not missing, missing
    assert (ROOT / "bomp_core" / "py.typed").is_file()


def _setup_version() -> str:
    for node in ast.walk(ast.parse((ROOT / "setup.py").read_text())):
        if isinstance(node, ast.keyword) and node.arg == "version":
            return ast.literal_eval(node.value)
    raise AssertionError("setup.py has no version")


def test_the_version_is_one_across_setup_package_xml_the_library_and_the_changelog(capsys):
    version = bomp_core.__version__
    assert re.fullmatch(r"\d+\.\d+\.\d+", version)
    assert _setup_version() == version
    assert ET.parse(ROOT / "package.xml").getroot().findtext("version") == version
    with pytest.raises(SystemExit) as done:
        bomp(["--version"])
    assert done.value.code == 0 and capsys.readouterr().out.strip() == f"bomp {version}"
    changelog = (ROOT / "CHANGELOG.md").read_text()
    assert re.search(rf"^## \[{re.escape(version)}\] - \d{{4}}-\d{{2}}-\d{{2}}$", changelog, re.M)


EXAMPLES = [(page, i) for page in DOCS for i in range(len(fenced(page, "python")))]


@pytest.mark.parametrize("page, index", EXAMPLES, ids=[f"{p.name}-{i}" for p, i in EXAMPLES])
def test_the_python_examples_run(page, index, tmp_path, monkeypatch, capsys):
    """Each ```python block of the docs runs as written (from an empty directory)."""
    block = fenced(page, "python")[index]
    monkeypatch.chdir(tmp_path)
    exec(compile(block, f"{page.name}[{index}]", "exec"), {"__name__": "example"})
    assert capsys.readouterr().out.strip()  # every example shows its result


def test_the_readme_example_plans_s1c1_and_writes_traj_json(tmp_path, monkeypatch):
    block = fenced(README, "python")[0]
    assert len(block.splitlines()) <= 10 and "S1C1" in block
    monkeypatch.chdir(tmp_path)
    scope: dict = {"__name__": "example"}
    exec(compile(block, "README.md", "exec"), scope)
    assert scope["result"].status is bomp_core.PlanStatus.SUCCESS and scope["result"].problem.name == "S1C1"
    written = (tmp_path / "traj.json").read_text()
    assert '"status": "success"' in written and '"samples"' in written
