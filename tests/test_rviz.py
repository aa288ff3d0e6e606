"""rviz/bomp.rviz against the planner node's code: topics, message types, QoS, marker namespaces,
the goal tool and the fixed frame.

The node's interfaces are read from the source of bomp_ros/ros/planner_node.py (its create_publisher
and create_subscription calls and its imports) and the marker namespaces from bomp_ros/ros/markers.py,
without importing either, so this stays a unit test without ROS; a topic renamed or retyped in
the node fails here until the rviz config follows.
"""

from __future__ import annotations

import ast
from dataclasses import dataclass
from glob import glob
from pathlib import Path

import pytest
import yaml

from bomp_ros.params import NodeConfig

ROOT = Path(__file__).resolve().parents[1]
RVIZ = ROOT / "rviz" / "bomp.rviz"
NODE_SOURCE = ROOT / "bomp_ros" / "ros" / "planner_node.py"
MARKERS_SOURCE = ROOT / "bomp_ros" / "ros" / "markers.py"
# What each rviz_default_plugins display subscribes to (rviz's contract, not the node's).
DISPLAY_TYPES = {
    "rviz_default_plugins/Path": "nav_msgs/msg/Path",
    "rviz_default_plugins/MarkerArray": "visualization_msgs/msg/MarkerArray",
    "rviz_default_plugins/Map": "nav_msgs/msg/OccupancyGrid",
    "rviz_default_plugins/Odometry": "nav_msgs/msg/Odometry",
    "rviz_default_plugins/Polygon": "geometry_msgs/msg/PolygonStamped",
}
SET_GOAL = "rviz_default_plugins/SetGoal"
SET_GOAL_TYPE = "geometry_msgs/msg/PoseStamped"
# The node's QoS profile for latched topics: a display must ask for transient local to get them.
LATCHED_QOS_NAME = "LATCHED"
QOS_ARG = {"create_publisher": 2, "create_subscription": 3}  # (type, topic, [callback,] qos)


@dataclass(frozen=True)
class Endpoint:
    topic: str
    types: frozenset[str]  # more than one where the node picks the type from a parameter
    latched: bool


def _message_imports(tree: ast.Module) -> dict[str, str]:
    """Local name → 'pkg/msg/Type' for `from pkg.msg import Type [as Name]`."""
    names = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.module.endswith(".msg"):
            for alias in node.names:
                names[alias.asname or alias.name] = f"{node.module.replace('.', '/')}/{alias.name}"
    return names


def _type_names(expr: ast.expr) -> list[str]:
    if isinstance(expr, ast.IfExp):  # `TwistStamped if cfg.cmd_vel_stamped else Twist`
        return _type_names(expr.body) + _type_names(expr.orelse)
    assert isinstance(expr, ast.Name), ast.dump(expr)
    return [expr.id]


def node_endpoints(method: str) -> dict[str, Endpoint]:
    """The planner node's publishers (method 'create_publisher') or subscriptions, by topic."""
    tree = ast.parse(NODE_SOURCE.read_text())
    imports = _message_imports(tree)
    found = {}
    for call in ast.walk(tree):
        if isinstance(call, ast.Call) and isinstance(call.func, ast.Attribute) and call.func.attr == method:
            kind, topic = call.args[0], call.args[1]
            qos = call.args[QOS_ARG[method]]
            assert isinstance(topic, ast.Constant), f"{method}: topic is not a literal: {ast.dump(topic)}"
            types = frozenset(imports[name] for name in _type_names(kind))
            found[topic.value] = Endpoint(topic.value, types, isinstance(qos, ast.Name) and qos.id == LATCHED_QOS_NAME)
    return found


def marker_namespaces() -> set[str]:
    """The namespaces bomp_ros.ros.markers gives its markers (the first argument of its `_marker` calls)."""
    tree = ast.parse(MARKERS_SOURCE.read_text())
    return {call.args[0].value for call in ast.walk(tree)
            if isinstance(call, ast.Call) and isinstance(call.func, ast.Name) and call.func.id == "_marker"
            and isinstance(call.args[0], ast.Constant)}


def _displays(items: list[dict]) -> list[dict]:
    out = []
    for d in items:
        out += _displays(d.get("Displays", [])) if d["Class"] == "rviz_common/Group" else [d]
    return out


@pytest.fixture(scope="module")
def config() -> dict:
    return yaml.safe_load(RVIZ.read_text())


@pytest.fixture(scope="module")
def topic_displays(config: dict) -> list[dict]:
    return [d for d in _displays(config["Visualization Manager"]["Displays"]) if "Topic" in d]


