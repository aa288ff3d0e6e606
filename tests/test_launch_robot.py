"""launch/robot.launch.py, read without importing `launch` (not installable here): it parses, runs
this package's executables and ROBOTIS'/Nav2's by their real names, and every parameter it gives our
nodes is one they declare, with a value they accept."""

from __future__ import annotations

import ast
from pathlib import Path

import yaml

from bomp_ros.params import SPEC_BY_NAME as PLANNER_SPECS
from bomp_ros.params import config_from_values
from bomp_ros.perception.pipeline import SPEC_BY_NAME as SCAN_SPECS
from bomp_ros.perception.pipeline import config_from_values as scan_config
from test_launch_sim import console_scripts, module_constant

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = ROOT / "launch" / "robot.launch.py"
TREE = ast.parse(LAUNCH.read_text())
# Other packages' executables, as their Jazzy packages install them.
OTHERS = {"nav2_map_server": "map_server", "nav2_amcl": "amcl", "nav2_lifecycle_manager": "lifecycle_manager"}


def node_calls() -> list[ast.Call]:
    return [n for n in ast.walk(TREE) if isinstance(n, ast.Call) and getattr(n.func, "id", "") == "Node"]


def dict_keys(node: ast.AST) -> set[str]:
    return {k.value for d in ast.walk(node) if isinstance(d, ast.Dict) for k in d.keys
            if isinstance(k, ast.Constant) and isinstance(k.value, str)}


def _keyword(call: ast.Call, name: str) -> ast.expr:
    return next(kw.value for kw in call.keywords if kw.arg == name)


def test_the_executables_are_ours_or_nav2s_and_the_package_is_this_one():
    assert module_constant(TREE, "PACKAGE") == "bomp_ros"
    ours, others = set(), {}
    for call in node_calls():
        package, executable = _keyword(call, "package"), _keyword(call, "executable").value
        if isinstance(package, ast.Name) and package.id == "PACKAGE":
            ours.add(executable)
        else:
            others[package.value] = executable
    assert ours == {"scan_obstacles", "planner"} and ours <= console_scripts()
    assert others == OTHERS
    assert module_constant(TREE, "BRINGUP_PACKAGE") == "turtlebot3_bringup"
    assert module_constant(TREE, "BRINGUP_LAUNCH") == "robot.launch.py"


def _function(name: str) -> ast.FunctionDef:
    return next(n for n in TREE.body if isinstance(n, ast.FunctionDef) and n.name == name)


def test_every_parameter_given_to_our_nodes_is_declared_and_accepted():
    nodes = _function("_nodes")
    scan_call, planner_call = (next(c for c in node_calls() if _keyword(c, "executable").value == name)
                               for name in ("scan_obstacles", "planner"))
    scan_keys = dict_keys(scan_call)
    assert scan_keys <= set(SCAN_SPECS), scan_keys - set(SCAN_SPECS)
    planner_keys = dict_keys(planner_call) | dict_keys(next(n for n in ast.walk(nodes) if isinstance(n, ast.Assign)
                                                            and getattr(n.targets[0], "id", "") == "in_map"))
    assert planner_keys <= set(PLANNER_SPECS), planner_keys - set(PLANNER_SPECS)
    topic = module_constant(TREE, "LOCALIZATION_POSE_TOPIC")
    for model, x in module_constant(TREE, "SENSOR_X_M").items():
        for lds, max_range in module_constant(TREE, "MAX_RANGE_M").items():
            for localized in ({}, {"localization_pose_topic": topic, "map_frame_id": "map"}):
                cfg = scan_config({"robot_model": model, "sensor_x_m": x, "max_range_m": max_range,
                                   "frame_id": "odom"} | localized)
                assert cfg.robot_model == model
    for model, filename in module_constant(TREE, "PARAM_FILES").items():
        (section,) = yaml.safe_load((ROOT / "config" / filename).read_text()).values()
        values = section["ros__parameters"]
        in_map = config_from_values(values | {"frame_id": "map", "odom_frame_id": "odom",
                                              "localization_pose_topic": topic})
        assert in_map.robot_model == model and in_map.frame_id == "map"
        assert config_from_values(values | {"frame_id": "odom"}).localization_pose_topic == ""


def test_the_sensor_mounts_are_turtlebot3s():
    # turtlebot3_description: base_scan at x = -0.032 m (burger), -0.064 m (waffle_pi) from base_footprint.
    assert module_constant(TREE, "SENSOR_X_M") == {"burger": -0.032, "waffle_pi": -0.064}
    assert module_constant(TREE, "MAX_RANGE_M") == {"LDS-01": 3.5, "LDS-02": 8.0}
