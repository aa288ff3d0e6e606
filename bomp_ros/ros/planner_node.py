"""The `bomp_planner` node: goals in, open-loop cmd_vel out, replanning on drift and obstacle updates.

    ros2 run bomp_ros planner --ros-args --params-file config/burger.yaml

The node only adapts messages and parameters: `bomp_ros.decisions.supervisor.Supervisor` decides what to do
(`bomp_ros.execution.follower` drives the plan), `bomp_core` plans (in a child process, `bomp_ros.planning.planning_process`, fed by `bomp_ros.planning.worker`),
`bomp_ros.world.obstacles` and `bomp_ros.world.maps` keep the obstacles.

Topics (all relative, so namespaces and remapping work)
-------------------------------------------------------
subscribed
  goal_pose   geometry_msgs/msg/PoseStamped          reliable, volatile, depth 10 (rviz2 "2D Goal Pose").
                                                     A new goal preempts the current one.
  odom        nav_msgs/msg/Odometry                  sensor-data QoS (best effort, depth 5): the latest
                                                     pose matters; matches reliable and best-effort writers.
  obstacles   geometry_msgs/msg/PolygonInstanceStamped  reliable, volatile, depth 1000 (a burst of one
                                                     message per obstacle must not be cut short);
                                                     transient local with `obstacles_transient_local`.
                                                     Keyed by polygon.id; an empty polygon removes its id.
  map         nav_msgs/msg/OccupancyGrid             reliable, transient local, depth 1 (like map_server).
                                                     Convex pieces (bomp_core.geometry.gridmap, map_*
                                                     parameters), converted off the executor, replace the
                                                     previous map's; planning waits for a conversion.
                                                     header.frame_id must be frame_id (no tf2).
published
  cmd_vel     geometry_msgs/msg/TwistStamped (default; header.frame_id = base_frame_id) or
              geometry_msgs/msg/Twist with cmd_vel_stamped:=false; reliable, depth 10.
  plan        nav_msgs/msg/Path, reliable, transient local, depth 1. Pose stamps are the times the
              poses are due: a plan is published once its clock starts (from rest: at its first
              control tick); an empty path is published when a plan is dropped (goal failed/preempted).
  plan_markers  visualization_msgs/msg/MarkerArray, transient local, depth 1: obstacles, map polygons
              ("map_polygons"), path, footprints every 0.5 s along it, goal footprint, moving obstacles'
              velocities and predicted polygons at the footprints' times (rviz/bomp.rviz).
  bomp/status diagnostic_msgs/msg/DiagnosticArray, reliable, depth 10, at status_rate_hz and on every
              change. One DiagnosticStatus: name = node's fully qualified name, hardware_id = robot
              model, level OK / WARN (odometry missing or stale) / ERROR (state failed), message =
              state. Key/values (numbers as decimal strings, '' when not available):
                state                 idle | planning | executing | replanning (a new plan in flight,
                                      the robot driving on or at rest) | stopping (to plan from
                                      rest) | succeeded | failed
                phase                 what the state is made of: idle | planning | executing |
                                      replanning in motion | handing over (the new plan waits for
                                      its handover time) | stopping | replanning at rest |
                                      succeeded | failed (bomp_ros.decisions.transitions)
                reason                why the node is in that state (failure reason, ...)
                goal                  "(x, y, theta)" of the current goal in frame_id
                goal_count            goals received so far
                replan_count          planning requests for the current goal after the first one
                failures_in_row       consecutive planning failures (goal fails at max_replans)
                last_plan_time_s      wall-clock seconds the last planner call took
                last_plan_stamp_s     node-clock time the last plan was published
                last_plan_cause       goal | drift | obstacle | prediction | goal not reached | retry | optimise
                last_plan_status      success | partial | failed: bomp_core's status of the last
                                      planner result (success and partial plans are executed)
                last_replan_latency_s node-clock seconds from a replan's trigger to its plan driving
                plan_duration_s       t_f of the plan being executed
                plan_elapsed_s        time into that plan
                position_error_m, heading_error_rad   last odometry-vs-plan error
                odom_age_s            age of the latest odometry
                obstacle_count, rejected_obstacles, robot_model, frame_id
                map_piece_count       convex pieces of the map in force ('0' without a map)
                map_conversion_s      wall-clock seconds the last map conversion took
                planner_nlps          building (at start, between goals) | built | off (prebuild_nlps)
Obstacles from the map are "map piece k" in status reasons and log lines, those from `obstacles`
"obstacle id <polygon.id>". Behaviour: `bomp_ros.decisions.supervisor`; parameters: `bomp_ros.params.NodeConfig`.
Timing uses the node clock (`use_sim_time:=true` works). Frames: `frame_id` (no tf2; localisation: world.localization)."""

