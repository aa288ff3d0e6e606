"""End-to-end episodes: the real sim node (own process) and the real planner node, over DDS.

    result = run_episode(EpisodeConfig(domain_id=81, real_time_factor=4.0))

One episode = the pybullet sim node in a child process, and here one private rclpy Context on
`domain_id` with the `bomp_planner` node on `use_sim_time` and a `Recorder` node that sends the
goal and records what both publish. Discovery must stay on this machine: the caller sets
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST before calling (rmw reads it at init), and `run_episode`
refuses to run otherwise. Planner and recorder spin on executors of their own on background threads
(the planner plans in its planning process). With `EpisodeConfig.lidar_only` the sim publishes no
polygons and a `scan_obstacles` node joins them, so that the planner sees the lidar's obstacles only;
with `map_obstacles` the recorder publishes those scenario obstacles as the `map`.

The episode waits for discovery and for the planner to hold every obstacle of the scenario (it
learns them only from the sim's `obstacles` topic), sends the goal on `goal_pose`, waits until
bomp/status says succeeded or failed (bounded in sim time and in wall time), lets the robot
settle, and returns a ROS-free `sim.episode.EpisodeResult`. With `EpisodeConfig.bag_path` the
recorder also writes every topic of the episode into a ROS 2 bag there (`sim.recorder`).
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped, TwistStamped
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
from nav_msgs.msg import Odometry
from nav_msgs.msg import Path as PathMsg
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import UInt32

from bomp_core.geometry.gridmap import OccupancyGrid
from bomp_core.model.problem import Pose
from bomp_core.model.scenario import load_scenario
from bomp_ros.ros.conversions import grid_message, quaternion_from_yaw, status_values, to_ns, yaw_and_tilt
from bomp_ros.params import NodeConfig
from bomp_ros.perception.node import ScanObstaclesNode
from bomp_ros.ros.planner_node import PlannerNode
from bomp_ros.status import TERMINAL
from sim.episode import EpisodeConfig, EpisodeResult, PlanEvent, PlanPath, StatusChange
from sim.lidar_episodes import scenario_map
from sim.recorder import BagRecorder

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
POLL_S = 0.01
DISCOVERY_TIMEOUT_S = 180.0  # NLP builds at the planner's start included (a loaded 2-core machine)


class EpisodeError(RuntimeError):
    """The episode could not be run at all (discovery, environment); not a planner failure."""


def odometry_row(msg: Odometry) -> tuple[float, ...]:
    yaw, _ = yaw_and_tilt(msg.pose.pose.orientation)
    p, tw = msg.pose.pose.position, msg.twist.twist
    return (to_ns(msg.header.stamp) * 1e-9, p.x, p.y, yaw, tw.linear.x, tw.angular.z)


def path_rows(msg: PathMsg) -> np.ndarray:
    return np.array([(to_ns(p.header.stamp) * 1e-9, p.pose.position.x, p.pose.position.y,
                      yaw_and_tilt(p.pose.orientation)[0]) for p in msg.poses]).reshape(-1, 4)


class Recorder(Node):
    """Sends the goal and records everything the sim and the planner publish (sim-time stamps);
    with a bag path, into a ROS 2 bag too (what it subscribes anyway is handed to the bag)."""

    def __init__(self, context: Context, bag_path: Path | None = None) -> None:
        super().__init__("e2e_recorder", context=context,
                         parameter_overrides=[Parameter("use_sim_time", value=True)])
        self.truth: list[tuple[float, ...]] = []
        self.odom: list[tuple[float, ...]] = []
        self.commands: list[tuple[float, float, float]] = []
        self.plans: list[PlanPath] = []
        self.statuses: list[tuple[float, dict[str, str]]] = []
        self.contacts: list[int] = []
        self.bag = BagRecorder(self, bag_path) if bag_path is not None else None
        self._heard: set[str] = set()  # topics subscribed here, which the bag gets from here
        self._subscribe(Odometry, "ground_truth/odom", lambda m: self.truth.append(odometry_row(m)), 100)
        self._subscribe(Odometry, "odom", lambda m: self.odom.append(odometry_row(m)), 100)
        self._subscribe(TwistStamped, "cmd_vel", self._on_cmd, 100)
        self._subscribe(PathMsg, "plan", self._on_plan, LATCHED)
        self._subscribe(DiagnosticArray, "bomp/status", self._on_status, 100)
        self._subscribe(UInt32, "sim/contacts", lambda m: self.contacts.append(m.data), LATCHED)
        if self.bag is not None:
            self.bag.subscribe(skip=self._heard)
        self.goal_pub = self.create_publisher(PoseStamped, "goal_pose", 10)

    def _subscribe(self, msg_type: type, topic: str, handle: Callable[[object], None], qos: QoSProfile | int) -> None:
        bag = self.bag

        def handle_and_record(msg: object) -> None:
            handle(msg)
            bag.write(topic, msg)

        self.create_subscription(msg_type, topic, handle if bag is None else handle_and_record, qos)
        self._heard.add(topic)

    def _on_cmd(self, msg: TwistStamped) -> None:
        self.commands.append((to_ns(msg.header.stamp) * 1e-9, msg.twist.linear.x, msg.twist.angular.z))

    def _on_plan(self, msg: PathMsg) -> None:
        if msg.poses:  # an empty path only withdraws the previous plan
            self.plans.append(PlanPath(path_rows(msg)))

    def _on_status(self, msg: DiagnosticArray) -> None:
        self.statuses.append((to_ns(msg.header.stamp) * 1e-9, status_values(msg)))

    def status(self) -> dict[str, str]:
        return self.statuses[-1][1] if self.statuses else {}

    def sim_time_s(self) -> float:
        return self.truth[-1][0] if self.truth else 0.0

    def publish_map(self, grid: OccupancyGrid) -> None:
        """The episode's map, latched as map_server publishes it."""
        self._map_pub = self.create_publisher(OccupancyGridMsg, "map", LATCHED)
        self._map_pub.publish(grid_message(grid, "odom", 0))

    def send_goal(self, goal: Pose) -> float:
        msg = PoseStamped()
        msg.header.frame_id = "odom"
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.pose.position.x, msg.pose.position.y = float(goal.x), float(goal.y)
        msg.pose.orientation = quaternion_from_yaw(goal.theta)
        self.goal_pub.publish(msg)
        return to_ns(msg.header.stamp) * 1e-9


