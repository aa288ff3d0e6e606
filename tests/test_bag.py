"""sim.recorder over DDS: one message on every episode topic, recorded on sim time into a ROS 2 bag
(odometry handed over by the caller's own subscription, as the episode recorder does; the rest on
the bag's subscriptions), read back with rosbags' reader (what rosbag2 and Foxglove read:
metadata.yaml + MCAP).

The types are checked three ways: against the planner node's own publishers and subscriptions
(a live node on this test's domain), against the message definitions installed with the ROS wheels
(the RIHS01 hashes of share/<pkg>/msg/<Type>.json), and by deserializing every recorded message
to the content that was sent.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import rclpy
import yaml
from ament_index_python.packages import get_package_share_directory
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Point32, PolygonInstanceStamped, PoseStamped, TwistStamped
from nav_msgs.msg import Odometry, Path as PathMsg
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from rosbags.interfaces import QosDurability
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore
from rosgraph_msgs.msg import Clock
from std_msgs.msg import UInt32
from visualization_msgs.msg import Marker, MarkerArray

from bomp_ros.ros.planner_node import NODE_NAME, PlannerNode
from sim.recorder import EPISODE_TOPICS, TYPESTORE, BagRecorder, bag_contents, type_name
from spinning import spin_until

DOMAIN_IDS = range(40, 60)
REQUIRED_TOPICS = {"odom", "ground_truth/odom", "cmd_vel", "plan", "plan_markers", "obstacles", "bomp/status"}
CLOCK_START_NS = 1_000_000_000_000  # sim time 1000 s
HEADER_NS = CLOCK_START_NS - 250_000_000  # the samples' own stamps: before the clock reaches the recorder
CLOCK_STEP_NS = 10_000_000
WAIT_S = 20.0
FRAME = "odom"


def samples() -> dict[str, object]:
    """One message per episode topic, each with something recognisable in it, stamped HEADER_NS
    where it has a header; the markers are unstamped, like sim/contacts."""
    odom = Odometry(child_frame_id="base_footprint")
    odom.header.frame_id = FRAME
    odom.pose.pose.position.x = 0.125
    truth = Odometry(child_frame_id="base_footprint")
    truth.header.frame_id = "map"
    truth.pose.pose.position.y = 0.25
    cmd = TwistStamped()
    cmd.header.frame_id = "base_footprint"
    cmd.twist.linear.x, cmd.twist.angular.z = 0.2, -1.5
    pose = PoseStamped()
    pose.header.frame_id = FRAME
    pose.pose.position.x = 0.75
    plan = PathMsg(poses=[pose, pose])
    plan.header.frame_id = FRAME
    marker = Marker(ns="footprints", id=3, type=Marker.LINE_LIST)
    marker.header.frame_id = FRAME
    obstacle = PolygonInstanceStamped()
    obstacle.header.frame_id = FRAME
    obstacle.polygon.id = 7
    obstacle.polygon.polygon.points = [Point32(x=0.0, y=0.0), Point32(x=1.0, y=0.0), Point32(x=0.0, y=1.0)]
    status = DiagnosticArray(status=[DiagnosticStatus(name="/bomp_planner", message="executing")])
    for msg in (odom, truth, cmd, pose, plan, obstacle, status):
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(HEADER_NS, 1_000_000_000)
    return {"odom": odom, "ground_truth/odom": truth, "cmd_vel": cmd, "plan": plan,
            "plan_markers": MarkerArray(markers=[marker]), "obstacles": obstacle, "bomp/status": status,
            "goal_pose": pose, "sim/contacts": UInt32(data=2)}


def recognisable(topic: str, msg: object) -> object:
    """The recognisable part of a sample, from an rclpy or a rosbags message alike."""
    return {
        "odom": lambda m: m.pose.pose.position.x, "ground_truth/odom": lambda m: m.pose.pose.position.y,
        "cmd_vel": lambda m: (m.twist.linear.x, m.twist.angular.z), "plan": lambda m: len(m.poses),
        "plan_markers": lambda m: (m.markers[0].ns, m.markers[0].id), "obstacles": lambda m: m.polygon.id,
        "bomp/status": lambda m: m.status[0].message, "goal_pose": lambda m: m.pose.position.x,
        "sim/contacts": lambda m: m.data,
    }[topic](msg)


class Source(Node):
    """Publishes the samples on the episode topics and, once started, a sim /clock from 1000 s."""

    def __init__(self, context: Context) -> None:
        super().__init__("bag_source", context=context)
        self.pubs = {t.name: self.create_publisher(t.msg_type, t.name, t.qos) for t in EPISODE_TOPICS}
        self._clock_pub = self.create_publisher(Clock, "/clock", 10)
        self.clock_ns = 0
        self.create_timer(0.01, self._tick)

    def _tick(self) -> None:
        if self.clock_ns:
            self.clock_ns += CLOCK_STEP_NS
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(self.clock_ns, 1_000_000_000)
            self._clock_pub.publish(msg)


def record(domain: int, bag: Path) -> tuple[dict[str, object], int]:
    """The samples, published on `domain` and recorded into `bag`; returns them and the last clock."""
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    executor = SingleThreadedExecutor(context=context)
    try:
        recording = Node("bag_recording", context=context, parameter_overrides=[Parameter("use_sim_time", value=True)])
        source = Source(context)
        for node in (recording, source):
            executor.add_node(node)
        recorder = BagRecorder(recording, bag)
        recording.create_subscription(Odometry, "odom", lambda m: recorder.write("odom", m), 100)
        recorder.subscribe(skip={"odom"})
        spin_until(executor, lambda: all(p.get_subscription_count() > 0 for p in source.pubs.values()),
                   WAIT_S, "discovery")
        sent = samples()
        # Unstamped and sent before the clock runs: held, then stamped like the next message.
        source.pubs["sim/contacts"].publish(sent["sim/contacts"])
        spin_until(executor, lambda: recorder.held_count == 1, WAIT_S, "the contacts received before the clock")
        source.clock_ns = CLOCK_START_NS
        spin_until(executor, lambda: recording.get_clock().now().nanoseconds > CLOCK_START_NS, WAIT_S, "sim time")
        for topic, msg in sent.items():
            if topic != "sim/contacts":
                source.pubs[topic].publish(msg)
        spin_until(executor, lambda: min(recorder.counts().values()) == 1, WAIT_S, "one message on every topic")
        recorder.close()
        return sent, source.clock_ns
    finally:
        executor.shutdown()
        rclpy.try_shutdown(context=context)


@pytest.fixture
def recorded(ros_domain: int, tmp_path: Path) -> tuple[Path, dict[str, object], int]:
    bag = tmp_path / "episode_bag"
    sent, last_clock_ns = record(ros_domain, bag)
    return bag, sent, last_clock_ns


def test_the_episode_topics_are_the_required_ones_with_the_planners_types(ros_domain: int) -> None:
    assert REQUIRED_TOPICS <= {t.name for t in EPISODE_TOPICS}
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    try:
        planner = PlannerNode(context=context, parameter_overrides=[Parameter("prebuild_nlps", value=False)])
        ends = (planner.get_publisher_names_and_types_by_node(NODE_NAME, "/")
                + planner.get_subscriber_names_and_types_by_node(NODE_NAME, "/"))
        node_types = {name: set(types) for name, types in ends}
        planner.stop()
        planner.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    on_planner = [t for t in EPISODE_TOPICS if f"/{t.name}" in node_types]
    assert {t.name for t in on_planner} >= REQUIRED_TOPICS - {"ground_truth/odom"}
    for topic in on_planner:
        assert node_types[f"/{topic.name}"] == {type_name(topic.msg_type)}, topic.name


def test_bag_holds_every_topic_with_its_type_and_content(recorded: tuple[Path, dict[str, object], int]) -> None:
    bag, sent, last_clock_ns = recorded
    metadata = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert (metadata["version"], metadata["storage_identifier"]) == (9, "mcap")
    assert metadata["relative_file_paths"] == [f"{bag.name}.mcap"] and (bag / f"{bag.name}.mcap").is_file()
    typestore = get_typestore(TYPESTORE)
    expected_types = {f"/{t.name}": type_name(t.msg_type) for t in EPISODE_TOPICS}
    with Reader(bag) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == expected_types
        for c in reader.connections:
            assert c.digest == installed_type_hash(c.msgtype), c.msgtype
        latched = {c.topic for c in reader.connections
                   if c.ext.offered_qos_profiles[0].durability == QosDurability.TRANSIENT_LOCAL}
        assert latched == {"/plan", "/plan_markers", "/sim/contacts"}
        seen = {}
        for connection, stamp_ns, raw in reader.messages():
            topic = connection.topic.lstrip("/")
            # The bytes as received (CDR padding is not defined, so not compared byte for byte).
            assert deserialize_message(bytes(raw), type(sent[topic])) == sent[topic], topic
            msg = typestore.deserialize_cdr(raw, connection.msgtype)
            assert recognisable(topic, msg) == recognisable(topic, sent[topic]), topic
            if hasattr(sent[topic], "header"):
                assert stamp_ns == HEADER_NS, topic  # the publisher's stamp, not the receive time
            else:  # receive time on the sim clock; the held contacts too
                assert CLOCK_START_NS < stamp_ns <= last_clock_ns, topic
            seen[topic] = seen.get(topic, 0) + 1
    assert seen == {topic: 1 for topic in sent}
    assert {(c.topic, c.msg_type, c.count) for c in bag_contents(bag)} == {(t, m, 1) for t, m in expected_types.items()}


def installed_type_hash(msg_type: str) -> str:
    """The RIHS01 hash of a message type as installed with the ROS wheels (rosidl's type description)."""
    package, _, name = msg_type.split("/")
    description = Path(get_package_share_directory(package)) / "msg" / f"{name}.json"
    hashes = json.loads(description.read_text())["type_hashes"]
    return next(h["hash_string"] for h in hashes if h["type_name"] == msg_type)
