"""A ROS 2 bag of an episode: what the sim and the planner published, as rosbag2 with MCAP storage.

    bag = BagRecorder(node, Path("out/demo_bag"))    # the episode's topics, EPISODE_TOPICS
    bag.write("odom", msg)                           # from a subscription the node already has
    bag.subscribe(skip={"odom"})                     # subscriptions of its own for the others
    ...spin...
    bag.close()                                      # after the executor stopped
    bag_contents(Path("out/demo_bag"))               # topic, type, count (ROS-free reader)

Messages are serialized with rclpy (CDR, as received) and stamped with their header stamp, the
time their publisher gave them (sim time in an episode); on a loaded machine the receive time
trails it by up to a few tenths of a second, which would smear the bag's timeline. A MarkerArray
takes its markers' latest stamp; a message without a stamp (sim/contacts) takes the recording
node's clock at receipt, and one that arrives before the first /clock its first reading.
The bag is rosbag2 metadata version 9 (Jazzy's) with MCAP storage, the message definitions of
rosbags' Jazzy typestore and each topic's QoS as its offered QoS, so `ros2 bag info`/`play` and
Foxglove open it, and `ros2 bag play` republishes the plan and the markers transient local.
The episode feeds the topics its recorder already subscribes through `write`, so that recording
adds no second subscription to the busiest topics (odometry and ground truth at 50 Hz).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Collection, Sequence

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PolygonInstanceStamped, PoseStamped, TwistStamped
from nav_msgs.msg import Odometry, Path as PathMsg
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosbags.interfaces import Connection, Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from std_msgs.msg import UInt32
from visualization_msgs.msg import MarkerArray

from bomp_ros.ros.conversions import to_ns

# rosbag2's metadata version in Jazzy; MCAP is Jazzy's default storage and Foxglove's native format.
BAG_VERSION = 9
TYPESTORE = Stores.ROS2_JAZZY
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Deep enough that a burst (one obstacle message per polygon, status on every change) is not cut.
STREAM = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


@dataclass(frozen=True)
class BagTopic:
    name: str  # as the nodes name it (relative); the bag holds the resolved name
    msg_type: type
    qos: QoSProfile


# An episode's topics: the sim's (odometry, ground truth, obstacles, contacts), the planner's
# (commands, plan, markers, status) and the goal the episode sent.
EPISODE_TOPICS: tuple[BagTopic, ...] = (
    BagTopic("odom", Odometry, STREAM),
    BagTopic("ground_truth/odom", Odometry, STREAM),
    BagTopic("cmd_vel", TwistStamped, STREAM),
    BagTopic("plan", PathMsg, LATCHED),
    BagTopic("plan_markers", MarkerArray, LATCHED),
    BagTopic("obstacles", PolygonInstanceStamped, STREAM),
    BagTopic("bomp/status", DiagnosticArray, STREAM),
    BagTopic("goal_pose", PoseStamped, QoSProfile(depth=10)),
    BagTopic("sim/contacts", UInt32, LATCHED),
)


@dataclass(frozen=True)
class BagTopicCount:
    topic: str
    msg_type: str
    count: int


def type_name(msg_type: type) -> str:
    """'pkg/msg/Type' of a generated rclpy message class (module pkg.msg._type)."""
    return f"{msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__}"


def _seconds(duration_ns: int) -> QosTime:
    return QosTime(duration_ns // 1_000_000_000, duration_ns % 1_000_000_000)


def bag_qos(qos: QoSProfile) -> Qos:
    """An rclpy QoS profile as rosbags writes it into the bag's offered_qos_profiles."""
    return Qos(history=QosHistory[qos.history.name], depth=qos.depth,
               reliability=QosReliability[qos.reliability.name], durability=QosDurability[qos.durability.name],
               deadline=_seconds(qos.deadline.nanoseconds), lifespan=_seconds(qos.lifespan.nanoseconds),
               liveliness=QosLiveliness[qos.liveliness.name],
               liveliness_lease_duration=_seconds(qos.liveliness_lease_duration.nanoseconds),
               avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions)


def stamp_ns(msg: object) -> int:
    """The message's own stamp (header, or a MarkerArray's latest marker stamp); 0 without one."""
    header = getattr(msg, "header", None)
    if header is not None:
        return to_ns(header.stamp)
    markers = getattr(msg, "markers", None)
    return max((to_ns(m.header.stamp) for m in markers), default=0) if markers is not None else 0


class BagRecorder:
    """Writes `topics` from `node`'s side into a new bag at `path`.

    Callbacks may run on several executor threads, so writing is serialised with a lock; close()
    writes the bag's index and metadata.yaml and drops the bag's own subscriptions."""

    def __init__(self, node: Node, path: Path, topics: Sequence[BagTopic] = EPISODE_TOPICS,
                 storage: StoragePlugin = StoragePlugin.MCAP) -> None:
        self.path = Path(path)
        self._node = node
        self._topics = {t.name: t for t in topics}
        self._lock = threading.Lock()
        self._held: list[tuple[Connection, bytes]] = []  # unstamped, received before the clock ran
        self._subscriptions = []
        self._writer = Writer(self.path, version=BAG_VERSION, storage_plugin=storage)
        self._writer.open()
        typestore = get_typestore(TYPESTORE)
        self._connections = {
            t.name: self._writer.add_connection(node.resolve_topic_name(t.name), type_name(t.msg_type),
                                                typestore=typestore, offered_qos_profiles=[bag_qos(t.qos)])
            for t in topics}
        self._open = True

    def subscribe(self, skip: Collection[str] = ()) -> None:
        """Subscribe every bag topic but those in `skip` (which the caller feeds through write)."""
        for topic in self._topics.values():
            if topic.name not in skip:
                self._subscriptions.append(self._node.create_subscription(
                    topic.msg_type, topic.name, lambda msg, name=topic.name: self.write(name, msg), topic.qos))

    def write(self, topic: str, msg: object) -> None:
        connection, data = self._connections[topic], serialize_message(msg)
        now_ns = self._node.get_clock().now().nanoseconds  # 0: sim time before the first /clock
        stamp = stamp_ns(msg) or now_ns
        with self._lock:
            if not self._open:
                return
            if now_ns and self._held:
                for held, held_data in self._held:
                    self._writer.write(held, now_ns, held_data)
                self._held.clear()
            if stamp:
                self._writer.write(connection, stamp, data)
            else:
                self._held.append((connection, data))

    @property
    def held_count(self) -> int:
        """Messages without a stamp received before the clock ran, waiting for its first reading."""
        with self._lock:
            return len(self._held)

    def counts(self) -> dict[str, int]:
        """Messages written so far, by topic as the nodes name it."""
        with self._lock:
            return {name: self._writer.counts[c.id] for name, c in self._connections.items()}

    def close(self) -> None:
        with self._lock:
            if not self._open:
                return
            self._open = False
            for sub in self._subscriptions:
                self._node.destroy_subscription(sub)
            now_ns = self._node.get_clock().now().nanoseconds
            for held, held_data in self._held:  # nothing came after them: stamped now
                self._writer.write(held, now_ns, held_data)
            self._held.clear()
            self._writer.close()


def bag_contents(path: Path) -> tuple[BagTopicCount, ...]:
    """What a bag holds, read back with rosbags' reader: topic, type and message count."""
    with Reader(path) as reader:
        return tuple(BagTopicCount(c.topic, c.msgtype, c.msgcount) for c in reader.connections)
