"""Parameters: descriptors, validation on start and on change, and the shipped config files."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from rcl_interfaces.msg import ParameterType
from rclpy.parameter import Parameter

from bomp_ros.params import SPECS, ConfigError, config_from_values
from bomp_ros.ros.planner_node import PlannerNode

CONFIG_DIR = Path(__file__).resolve().parents[1] / "config"


@pytest.mark.parametrize("name", ["burger", "waffle_pi"])
def test_shipped_config_is_complete_and_valid(name):
    data = yaml.safe_load((CONFIG_DIR / f"{name}.yaml").read_text())
    (key, section), = data.items()
    assert key.endswith("bomp_planner")
    values = section["ros__parameters"]
    assert set(values) == {s.name for s in SPECS}
    cfg = config_from_values(values)
    assert cfg.robot_model == name and cfg.vehicle.name == name
    assert cfg.vehicle.v_max_mps == values["v_max_mps"] and cfg.vehicle.omega_max_radps == values["omega_max_radps"]


@pytest.mark.parametrize("values, fragment", [
    ({"robot_model": "tank"}, "robot_model"),
    ({"footprint": "[[0, 0], [1, 1], [1, 0], [0, 1]]"}, "footprint"),
    ({"footprint": "[[0, 0], [nan, 1], [1, 0]]"}, "footprint"),
    ({"robot_model": "unicycle"}, "needs footprint"),
    ({"replan_position_tolerance_m": -0.1}, "replan_position_tolerance_m"),
    ({"max_replans": 1.5}, "max_replans"),
    ({"frame_id": "/odom"}, "frame_id"),
    ({"robot_model": "paper_car", "omega_max_radps": 1.0}, "omega_max_radps"),
])
def test_invalid_values_are_refused_with_the_parameter_named(values, fragment):
    with pytest.raises(ConfigError, match=fragment):
        config_from_values(values)


def test_explicit_footprint_builds_a_unicycle():
    square = "[[-0.1, -0.1], [0.1, -0.1], [0.1, 0.1], [-0.1, 0.1]]"
    cfg = config_from_values({"robot_model": "unicycle", "footprint": square, "v_max_mps": 0.3,
                              "omega_max_radps": 1.5})
    assert cfg.vehicle.kind == "unicycle" and cfg.vehicle.v_max_mps == 0.3 and len(cfg.vehicle.footprint) == 4


def test_node_declares_descriptors_and_validates_changes(harness):
    harness.start((0.0, 0.0, 0.0))
    node = harness.planner
    for spec, desc in zip(SPECS, node.describe_parameters([s.name for s in SPECS])):
        assert desc.description and desc.type != ParameterType.PARAMETER_NOT_SET, spec.name
        if isinstance(spec.default, float):
            assert desc.floating_point_range, spec.name
        assert desc.read_only == spec.read_only
    refused = node.set_parameters([Parameter("robot_model", value="tank"),
                                   Parameter("footprint", value="[[0, 0], [1, 1], [1, 0], [0, 1]]"),
                                   Parameter("replan_position_tolerance_m", value=-1.0),
                                   Parameter("cmd_vel_stamped", value=False)])
    assert not any(r.successful for r in refused)
    assert "robot_model" in refused[0].reason
    assert node.get_parameter("robot_model").value == "burger"
    ok = node.set_parameters([Parameter("robot_model", value="waffle_pi")])
    assert ok[0].successful
    harness.spin_until(lambda: harness.robot.status().get("robot_model") == "waffle_pi", 5.0, "the new model")


def test_node_refuses_to_start_with_invalid_overrides(harness):
    with pytest.raises(ConfigError, match="robot_model"):
        PlannerNode(context=harness.context, parameter_overrides=[Parameter("robot_model", value="tank")])
    with pytest.raises(ConfigError, match="odom_timeout_s"):
        PlannerNode(context=harness.context, parameter_overrides=[Parameter("odom_timeout_s", value=-1.0)])
