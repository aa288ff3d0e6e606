"""The pybullet TurtleBot3 as a stand-in for the unicycle model: URDF, drive, odometry, contacts."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import shapely

from bomp_core.model.problem import Pose
from bomp_core.model.scenario import SCENARIO_DIR, load_scenario
from bomp_core.model.vehicles import BURGER, WAFFLE_PI, UnicycleModel
from sim.kinematics import unicycle_step
from sim.odometry import OdometryErrors, WheelOdometry
from sim.turtlebot import SimConfig, TurtleBotSim, wheel_speeds
from sim.urdf import robot_geometry, urdf_text

ROBOTS = [BURGER, WAFFLE_PI]
START = Pose(0.1, 0.2, 0.3)
ODOM_EVERY = 4  # physics steps per odometry read: 50 Hz at the default 200 Hz


def planner_like_command(t: float) -> tuple[float, float]:
    """10 s of smooth commands as a planner sends them: ramp up, curve left then right, ramp down.

    The peaks (0.15 m/s, 0.8 rad/s) keep both robots' wheels under the firmware limit.
    """
    s = min(1.0, t / 1.5, max(0.0, (10.0 - t) / 1.5))
    return 0.15 * s, 0.8 * math.sin(2 * math.pi * t / 6.0) * s


def drive_open_loop(sim: TurtleBotSim, seconds: float, command_rate_hz: float = 20.0):
    """Send planner_like_command at command_rate_hz; yield (model pose, ground truth, odometry)."""
    dt = sim.config.time_step_s
    hold = round(1.0 / (command_rate_hz * dt))
    start = sim.ground_truth().pose
    model = np.array([start.x, start.y, start.theta])
    v = omega = 0.0
    for k in range(round(seconds / dt)):
        if k % hold == 0:
            v, omega = planner_like_command(k * dt)
            sim.command(v, omega)
        sim.step()
        model = unicycle_step(model, v, omega, dt)
        if k % ODOM_EVERY == ODOM_EVERY - 1:
            yield model, sim.ground_truth().pose, sim.read_odometry().pose


def pose_error(a: Pose | np.ndarray, b: Pose) -> tuple[float, float]:
    ax, ay, ath = (a.x, a.y, a.theta) if isinstance(a, Pose) else a
    return math.hypot(ax - b.x, ay - b.y), abs(math.remainder(ath - b.theta, 2 * math.pi))


# --- URDF -------------------------------------------------------------------------------------


@pytest.mark.parametrize("model", ROBOTS, ids=lambda m: m.name)
def test_urdf_solids_lie_inside_the_planner_footprint(model: UnicycleModel) -> None:
    g = robot_geometry(model)
    footprint = shapely.Polygon(model.footprint)
    (cx, cy, _), (sx, sy, _) = g.body.center_m, g.body.size_m
    assert footprint.contains(shapely.box(cx - sx / 2, cy - sy / 2, cx + sx / 2, cy + sy / 2))
    for guard in g.wheel_guards:
        (gx, gy, _), (wx, wy, _) = guard.center_m, guard.size_m
        assert footprint.contains(shapely.box(gx - wx / 2, gy - wy / 2, gx + wx / 2, gy + wy / 2))
    # The body fills most of the footprint, so the sim does not miss the planner's collisions.
    assert sx * sy > 0.75 * footprint.area


@pytest.mark.parametrize(
    ("model", "mass_kg", "casters"), [(BURGER, 1.0, 1), (WAFFLE_PI, 1.8, 2)], ids=["burger", "waffle_pi"]
)
def test_urdf_names_masses_and_wheels_follow_robotis(model: UnicycleModel, mass_kg: float, casters: int) -> None:
    root = ET.fromstring(urdf_text(robot_geometry(model)))
    links = {link.get("name") for link in root.iter("link")}
    assert {"base_footprint", "base_link", "wheel_left_link", "wheel_right_link"} <= links
    assert sum(name.startswith("caster_back") for name in links) == casters
    assert (casters == 1) == ("caster_back_link" in links)
    total = sum(float(m.get("value")) for m in root.iter("mass"))
    assert total == pytest.approx(mass_kg, abs=0.002)
    joints = {j.get("name"): j for j in root.iter("joint")}
    assert joints["base_joint"].find("parent").get("link") == "base_footprint"
    for side, sign in (("left", 1), ("right", -1)):
        joint = joints[f"wheel_{side}_joint"]
        assert joint.get("type") == "continuous"
        x, y, z = map(float, joint.find("origin").get("xyz").split())
        assert y == pytest.approx(sign * model.wheel_separation_m / 2)
        assert z + 0.010 == pytest.approx(model.wheel_radius_m)  # axle at wheel radius above the floor


# --- drive ------------------------------------------------------------------------------------


def test_wheel_speeds_split_and_clamp_like_the_firmware() -> None:
    left, right = wheel_speeds(0.1, 1.0, BURGER, max_wheel_radps=8.0)
    assert (left, right) == pytest.approx(((0.1 - 0.08) / 0.033, (0.1 + 0.08) / 0.033))
    # v is clamped to v_max first, then each wheel to the firmware limit.
    assert wheel_speeds(1.0, 0.0, BURGER, 100.0) == pytest.approx((0.22 / 0.033,) * 2)
    assert wheel_speeds(0.22, 2.84, BURGER, 8.0) == pytest.approx(((0.22 - 2.84 * 0.08) / 0.033, 8.0))


@pytest.mark.parametrize("model", ROBOTS, ids=lambda m: m.name)
def test_open_loop_ground_truth_follows_the_unicycle_model(model: UnicycleModel) -> None:
    """10 s, 1.3 m of planner-like commands at 20 Hz: ground truth within 1 cm and 0.01 rad.

    Why that tolerance: the one deliberate departure from the unicycle is the wheels' spin-up
    limit (2.5 m/s² at the rim); against 20 Hz command steps it lags well under a millimetre
    (measured: 0.9 mm, 2 mrad). 1 cm / 0.01 rad leaves room for solver noise yet is below the
    TurtleBot3 scenario's goal tolerance (2 cm, 0.1 rad) and its ~1.5 cm planned clearance, so a
    sim that passes can be trusted to reproduce what the planner predicted.
    """
    with TurtleBotSim(model, [], START) as sim:
        errors = [pose_error(m, truth) for m, truth, _ in drive_open_loop(sim, 10.0)]
        final = sim.ground_truth().pose
    worst_m, worst_rad = np.max(errors, axis=0)
    assert worst_m < 0.01 and worst_rad < 0.01, (worst_m, worst_rad)
    assert math.hypot(final.x - START.x, final.y - START.y) > 0.5  # it really drove somewhere


def test_step_command_lags_the_model_by_the_spin_up_distance() -> None:
    """From rest, a 0.2 m/s step: the robot trails the model by v²/(2a), a = spin-up limit x r."""
    config = SimConfig()
    with TurtleBotSim(BURGER, [], Pose(0, 0, 0), config) as sim:
        for _ in range(round(3.0 / config.time_step_s)):
            sim.command(0.2, 0.0)
            sim.step()
        truth = sim.ground_truth()
    accel = BURGER.wheel_accel_max_radps2 * BURGER.wheel_radius_m
    expected_lag = 0.2**2 / (2 * accel)
    assert 0.6 - truth.pose.x == pytest.approx(expected_lag, abs=0.002)
    assert abs(truth.pose.y) < 0.002 and abs(truth.pose.theta) < 0.005
    assert truth.v_mps == pytest.approx(0.2, abs=0.002)


def test_command_timeout_stops_the_robot() -> None:
    config = SimConfig()
    with TurtleBotSim(BURGER, [], Pose(0, 0, 0), config) as sim:
        sim.command(0.15, 0.0)  # once, then silence
        sim.step(round(0.4 / config.time_step_s))
        assert sim.ground_truth().v_mps == pytest.approx(0.15, abs=0.005)
        assert not sim.stopped_by_timeout
        sim.step(round(1.6 / config.time_step_s))
        truth = sim.ground_truth()
        assert sim.stopped_by_timeout
    assert abs(truth.v_mps) < 1e-3 and abs(truth.omega_radps) < 1e-3
    # It drove only until the 0.5 s timeout (plus spin-up and braking): about 0.15 m/s x 0.5 s.
    assert truth.pose.x == pytest.approx(0.075, abs=0.01)


def test_runs_are_deterministic() -> None:
    def final_pose() -> Pose:
        with TurtleBotSim(WAFFLE_PI, [], START) as sim:
            for _ in drive_open_loop(sim, 3.0):
                pass  # drive to the end; only the final pose is compared
            return sim.ground_truth().pose

    assert final_pose() == final_pose()


# --- odometry ---------------------------------------------------------------------------------


@pytest.mark.parametrize("model", ROBOTS, ids=lambda m: m.name)
def test_exact_odometry_matches_ground_truth(model: UnicycleModel) -> None:
    with TurtleBotSim(model, [], START) as sim:
        errors = [pose_error(odom, truth) for _, truth, odom in drive_open_loop(sim, 10.0)]
    worst_m, worst_rad = np.max(errors, axis=0)
    # Only the 4096-tick encoders and 50 Hz midpoint integration separate them.
    assert worst_m < 0.003 and worst_rad < 0.005, (worst_m, worst_rad)


@pytest.mark.parametrize("model", ROBOTS, ids=lambda m: m.name)
def test_turns_at_the_wheels_acceleration_limit_do_not_slip(model: UnicycleModel) -> None:
    """Six turns in place at full yaw rate, each spun up and braked at the wheels' limit (the
    search's paths do this): the exact odometry still matches the truth. With Bullet's solver at
    50 iterations this run ended 11 mrad (burger) and 1.1 mrad (waffle_pi) off; now 0.1 and 0.02."""
    config = SimConfig()
    hold = round(0.05 / config.time_step_s)
    turns = [(model.omega_max_radps, 10), (0.0, 5), (-model.omega_max_radps, 10), (0.0, 5)] * 3
    with TurtleBotSim(model, [], START, config) as sim:
        for k, omega in enumerate(np.repeat([w for w, _ in turns], [n * hold for _, n in turns])):
            sim.command(0.0, omega)
            sim.step()
            if k % ODOM_EVERY == ODOM_EVERY - 1:
                odom = sim.read_odometry()
        for _ in range(40):
            sim.command(0.0, 0.0)
            sim.step(ODOM_EVERY)
            odom = sim.read_odometry()
        truth = sim.ground_truth()
    assert abs(truth.omega_radps) < 1e-3
    position_m, heading_rad = pose_error(odom.pose, truth.pose)
    assert position_m < 0.001 and heading_rad < 0.001, (position_m, heading_rad)


def test_wheel_radius_error_scales_odometry_distance() -> None:
    error_m = 0.001  # the odometry believes 34 mm wheels: 3 % too far
    with TurtleBotSim(BURGER, [], Pose(0, 0, 0), odometry_errors=OdometryErrors(wheel_radius_error_m=error_m)) as sim:
        for k in range(600):
            sim.command(0.2, 0.0)
            sim.step()
            if k % ODOM_EVERY == ODOM_EVERY - 1:
                odom = sim.read_odometry()
        truth = sim.ground_truth()
    assert odom.pose.x == pytest.approx(truth.pose.x * (1 + error_m / BURGER.wheel_radius_m), abs=0.002)


def test_odometry_errors_make_it_drift_from_ground_truth() -> None:
    errors = OdometryErrors(
        wheel_separation_error_m=0.008, encoder_noise_std_rad=0.002, heading_random_walk_rad_per_sqrt_m=0.02, seed=3
    )
    with TurtleBotSim(BURGER, [], START, odometry_errors=errors) as sim:
        drift = [pose_error(odom, truth) for _, truth, odom in drive_open_loop(sim, 10.0)]
    worst_m, worst_rad = np.max(drift, axis=0)
    # The heading swings by about 1.5 rad; a 5 % wrong separation alone misreads that by 0.075.
    assert worst_m > 0.01 and worst_rad > 0.03, (worst_m, worst_rad)
    assert drift[-1][0] > 5 * drift[len(drift) // 10][0]  # and the position error accumulates


def test_odometry_noise_is_seeded() -> None:
    def run(seed: int) -> Pose:
        errors = OdometryErrors(encoder_noise_std_rad=0.01, heading_random_walk_rad_per_sqrt_m=0.05, seed=seed)
        odom = WheelOdometry(0.033, 0.16, Pose(0, 0, 0), errors)
        for k in range(200):
            state = odom.update(0.1 * k, 0.12 * k, 0.02)
        return state.pose

    assert run(1) == run(1)
    assert run(1) != run(2)


# --- contacts ---------------------------------------------------------------------------------

WALL = np.array([[0.5, -0.3], [0.7, -0.3], [0.7, 0.3], [0.5, 0.3]])


def drive(sim: TurtleBotSim, v: float, seconds: float) -> list:
    events = []
    for _ in range(round(seconds / sim.config.time_step_s)):
        sim.command(v, 0.0)
        events += sim.step()
    return events


@pytest.mark.parametrize("model", ROBOTS, ids=lambda m: m.name)
def test_driving_into_an_obstacle_counts_each_contact_once(model: UnicycleModel) -> None:
    front_m = max(x for x, _ in model.footprint)
    with TurtleBotSim(model, [np.array([[9, 9], [10, 9], [10, 10]]), WALL], Pose(0, 0, 0)) as sim:
        first = drive(sim, 0.1, 6.0)  # reaches the wall after ~4.5 s and keeps pushing
        assert len(first) == 1 and first[0].obstacle_index == 1
        # The contact begins where the planner's footprint meets the wall (body inset ≤ 2 mm).
        assert first[0].point_m[0] == pytest.approx(0.5, abs=0.002)
        assert sim.ground_truth().pose.x + front_m == pytest.approx(0.5, abs=0.003)
        drive(sim, -0.1, 1.0)
        assert sim.contact_count == 1
        drive(sim, 0.1, 2.0)
        assert sim.contact_count == 2


@pytest.mark.parametrize("model", ROBOTS, ids=lambda m: m.name)
def test_passing_close_beside_an_obstacle_is_no_contact(model: UnicycleModel) -> None:
    """5 mm of lateral clearance to the footprint: the wheels must not reach past it."""
    side = max(y for _, y in model.footprint) + 0.005
    rail = np.array([[-0.3, side], [1.0, side], [1.0, side + 0.1], [-0.3, side + 0.1]])
    with TurtleBotSim(model, [rail], Pose(0, 0, 0)) as sim:
        drive(sim, 0.2, 3.0)
        assert sim.ground_truth().pose.x > 0.5
        assert sim.contact_count == 0


def test_tb3_scenario_world_loads_and_start_is_free() -> None:
    problem = load_scenario(SCENARIO_DIR / "tb3_experiment.yaml")
    with TurtleBotSim(BURGER, problem.obstacles, problem.start.pose) as sim:
        sim.step(200)
        assert sim.contact_count == 0
        assert pose_error(problem.start.pose, sim.ground_truth().pose)[0] < 0.001