from __future__ import annotations

import queue

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PolygonInstanceStamped, PoseStamped, Twist, TwistStamped
from nav_msgs.msg import Odometry as OdometryMsg
from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
from nav_msgs.msg import Path
from rcl_interfaces.msg import SetParametersResult
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from visualization_msgs.msg import Marker, MarkerArray

from bomp_core.geometry.gridmap import OccupancyGrid
from bomp_ros.ros.conversions import (MAX_GOAL_TILT_RAD, MessageError, check_frame, declared_values,
                                      diagnostics_message, grid_from_message, path_message, planar_pose,
                                      polygon_points, to_ns, twist_message)
from bomp_ros.world.maps import MapLayer, MapResult
from bomp_ros.ros.markers import map_marker, plan_markers
from bomp_ros.world.obstacles import ObstacleStore, UpdateKind, obstacle_stamp_s
from bomp_ros.world.plan_check import renews
from bomp_ros.world.tracks import TrackingConfig
from bomp_ros.world.odometry import Odometry, odometry_sample
from bomp_ros.world.localization import FrameError, compose, transform_points
from bomp_ros.ros.localization_input import localization_frames
from bomp_ros.params import SPEC_BY_NAME, SPECS, ConfigError, NodeConfig, config_from_values, execution_config
from bomp_ros.planning.requests import PlanOutcome
from bomp_ros.status import ACTIVE, Severity, State
from bomp_ros.decisions.effects import Effects
from bomp_ros.decisions.supervisor import Supervisor
from bomp_ros.planning.planning_process import ProcessPlanner
from bomp_ros.planning.worker import ClockRate, PlanWorker, TimeLimitedPlanner, nlp_cache_directory, prebuild_report

NODE_NAME = "bomp_planner"
WARN_THROTTLE_S = 5.0
MAP_HOLD = "the map conversion"
STOP_ACK_TIMEOUT_S = 1.0  # for the final zero: the process may exit next, losing an undelivered sample
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


