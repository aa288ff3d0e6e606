"""Never standing in the way of what moves: a robot that a predicted obstacle would run into where
it stands drives out of the way (`bomp_ros.execution.evasion`), and the supervisor does so
wherever it would stop; judged on the integrated motion against the obstacle's true motion."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bomp_core.geometry.motion import ConstantVelocity
from bomp_core.model.problem import Pose
from bomp_core.model.vehicles import BURGER, footprint_array
from bomp_ros.decisions.supervisor import Supervisor
from bomp_ros.decisions.transitions import Ask, Decision, Move, NoHandover, NoHandoverWhy, Phase, decide
from bomp_ros.execution.evasion import way_out
from bomp_ros.params import ExecutionConfig
from bomp_ros.planning.requests import PlanCause
from bomp_ros.world.odometry import Odometry
from bomp_ros.world.plan_check import ObstaclesInForce
from sim.moving_obstacles import MovingObstacle, clearance
from plans import at_rest, executing, line

FOOT = footprint_array(BURGER)
BOX = np.array([[-0.15, -0.15], [0.15, -0.15], [0.15, 0.15], [-0.15, 0.15]])
WALLS = (np.array([[-2.0, 0.6], [5.0, 0.6], [5.0, 0.7], [-2.0, 0.7]]),
         np.array([[-2.0, -0.7], [5.0, -0.7], [5.0, -0.6], [-2.0, -0.6]]))
HORIZON_S = 5.0


def in_force(centre, velocity, t0_s: float = 0.0, walls=WALLS) -> ObstaclesInForce:
    items = tuple((k + 1, w) for k, w in enumerate(walls)) + ((9, BOX + np.asarray(centre, dtype=float)),)
    return ObstaclesInForce(items, 1, ((0.0, 0.0),) * len(walls) + (tuple(velocity),), t0_s, HORIZON_S)


def truth_of(motion, start_s: float, until_s: float) -> np.ndarray:
    """(t, x, y, θ) rows of the motion from start_s, then at rest at its end until until_s."""
    times = np.arange(0.0, until_s - start_s, 0.02)
    states, _ = motion.at(np.minimum(times, motion.t_final_s))
    return np.column_stack([start_s + times, states[:3].T])


@pytest.mark.parametrize("velocity", [(-0.3, 0.0), (0.0, -0.3), (-0.2, 0.15)], ids=["head-on", "crossing", "slanted"])
def test_a_robot_in_a_movers_way_gets_out_of_it(velocity):
    centre = -np.array(velocity) / np.hypot(*velocity) * 0.9  # 0.9 m away, coming straight at it
    obstacles = in_force(centre, velocity, walls=WALLS if velocity[1] == 0.0 else ())
    out = way_out(obstacles, BURGER, np.zeros(3), (0.0, 0.0), 0.0, 3.0)
    assert not out.stop and out.clear, out.description
    truth = truth_of(out.motion, 0.0, HORIZON_S)
    judged = clearance(truth, FOOT, [MovingObstacle(9, BOX + centre, ConstantVelocity(velocity))])
    assert judged.contacts == 0 and judged.min_m >= 0.03
    standing = truth.copy()
    standing[:, 1:] = 0.0
    assert clearance(standing, FOOT, [MovingObstacle(9, BOX + centre, ConstantVelocity(velocity))]).contacts > 0


def test_a_robot_out_of_a_movers_way_stops_where_it_is():
    passing = in_force((1.0, -1.0), (0.0, 0.3), walls=())  # crosses 1 m ahead
    out = way_out(passing, BURGER, np.zeros(3), (0.0, 0.0), 0.0, 2.0)
    assert out.stop and out.clear
    assert way_out(ObstaclesInForce(), BURGER, np.zeros(3), (0.1, 0.0), 0.0, 2.0).stop


def test_the_decision_to_stop_is_to_evade_where_standing_would_meet_a_mover():
    contact = NoHandover(NoHandoverWhy.CONTACT_FIRST, "")
    assert decide(Phase.EXECUTING, Ask(PlanCause.OBSTACLE), contact, 1.2, 1.0, 0.05, rest_clear=False) == Decision(Move.EVADE)
    assert decide(Phase.EXECUTING, Ask(PlanCause.OBSTACLE), contact, 1.2, 1.0, 0.05) == Decision(Move.STOP_NOW)
    not_driving = NoHandover(NoHandoverWhy.NOT_DRIVING, "")
    assert decide(Phase.PLANNING, Ask(PlanCause.GOAL), not_driving, math.inf, 0.0, 0.05, False) == Decision(Move.EVADE)
    # Drift before a contact 3 s on drives on to stop before it, unless it would stand there in a
    # moving obstacle's way: then it stops (or gets out of the way) now.
    assert decide(Phase.EXECUTING, Ask(PlanCause.DRIFT), contact, 4.0, 1.0, 0.05) == Decision(Move.STOP_AHEAD, 3.5)
    assert decide(Phase.EXECUTING, Ask(PlanCause.DRIFT), contact, 4.0, 1.0, 0.05, True, False) == Decision(Move.STOP_NOW)
    assert decide(Phase.EXECUTING, Ask(PlanCause.DRIFT), contact, 4.0, 1.0, 0.05, False, False) == Decision(Move.EVADE)
    # A handover in time needs no stop at all, whatever standing would meet.
    assert decide(Phase.EXECUTING, Ask(PlanCause.DRIFT), None, math.inf, 1.0, 0.05, False) == Decision(Move.IN_MOTION)


def closed_loop(sup: Supervisor, pose: np.ndarray, box: MovingObstacle, until_s: float,
                period_s: float = 0.05) -> np.ndarray:
    """Tick the supervisor, drive its commands exactly (a unicycle, held for each period), give it
    the box's true polygon at 10 Hz with its velocity; the planner never answers. (t, x, y, θ) rows."""
    rows, command, t = [], (0.0, 0.0), 0.0
    velocity = box.motion.velocity_mps
    while t < until_s:
        odom = Odometry(Pose(*pose), t, t, command[0], command[1])
        if round(t / period_s) % 2 == 0:
            sup.set_obstacles(((9, box.at(t)),), 1 + round(t / period_s), t, odom, (velocity,), HORIZON_S)
        fx = sup.tick(t, odom)
        command = fx.command if fx.command is not None else command
        for _ in range(10):  # exact enough at 5 ms steps
            pose = pose + 0.1 * period_s * np.array([command[0] * math.cos(pose[2]), command[0] * math.sin(pose[2]),
                                                      command[1]])
            rows.append((t, *pose))
            t += 0.1 * period_s
    return np.array(rows)


