"""The node's ROS-free parts: obstacle store, odometry stamps, and the execution state machine.

No DDS here: the supervisor is driven with hand-made trajectories and planner outcomes."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import shapely

from bomp_core.planner import PlanResult, PlanStatus
from bomp_core.model.problem import Pose
from bomp_core.ocp.rollout import Motion, rollout
from bomp_core.search.drive import DriveConfig, drive
from bomp_core.search.pieces import Piece
from bomp_core.model.vehicles import BURGER
from bomp_ros.execution import spinup
from bomp_ros.execution.follower import REST_HANDOVER_WAIT_S, Follower
from bomp_ros.execution.handover import ANSWER_RESERVE_S, DEFAULT_GUIDED_LEAD_S, DEFAULT_SCRATCH_LEAD_S, STOP_MARGIN_S, LatencyEstimate, Pace
from bomp_ros.world.odometry import Odometry, odometry_sample
from bomp_ros.params import ExecutionConfig
from bomp_ros.planning.requests import FIRST_ODOMETRY_WAIT_S, PlanOutcome
from bomp_ros.status import State
from bomp_ros.decisions.supervisor import Supervisor
from bomp_ros.world.obstacles import ObstacleStore, UpdateKind, obstacle_stamp_s
from plans import accepted, at_rest, drifted, executing, in_motion_plan, line, outcome_for, quick_outcome
from sim.kinematics import spin_up_step

SQUARE = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]


# ---------------------------------------------------------------- obstacle store
def test_store_adds_refreshes_updates_removes_and_expires():
    store = ObstacleStore()
    assert store.update(1, SQUARE, 0.0).kind is UpdateKind.ADDED
    assert store.update(1, SQUARE[::-1], 1.0).kind is UpdateKind.REFRESHED  # same polygon, other order
    version = store.version
    assert store.update(1, [(0.0, 0.0), (2.0, 0.0), (2.0, 1.0)], 1.0).kind is UpdateKind.UPDATED
    assert store.version == version + 1
    store.update(2, SQUARE, 1.0)
    assert store.expire(2.5, 1.0) == [1, 2] and len(store) == 0
    store.update(3, SQUARE, 3.0)
    assert store.expire(100.0, 0.0) == []  # timeout 0 keeps obstacles
    assert store.update(3, [], 3.0).kind is UpdateKind.REMOVED and len(store) == 0
    assert store.update(3, [], 3.0).kind is UpdateKind.UNKNOWN_REMOVAL


@pytest.mark.parametrize("points", [
    [(0.0, 0.0), (math.nan, 0.0), (1.0, 1.0)],
    [(0.0, 0.0), (1.0, 1.0)],
    [(0.0, 0.0), (1.0, 1.0), (1.0, 0.0), (0.0, 1.0)],
    [(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)],
])
def test_malformed_polygons_are_rejected_and_the_old_one_kept(points):
    store = ObstacleStore()
    store.update(7, SQUARE, 0.0)
    update = store.update(7, points, 1.0)
    assert update.kind is UpdateKind.REJECTED and "obstacle id 7" in update.warning
    assert len(store) == 1 and shapely.Polygon(store.items()[0][1]).equals(shapely.Polygon(SQUARE))


def test_non_convex_polygon_becomes_convex_pieces_with_a_note():
    import shapely

    store = ObstacleStore()
    ell = [(0.0, 0.0), (2.0, 0.0), (2.0, 2.0), (1.0, 2.0), (1.0, 1.0), (0.0, 1.0)]
    update = store.update(1, ell, 0.0)
    assert update.kind is UpdateKind.ADDED and "convex pieces" in update.warning
    items = store.items()
    assert len(items) >= 2 and all(obstacle_id == 1 for obstacle_id, _ in items)
    union = shapely.union_all([shapely.Polygon(p) for _, p in items])
    assert union.symmetric_difference(shapely.Polygon(ell)).area < 1e-9  # exactly the L, not its hull
    assert store.update(1, list(reversed(ell)), 1.0).kind is UpdateKind.REFRESHED


def test_obstacles_are_dated_by_their_header_stamp_and_expire_from_it():
    assert obstacle_stamp_s(9.5, 10.0) == (9.5, False)
    assert obstacle_stamp_s(0.0, 10.0) == (10.0, True)  # unset: the arrival time stands in
    store = ObstacleStore()
    store.update(1, SQUARE, 9.0)  # seen at 9 s, arrived later
    assert store.expire(10.5, 1.0) == [1]  # 1.5 s after it was seen, though 0.5 s after it arrived


# ---------------------------------------------------------------- odometry
def test_odometry_stamp_falls_back_to_arrival_time():
    assert odometry_sample(Pose(0, 0, 0), 9.95, 10.0, 0.5).stamp_s == 9.95
    assert odometry_sample(Pose(0, 0, 0), 0.0, 10.0, 0.5).stamp_s == 10.0
    assert odometry_sample(Pose(0, 0, 0), 3.0, 10.0, 0.5).stamp_s == 10.0  # unsynchronised clock


# ---------------------------------------------------------------- supervisor
def test_commands_drive_the_plans_integral_over_each_period_and_stop_after_it():
    traj = line(lambda t: 0.1 + 0.0 * t)
    sup, now = executing(traj)
    fx = sup.tick(now, at_rest(0.0, now))
    # Held for the period from rest, the first command drives what the plan drives over it,
    # the wheels spinning up to it at their limit.
    half, accel = 0.5 * BURGER.wheel_separation_m, BURGER.wheel_radius_m * BURGER.wheel_accel_max_radps2
    driven, _ = spinup.held(np.zeros(2), spinup.rims(np.array(fx.command), half), 0.05, accel)
    planned = float(traj.at(np.array([0.05]))[0][0, 0] - traj.states[0, 0])  # the distance
    assert spinup.unicycle(driven, half) == pytest.approx((planned, 0.0), abs=1e-9)
    assert fx.command[0] > float(traj.at(np.array([0.025]))[1][0, 0])  # more than the plan's mean: the spin-up
    for k in range(1, 21):  # on the plan, every period for a second: at its steady speed
        t = now + 0.05 * k
        fx = sup.tick(t, Odometry(Pose(float(traj.at(np.array([t - now]))[0][0, 0]), 0.0, 0.0), t, t))
    assert fx.command == pytest.approx((0.1, 0.0))
    fx = sup.tick(now + 2.5, Odometry(Pose(float(traj.states[0, -1]), 0.0, 0.0), now + 2.45, now + 2.5))
    assert fx.command == (0.0, 0.0) and sup.state is State.SUCCEEDED


def test_commands_are_clamped_and_direction_changes_stop_once():
    sup, now = executing(line(lambda t: np.where(t < 1.0, 0.2, -0.2)))
    slower = BURGER.with_limits(v_max_mps=0.15)
    sup.configure(ExecutionConfig(vehicle=slower))  # new limits clamp at once
    commands = [sup.tick(now + k * 0.05, Odometry(Pose(0, 0, 0), -1.0, now + k * 0.05)).command[0]
                for k in range(40)]
    assert max(commands) == slower.v_max_mps and min(commands) == -slower.v_max_mps
    flip = next(i for i, v in enumerate(commands) if v <= 0.0)
    assert commands[flip] == 0.0 and commands[flip + 1] < 0.0


def _held_commands_end_pose(plan: Motion, tick_times: np.ndarray, pace: Pace = Pace(),
                            speed_scale: float = 1.0) -> np.ndarray:
    """Where a burger comes to rest that holds each of the Follower's commands (sent at node times
    tick_times) until the next one, its wheels spinning up to each at their acceleration limit
    (`sim.kinematics.spin_up_step`), driving speed_scale × the speed they make."""
    follower, pose, rims = Follower(plan, start_s=0.0, pace=pace), np.zeros(3), np.zeros(2)
    half = 0.5 * BURGER.wheel_separation_m
    for t, t_next in zip(tick_times[:-1], tick_times[1:]):
        if follower.plan_time(t) >= plan.t_final_s:
            break
        command = np.array(follower.command(follower.plan_time(t), ExecutionConfig(vehicle=BURGER)))
        pose, rims, _ = spin_up_step(pose, rims, spinup.rims(command, half), t_next - t, BURGER, speed_scale)
    pose, _, _ = spin_up_step(pose, rims, np.zeros(2), 0.5, BURGER, speed_scale)  # the node sends zero
    return pose


def test_a_control_tick_that_comes_late_is_made_up_by_the_next_command():
    """A tick 30 ms late in the ramp-down of a 2 rad/s turn holds the previous command 30 ms too
    long; the next command makes up the difference, so the robot turns what the plan turns.
    (Commands that make up for late ticks but not for the wheels' spin-up end 11 mrad and 2.1 mm
    off here; the plan's value at each period's middle, 9 mrad and 1.8 mm off without the
    spin-up.)"""
    t = np.arange(0.0, 2.0001, 0.05)
    omega = np.interp(t, [0.0, 0.2, 0.6, 0.8, 2.0], [0.0, 2.0, 2.0, 0.0, 0.0])
    v = np.interp(t, [0.0, 0.8, 1.0, 1.8, 2.0], [0.0, 0.0, 0.2, 0.2, 0.0])
    plan = rollout(BURGER, t, np.zeros(3), np.vstack([v, omega]))
    ticks = np.arange(0.0, 2.5, 0.05)
    ticks[14] += 0.03  # the tick at 0.7 s
    end = _held_commands_end_pose(plan, ticks)
    assert abs(end[2] - plan.states[2, -1]) < 1e-4
    assert math.hypot(*(end[:2] - plan.states[:2, -1])) < 1e-4


def test_a_path_at_the_wheels_limit_is_driven_with_the_spin_ups_own_lag():
    """A path that spins the wheels up at their limit, where no command can make up for the
    spin-up: its commands leave the lag alone, which the spin-up gives back at the next change.
    (Made up for where it can be, the same path ends 28 mm and 65 mrad off.)"""
    plan = drive(BURGER, np.zeros(3), [Piece(0.0, 0.0, 1.2), Piece(0.0, 0.4), Piece(0.0, 0.0, -1.0), Piece(2.0, 0.3)],
                 config=DriveConfig(accel_fraction=0.999))
    end = _held_commands_end_pose(plan, np.arange(0.0, plan.t_final_s + 1.0, 0.05))
    assert math.hypot(*(end[:2] - plan.states[:2, -1])) < 0.006 and abs(end[2] - plan.states[2, -1]) < 0.015


def test_a_short_turns_last_command_counts_the_spin_down_after_it():
    """A 0.07 rad turn in place lasts 0.11 s, so its second command is its last, and the wheels
    spin down from it after the node sends zero: that command's integral includes the spin-down
    (`spinup.command_then_stop_for`), and the robot stops where the plan ends. (Held as if
    another command followed, it ended 8 mrad short of the turn.)"""
    plan = drive(BURGER, np.zeros(3), [Piece(0.0, 0.0, 0.07)])
    assert 0.05 < plan.t_final_s < 0.15
    end = _held_commands_end_pose(plan, np.arange(0.0, 1.0, 0.05))
    assert abs(end[2] - plan.states[2, -1]) < 1e-4 and math.hypot(*end[:2]) < 1e-9


def test_a_robot_that_drives_8_percent_slow_but_turns_as_commanded_drives_the_planned_path_at_its_pace():
    """Its plan's clock at 0.92 and its turn commands × 0.92 (`Pace`): the robot's arc is the
    plan's. On the plan's own clock it turns as fast on an arc 8 % shorter: 3.1 cm off at the end."""
    t = np.arange(0.0, 3.0001, 0.05)
    ramp = np.interp(t, [0.0, 0.3, 2.7, 3.0], [0.0, 1.0, 1.0, 0.0])
    plan = rollout(BURGER, t, np.zeros(3), np.vstack([0.2 * ramp, 1.0 * ramp]))
    ticks = np.arange(0.0, 4.0, 0.05)
    paced = _held_commands_end_pose(plan, ticks, Pace.for_ratios((0.92, 1.0), is_car=False), speed_scale=0.92)
    assert math.hypot(*(paced[:2] - plan.states[:2, -1])) < 1e-3 and abs(paced[2] - plan.states[2, -1]) < 1e-3
    unpaced = _held_commands_end_pose(plan, ticks, speed_scale=0.92)
    assert math.hypot(*(unpaced[:2] - plan.states[:2, -1])) > 0.02
    assert Pace.for_ratios((0.92, 1.0), is_car=False).residual((0.92, 1.0)) == (1.0, 1.0)


def test_a_car_is_commanded_its_speed_and_the_yaw_rate_of_its_planned_steering():
    """A car-like base turns cmd_vel's yaw rate back into a steering angle; held per period, the
    commands drive the planned arc (the steering is geometry: no spin-up, nothing owed)."""
    from bomp_core.model.vehicles import PAPER_CAR
    t = np.arange(0.0, 5.0001, 0.05)
    v = np.interp(t, [0.0, 1.0, 4.0, 5.0], [0.0, 2.0, 2.0, 0.0])
    plan = rollout(PAPER_CAR, t, np.zeros(3), np.vstack([v, np.full_like(t, 0.3)]))
    follower, pose = Follower(plan, start_s=0.0), np.zeros(3)
    cfg = ExecutionConfig(vehicle=PAPER_CAR)
    for k in range(100):
        speed, yaw_rate = follower.command(0.05 * k, cfg)
        if speed != 0.0:
            assert math.atan(yaw_rate * PAPER_CAR.wheelbase_m / speed) == pytest.approx(0.3)
        for _ in range(10):
            pose = pose + 0.005 * np.array([speed * math.cos(pose[2]), speed * math.sin(pose[2]), yaw_rate])
    assert math.hypot(*(pose[:2] - plan.states[:2, -1])) < 0.01 and abs(pose[2] - plan.states[2, -1]) < 1e-3


def test_drift_near_the_end_of_the_plan_is_judged_where_the_robot_comes_to_rest():
    """Too near the end for a handover in motion, drift does not replan: the plan is driven to its
    end, and the next plan starts from where odometry shows the robot at rest (a plan starting at
    a predicted rest pose would start off a robot still settling)."""
    traj = line(lambda t: 0.1 + 0.0 * t)
    sup, now = executing(traj)
    sup.tick(now, at_rest(0.0, now))
    t = now + 1.8  # 0.2 s of the 2 s plan left: too little for a handover in motion
    planned, _ = traj.at(np.array([1.8, 2.0]))
    drifted = Odometry(Pose(float(planned[0, 0]), 0.07, 0.0), t, t, 0.1, 0.0)
    fx = sup.tick(t, drifted)
    assert sup.state is State.EXECUTING and fx.request is None and fx.command[0] > 0.0
    assert "judged where the robot comes to rest" in fx.logs[0][1]
    assert sup.tick(t + 0.05, drifted).logs == []  # said once
    end = now + traj.t_final_s + 0.05
    coasting = Odometry(Pose(float(planned[0, 1]) - 0.005, 0.07, 0.0), end, end, 0.05, 0.0)
    fx = sup.tick(end, coasting)
    assert fx.command == (0.0, 0.0) and fx.request is None and sup.state is State.EXECUTING
    rest = Odometry(Pose(float(planned[0, 1]), 0.07, 0.0), end + 0.1, end + 0.1)
    fx = sup.tick(end + 0.1, rest)
    assert fx.request is not None and fx.request.cause == "goal not reached" and sup.state is State.REPLANNING
    start = fx.request.problem.start
    assert start.pose == rest.pose and start.v_mps == 0.0 and sup.replan_count == 1


def test_a_pushed_robot_is_predicted_from_the_odometrys_time_not_the_closest_pose():
    """Drift in motion: the robot pushed 6 cm sideways and 1 cm ahead drives the plan's commands
    from now on, from where it is. The closest pose of the plan (1 cm ahead, 0.1 s later) is not
    where its commands stand: the handover start is odometry's pose moved on by the commands from
    odometry's time (with the closest pose's time it would be 1 cm short)."""
    traj = line(lambda t: 0.1 + 0.0 * t)
    sup, now = executing(traj)
    sup.tick(now, at_rest(0.0, now))
    t = now + 0.5
    planned, _ = traj.at(np.array([0.5]))
    pushed = Odometry(Pose(float(planned[0, 0]) + 0.01, 0.06, 0.0), t, t, 0.1, 0.0)
    fx = sup.tick(t, pushed)
    assert fx.request is not None and fx.request.cause == "drift" and sup.state is State.REPLANNING
    t_h = sup._handover.plan_time_s
    ahead, _ = traj.at(np.array([0.5, t_h]))
    start = fx.request.problem.start.pose
    assert start.x == pytest.approx(pushed.pose.x + float(ahead[0, 1] - ahead[0, 0]), abs=1e-3)
    assert start.y == pytest.approx(0.06, abs=1e-6)


def add_post(sup: Supervisor, now: float, x: float, half_width: float, y_span: tuple[float, float]) -> None:
    """A post (obstacle id 9) across x ± half_width, y_span."""
    (lo, hi), a, b = y_span, x - half_width, x + half_width
    sup.set_obstacles(((9, np.array([(a, lo), (b, lo), (b, hi), (a, hi)])),), 1, now, at_rest(0.0, now))


def test_drift_near_the_end_stops_when_the_rest_driven_from_there_meets_an_obstacle():
    """Near the end, drift is judged at rest only if the rest of the plan, driven from where the
    robot is, stays clear: here it runs into a post beside the plan, so the robot stops."""
    traj = line(lambda t: 0.1 + 0.0 * t)
    sup, now = executing(traj)
    add_post(sup, now, float(traj.states[0, -1]), 0.05, (0.12, 0.2))
    sup.tick(now, at_rest(0.0, now))
    fx = sup.tick(now + 1.8, drifted(traj, now, 1.8, 0.07))
    assert fx.command == (0.0, 0.0) and sup.state is State.STOPPING, fx.logs
    assert "meets an obstacle" in fx.logs[-1][1]


def test_drift_toward_a_far_obstacle_drives_on_and_stops_before_the_contact():
    """Drift early in a long plan whose rest, driven from the drifted pose, meets a post 4 s on,
    with no handover possible before it (a 4 s lead): stopping now would only delay; the robot
    drives on and stops STOP_MARGIN_S before the predicted contact, to plan from rest there."""
    traj = line(lambda t: 0.1 + 0.0 * t, t_final=6.0, n=31)
    sup, now = executing(traj)
    sup._latency.record(2.0, guided=True)  # a lead of 4 s
    add_post(sup, now, float(traj.at(np.array([4.5]))[0][0, 0]), 0.03, (0.1, 0.16))
    sup.tick(now, at_rest(0.0, now))
    fx = sup.tick(now + 0.5, drifted(traj, now, 0.5, 0.06))
    assert fx.request is None and fx.command[0] > 0.0 and sup.state is State.EXECUTING, fx.logs
    assert "driving on, to stop and plan from rest" in fx.logs[-1][1]
    stop_s = sup._follower.stop_for[2]
    assert 3.0 < stop_s < 4.5
    assert sup.tick(now + stop_s - 0.1, drifted(traj, now, stop_s - 0.1, 0.06)).command[0] > 0.0
    fx = sup.tick(now + stop_s + 0.01, drifted(traj, now, stop_s + 0.01, 0.06))
    assert fx.command == (0.0, 0.0) and sup.state is State.STOPPING and "contact is near" in fx.logs[-1][1]


def test_drift_that_grows_while_a_replan_is_on_its_way_stops_the_robot_before_contact():
    """A replan in motion is on its way (a 4 s lead), and the robot keeps turning off the plan
    meanwhile (late control ticks on a loaded machine, a wheel that slips) toward a wall that the
    rest driven from the first drifted pose cleared: the rest is watched from every odometry, and
    the robot stops once it would meet the wall within STOP_MARGIN_S."""
    traj = line(lambda t: 0.1 + 0.0 * t, t_final=6.0, n=31)
    sup, now = executing(traj)
    sup._latency.record(2.0, guided=True)  # a lead of 4 s
    wall = np.array([(0.0, 0.13), (0.6, 0.13), (0.6, 0.2), (0.0, 0.2)])  # 4 cm beside the footprint
    sup.set_obstacles(((9, wall),), 1, now, at_rest(0.0, now))
    sup.tick(now, at_rest(0.0, now))

    def turned(t_plan: float, heading: float) -> Odometry:  # 3 cm off the line at plan time t_plan
        x = float(traj.at(np.array([t_plan]))[0][0, 0])
        return Odometry(Pose(x, 0.03, heading), now + t_plan, now + t_plan, 0.1, 0.0)

    fx = sup.tick(now + 0.5, turned(0.5, 0.01))
    assert fx.request is not None and sup.state is State.REPLANNING and fx.command[0] > 0.0, fx.logs
    assert sup.tick(now + 1.0, turned(1.0, 0.05)).command[0] > 0.0  # the wall more than 0.5 s away
    fx = sup.tick(now + 1.5, turned(1.5, 0.2))  # its front corner reaches the wall 0.2 s on
    assert fx.command == (0.0, 0.0) and sup.state is State.STOPPING, fx.logs
    assert "contact is near" in fx.logs[-1][1]


def test_an_obstacle_replan_whose_handover_comes_just_in_time_drives_on_to_it():
    """The contact watch does not stop a robot whose replan in motion takes over STOP_MARGIN_S
    before the contact (what it was asked for under), odometry a tick old included."""
    traj = line(lambda t: 0.1 + 0.0 * t, t_final=8.0, n=31)
    sup, now = executing(traj)
    sup.tick(now, at_rest(0.0, now))

    def on_plan(t_plan: float) -> Odometry:  # stamped a tick before now
        x = float(traj.at(np.array([t_plan - 0.05]))[0][0, 0])
        return Odometry(Pose(x, 0.0, 0.0), now + t_plan - 0.05, now + t_plan - 0.05, 0.1, 0.0)

    t_h = sup._handover_time_s(now + 0.5, guided=False)  # of a replan from scratch asked for at 0.5 s
    face = float(traj.at(np.array([t_h + STOP_MARGIN_S + 0.02]))[0][0, 0]) + 0.04  # the footprint's front
    post = np.array([(face, -0.05), (face + 0.05, -0.05), (face + 0.05, 0.05), (face, 0.05)])
    request = sup.set_obstacles(((9, post),), 1, now + 0.5, on_plan(0.5)).request
    assert request is not None and request.cause == "obstacle" and sup._handover.plan_time_s == pytest.approx(t_h)
    stop = in_motion_plan(request, t_final=0.4, fade_s=0.3)  # 2.5 cm on, short of the post
    for k in range(11, 41):
        if k == 20:
            assert sup.plan_finished(accepted(request, stop), now + 0.98, on_plan(0.98)).command is None
        t = 0.05 * k + 0.03  # ticks that do not fall on the handover time
        fx = sup.tick(now + t, on_plan(t))
        assert fx.command[0] > 0.0 and sup.state is not State.STOPPING, (t, fx.logs)
        if sup._follower.plan is stop:
            break
    assert sup._follower.plan is stop and sup.state is State.EXECUTING  # taken over in motion


def test_drift_while_planning_waits_for_a_map_stops_the_robot():
    """No handover while planning is held for an obstacle update, and nothing ahead to drive on
    to: the drifted robot stops (and plans from rest once the update is in)."""
    traj = line(lambda t: 0.1 + 0.0 * t, t_final=6.0, n=31)
    sup, now = executing(traj)
    sup.tick(now, at_rest(0.0, now))
    sup._requests.hold = "a map being converted"
    t = now + 1.0
    planned, _ = traj.at(np.array([1.0]))
    fx = sup.tick(t, Odometry(Pose(float(planned[0, 0]), 0.05, 0.0), t, t, 0.1, 0.0))
    assert fx.command == (0.0, 0.0) and sup.state is State.STOPPING and sup._follower.stop_for is None
    assert "planning waits for a map being converted" in fx.logs[-1][1]


def test_a_robot_that_lags_past_the_plans_end_succeeds_where_it_comes_to_rest():
    """At the plan's last tick a lagging robot is still short of the goal and moving; it is judged
    once odometry shows it at rest, on the goal."""
    traj = line(lambda t: 0.1 + 0.0 * t)
    sup, now = executing(traj, goal_position_tolerance_m=0.01)
    sup.tick(now, at_rest(0.0, now))
    goal_x = float(traj.states[0, -1])
    end = now + traj.t_final_s + 0.05
    fx = sup.tick(end, Odometry(Pose(goal_x - 0.02, 0.0, 0.0), end, end, 0.04, 0.0))
    assert fx.command == (0.0, 0.0) and fx.request is None and sup.state is State.EXECUTING
    fx = sup.tick(end + 0.2, Odometry(Pose(goal_x - 0.002, 0.0, 0.0), end + 0.2, end + 0.2))
    assert sup.state is State.SUCCEEDED and fx.request is None and sup.replan_count == 0


def test_a_robot_that_lags_its_commands_is_not_replanned_by_the_end_check():
    """A robot that drives every command, 90 ms late (a real base's response), comes to rest
    where the plan does: the end check predicts its rest from where it is on the plan, and the
    18 mm it is behind the plan's clock is not read as falling short of the goal."""
    traj = line(lambda t: 0.2 + 0.0 * t, t_final=3.0, n=31)
    sup, now = executing(traj, goal_position_tolerance_m=0.02)  # the end check's bar: 15 mm
    lag_s = 0.09
    for k in range(40):  # past the end check (the default lead puts it ~1 s into the 3 s plan)
        t = now + 0.05 * k
        planned, controls = traj.at(np.array([max(0.05 * k - lag_s, 0.0)]))
        fx = sup.tick(t, Odometry(Pose(float(planned[0, 0]), 0.0, 0.0), t, t, float(controls[0, 0]), 0.0))
        assert fx.request is None and sup.state is State.EXECUTING, (k, fx.logs)
    assert sup._follower.end_checked


def test_a_plan_that_ends_off_the_goal_stops_and_replans_from_rest():
    traj = line(lambda t: 0.1 + 0.0 * t)
    sup, now = executing(traj)
    sup.tick(now, at_rest(0.0, now))
    end = now + traj.t_final_s + 0.1
    short = Odometry(Pose(float(traj.states[0, -1]) - 0.07, 0.0, 0.0), end, end, 0.02, 0.0)
    fx = sup.tick(end, short)
    assert fx.command == (0.0, 0.0) and sup.state is State.EXECUTING and fx.request is None  # still moving
    fx = sup.tick(end + 0.05, Odometry(short.pose, end + 0.05, end + 0.05))
    assert "goal not reached" in fx.logs[0][1]
    assert fx.request is not None and fx.request.cause == "goal not reached"
    assert fx.request.problem.start.pose == short.pose and fx.request.problem.start.v_mps == 0.0
    assert sup.state is State.REPLANNING


def test_latency_leads_are_kept_apart_for_guided_replans_and_plans_from_scratch():
    est = LatencyEstimate()
    assert est.lead_s(True) == DEFAULT_GUIDED_LEAD_S < est.lead_s(False) == DEFAULT_SCRATCH_LEAD_S
    est.record(1.6, guided=False)  # a first goal, planned from scratch
    est.record(0.3, guided=True)  # a drift replan from the rest of the plan
    assert est.lead_s(False) == pytest.approx(3.2) and est.lead_s(True) == pytest.approx(0.6)


def test_a_plan_that_waited_behind_a_superseded_one_does_not_lengthen_the_lead():
    """The planner cannot abort a call: a request issued while a superseded one still runs waits
    for it. Its latency on the node clock (here 6 s) is not its own (0.3 s of planning)."""
    traj = line(lambda t: 0.1 + 0.0 * t, t_final=3.0, n=31)
    sup = Supervisor(ExecutionConfig(vehicle=BURGER, quick_start=False))
    request = sup.new_goal(Pose(float(traj.states[0, -1]), 0.0, 0.0), 0.0, at_rest(0.0, 0.0)).request
    outcome = dataclasses.replace(outcome_for(request, traj), compute_s=0.3)
    sup.plan_finished(outcome, 6.0, at_rest(0.0, 6.0))
    assert sup._latency.lead_s(guided=False) == pytest.approx(2.0 * (0.3 + sup.config.control_period_s))


def test_a_slow_first_plan_does_not_push_a_drift_replans_handover_back():
    """The first goal took 1.6 s from scratch; a drift replan (guided by the rest of the plan)
    1.2 s before the plan's end is still made in motion, on the default lead."""
    traj = line(lambda t: 0.1 + 0.0 * t, t_final=3.0, n=31)
    sup = Supervisor(ExecutionConfig(vehicle=BURGER))
    request = sup.new_goal(Pose(float(traj.states[0, -1]), 0.0, 0.0), 0.0, at_rest(0.0, 0.0)).request
    sup.plan_finished(outcome_for(request, traj), 1.6, at_rest(0.0, 1.6))
    now = 1.6
    sup.tick(now, at_rest(0.0, now))
    planned, _ = traj.at(np.array([1.8]))
    t = now + 1.8
    fx = sup.tick(t, Odometry(Pose(float(planned[0, 0]), 0.05, 0.0), t, t, 0.1, 0.0))
    assert fx.request is not None and fx.request.initial_guess is not None and sup.state is State.REPLANNING
    assert sup._handover.plan_time_s == pytest.approx(1.8 + DEFAULT_GUIDED_LEAD_S)


def test_a_replan_in_motion_gets_until_its_handover_to_plan():
    traj = line(lambda t: 0.1 + 0.0 * t, t_final=6.0, n=31)
    sup, now = executing(traj)
    sup.tick(now, at_rest(0.0, now))
    t = now + 1.0
    fx = sup.tick(t, drifted(traj, now, 1.0, 0.05))
    assert fx.request is not None and sup.state is State.REPLANNING
    assert fx.request.time_limit_s == pytest.approx(sup._handover.at_s - t - sup.config.control_period_s - ANSWER_RESERVE_S)
    from bomp_ros.planning.worker import TimeLimitedPlanner

    class Limits:
        def plan(self, problem, initial_guess=None, time_limit_s=None, cancelled=None):
            return time_limit_s

    assert TimeLimitedPlanner(Limits(), lambda: 5.0).plan(None, None, time_limit_s=0.4) == 0.4
    assert TimeLimitedPlanner(Limits(), lambda: 0.3).plan(None, None, time_limit_s=0.4) == 0.3
    assert TimeLimitedPlanner(Limits(), lambda: 0.0).plan(None, None, time_limit_s=0.4) == 0.4  # 0: no budget
    assert TimeLimitedPlanner(Limits(), lambda: 5.0).plan(None, None) == 5.0


def test_an_obstacle_replan_out_of_its_time_in_motion_is_late_not_failed():
    """An in-motion replan gets only until its handover; running out of that time is lateness:
    the obstacle replan is asked for again (in motion, the contact being far), not as a failure
    retried from a fresh guess."""
    traj = line(lambda t: 0.1 + 0.0 * t, t_final=8.0, n=31)
    sup, now = executing(traj)
    sup.tick(now, at_rest(0.0, now))
    t = now + 1.0
    odom = drifted(traj, now, 1.0, 0.0)
    sup.tick(t, odom)
    post = np.array([(0.57, -0.05), (0.63, -0.05), (0.63, 0.05), (0.57, 0.05)])
    first = sup.set_obstacles(((9, post),), 1, t, odom).request
    assert first is not None and first.cause == "obstacle" and sup.state is State.REPLANNING
    done = t + first.time_limit_s
    timed_out = PlanOutcome(first, PlanResult("failed", "time limit reached", first.problem, out_of_time=True),
                            compute_s=first.time_limit_s)
    later = drifted(traj, now, done - now, 0.0)
    fx = sup.plan_finished(timed_out, done, later)
    assert fx.request is not None and fx.request.cause == "obstacle" and sup.state is State.REPLANNING
    assert sup.failures_in_row == 1 and not any("planning failed" in m for _, m in fx.logs), fx.logs
    assert sup.tick(done, later).command[0] > 0.05  # driving on meanwhile
    assert sup.last_plan_cause == "obstacle"


def test_drift_replans_in_motion_and_the_new_plan_takes_over_at_its_handover_time():
    traj = line(lambda t: 0.1 + 0.0 * t, t_final=6.0, n=31)
    sup, now = executing(traj)
    commands = [sup.tick(now, at_rest(0.0, now)).command]
    t = 1.0
    planned, _ = traj.at(np.array([t]))
    pose = Pose(float(planned[0, 0]), 0.05, 0.0)
    drifted = Odometry(pose, now + t, now + t, 0.1, 0.0)
    fx = sup.tick(now + t, drifted)
    assert sup.state is State.REPLANNING and fx.request is not None and "in motion" in fx.logs[0][1]
    commands.append(fx.command)
    start = fx.request.problem.start
    # The new plan starts from the drifted pose moved on by the plan, with the plan's commands.
    lead = start.v_mps and sup._handover.plan_time_s - t
    ahead, controls = traj.at(np.array([t + lead]))
    assert start.pose.y == pytest.approx(0.05) and start.pose.x == pytest.approx(float(ahead[0, 0]), abs=1e-9)
    assert start.v_mps == pytest.approx(float(controls[0, 0])) and start.v_mps > 0.05
    assert fx.request.initial_guess is not None
    new_plan = in_motion_plan(fx.request)
    sup.plan_finished(accepted(fx.request, new_plan), now + t + 0.2, drifted)
    assert sup.state is State.REPLANNING
    takeover = sup._next.start_s
    k = 1
    while now + t + 0.05 * k < takeover:
        tick_s = now + t + 0.05 * k
        out = sup.tick(tick_s, Odometry(pose, drifted.stamp_s, tick_s, 0.1, 0.0))
        assert out.plan is None and out.command[0] > 0.05  # the old plan drives on
        k += 1
    tick_s = now + t + 0.05 * k
    fx = sup.tick(tick_s, Odometry(pose, drifted.stamp_s, tick_s, 0.1, 0.0))
    assert fx.plan is new_plan and sup.state is State.EXECUTING and fx.command[0] > 0.05
    assert sup.replan_count == 1 and min(c[0] for c in commands) > 0.0


def test_a_robot_that_lags_is_on_the_new_plan_when_it_takes_over():
    """A robot that drives every command 90 ms late is ~16 mm short of a new plan's start when that
    plan takes over in motion from the course it was commanded: it still drives the old plan's
    last commands (`Follower.lead_in`). That is neither drift (tolerance 10 mm) nor a plan that
    will end short of its end."""
    traj = line(lambda t: 0.2 + 0.0 * t, t_final=6.0, n=31)
    sup, now = executing(traj, replan_position_tolerance_m=0.01)
    lag_s = 0.09

    def lagging(t_plan: float) -> Odometry:  # the robot at plan time t_plan, on the line
        x = float(traj.at(np.array([t_plan - lag_s]))[0][0, 0])
        return Odometry(Pose(x, 0.0, 0.0), now + t_plan, now + t_plan, 0.2, 0.0)

    for k in range(21):
        fx = sup.tick(now + 0.05 * k, lagging(0.05 * k))
        assert fx.request is None, fx.logs  # on the plan: lag is not drift
    post = np.array([(0.95, -0.05), (1.0, -0.05), (1.0, 0.05), (0.95, 0.05)])  # across the plan's rest
    request = sup.set_obstacles(((9, post),), 1, now + 1.0, lagging(1.0)).request
    assert request is not None and request.cause == "obstacle" and sup.state is State.REPLANNING
    new_plan = in_motion_plan(request, t_final=2.0)  # ends short of the post
    sup.plan_finished(accepted(request, new_plan), now + 1.3, lagging(1.3))
    takeover_s, t_h = sup._next.start_s, sup._handover.plan_time_s
    odom = lagging(t_h)
    short_m = float(new_plan.states[0, 0]) - odom.pose.x  # lag less the tracking's 20 ms resolution
    assert 0.012 < short_m <= 0.2 * lag_s + 1e-9
    fx = sup.tick(takeover_s, odom)
    assert sup._follower.plan is new_plan and sup.state is State.EXECUTING and fx.request is None, fx.logs
    t_on, pos_err, _ = sup._follower.tracking(odom, 0.0, sup.config)
    assert t_on == pytest.approx(-short_m / 0.2, abs=0.011) and pos_err < 0.0025
    # What the end check predicts: the rest driven from there, the lead-in's last metres included.
    end = sup._follower.predicted_start(odom, t_on, new_plan.t_final_s, BURGER, (1.0, 1.0)).pose
    assert end.x == pytest.approx(float(new_plan.states[0, -1]), abs=0.0025)


def test_a_late_replan_is_asked_for_again_in_motion_with_a_longer_lead():
    traj = line(lambda t: 0.1 + 0.0 * t, t_final=8.0, n=31)
    sup, now = executing(traj)
    sup.tick(now, at_rest(0.0, now))
    drifted = Odometry(Pose(0.1, 0.05, 0.0), now + 1.0, now + 1.0, 0.1, 0.0)
    first = sup.tick(now + 1.0, drifted).request
    lead = sup._handover.at_s - (now + 1.0)
    late_s = now + 1.0 + lead + 0.3
    fx = sup.plan_finished(accepted(first, in_motion_plan(first)), late_s, drifted)
    assert fx.request is not None and fx.request.cause == "drift" and sup.state is State.REPLANNING
    assert sup._handover.at_s - late_s > lead  # the lead now covers the latency just seen
    assert sup.tick(late_s, Odometry(drifted.pose, late_s, late_s, 0.1, 0.0)).command[0] > 0.05


def test_preempting_goal_while_moving_hands_over_without_a_stop():
    traj = line(lambda t: 0.1 + 0.0 * t, t_final=6.0, n=31)
    sup, now = executing(traj)
    sup.tick(now, at_rest(0.0, now))
    odom = Odometry(Pose(0.08, 0.0, 0.0), now + 1.0, now + 1.0, 0.1, 0.0)
    fx = sup.new_goal(Pose(0.3, 0.3, 1.0), now + 1.0, odom)
    assert sup.state is State.REPLANNING and fx.request is not None and fx.request.cause == "goal"
    assert fx.request.initial_guess is None and fx.request.problem.start.v_mps > 0.05
    assert not fx.clear_plan and sup.tick(now + 1.05, odom).command[0] > 0.05


def test_failures_in_a_row_end_in_failed_and_stale_outcomes_are_ignored():
    traj = line(lambda t: 0.1 + 0.0 * t)
    sup = Supervisor(ExecutionConfig(vehicle=BURGER, max_replans=2))
    first = sup.new_goal(Pose(0.2, 0.0, 0.0), 0.0, at_rest(0.0, 0.0)).request
    retry = sup.plan_finished(outcome_for(first, traj, ok=False), 0.1, at_rest(0.0, 0.1)).request
    assert retry is not None and retry.cause == "retry" and retry.initial_guess is None
    assert sup.plan_finished(outcome_for(first, traj), 0.15, at_rest(0.0, 0.15)).plan is None  # superseded
    fx = sup.plan_finished(outcome_for(retry, traj, ok=False), 0.2, at_rest(0.0, 0.2))
    assert sup.state is State.FAILED and fx.command == (0.0, 0.0) and "2 in a row" in sup.reason


def test_an_unvalidated_plan_is_never_executed():
    traj = line(lambda t: 0.1 + 0.0 * t)
    sup = Supervisor(ExecutionConfig(vehicle=BURGER, max_replans=1))
    request = sup.new_goal(Pose(0.5, 0.0, 0.0), 0.0, at_rest(0.0, 0.0)).request
    # The planner claims success, but the trajectory misses the goal: validation says no.
    fx = sup.plan_finished(outcome_for(request, traj), 0.1, at_rest(0.0, 0.1))
    assert fx.plan is None and sup.state is State.FAILED


def test_a_goal_before_the_first_odometry_waits_for_it_and_is_planned_from_there():
    traj = line(lambda t: 0.1 + 0.0 * t).translated(0.5, 0.0)
    sup = Supervisor(ExecutionConfig(vehicle=BURGER, quick_start=False))
    fx = sup.new_goal(Pose(float(traj.states[0, -1]), 0.0, 0.0), 0.0, None)
    assert fx.request is None and fx.command == (0.0, 0.0) and sup.state is State.PLANNING
    assert "first odometry" in sup.reason
    assert sup.tick(0.05, None).command == (0.0, 0.0) and sup.state is State.PLANNING
    request = sup.odometry(0.3, at_rest(0.5, 0.3)).request
    assert request is not None and request.cause == "goal" and request.problem.start.pose.x == 0.5
    assert sup.plan_finished(outcome_for(request, traj), 0.4, at_rest(0.5, 0.4)).plan is traj


def test_a_goal_whose_first_odometry_does_not_come_fails_naming_it():
    sup = Supervisor(ExecutionConfig(vehicle=BURGER))
    sup.new_goal(Pose(0.7, 0.0, 0.0), 0.0, None)
    sup.tick(FIRST_ODOMETRY_WAIT_S - 0.1, None)
    assert sup.state is State.PLANNING
    fx = sup.tick(FIRST_ODOMETRY_WAIT_S + 0.1, None)
    assert sup.state is State.FAILED and fx.command == (0.0, 0.0) and "no odometry received" in sup.reason


def test_a_goal_that_waited_for_odometry_is_rejected_when_it_turns_out_too_far():
    sup = Supervisor(ExecutionConfig(vehicle=BURGER, max_goal_distance_m=1.0))
    sup.new_goal(Pose(0.7, 0.0, 0.0), 0.0, None)
    fx = sup.odometry(0.3, at_rest(-2.0, 0.3))
    assert fx.request is None and sup.state is State.FAILED and "beyond max_goal_distance_m" in sup.reason


def test_stale_odometry_while_executing_fails_with_zero():
    sup, now = executing(line(lambda t: 0.1 + 0.0 * t), odom_timeout_s=0.2)
    sup.tick(now, at_rest(0.0, now))
    fx = sup.tick(now + 0.5, at_rest(0.0, now))
    assert sup.state is State.FAILED and fx.command == (0.0, 0.0) and "odometry stale" in sup.reason


def test_obstacle_on_the_remaining_plan_triggers_a_replan():
    sup, now = executing(line(lambda t: 0.1 + 0.0 * t))
    sup.tick(now, at_rest(0.0, now))
    behind = ((1, np.array([(-0.5, -0.1), (-0.4, -0.1), (-0.4, 0.1), (-0.5, 0.1)])),)
    assert sup.set_obstacles(behind, 1, now + 0.5, at_rest(0.05, now + 0.5)).command is None
    ahead = behind + ((2, np.array([(0.18, -0.1), (0.3, -0.1), (0.3, 0.1), (0.18, 0.1)])),)
    fx = sup.set_obstacles(ahead, 2, now + 0.5, Odometry(Pose(0.05, 0.0, 0.0), now + 0.5, now + 0.5, 0.1, 0.0))
    # Contact within a second: too close for a replan in motion, so the robot stops to plan.
    assert sup.state is State.STOPPING and fx.command == (0.0, 0.0)
    assert any("obstacle id 2" in text for _, text in fx.logs)


def test_an_obstacle_far_ahead_on_the_plan_is_replanned_around_in_motion():
    sup, now = executing(line(lambda t: 0.1 + 0.0 * t, t_final=8.0, n=31))
    sup.tick(now, at_rest(0.0, now))
    ahead = ((2, np.array([(0.45, -0.1), (0.5, -0.1), (0.5, 0.1), (0.45, 0.1)])),)
    odom = Odometry(Pose(0.05, 0.0, 0.0), now + 0.5, now + 0.5, 0.1, 0.0)
    fx = sup.set_obstacles(ahead, 2, now + 0.5, odom)
    assert sup.state is State.REPLANNING and fx.request is not None and fx.request.cause == "obstacle"
    assert fx.command is None and sup.tick(now + 0.55, odom).command[0] > 0.05


def test_planning_runs_at_a_lower_priority_than_the_control_loop():
    """The worker's thread is niced, so odometry and cmd_vel keep their CPU while a plan is
    computed (measured: without it, end-to-end runs on 2 cores saw odometry go stale)."""
    import os
    import queue
    import threading

    from bomp_ros.planning.worker import PLANNING_NICENESS, PlanWorker

    seen: queue.SimpleQueue = queue.SimpleQueue()

    class Recorder:
        def plan(self, problem, initial_guess=None, time_limit_s=None, cancelled=None):
            seen.put(os.getpriority(os.PRIO_PROCESS, threading.get_native_id()))
            return None

    sup = Supervisor(ExecutionConfig(vehicle=BURGER, quick_start=False))
    request = sup.new_goal(Pose(1.0, 0.0, 0.0), 0.0, at_rest(0.0, 0.0)).request
    done: queue.SimpleQueue = queue.SimpleQueue()
    worker = PlanWorker(Recorder(), done.put, lambda seq: True)
    try:
        worker.submit(request)
        assert done.get(timeout=10.0).request is request
    finally:
        worker.shutdown()
    base = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
    assert seen.get(timeout=1.0) == max(base, PLANNING_NICENESS)


def test_a_request_superseded_while_it_plans_is_cancelled_and_the_next_one_runs():
    import queue
    import time

    from bomp_ros.planning.worker import PlanWorker

    started: queue.SimpleQueue = queue.SimpleQueue()

    class Slow:
        """Plans until cancelled (at most 10 s), and says whether it was."""

        def plan(self, problem, initial_guess=None, time_limit_s=None, cancelled=None):
            started.put(problem)
            t0 = time.monotonic()
            while time.monotonic() - t0 < 10.0:
                if cancelled():
                    return "cancelled"
                time.sleep(0.005)
            return "ran to the end"

    sup = Supervisor(ExecutionConfig(vehicle=BURGER, quick_start=False))
    first = sup.new_goal(Pose(1.0, 0.0, 0.0), 0.0, at_rest(0.0, 0.0)).request
    done: queue.SimpleQueue = queue.SimpleQueue()
    worker = PlanWorker(Slow(), done.put, sup.is_current)
    try:
        worker.submit(first)
        assert started.get(timeout=5.0) is first.problem  # the first is being planned
        second = sup.new_goal(Pose(0.5, 0.5, 0.0), 0.1, at_rest(0.0, 0.1)).request  # supersedes it
        worker.submit(second)
        given_up = done.get(timeout=5.0)
        assert given_up.request is first and given_up.result == "cancelled"
        assert started.get(timeout=5.0) is second.problem
        assert done.empty()  # the second is being planned, not cancelled
        sup.shutdown(0.3)  # which cancels it in turn
        assert done.get(timeout=5.0).request is second
    finally:
        worker.shutdown()


def test_the_worker_prebuilds_the_nlps_between_requests():
    """A goal sent while the NLPs are being built goes first; once they are built, plans of other
    structures build nothing."""
    import queue

    from bomp_core.planner import BompPlanner
    from bomp_ros.planning.worker import PlanWorker

    events: queue.SimpleQueue = queue.SimpleQueue()
    sup = Supervisor(ExecutionConfig(vehicle=BURGER, quick_start=False))
    near = sup.new_goal(Pose(0.5, 0.2, 0.0), 0.0, at_rest(0.0, 0.0)).request
    worker = PlanWorker(BompPlanner(), lambda outcome: events.put(("plan", outcome)), lambda seq: True)
    try:
        worker.prebuild(BURGER, near.problem.beta, lambda s, error: events.put(("built", error)), lambda: True)
        worker.submit(near)
        first = events.get(timeout=120.0)
        assert first[0] == "plan" and first[1].ok, first
        assert events.get(timeout=300.0) == ("built", "")
        far = sup.new_goal(Pose(1.5, 0.3, 0.0), 1.0, at_rest(0.0, 1.0)).request  # a longer plan: a bigger mesh
        worker.submit(far)
        kind, outcome = events.get(timeout=120.0)
    finally:
        worker.shutdown()
    assert kind == "plan" and outcome.ok, outcome.reason
    assert outcome.result.collocated.mesh.n_segments != first[1].result.collocated.mesh.n_segments
    assert [s.name for s in outcome.result.stages if s.build_s > 0] == []


def test_a_replan_in_flight_when_the_goal_is_reached_is_dropped():
    traj = line(lambda t: 0.1 + 0.0 * t, t_final=6.0, n=31)
    sup, now = executing(traj)
    sup.tick(now, at_rest(0.0, now))
    drifted = Odometry(Pose(0.1, 0.02, 0.0), now + 1.0, now + 1.0, 0.1, 0.0)
    request = sup.tick(now + 1.0, drifted).request
    assert request is not None and sup.state is State.REPLANNING
    end = float(traj.states[0, -1])
    done = now + traj.t_final_s + 0.1
    sup.tick(done, Odometry(Pose(end, 0.0, 0.0), done, done))
    assert sup.state is State.SUCCEEDED
    late = sup.plan_finished(accepted(request, in_motion_plan(request)), done + 0.1, at_rest(end, done + 0.1))
    assert late.plan is None and late.request is None and sup.state is State.SUCCEEDED


def test_a_slow_robot_is_predicted_where_it_will_be():
    from bomp_ros.execution.handover import SpeedRatio, predicted_start

    plan = drive(BURGER, np.zeros(3), [Piece(0.0, 0.9)])  # 0.9 m straight ahead, rest to rest
    speed = SpeedRatio()
    assert speed.ratios() == (1.0, 1.0)  # nothing driven yet
    for t in np.arange(0.0, plan.t_final_s, 0.02):  # odometry of a robot driving at 92 % of the commanded speed
        v = float(np.interp(t, plan.times_s, plan.commanded[0]))
        speed.update(plan, float(t), Odometry(Pose(0.0, 0.0, 0.0), float(t), float(t), 0.92 * v, 0.0))
    travel, turn = speed.ratios()
    assert travel == pytest.approx(0.92, abs=1e-3) and turn == 1.0
    odom = Odometry(Pose(0.5, 0.1, 0.2), 0.0, 0.0)
    exact = predicted_start(plan, odom, 1.0, plan.t_final_s, BURGER)
    slow = predicted_start(plan, odom, 1.0, plan.t_final_s, BURGER, (travel, turn))
    planned = plan.at(np.array([1.0, plan.t_final_s]))[0][0]
    rest_m = planned[1] - planned[0]
    # The plan's remaining travel, carried on odometry's heading: all of it, or 92 % of it.
    assert math.hypot(exact.pose.x - 0.5, exact.pose.y - 0.1) == pytest.approx(rest_m, abs=1e-6)
    assert math.hypot(slow.pose.x - 0.5, slow.pose.y - 0.1) == pytest.approx(travel * rest_m, abs=1e-6)
    assert math.atan2(slow.pose.y - 0.1, slow.pose.x - 0.5) == pytest.approx(0.2, abs=1e-9)
    assert slow.v_mps == exact.v_mps == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("span_s", [0.0, 5e-10, 2e-9])
def test_the_driven_rest_of_a_vanishing_span_is_a_finite_motion_that_sweeps(span_s):
    # A robot a hair short of its plan's end, checked to a horizon that ends there too: one sample
    # would give an integration grid of one time, whose rates are not finite.
    from bomp_core.geometry.footprint import sweep
    from bomp_core.model.vehicles import footprint_array
    from bomp_ros.execution.handover import driven_rest

    plan = drive(BURGER, np.zeros(3), [Piece(0.0, 0.9)])
    odom = Odometry(Pose(0.9, 0.0, 0.0), 0.0, 0.0)
    t_from = plan.t_final_s - span_s
    rest = driven_rest(plan, odom, t_from, BURGER, until_s=plan.t_final_s)
    assert rest.times_s[0] == 0.0 and len(rest.times_s) >= 2
    swept = sweep(rest, footprint_array(BURGER))
    assert np.all(np.isfinite(swept.poses)) and np.allclose(swept.poses[:, :2], [0.9, 0.0], atol=1e-6)


def test_a_goal_from_rest_drives_the_quick_plan_at_once_and_its_optimum_takes_over_in_motion():
    quick = line(lambda t: 0.1 + 0.0 * t, t_final=6.0, n=31)
    sup = Supervisor(ExecutionConfig(vehicle=BURGER, quick_start=True))
    fx = sup.new_goal(Pose(float(quick.states[0, -1]), 0.0, 0.0), 0.0, at_rest(0.0, 0.0))
    assert fx.request.quick and fx.request.cause == "goal"
    fx = sup.plan_finished(quick_outcome(fx.request, quick), 0.05, at_rest(0.0, 0.05))
    assert fx.plan is quick and sup.state is State.EXECUTING and "search's path" in sup.reason
    # The first control tick starts the plan's clock and drives; once its command is out, the
    # optimum is asked for in motion.
    fx = sup.tick(0.1, at_rest(0.0, 0.1))
    assert fx.command[0] > 0.0 and fx.request is None
    fx = sup.after_command(0.1, at_rest(0.0, 0.1))
    optimise = fx.request
    assert optimise is not None and optimise.cause == "optimise" and not optimise.quick
    assert fx.command is None and sup.state is State.REPLANNING
    assert optimise.initial_guess is None  # from scratch: the search's path is a poor stage-2 guess
    optimum = in_motion_plan(optimise, t_final=3.0)
    sup.plan_finished(accepted(optimise, optimum), 0.3, at_rest(0.0, 0.3))
    took = None
    for now in np.arange(0.35, 2.0, 0.05):  # the quick plan drives until the optimum takes over
        planned = quick.at(np.array([now - 0.1]))[0]
        fx = sup.tick(float(now), Odometry(Pose(float(planned[0, 0]), 0.0, 0.0), float(now), float(now), 0.1, 0.0))
        assert fx.command[0] > 0.0
        if fx.plan is not None:
            took = fx.plan
            break
    assert took is optimum and sup.state is State.EXECUTING
    assert sup.replan_count == 0  # the optimum of the quick plan is no replan


def test_drift_on_the_search_path_is_replanned_from_scratch_and_on_an_optimum_from_its_rest():
    quick = line(lambda t: 0.1 + 0.0 * t, t_final=6.0, n=31)
    sup = Supervisor(ExecutionConfig(vehicle=BURGER, quick_start=True))
    fx = sup.new_goal(Pose(float(quick.states[0, -1]), 0.0, 0.0), 0.0, at_rest(0.0, 0.0))
    sup.plan_finished(quick_outcome(fx.request, quick), 0.05, at_rest(0.0, 0.05))
    sup.tick(0.1, at_rest(0.0, 0.1))
    fx = sup.tick(1.1, drifted(quick, 0.1, 1.0, 0.05))
    assert fx.request is not None and fx.request.cause == "drift" and fx.request.initial_guess is None
    optimum = in_motion_plan(fx.request, t_final=5.0)
    sup.plan_finished(accepted(fx.request, optimum), 1.3, drifted(quick, 0.1, 1.2, 0.05))
    sup.tick(sup._next.start_s, drifted(quick, 0.1, sup._next.start_s - 0.1, 0.05))
    assert sup.plan is optimum and not sup._follower.searched
    y = float(optimum.states[1, 0]) + 0.05
    fx = sup.tick(sup._follower.start_s + 1.0, drifted(optimum, sup._follower.start_s, 1.0, y))
    assert fx.request is not None and fx.request.cause == "drift" and fx.request.initial_guess is not None


def _driven_to_handover(quick: Motion):
    """The optimise request of quick (the search's path) driven by a burger whose wheels spin up
    (`sim.kinematics.spin_up_step`), its handover, the robot's pose at the handover time, and the
    pose where it would come to rest from there."""
    sup = Supervisor(ExecutionConfig(vehicle=BURGER, quick_start=True))
    fx = sup.new_goal(Pose(*quick.states[:3, -1]), 0.0, at_rest(0.0, 0.0))
    sup.plan_finished(quick_outcome(fx.request, quick), 0.05, at_rest(0.0, 0.05))
    pose, rims, half = np.zeros(3), np.zeros(2), 0.5 * BURGER.wheel_separation_m
    now, optimise = 0.1, None
    while optimise is None or now < sup._handover.at_s - 1e-9:
        v, omega = spinup.unicycle(rims, half)
        odom = Odometry(Pose(*pose), now, now, float(v), float(omega))
        command = sup.tick(now, odom).command
        optimise = optimise or sup.after_command(now, odom).request
        step = min(0.05, sup._handover.at_s - now)
        pose, rims, _ = spin_up_step(pose, rims, spinup.rims(np.array(command), half), step, BURGER)
        now += step
    assert optimise.cause == "optimise"
    rest, _, _ = spin_up_step(pose, rims, np.zeros(2), 0.3, BURGER)  # where it comes to rest from there
    return optimise, sup._handover, pose, rest


def _along_and_off(pose: np.ndarray, start) -> tuple[float, float]:
    """How far pose is ahead of the start along its heading, and how far from it."""
    p = start.pose
    along = (pose[0] - p.x) * math.cos(p.theta) + (pose[1] - p.y) * math.sin(p.theta)
    return along, math.hypot(p.x - pose[0], p.y - pose[1])


def test_the_optimum_of_the_searchs_path_is_planned_from_the_path_where_the_robot_is_on_it():
    """The search's path leaves the wheels headroom (`DriveConfig.accel_fraction`), so the
    commands make up for their spin-up and the robot drives the path itself: its optimum is
    planned from the path's state at the handover, where the robot is then."""
    quick = drive(BURGER, np.zeros(3), [Piece(0.0, 0.0, 0.6), Piece(0.0, 1.0)])
    optimise, handover, pose, _ = _driven_to_handover(quick)
    start = optimise.problem.start
    assert start.v_mps == pytest.approx(BURGER.v_max_mps)  # cruising
    assert handover.driven_to_s == handover.plan_time_s
    planned = quick.at(np.array([handover.plan_time_s]))[0][:3, 0]
    assert np.allclose([start.pose.x, start.pose.y, start.pose.theta], planned, atol=1e-9)
    # What the commands cannot make up (the last of the spin-up to the speed limit) leaves it
    # 1.4 mm behind along the path, 0.8 mm across it and 3.8 mrad short of the turn.
    along, off = _along_and_off(pose, start)
    assert abs(along) < 1.5e-3 and off < 2e-3 and abs(pose[2] - start.pose.theta) < 5e-3


def test_a_plan_that_spins_the_wheels_up_at_their_limit_is_replanned_from_where_the_lagging_robot_is():
    """At the wheels' limit no command makes up for the spin-up: the robot drives the plan half a
    control period behind (`Commands.lag_s`), and its replan is planned from the plan's state that
    much before the handover. (From the state at the handover itself, it starts 4.9 mm ahead of
    the robot along the path, and the robot drives the whole new plan that far behind.)"""
    quick = drive(BURGER, np.zeros(3), [Piece(0.0, 0.0, 0.6), Piece(0.0, 1.0)], config=DriveConfig(accel_fraction=0.999))
    optimise, handover, pose, _ = _driven_to_handover(quick)
    start = optimise.problem.start
    assert handover.plan_time_s - handover.driven_to_s == pytest.approx(0.5 * ExecutionConfig(vehicle=BURGER).control_period_s)
    along, off = _along_and_off(pose, start)
    assert abs(along) < 1e-3 and off < 2.5e-3


def test_a_handover_on_the_searchs_path_waits_for_its_next_rest_and_the_optimum_starts_from_rest():
    """Where the search's path comes to rest between pieces soon after the earliest handover, the
    optimum takes over there: the robot is at rest at that pose whatever its lag, and the optimum is
    planned from rest."""
    quick = drive(BURGER, np.zeros(3), [Piece(0.0, 0.0, 0.6), Piece(0.0, 0.3), Piece(0.0, 0.0, -0.6), Piece(0.0, 0.5)])
    optimise, handover, _, rest = _driven_to_handover(quick)
    start = optimise.problem.start
    earliest = 0.1 + DEFAULT_SCRATCH_LEAD_S  # the first tick, and the lead of a plan from scratch
    assert earliest <= handover.plan_time_s <= earliest + REST_HANDOVER_WAIT_S
    assert handover.driven_to_s == handover.plan_time_s
    assert start.v_mps == 0.0 and start.omega_radps == 0.0
    planned = quick.at(np.array([handover.plan_time_s]))[0][:3, 0]
    assert np.allclose([start.pose.x, start.pose.y, start.pose.theta], planned, atol=1e-9)
    # Held at zero from its state at the handover, the robot comes to rest there, as far as it
    # drives the path's pieces before: 0.6 mm short along the path, and the turns leave it 5.6 mrad
    # off in heading (1.0 mm across the path).
    along, _ = _along_and_off(rest, start)
    assert abs(along) < 1.5e-3 and abs(rest[2] - start.pose.theta) < 0.01


def test_when_the_optimum_fails_the_quick_plan_drives_on_to_the_goal():
    quick = line(lambda t: 0.1 + 0.0 * t, t_final=6.0, n=31)
    sup = Supervisor(ExecutionConfig(vehicle=BURGER, quick_start=True))
    fx = sup.new_goal(Pose(float(quick.states[0, -1]), 0.0, 0.0), 0.0, at_rest(0.0, 0.0))
    sup.plan_finished(quick_outcome(fx.request, quick), 0.05, at_rest(0.0, 0.05))
    sup.tick(0.1, at_rest(0.0, 0.1))
    optimise = sup.after_command(0.1, at_rest(0.0, 0.1)).request
    fx = sup.plan_finished(outcome_for(optimise, quick, ok=False), 0.5, at_rest(0.0, 0.5))
    assert sup.state is State.EXECUTING and sup.failures_in_row == 0 and fx.request is None
    assert any("driving it on to the goal" in line for _, line in fx.logs)
    planned = quick.at(np.array([0.6]))[0]
    fx = sup.tick(0.7, Odometry(Pose(float(planned[0, 0]), 0.0, 0.0), 0.7, 0.7, 0.1, 0.0))
    assert fx.command[0] > 0.0 and fx.request is None and sup.plan is quick


def test_without_quick_start_the_goal_waits_for_the_optimum():
    assert ExecutionConfig(vehicle=BURGER).quick_start  # on by default
    sup = Supervisor(ExecutionConfig(vehicle=BURGER, quick_start=False))
    assert not sup.new_goal(Pose(1.0, 0.0, 0.0), 0.0, at_rest(0.0, 0.0)).request.quick


def test_budgets_and_leads_are_node_time():
    """Under sim time running 4x real time, a 2 s budget of node time is 0.5 s of the planner's
    own (wall) budget, and a plan's latency for the handover lead is measured on the node clock."""
    from bomp_ros.planning.worker import RATE_WINDOW_S, ClockRate, TimeLimitedPlanner

    rate = ClockRate()
    assert rate.rate() == 1.0  # nothing seen yet
    for k in range(30):
        rate.sample(node_s=100.0 + 0.2 * k, wall_s=0.05 * k)  # 4 node seconds per wall second
    assert rate.rate() == pytest.approx(4.0)

    class Limits:
        def plan(self, problem, initial_guess=None, time_limit_s=None, cancelled=None):
            return time_limit_s

        def plan_quick(self, problem, time_limit_s=None, cancelled=None):
            return time_limit_s

    planner = TimeLimitedPlanner(Limits(), lambda: 2.0, rate.rate)
    assert planner.plan(None) == pytest.approx(0.5) and planner.plan_quick(None) == pytest.approx(0.5)
    assert planner.plan(None, None, time_limit_s=1.0) == pytest.approx(0.25)
    rate.sample(node_s=50.0, wall_s=2.0)  # the clock jumped back: unknown again
    assert rate.rate() == 1.0 and RATE_WINDOW_S > 0.0
    traj = line(lambda t: 0.1 + 0.0 * t, t_final=3.0, n=31)
    sup = Supervisor(ExecutionConfig(vehicle=BURGER, quick_start=False))
    request = sup.new_goal(Pose(float(traj.states[0, -1]), 0.0, 0.0), 0.0, at_rest(0.0, 0.0)).request
    outcome = dataclasses.replace(outcome_for(request, traj), compute_s=0.3, node_compute_s=1.2)
    sup.plan_finished(outcome, 6.0, at_rest(0.0, 6.0))
    assert sup._latency.lead_s(guided=False) == pytest.approx(2.0 * (1.2 + sup.config.control_period_s))


def test_a_partial_plan_in_motion_takes_over_and_its_optimum_is_asked_for_then():
    """A replan in motion that answers in time with a partial plan (the search's, braking first,
    when the optimum did not come): it takes over as planned, and its optimum follows, planned
    by the whole algorithm (no guess from a rest-to-rest path)."""
    traj = line(lambda t: 0.1 + 0.0 * t, t_final=6.0, n=31)
    sup, now = executing(traj)
    sup.tick(now, at_rest(0.0, now))
    t = 1.0
    planned, _ = traj.at(np.array([t]))
    pose = Pose(float(planned[0, 0]), 0.05, 0.0)
    odom = Odometry(pose, now + t, now + t, 0.1, 0.0)
    fx = sup.tick(now + t, odom)
    assert sup.state is State.REPLANNING and fx.request is not None
    new_plan = in_motion_plan(fx.request)
    partial = dataclasses.replace(accepted(fx.request, new_plan), result=dataclasses.replace(
        accepted(fx.request, new_plan).result, status=PlanStatus.PARTIAL,
        reason="time limit reached; returning the search's path, driven exactly (not optimised)"))
    fx = sup.plan_finished(partial, now + t + 0.2, odom)
    assert any("partial" in m for _, m in fx.logs), fx.logs
    takeover = sup._next.start_s
    tick_s = now + t + 0.2
    while True:
        tick_s += 0.05
        fx = sup.tick(tick_s, Odometry(pose, odom.stamp_s, tick_s, 0.1, 0.0))
        after = sup.after_command(tick_s, Odometry(pose, odom.stamp_s, tick_s, 0.1, 0.0))
        if tick_s >= takeover:
            break
        assert after.request is None
    assert fx.plan is new_plan and sup.state is State.REPLANNING
    assert after.request is not None and after.request.cause == "optimise"
    assert after.request.initial_guess is None


def asking_for_a_prediction_plan():
    """A supervisor driving a line 1 s in, asking for a prediction replan: (it, t0, odometry, effects)."""
    from bomp_ros.decisions.effects import Effects
    from bomp_ros.planning.requests import PlanCause

    traj = line(lambda t: 0.1 + 0.0 * t, t_final=6.0, n=31)
    sup, now = executing(traj)
    sup.tick(now, at_rest(0.0, now))
    odom = drifted(traj, now, 1.0, 0.0)
    sup.tick(now + 1.0, odom)
    fx = sup._replan(Effects(), now + 1.0, odom, PlanCause.PREDICTION, "a moving obstacle left the prediction",
                     sup._follower.guide(0.0))
    return sup, now, odom, fx


def test_a_partial_answer_to_a_prediction_replan_leaves_the_running_plan_to_drive_on():
    """A prediction replan is asked for while the running plan still clears what moved: a
    partial answer (braking, then the search's path) would only be slower, and is not taken."""
    sup, now, odom, fx = asking_for_a_prediction_plan()
    assert fx.request is not None and fx.request.cause == "prediction" and sup.state is State.REPLANNING
    answer = accepted(fx.request, in_motion_plan(fx.request))
    partial = dataclasses.replace(answer, result=dataclasses.replace(answer.result, status=PlanStatus.PARTIAL))
    fx = sup.plan_finished(partial, now + 1.2, odom)
    assert sup.state is State.EXECUTING and sup._next is None and fx.plan is None
    assert any("driving it on" in m for _, m in fx.logs), fx.logs
    assert sup.tick(now + 1.25, odom).command[0] > 0.05


def test_the_worker_makes_ready_what_a_plan_could_not_wait_for_once_idle():
    """NLPs that a plan in a tight budget could not afford to load (`NlpCache.wanted`) are loaded
    between goals, never while one is active."""
    import queue
    import threading

    from bomp_ros.planning.worker import PlanWorker

    loaded = threading.Event()

    class Wanting:
        """A planner whose every plan leaves one NLP wanted."""

        def __init__(self) -> None:
            self.wanted: list = []

        def prebuild_steps(self, vehicle, beta):
            return []

        def wanted_steps(self):
            return [lambda: (self.wanted.clear(), loaded.set())] if self.wanted else []

        def plan(self, problem, initial_guess=None, time_limit_s=None, cancelled=None):
            self.wanted.append("stage2")
            return PlanResult("failed", "time limit reached", problem, out_of_time=True)

    events: queue.SimpleQueue = queue.SimpleQueue()
    goal_active = threading.Event()
    goal_active.set()
    sup = Supervisor(ExecutionConfig(vehicle=BURGER, quick_start=False))
    request = sup.new_goal(Pose(0.5, 0.2, 0.0), 0.0, at_rest(0.0, 0.0)).request
    planner = Wanting()
    worker = PlanWorker(planner, events.put, lambda seq: True)
    try:
        worker.prebuild(BURGER, 0.5, lambda s, error: None, lambda: not goal_active.is_set())
        worker.submit(request)
        events.get(timeout=10.0)
        assert not loaded.wait(0.5) and planner.wanted == ["stage2"], "not while a goal is active"
        goal_active.clear()
        worker.resume_prebuild()  # the node, once idle
        assert loaded.wait(10.0) and planner.wanted == []
    finally:
        worker.shutdown()


def test_an_optional_replan_the_planner_could_not_plan_in_its_time_is_not_asked_again_at_once():
    """The planner answers out of time well within the lead (an NLP it could not load in it):
    asking again at once would loop on the same answer; the running plan drives on."""
    sup, now, odom, fx = asking_for_a_prediction_plan()
    request = fx.request
    unaffordable = PlanOutcome(request, PlanResult("failed", "time limit reached: making an NLP ready would take "
                                                   "about 3.0 s, 0.40 s were left", request.problem, out_of_time=True),
                               compute_s=0.05)
    fx = sup.plan_finished(unaffordable, now + 1.05, odom)
    assert fx.request is None and sup.state is State.EXECUTING and sup.failures_in_row == 0
    assert any("driving the running plan on" in m for _, m in fx.logs), fx.logs
    assert sup.tick(now + 1.1, odom).command[0] > 0.05