class PlannerNode(Node):
    def __init__(self, **node_kwargs) -> None:
        super().__init__(NODE_NAME, **node_kwargs)
        self._config = self._declare_parameters()
        self._store = ObstacleStore(_tracking(self._config))
        self._supervisor = Supervisor(execution_config(self._config))
        self._odom: Odometry | None = None
        self._plan_due = False  # a new plan (or none) to publish once its clock has started
        # Obstacle messages changed the store since the plan was last checked against it: a scan's
        # burst of polygons is checked once, on the next control tick, not once per message.
        self._obstacles_due = False
        self._deviated = False  # and a moving one among them left its prediction
        self._warned_child_frame = False
        self._outcomes: queue.SimpleQueue[PlanOutcome] = queue.SimpleQueue()
        # Planner results arrive on the worker thread; the guard condition hands them to the executor.
        self._outcome_ready = self.create_guard_condition(self._drain_outcomes)
        self._nlp_dir = nlp_cache_directory(self._config.nlp_cache_dir)
        self._planner = ProcessPlanner(self._nlp_dir, self._config.planner, self._config.plan_library)
        self._clock_rate = ClockRate()
        self._worker = PlanWorker(TimeLimitedPlanner(self._planner, lambda: self._config.planning_timeout_s,
                                                     self._clock_rate.rate),
                                  self._on_plan_done, self._supervisor.is_current, self._now_s)
        self._nlps = "building" if self._config.prebuild_nlps else "off"
        if self._config.prebuild_nlps:
            self._worker.prebuild(self._config.vehicle, self._config.beta, self._on_prebuilt,
                                  lambda: self._supervisor.state not in ACTIVE)
        self._map_results: queue.SimpleQueue[tuple[MapResult, Marker | None]] = queue.SimpleQueue()
        self._map_marker: Marker | None = None
        self._map_ready = self.create_guard_condition(self._drain_maps)
        self._map = MapLayer(self._on_map_converted)
        self._create_interfaces(self._config)
        self.add_on_set_parameters_callback(self._validate_parameters)
        self.add_post_set_parameters_callback(self._apply_parameters)
        cfg = self._config
        self.get_logger().info(
            f"ready: robot_model {cfg.robot_model} (v_max {cfg.vehicle.v_max_mps} m/s), frame '{cfg.frame_id}', "
            f"cmd_vel as {'TwistStamped' if cfg.cmd_vel_stamped else 'Twist'} at {cfg.control_rate_hz} Hz, "
            f"replan beyond {cfg.replan_position_tolerance_m} m / {cfg.replan_heading_tolerance_rad} rad")

    # ------------------------------------------------------------------ set-up
    def _declare_parameters(self) -> NodeConfig:
        return config_from_values(declared_values(self, SPECS))

    def _create_interfaces(self, cfg: NodeConfig) -> None:
        self._cmd_pub = self.create_publisher(TwistStamped if cfg.cmd_vel_stamped else Twist, "cmd_vel", 10)
        self._plan_pub = self.create_publisher(Path, "plan", LATCHED)
        self._marker_pub = self.create_publisher(MarkerArray, "plan_markers", LATCHED)
        self._status_pub = self.create_publisher(DiagnosticArray, "bomp/status", 10)
        obstacle_qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE, durability=(
            DurabilityPolicy.TRANSIENT_LOCAL if cfg.obstacles_transient_local else DurabilityPolicy.VOLATILE))
        self.create_subscription(PoseStamped, "goal_pose", self._on_goal, 10)
        self.create_subscription(OdometryMsg, "odom", self._on_odom, qos_profile_sensor_data)
        self.create_subscription(PolygonInstanceStamped, "obstacles", self._on_obstacle, obstacle_qos)
        self.create_subscription(OccupancyGridMsg, "map", self._on_map, LATCHED)
        self._frames = localization_frames(self, cfg)  # and the localisation pose's subscription, if any
        self.create_timer(cfg.control_period_s, self._on_control_tick)
        self.create_timer(1.0 / cfg.status_rate_hz, self._publish_status)

    # ------------------------------------------------------------------ callbacks
    def _on_goal(self, msg: PoseStamped) -> None:
        if self._obstacles_due:
            self._obstacles_changed()  # the goal is planned against every obstacle received so far
        try:
            to_plan = self._frames.into_plan(msg.header.frame_id, "goal_pose")
            pose = compose(to_plan, planar_pose(msg.pose, "goal_pose", MAX_GOAL_TILT_RAD))
        except (MessageError, FrameError) as exc:
            self.get_logger().warning(f"goal rejected: {exc}")
            self._apply(self._supervisor.reject_goal(self._now_s(), str(exc)))
            return
        self._apply(self._supervisor.new_goal(pose, self._now_s(), self._odom))

    def _on_odom(self, msg: OdometryMsg) -> None:
        try:
            pose = planar_pose(msg.pose.pose, "odom")
            pose = self._frames.odometry(msg.header.frame_id, to_ns(msg.header.stamp) * 1e-9, pose)
        except (MessageError, FrameError) as exc:
            self.get_logger().warning(f"odometry dropped: {exc}", throttle_duration_sec=WARN_THROTTLE_S)
            return
        if pose is None:
            return  # not localised yet: where the robot is in the planning frame is not known
        if msg.child_frame_id != self._config.base_frame_id and not self._warned_child_frame:
            self._warned_child_frame = True
            self.get_logger().warning(f"odometry child_frame_id '{msg.child_frame_id}' is not base_frame_id "
                                      f"'{self._config.base_frame_id}'; using the pose anyway")
        twist = msg.twist.twist
        now_s = self._now_s()
        self._odom = odometry_sample(pose, to_ns(msg.header.stamp) * 1e-9, now_s, self._config.odom_timeout_s,
                                     (twist.linear.x, twist.angular.z))
        self._apply(self._supervisor.odometry(now_s, self._odom))

    def _on_obstacle(self, msg: PolygonInstanceStamped) -> None:
        try:
            to_plan = self._frames.into_plan(msg.header.frame_id, "obstacles")
        except FrameError as exc:
            self.get_logger().warning(f"obstacle id {msg.polygon.id} dropped: {exc}",
                                      throttle_duration_sec=WARN_THROTTLE_S)
            return
        stamp_s, unstamped = obstacle_stamp_s(to_ns(msg.header.stamp) * 1e-9, self._now_s())
        if unstamped:
            self.get_logger().warning(f"obstacle id {msg.polygon.id} has a zero header stamp: dated by its arrival "
                                      "instead", throttle_duration_sec=WARN_THROTTLE_S)
        points = transform_points(to_plan, polygon_points(msg.polygon.polygon.points))
        update = self._store.update(msg.polygon.id, points, stamp_s)
        if update.warning:
            self.get_logger().warning(update.warning)
        due, deviated = renews(self._supervisor.obstacles, update, self._store.track(update.obstacle_id),
                               self._store.pieces(update.obstacle_id), stamp_s,
                               self._config.obstacle_deviation_tolerance_m)
        if update.kind in (UpdateKind.ADDED, UpdateKind.REMOVED):
            self.get_logger().info(f"obstacle id {update.obstacle_id} {update.kind.value}; {len(self._store)} held")
        self._obstacles_due, self._deviated = self._obstacles_due or due, self._deviated or deviated  # once per batch

    def _on_map(self, msg: OccupancyGridMsg) -> None:
        try:
            check_frame(msg.header.frame_id, self._config.frame_id, "map")
            grid = grid_from_message(msg)
        except (MessageError, ValueError) as exc:
            self.get_logger().warning(f"map rejected: {exc}", throttle_duration_sec=WARN_THROTTLE_S)
            return
        self._convert_map(grid, msg.header.frame_id)

    def _convert_map(self, grid: OccupancyGrid, frame_id: str) -> None:
        self._map.submit(grid, self._config.grid_conversion, frame_id)
        self._apply(self._supervisor.hold_planning(MAP_HOLD))

    def _on_map_converted(self, result: MapResult) -> None:
        """Map thread: build the map's marker here too (large maps make it slow), queue both and
        wake the executor."""
        self._map_results.put((result, map_marker(result.pieces, result.job.frame_id, self._now_ns())))
        self._map_ready.trigger()

    def _drain_maps(self) -> None:
        while not self._map_results.empty():
            result, marker = self._map_results.get()
            update = self._map.accept(result)
            if update is None:
                continue  # a newer map is being converted
            self._log(update.severity, update.text)
            if update.changed:
                self._map_marker = marker
                self._obstacles_changed()
            if not self._map.busy:
                self._apply(self._supervisor.release_planning(self._now_s(), self._odom))

    def _on_control_tick(self) -> None:
        now_s = self._now_s()
        self._clock_rate.sample(now_s)
        expired = self._store.expire(now_s, self._config.obstacle_timeout_s)
        if expired:
            self.get_logger().warning(f"obstacles {expired} not refreshed within obstacle_timeout_s "
                                      f"{self._config.obstacle_timeout_s}: dropped")
        if expired or self._obstacles_due:
            self._obstacles_changed()
        self._apply(self._supervisor.tick(now_s, self._odom))
        self._apply(self._supervisor.after_command(now_s, self._odom))

    def _on_prebuilt(self, seconds: float, error: str) -> None:
        """Worker thread: report the NLP prebuild (rclpy's logging is thread-safe)."""
        self._nlps = "off" if error else "built"  # reported with the next status
        self._log(*prebuild_report(seconds, error, self._planner, self._nlp_dir))

    def _on_plan_done(self, outcome: PlanOutcome) -> None:
        """Worker thread: queue the outcome and wake the executor."""
        self._outcomes.put(outcome)
        self._outcome_ready.trigger()

    def _drain_outcomes(self) -> None:
        while not self._outcomes.empty():
            self._apply(self._supervisor.plan_finished(self._outcomes.get(), self._now_s(), self._odom))

    # ------------------------------------------------------------------ parameters
    def _current_values(self) -> dict:
        return {name: self.get_parameter(name).value for name in SPEC_BY_NAME}

    def _validate_parameters(self, params: list) -> SetParametersResult:
        changed = {p.name: p.value for p in params if p.name in SPEC_BY_NAME}
        try:
            config_from_values(self._current_values() | changed)
        except ConfigError as exc:
            self.get_logger().warning(f"parameter change refused: {exc}")
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: list) -> None:
        if not any(p.name in SPEC_BY_NAME for p in params):
            return
        old, self._config = self._config, config_from_values(self._current_values())
        self._supervisor.configure(execution_config(self._config))
        self._store.tracking = _tracking(self._config)
        names = ", ".join(f"{p.name}={p.value!r}" for p in params if p.name in SPEC_BY_NAME)
        self.get_logger().info(f"parameters changed ({names}); they apply from the next plan")
        if self._map.grid is not None and old.grid_conversion != self._config.grid_conversion:
            self.get_logger().info("map conversion parameters changed: converting the map again")
            self._convert_map(self._map.grid, self._map.frame_id)

    # ------------------------------------------------------------------ outputs
    def _apply(self, fx: Effects) -> None:
        # The command first: held open loop until the next one, it would be held short if sent late.
        if fx.command is not None:
            self._publish_command(*fx.command)
        for severity, text in fx.logs:
            self._log(severity, text)
        if fx.request is not None:
            self._worker.submit(fx.request)
        self._plan_due |= fx.plan is not None or fx.clear_plan
        if self._plan_due and (self._supervisor.plan is None or self._supervisor.plan_clock is not None):
            self._publish_plan()
        if fx.status_changed:
            self._publish_status()
            if self._supervisor.state not in ACTIVE:
                self._worker.resume_prebuild()  # idle again: the NLP builds left go on

    def _log(self, severity: Severity, text: str) -> None:
        # One call site per severity: rclpy's logger refuses a severity change at the same line.
        if severity is Severity.ERROR:
            self.get_logger().error(text)
        elif severity is Severity.WARN:
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)

    def _publish_command(self, v: float, omega: float) -> None:
        cfg = self._config
        self._cmd_pub.publish(twist_message(v, omega, cfg.cmd_vel_stamped, self._now_ns(), cfg.base_frame_id))

    def _publish_plan(self) -> None:
        start_s, rate = self._supervisor.plan_clock or (self._now_s(), 1.0)
        self._plan_due = False
        self._plan_pub.publish(path_message(self._supervisor.plan, self._config.frame_id, int(start_s * 1e9), rate))
        self._publish_markers()

    def _publish_markers(self) -> None:
        goal, in_force = self._supervisor.goal, self._supervisor.obstacles
        moving = in_force.moving_at((self._supervisor.plan_clock or (self._now_s(), 1.0))[0])
        self._marker_pub.publish(plan_markers(self._store.items(), self._supervisor.plan,
                                              goal.pose if goal else None, self._config.vehicle,
                                              self._config.frame_id, self._now_ns(), self._map_marker, moving))

    def _publish_status(self) -> None:
        now_s = self._now_s()
        values = self._supervisor.status(now_s, self._odom)
        values |= {"obstacle_count": str(len(self._store)), "rejected_obstacles": str(self._store.rejected_count),
                   "robot_model": self._config.robot_model, "frame_id": self._config.frame_id,
                   "map_piece_count": str(len(self._map.pieces)), "map_conversion_s": self._map_conversion_s(),
                   "planner_nlps": self._nlps}
        self._status_pub.publish(diagnostics_message(self.get_fully_qualified_name(), self._level(now_s), values,
                                                     self._now_ns(), self._config.robot_model))

    def _level(self, now_s: float) -> bytes:
        if self._supervisor.state is State.FAILED:
            return DiagnosticStatus.ERROR
        if self._odom is None or now_s - self._odom.received_s > self._config.odom_timeout_s:
            return DiagnosticStatus.WARN
        return DiagnosticStatus.OK

    def _map_conversion_s(self) -> str:
        last = self._map.last
        return f"{last.conversion_s:.4f}" if last is not None else ""

    def _obstacles_changed(self) -> None:
        deviated, self._obstacles_due, self._deviated = self._deviated, False, False
        now_s = self._now_s()
        predicted = self._store.predicted(now_s)
        obstacles = tuple((p.obstacle_id, p.polygon) for p in predicted) + self._map.pieces
        velocities = tuple(p.velocity_mps for p in predicted) + ((0.0, 0.0),) * len(self._map.pieces)
        # Both versions only grow, so their sum changes whenever either set does.
        self._apply(self._supervisor.set_obstacles(obstacles, self._store.version + self._map.version, now_s,
                                                   self._odom, velocities, self._config.obstacle_prediction_horizon_s,
                                                   deviated))
        self._publish_markers()

    # ------------------------------------------------------------------ helpers
    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _now_s(self) -> float:
        return self._now_ns() * 1e-9

    def stop(self) -> None:
        """Zero velocity and no more planning; call before destroy_node (the context must be valid)."""
        self._worker.shutdown()  # first: the idle status below must not resume NLP builds
        self._planner.close()
        self._apply(self._supervisor.shutdown(self._now_s()))
        acked = self._cmd_pub.wait_for_all_acked(Duration(seconds=STOP_ACK_TIMEOUT_S))
        self._map.shutdown()
        self.get_logger().info("stopped: zero velocity sent" + ("" if acked else ", not acknowledged"))


def _tracking(cfg: NodeConfig) -> TrackingConfig:
    return TrackingConfig(cfg.obstacle_velocity_window_s, cfg.obstacle_max_speed_mps)