def test_a_robot_planning_from_rest_gets_out_of_a_movers_way_untouched():
    sup = Supervisor(ExecutionConfig(vehicle=BURGER, quick_start=False))
    sup.new_goal(Pose(2.0, 0.0, 0.0), 0.0, Odometry(Pose(0.0, 0.0, 0.0), 0.0, 0.0))
    box = MovingObstacle(9, BOX + (1.2, 0.0), ConstantVelocity((-0.3, 0.0)))  # on it in about 3 s
    truth = closed_loop(sup, np.zeros(3), box, 10.0)
    judged = clearance(truth, FOOT, [box])
    assert judged.contacts == 0 and judged.min_m > 0.0
    assert np.max(np.abs(truth[:, 2])) > 0.2, "it stepped aside"
    assert sup.phase is Phase.STOPPING or sup.phase is Phase.REPLANNING_AT_REST, sup.phase


def test_a_late_replan_stops_while_stopping_is_safe_rather_than_drive_on_toward_a_mover():
    # A box crosses the robot's line about when the robot gets there. The obstacle replan in
    # motion comes late; the next try would be known late only with the robot in the box's way,
    # so it stops now, where the box passes ahead of it.
    traj = line(lambda t: 0.2 + 0.0 * t, t_final=10.0, n=31)
    sup, now = executing(traj)
    sup.tick(now, at_rest(0.0, now))
    sup._latency.record(2.0, guided=False)  # a lead of 4 s
    crossing, t = (0.0, 0.3), now + 0.5
    box = BOX + (1.6, -2.55)  # on the line in 8.5 s
    horizon_s = 12.0
    fx = sup.set_obstacles(((9, box),), 1, t, odometry_on(traj, now, t), (crossing,), horizon_s)
    assert fx.request is not None and fx.request.cause == "obstacle" and sup.phase is Phase.REPLANNING_IN_MOTION
    late = sup._handover.at_s + 0.05
    odom = odometry_on(traj, now, late)
    fx = sup.tick(late, odom)
    assert fx.command == (0.0, 0.0) and sup.phase is not Phase.REPLANNING_IN_MOTION, fx.logs
    assert any("stopping while standing here is safe" in line for _, line in fx.logs), fx.logs
    mover = MovingObstacle(9, box - np.array(crossing) * t, ConstantVelocity(crossing))  # at time 0
    standing = np.array([(late + s, odom.pose.x, 0.0, 0.0) for s in np.arange(0.0, horizon_s, 0.02)])
    assert clearance(standing, FOOT, [mover]).contacts == 0
    assert clearance(truth_of(traj, now, late + horizon_s), FOOT, [mover]).contacts > 0  # driven on


def odometry_on(traj, start_s: float, t_s: float) -> Odometry:
    x = float(traj.at(np.array([t_s - start_s]))[0][0, 0])
    return Odometry(Pose(x, 0.0, 0.0), t_s, t_s, 0.2, 0.0)