def sim_parameters(config: EpisodeConfig) -> list[Parameter]:
    e = config.odometry_errors
    values = {"scenario": str(config.scenario_path), "robot_model": config.robot_model,
              "real_time_factor": float(config.real_time_factor),
              "odom_wheel_radius_error_m": float(e.wheel_radius_error_m),
              "odom_wheel_separation_error_m": float(e.wheel_separation_error_m),
              "odom_encoder_noise_std_rad": float(e.encoder_noise_std_rad),
              "odom_heading_random_walk_rad_per_sqrt_m": float(e.heading_random_walk_rad_per_sqrt_m),
              "odom_seed": int(e.seed), "publish_obstacles": not config.lidar_only,
              "lidar": "LDS-01" if config.lidar_only else "none", "lidar_seed": int(config.lidar_seed)}
    return [Parameter(k, value=v) for k, v in values.items()]


EPISODE_PLANNING_TIMEOUT_S = 30.0


def planner_parameters(config: EpisodeConfig) -> list[Parameter]:
    """The planner's parameters for an episode. Its clock is the sim's, so the odometry staleness
    limit (a wall-time figure for a real robot's driver, NodeConfig.odom_timeout_s) is scaled by
    the real-time factor: at 2× a 0.25 s wall-clock hiccup of a loaded 2-core machine would
    otherwise count as 0.5 s of lost odometry and stop the robot."""
    timeout = NodeConfig.odom_timeout_s * max(1.0, config.real_time_factor)
    # Cold plans (NLP builds) take 7-10 s of wall time next to the sim on 2 cores, at the node's
    # 10 s default budget; episodes give them room (a test that wants a budget sets its own).
    values = ({"use_sim_time": True, "robot_model": config.robot_model, "odom_timeout_s": timeout,
               "planning_timeout_s": EPISODE_PLANNING_TIMEOUT_S} | dict(config.planner_parameters))
    return [Parameter(k, value=v) for k, v in values.items()]