def test_the_node_source_yields_its_interfaces() -> None:
    # Guards the source reading itself: the node's documented outputs and inputs are found.
    pubs, subs = node_endpoints("create_publisher"), node_endpoints("create_subscription")
    assert pubs["plan"] == Endpoint("plan", frozenset({"nav_msgs/msg/Path"}), latched=True)
    assert pubs["plan_markers"].types == {"visualization_msgs/msg/MarkerArray"}
    assert pubs["cmd_vel"].types == {"geometry_msgs/msg/TwistStamped", "geometry_msgs/msg/Twist"}
    assert subs["goal_pose"].types == {"geometry_msgs/msg/PoseStamped"}
    assert {"odom", "map", "obstacles"} <= set(subs)
    assert {"obstacles", "map_polygons", "path", "footprints", "goal"} <= marker_namespaces()


def test_every_display_topic_is_one_of_the_nodes_with_its_type(topic_displays: list[dict]) -> None:
    """Outputs (plan, plan_markers) are what the node publishes; the inputs shown (map, odom) are
    what it plans against, with the type it subscribes them as."""
    pubs, subs = node_endpoints("create_publisher"), node_endpoints("create_subscription")
    assert topic_displays
    for display in topic_displays:
        topic, expected = display["Topic"]["Value"], DISPLAY_TYPES[display["Class"]]
        endpoint = pubs.get(topic) or subs.get(topic)
        assert endpoint is not None, f"display {display['Name']!r}: the node has no topic {topic!r}"
        assert endpoint.types == {expected}, f"display {display['Name']!r} on {topic}: {endpoint.types} != {expected}"


def test_every_displayable_output_of_the_node_is_shown(topic_displays: list[dict]) -> None:
    shown = {d["Topic"]["Value"] for d in topic_displays}
    displayable = set(DISPLAY_TYPES.values())
    outputs = {e.topic for e in node_endpoints("create_publisher").values() if e.types & displayable}
    assert {"plan", "plan_markers"} <= outputs
    assert outputs <= shown
    assert {"map", "odom"} <= shown


def test_latched_topics_are_subscribed_transient_local(topic_displays: list[dict]) -> None:
    # A volatile display would miss the plan published before rviz2 started.
    endpoints = node_endpoints("create_publisher") | node_endpoints("create_subscription")
    latched = [d for d in topic_displays if endpoints[d["Topic"]["Value"]].latched]
    assert {d["Topic"]["Value"] for d in latched} >= {"plan", "plan_markers", "map"}
    for display in latched:
        assert display["Topic"]["Durability Policy"] == "Transient Local", display["Name"]
        assert display["Topic"]["Reliability Policy"] == "Reliable", display["Name"]


def test_marker_namespaces_are_the_nodes_and_each_is_shown(topic_displays: list[dict]) -> None:
    namespaces = marker_namespaces()
    marker_displays = [d for d in topic_displays if d["Class"] == "rviz_default_plugins/MarkerArray"]
    shown = set()
    for display in marker_displays:
        configured = display["Namespaces"]
        assert set(configured) == namespaces, display["Name"]
        shown |= {ns for ns, enabled in configured.items() if enabled}
    assert shown == namespaces
    by_name = {d["Name"]: d["Namespaces"] for d in marker_displays}
    assert by_name["Footprints"]["footprints"] and by_name["Footprints"]["goal"]
    assert by_name["Obstacles"]["obstacles"] and by_name["Obstacles"]["map_polygons"]


def test_the_goal_tool_publishes_where_the_node_takes_goals(config: dict) -> None:
    tools = [t for t in config["Visualization Manager"]["Tools"] if t["Class"] == SET_GOAL]
    assert len(tools) == 1
    goal_topics = [e.topic for e in node_endpoints("create_subscription").values() if e.types == {SET_GOAL_TYPE}]
    assert goal_topics == [tools[0]["Topic"]["Value"]]


def test_fixed_frame_is_the_nodes_default_frame(config: dict) -> None:
    # SetGoal stamps goals in the fixed frame, and the node takes goals only in frame_id.
    assert config["Visualization Manager"]["Global Options"]["Fixed Frame"] == NodeConfig().frame_id


def test_setup_installs_the_config() -> None:
    tree = ast.parse((ROOT / "setup.py").read_text())
    entries = [node for node in ast.walk(tree) if isinstance(node, ast.Tuple) and len(node.elts) == 2
               and isinstance(node.elts[0], ast.JoinedStr) and ast.unparse(node.elts[0]).endswith("/rviz'")]
    assert len(entries) == 1, "setup.py data_files: one share/<package>/rviz entry"
    assert ast.unparse(entries[0].elts[1]) == "glob('rviz/*.rviz')"
    assert "rviz/bomp.rviz" in glob("rviz/*.rviz", root_dir=ROOT)
