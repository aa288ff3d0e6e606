"""The sim node over real DDS on localhost: in-process with its own Context, and as `python -m sim.sim_node`."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import PolygonInstanceStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import LaserScan
from std_msgs.msg import UInt32

from bomp_core.model.scenario import SCENARIO_DIR, load_scenario
from sim.car import CarSim
from sim.moving_episodes import write_scene
from sim.sim_node import SimNode
from spinning import spin_until

REPO = Path(__file__).resolve().parents[1]
SCENARIO = load_scenario(SCENARIO_DIR / "tb3_experiment.yaml")


DOMAIN_IDS = range(120, 140)


@pytest.fixture
def ros_context(ros_domain: int):
    """A private rclpy Context on this test's ROS domain (conftest's `ros_domain`: localhost only,
    also for subprocesses)."""
    context = Context()
    rclpy.init(context=context, domain_id=ros_domain)
    yield context
    rclpy.try_shutdown(context=context)


class Probe:
    """A use_sim_time node that records what the sim publishes."""

    def __init__(self, context: Context, stamped: bool = True) -> None:
        self.node = Node("probe", context=context, parameter_overrides=[Parameter("use_sim_time", value=True)])
        self.clock: list[Clock] = []
        self.odom: list[Odometry] = []
        self.truth: list[Odometry] = []
        self.obstacles: list[PolygonInstanceStamped] = []
        self.contacts: list[int] = []
        self.scans: list[LaserScan] = []
        n = self.node
        n.create_subscription(LaserScan, "scan", self.scans.append, qos_profile_sensor_data)
        n.create_subscription(Clock, "/clock", self.clock.append, 100)
        n.create_subscription(Odometry, "odom", self.odom.append, 100)
        n.create_subscription(Odometry, "ground_truth/odom", self.truth.append, 100)
        n.create_subscription(PolygonInstanceStamped, "obstacles", self.obstacles.append, 100)
        latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
        n.create_subscription(UInt32, "sim/contacts", lambda m: self.contacts.append(m.data), latched)
        self.cmd_type = TwistStamped if stamped else Twist
        self.cmd_pub = n.create_publisher(self.cmd_type, "cmd_vel", 10)

    def send(self, v_mps: float, omega_radps: float = 0.0) -> None:
        msg = self.cmd_type()
        twist = msg.twist if isinstance(msg, TwistStamped) else msg
        if isinstance(msg, TwistStamped):
            msg.header.stamp = self.node.get_clock().now().to_msg()
            msg.header.frame_id = "base_footprint"
        twist.linear.x, twist.angular.z = v_mps, omega_radps
        self.cmd_pub.publish(msg)

    def sim_time_s(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9


def stamp_s(msg: Odometry | PolygonInstanceStamped) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def drive_for(executor: SingleThreadedExecutor, probe: Probe, v_mps: float, until_sim_s: float, timeout_s: float) -> None:
    """Send v at 10 Hz of sim time (as a planner on use_sim_time would) until the sim clock says so."""
    last = [-1.0]

    def maybe_send() -> None:
        if probe.sim_time_s() - last[0] >= 0.1:
            last[0] = probe.sim_time_s()
            probe.send(v_mps)

    spin_until(executor, lambda: probe.sim_time_s() >= until_sim_s, timeout_s, "sim time", each=maybe_send)


def test_node_in_process_drives_publishes_and_counts_contacts(ros_context: Context) -> None:
    context = ros_context
    overrides = [Parameter("real_time_factor", value=4.0), Parameter("start_theta", value=math.pi / 2)]
    sim = SimNode(context=context, parameter_overrides=overrides)
    probe = Probe(context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(sim)
    executor.add_node(probe.node)
    try:
        spin_until(executor, lambda: probe.odom and probe.contacts and probe.sim_time_s() > 0, 10.0)
        sim0 = probe.sim_time_s()
        # North from (0.15, 0.15) at 0.1 m/s: free for 0.46 m, then obstacle 2 (id 2) at y = 0.65.
        drive_for(executor, probe, 0.1, until_sim_s=sim0 + 3.0, timeout_s=10.0)
        moved = probe.truth[-1].pose.pose.position
        assert moved.y - 0.15 == pytest.approx(0.3, abs=0.02) and moved.x == pytest.approx(0.15, abs=0.005)
        # Exact odometry (no errors configured) agrees with the ground truth to a few mm.
        assert probe.odom[-1].pose.pose.position.y == pytest.approx(moved.y, abs=0.005)
        assert probe.contacts[-1] == 0
        drive_for(executor, probe, 0.1, until_sim_s=sim0 + 6.0, timeout_s=10.0)
        spin_until(executor, lambda: probe.contacts[-1] == 1, 5.0)
        # No more commands: after the 0.5 s timeout the wheels stop.
        spin_until(executor, lambda: probe.sim_time_s() > sim0 + 7.0, 5.0)
        final = probe.truth[-1]
    finally:
        executor.shutdown()
        sim.destroy_node()
        probe.node.destroy_node()

    body_front_m = max(x for x, _ in SCENARIO.vehicle.footprint)
    assert final.pose.pose.position.y + body_front_m == pytest.approx(0.65, abs=0.005)  # stopped at the wall
    assert abs(final.twist.twist.linear.x) < 1e-3
    # Pushing on the wall spun the wheels, so the encoders ran ahead of the robot (slip).
    assert probe.odom[-1].pose.pose.position.y > final.pose.pose.position.y + 0.1
    check_streams(probe)


def test_node_scans_with_the_lds_02_and_can_leave_the_polygons_out(ros_context: Context) -> None:
    context = ros_context
    overrides = [Parameter("real_time_factor", value=4.0), Parameter("start_theta", value=math.pi / 2),
                 Parameter("lidar", value="LDS-02"), Parameter("publish_obstacles", value=False)]
    sim = SimNode(context=context, parameter_overrides=overrides)
    probe = Probe(context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(sim)
    executor.add_node(probe.node)
    try:
        spin_until(executor, lambda: len(probe.scans) >= 8 and probe.sim_time_s() > 2.0, 20.0, "8 scans")
    finally:
        executor.shutdown()
        sim.destroy_node()
        probe.node.destroy_node()
    assert probe.obstacles == [], "publish_obstacles false: the lidar is the only source"
    stamps = [stamp_s(m) for m in probe.scans]
    assert np.allclose(np.diff(stamps), 0.2, atol=1e-6), stamps  # 5 Hz of sim time
    scan = probe.scans[-1]
    assert scan.header.frame_id == "base_scan" and len(scan.ranges) == 360
    assert (scan.angle_min, scan.range_min, scan.range_max) == pytest.approx((0.0, 0.16, 8.0))
    assert scan.angle_increment == pytest.approx(2 * math.pi / 360)
    # Facing north from (0.15, 0.15): base_scan is at y = 0.118, obstacle 2's face at y = 0.65.
    assert scan.ranges[0] == pytest.approx(0.65 - 0.118, abs=0.05)
    valid = np.array([r for r in scan.ranges if math.isfinite(r)])
    assert np.all((valid >= scan.range_min) & (valid <= scan.range_max))  # float32 both


def check_streams(probe: Probe) -> None:
    clock_ns = [c.clock.sec * 10**9 + c.clock.nanosec for c in probe.clock]
    assert len(clock_ns) > 300
    assert all(b - a == 20_000_000 for a, b in zip(clock_ns, clock_ns[1:]))  # one tick = 1/odom_rate_hz
    odom_ns = {o.header.stamp.sec * 10**9 + o.header.stamp.nanosec for o in probe.odom}
    assert odom_ns <= set(clock_ns)  # odometry is stamped with a published sim time
    odom, truth = probe.odom[-1], probe.truth[-1]
    assert (odom.header.frame_id, odom.child_frame_id) == ("odom", "base_footprint")
    assert (truth.header.frame_id, truth.child_frame_id) == ("map", "base_footprint")
    # Quaternion of a pure yaw, heading north.
    q = truth.pose.pose.orientation
    assert 2 * math.atan2(q.z, q.w) == pytest.approx(math.pi / 2, abs=0.02)
    check_obstacles(probe.obstacles)


def check_obstacles(messages: list[PolygonInstanceStamped]) -> None:
    bursts: dict[float, list[PolygonInstanceStamped]] = {}
    for m in messages:
        bursts.setdefault(stamp_s(m), []).append(m)
    # The first burst goes out on the first tick, possibly while DDS is still matching the probe;
    # the probe may stop spinning in the middle of the last one.
    bursts.pop(min(bursts))
    bursts.pop(max(bursts))
    assert len(bursts) >= 4  # once per sim second over ~7 s
    n = len(SCENARIO.obstacles)
    assert all(len(b) == n for b in bursts.values()), {k: len(b) for k, b in bursts.items()}
    for stamp, burst in bursts.items():
        assert stamp == pytest.approx(round(stamp), abs=0.021)  # on (the first tick after) each whole second
        assert sorted(m.polygon.id for m in burst) == list(range(1, n + 1))
    for m in next(iter(bursts.values())):
        assert m.header.frame_id == "odom"
        expected = SCENARIO.obstacles[m.polygon.id - 1]
        got = np.array([(p.x, p.y) for p in m.polygon.polygon.points])
        assert got.shape == expected.shape and np.allclose(got, expected, atol=1e-6)  # float32 points


def test_node_as_a_subprocess_with_plain_twist_and_waffle_pi(ros_context: Context) -> None:
    context = ros_context
    env = dict(os.environ, AMENT_PREFIX_PATH=os.environ.get("AMENT_PREFIX_PATH", sys.prefix))
    args = ["-p", "cmd_vel_stamped:=false", "-p", "robot_model:=waffle_pi", "-p", "real_time_factor:=4.0",
            "-p", "start_x:=0.75", "-p", "start_y:=0.75"]
    proc = subprocess.Popen([sys.executable, "-m", "sim.sim_node", "--ros-args", *args], cwd=REPO, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    probe = Probe(context, stamped=False)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(probe.node)
    try:
        spin_until(executor, lambda: len(probe.truth) > 0, 20.0, "ground truth from the subprocess")
        start = probe.truth[-1].pose.pose.position
        assert (start.x, start.y) == pytest.approx((0.75, 0.75), abs=0.002)
        sim0 = probe.sim_time_s()
        drive_for(executor, probe, 0.1, until_sim_s=sim0 + 2.0, timeout_s=10.0)  # east, free for > 0.2 m
        # Judged by the truth's own stamps over the second second: where the probe stands in sim
        # time lags the subprocess by some tens of ms of wall time (discovery of the first commands,
        # messages waiting to be taken), a centimetre or more at 4x real time.
        first, last = (min(probe.truth, key=lambda m: abs(stamp_s(m) - t)) for t in (sim0 + 0.9, sim0 + 1.9))
    finally:
        executor.shutdown()
        probe.node.destroy_node()
        proc.send_signal(signal.SIGINT)
        try:
            output, _ = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()  # never leave it running on the test's ROS domain
            output, _ = proc.communicate()
            pytest.fail(f"the sim node did not stop within 10 s of SIGINT:\n{output}")
    assert stamp_s(last) - stamp_s(first) == pytest.approx(1.0, abs=0.05)
    assert last.pose.pose.position.x - first.pose.pose.position.x == pytest.approx(0.1, abs=0.005), output
    assert "waffle_pi" in output
    assert proc.returncode == 0, output


@pytest.mark.parametrize(
    ("name", "value", "message"),
    [("odom_rate_hz", 30.0, "must divide"), ("robot_model", "tank", "unknown vehicle preset"),
     ("lidar", "hokuyo", "LDS-01, LDS-02")],
)
def test_node_rejects_bad_parameters(ros_context: Context, name: str, value: object, message: str) -> None:
    context = ros_context
    with pytest.raises(ValueError, match=message):
        SimNode(context=context, parameter_overrides=[Parameter(name, value=value)])


def test_a_car_preset_drives_the_car_among_the_lots_moving_pedestrian(ros_context: Context, tmp_path: Path) -> None:
    scene = write_scene("parking", 0, tmp_path)
    node = SimNode(context=ros_context, parameter_overrides=[
        Parameter("robot_model", value="paper_car"), Parameter("scenario", value=str(scene))])
    try:
        assert isinstance(node.sim, CarSim) and node.sim.lidar is None
        assert len(node.sim.moving) == 1  # the pedestrian, a kinematic body
        start = node.sim.ground_truth().pose
        node.sim.command(1.0, 0.0)
        node.sim.step(40)  # 0.2 s at 200 Hz
        moved = node.sim.ground_truth().pose
        assert math.hypot(moved.x - start.x, moved.y - start.y) == pytest.approx(0.2, abs=1e-6)
    finally:
        node.destroy_node()