class _Spinner:
    """Each node spun by a SingleThreadedExecutor of its own on a background thread (so that a
    planner callback and the recorder never queue behind each other); keeps the exception that
    ended one, if any. `stop` returns once no callback runs any more: Jazzy's
    MultiThreadedExecutor.shutdown does not wait for the callbacks its pool still has queued, and
    those that ran after destroy_node raised "cannot use Destroyable" at the demo's exit."""

    SPIN_TIMEOUT_S = 0.05  # how long stop() may wait for a thread's idle spin to end
    JOIN_TIMEOUT_S = 10.0  # a callback that hangs longer is left behind

    def __init__(self, nodes: tuple[Node, ...], context: Context) -> None:
        self.error: BaseException | None = None
        self._stopping = threading.Event()
        self._executors = [SingleThreadedExecutor(context=context) for _ in nodes]
        self._threads = []
        for node, executor in zip(nodes, self._executors):
            executor.add_node(node)
            thread = threading.Thread(target=self._run, args=(executor,), name=f"spin_{node.get_name()}", daemon=True)
            thread.start()
            self._threads.append(thread)

    def _run(self, executor: SingleThreadedExecutor) -> None:
        try:
            while not self._stopping.is_set():
                executor.spin_once(timeout_sec=self.SPIN_TIMEOUT_S)
        except BaseException as exc:  # noqa: BLE001 - re-raised on the main thread by check()
            self.error = self.error or exc

    def check(self) -> None:
        if self.error is not None:
            raise EpisodeError(f"a node callback raised: {self.error!r}") from self.error

    def stop(self) -> None:
        self._stopping.set()
        for thread in self._threads:
            thread.join(timeout=self.JOIN_TIMEOUT_S)
        for executor in self._executors:
            executor.shutdown()


@dataclass(frozen=True)
class _Limits:
    """Deadlines of one wait: wall clock (monotonic) and sim time."""

    wall_deadline: float
    sim_deadline_s: float = math.inf


def _wait(recorder: Recorder, spinner: _Spinner, done: Callable[[], bool], limits: _Limits) -> str:
    """Poll until done(); returns "" or the name of the limit that ran out."""
    while not done():
        spinner.check()
        if time.monotonic() > limits.wall_deadline:
            return "wall-time limit"
        if recorder.sim_time_s() > limits.sim_deadline_s:
            return "sim-time limit"
        time.sleep(POLL_S)
    return ""


def _require_localhost() -> None:
    if os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE") != "LOCALHOST":
        # The episode would otherwise talk to every ROS machine on the network on its domain.
        raise EpisodeError("set ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST before run_episode")


def run_episode(config: EpisodeConfig) -> EpisodeResult:
    _require_localhost()
    context = Context()
    rclpy.init(context=context, domain_id=config.domain_id)
    try:
        return _run_in_context(context, config)
    finally:
        rclpy.try_shutdown(context=context)


def _run_in_context(context: Context, config: EpisodeConfig) -> EpisodeResult:
    sim = _start_sim_process(config)
    try:
        planner = PlannerNode(context=context, parameter_overrides=planner_parameters(config))
        recorder = Recorder(context, config.bag_path)
        perception = (ScanObstaclesNode(context=context, parameter_overrides=[Parameter("use_sim_time", value=True)])
                      if config.lidar_only else None)
        nodes = (planner, recorder) + ((perception,) if perception else ())
        spinner = _Spinner(nodes, context)
        try:
            return _drive(config, recorder, spinner, perception)
        finally:
            planner.stop()
            spinner.stop()
            if recorder.bag is not None:
                recorder.bag.close()  # after the executor, so the planner's final zero command is in it
            for node in nodes:
                node.destroy_node()
    finally:
        _stop_process(sim)


