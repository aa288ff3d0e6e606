"""launch/sim.launch.py, read without importing `launch` (not installable here): every executable
it names is a console script of setup.py, every file it names exists, and the parameter files load."""

from __future__ import annotations

import ast
from pathlib import Path

import yaml

from bomp_ros.params import config_from_values

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / "launch" / "sim.launch.py"


def console_scripts() -> set[str]:
    tree = ast.parse((ROOT / "setup.py").read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Dict):
            for key, value in zip(node.keys, node.values, strict=True):
                if isinstance(key, ast.Constant) and key.value == "console_scripts":
                    return {ast.literal_eval(item).split("=")[0].strip() for item in value.elts}
    raise AssertionError("setup.py declares no console_scripts")


def keyword_constants(tree: ast.AST, name: str) -> list[str]:
    return [kw.value.value for node in ast.walk(tree) if isinstance(node, ast.Call)
            for kw in node.keywords if kw.arg == name and isinstance(kw.value, ast.Constant)]


def module_constant(tree: ast.Module, name: str):
    for node in tree.body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == name for t in node.targets):
            return ast.literal_eval(node.value)
    raise AssertionError(f"{LAUNCH.name} defines no {name}")


def test_every_executable_is_an_entry_point_of_this_package():
    tree = ast.parse(LAUNCH.read_text())
    executables = keyword_constants(tree, "executable")
    assert sorted(executables) == ["planner", "sim"]
    assert set(executables) <= console_scripts()
    package = module_constant(tree, "PACKAGE")
    assert package == "bomp_ros" and f"<name>{package}</name>" in (ROOT / "package.xml").read_text()


def test_every_named_file_exists_and_parameter_files_are_valid():
    tree = ast.parse(LAUNCH.read_text())
    param_files = module_constant(tree, "PARAM_FILES")
    scenario = module_constant(tree, "DEFAULT_SCENARIO")
    assert (ROOT / "bomp_core" / "scenarios" / scenario).is_file()
    for model, filename in param_files.items():
        path = ROOT / "config" / filename
        assert path.is_file(), path
        (section,) = yaml.safe_load(path.read_text()).values()
        assert config_from_values(section["ros__parameters"]).robot_model == model
    named = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant) and isinstance(n.value, str)
             and n.value.endswith((".yaml", ".yml"))}
    assert named == set(param_files.values()) | {scenario}, "a file name the test does not check"