def _start_sim_process(config: EpisodeConfig) -> subprocess.Popen:
    """The sim node in a process of its own, as on a real system: pybullet holds the GIL while it
    steps, and sharing one interpreter with the planner slowed planning several-fold."""
    args = [sys.executable, "-m", "sim.sim_node", "--ros-args"]
    for p in sim_parameters(config):
        args += ["-p", f"{p.name}:={_ros_arg(p.value)}"]
    env = dict(os.environ, ROS_DOMAIN_ID=str(config.domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    return subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL)  # its log lines go to our stderr


def _ros_arg(value: object) -> str:
    """A parameter value as `ros2 run ... -p` parses it (floats keep their decimal point)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ("nan" if math.isnan(value) else repr(value))
    return str(value)


def _stop_process(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _drive(config: EpisodeConfig, recorder: Recorder, spinner: _Spinner,
           perception: ScanObstaclesNode | None) -> EpisodeResult:
    problem = load_scenario(config.scenario_path)
    goal = config.goal or problem.goal.pose
    wall0 = time.monotonic()
    if config.map_obstacles is not None:
        recorder.publish_map(scenario_map(problem, config.map_obstacles))
    _wait_ready(recorder, spinner, _obstacles_ready(len(problem.obstacles), perception, config.map_obstacles), wall0)
    goal_sent_s = recorder.send_goal(goal)
    wall_deadline = wall0 + config.wall_time_limit_s
    timed_out = _wait(recorder, spinner, lambda: _terminal(recorder),
                      _Limits(wall_deadline, goal_sent_s + config.sim_time_limit_s))
    finished_s = _terminal_stamp(recorder) if not timed_out else recorder.sim_time_s()
    # The settling time may exceed the wall limit a little: a result without it would be useless.
    _wait(recorder, spinner, lambda: recorder.sim_time_s() >= finished_s + config.settle_s,
          _Limits(time.monotonic() + max(10.0, 4 * config.settle_s)))
    return _result(config, problem.start.pose, goal, recorder, goal_sent_s, finished_s, timed_out,
                   time.monotonic() - wall0, problem.obstacles)


def _obstacles_ready(n_obstacles: int, perception: ScanObstaclesNode | None,
                     map_obstacles: tuple[int, ...] | None) -> Callable[[dict[str, str]], bool]:
    """Whether the planner holds the obstacles: all the scenario's, or those scan_obstacles tracks
    after a few scans (and the map's pieces when there is a map)."""
    def ready(status: dict[str, str]) -> bool:
        if map_obstacles is not None and status.get("map_piece_count", "0") == "0":
            return False
        if perception is None:
            return status.get("obstacle_count") == str(n_obstacles)
        return (perception.processed_scans >= 5
                and status.get("obstacle_count") == str(len(perception.pipeline.tracker.tracks)))
    return ready


def _wait_ready(recorder: Recorder, spinner: _Spinner, obstacles_ready: Callable[[dict[str, str]], bool],
                wall0: float) -> None:
    """Discovery done, the planner holds the obstacles and has built its NLPs, and the sim's
    odometry flows: a user who starts the nodes and then sends a goal."""
    def ready() -> bool:
        status = recorder.status()
        return (recorder.goal_pub.get_subscription_count() > 0 and len(recorder.truth) > 0
                and obstacles_ready(status) and status.get("planner_nlps") in ("built", "off"))

    if _wait(recorder, spinner, ready, _Limits(wall0 + DISCOVERY_TIMEOUT_S)):
        raise EpisodeError(f"not ready after {DISCOVERY_TIMEOUT_S} s: goal subscribers "
                           f"{recorder.goal_pub.get_subscription_count()}, ground truth samples "
                           f"{len(recorder.truth)}, planner status {recorder.status()}")


def _terminal(recorder: Recorder) -> bool:
    status = recorder.status()
    return status.get("goal_count") == "1" and status.get("state") in TERMINAL


def _terminal_stamp(recorder: Recorder) -> float:
    """Stamp of the first status that reported the end (later ones repeat it at status_rate_hz)."""
    return next(t for t, s in recorder.statuses if s.get("goal_count") == "1" and s.get("state") in TERMINAL)


def _result(config: EpisodeConfig, start: Pose, goal: Pose, recorder: Recorder, goal_sent_s: float,
            finished_s: float, timed_out: str, wall_s: float, obstacles: tuple[np.ndarray, ...]) -> EpisodeResult:
    statuses = list(recorder.statuses)
    last = statuses[-1][1]
    return EpisodeResult(
        config=config, start=start, goal=goal, final_state=last.get("state", ""), reason=last.get("reason", ""),
        timed_out=timed_out, goal_sent_s=goal_sent_s, finished_s=finished_s, wall_s=wall_s,
        contacts=recorder.contacts[-1] if recorder.contacts else 0,
        replan_count=int(last.get("replan_count") or 0),
        plan_events=_plan_events(statuses), plans=tuple(recorder.plans), status_changes=_changes(statuses),
        truth=np.array(recorder.truth), odom=np.array(recorder.odom),
        commands=np.array(recorder.commands).reshape(-1, 3), obstacles=tuple(obstacles),
    )


def _plan_events(statuses: list[tuple[float, dict[str, str]]]) -> tuple[PlanEvent, ...]:
    events: dict[str, PlanEvent] = {}
    for _, s in statuses:
        stamp = s.get("last_plan_stamp_s", "")
        if stamp and stamp not in events:
            events[stamp] = PlanEvent(float(stamp), s.get("last_plan_cause", ""), float(s["last_plan_time_s"]))
    return tuple(events.values())


def _changes(statuses: list[tuple[float, dict[str, str]]]) -> tuple[StatusChange, ...]:
    changes: list[StatusChange] = []
    for stamp, s in statuses:
        state, replans, phase = s.get("state", ""), int(s.get("replan_count") or 0), s.get("phase", "")
        if not changes or (changes[-1].state, changes[-1].replan_count, changes[-1].phase) != (state, replans, phase):
            changes.append(StatusChange(stamp, state, s.get("reason", ""), replans,
                                        _number(s, "position_error_m"), _number(s, "heading_error_rad"), phase))
    return tuple(changes)


def _number(status: dict[str, str], key: str) -> float:
    """A numeric status value; the node sends '' for 'not available'."""
    text = status.get(key, "")
    return float(text) if text else math.nan
