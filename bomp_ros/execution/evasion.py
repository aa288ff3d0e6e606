"""Out of the way of what moves: whether the robot, stopped where it is, stays clear of every
predicted obstacle for as long as it would stand there, and where it would not, a short evasive
motion after which it does.

The candidates are the stop itself, then short motions from the robot's state: backing off,
driving on, and (a differential drive) a turn in place of 45° or 90° either way and a step on
(or back) from there. Each is a `Motion` of the robot's commands, ramped from the twist it has now within the
wheels' acceleration limit and held within every bound, that ends at rest. Each is checked with
the plan check (`ObstaclesInForce.first_collision`): against everything with the footprint as it
is, against the moving obstacles with the footprint grown by CLEARANCE_M, and then at rest at its
end for the rest of the time it must stand. The stop is chosen where it stays clear; else, of the
candidates that stay clear over the prediction, the shortest that would stay clear for LASTING_S
if the predictions held that long, else the one that would stay clear longest; when none stays
clear, the one whose first contact comes latest.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from bomp_core.geometry.footprint import inflate_convex
from bomp_core.model.vehicles import VehicleModel, footprint_array
from bomp_core.ocp.rollout import SAMPLE_STEP_S, Motion, rollout
from bomp_ros.world.plan_check import ObstaclesInForce

# Kept from a moving obstacle's prediction by every candidate: its polygons come at 10 Hz from a
# tracker, and the robot does not start the motion exactly where odometry last put it.
CLEARANCE_M = 0.05
# Each change of command is ramped over this: from full speed one way to full speed the other
# way and a turn, a TurtleBot3's wheels stay within 2.5 m/s² (their limit); a car's, over CAR_RAMP_S.
RAMP_S = 0.3
CAR_RAMP_S = 1.0
# Each candidate starts at odometry's stamp with the robot holding its twist this long: odometry's
# age, the candidates' checks (tenths of a second on a loaded machine) and a control period go by
# before its first command is sent, and the robot drives on meanwhile.
HOLD_S = 0.3
# Shares of the limits the candidates drive at (the rest is headroom for the follower's catch-up).
SPEED_SHARE = 0.9
CRUISE_S = (1.0, 2.0, 3.0)
# Clear candidates are ranked by how long they stay clear of the predictions, up to this.
LASTING_S = 20.0

STOP_DESCRIPTION = "stop where it is"
Segment = tuple[float, float, float]  # (v m/s, ω rad/s or steering angle rad, seconds held)


@dataclass(frozen=True)
class Evasion:
    """A candidate, checked: its motion from node time start_s, and its first contact."""

    description: str
    motion: Motion
    contact_s: float  # after the motion's start, over it and the rest after it; inf: none
    stop: bool = False  # the stop where the robot is, not an evasive motion

    @property
    def clear(self) -> bool:
        return math.isinf(self.contact_s)


def _unicycle_segments(vehicle: VehicleModel) -> list[tuple[str, tuple[Segment, ...]]]:
    """Straight on and back, and after a turn in place of 45° or 90° either way, on (or back)."""
    rim = vehicle.wheel_rim_speed_max_mps
    v = SPEED_SHARE * min(vehicle.v_max_mps, rim)
    w_turn = SPEED_SHARE * min(vehicle.omega_max_radps, rim / (0.5 * vehicle.wheel_separation_m))
    out: list[tuple[str, tuple[Segment, ...]]] = []
    for cruise_s in CRUISE_S:
        m = f"{v * cruise_s:.2f} m"
        out += [(f"back off {m}", ((-v, 0.0, cruise_s),)), (f"drive on {m}", ((v, 0.0, cruise_s),))]
        for sign in (1.0, -1.0):
            for degrees, direction, forward in ((45, "ahead ", 1.0), (45, "behind ", -1.0), (90, "", 1.0)):
                # The ramps either side of the turn turn RAMP_S × w_turn of it.
                turn_s = max(math.radians(degrees) / w_turn - RAMP_S, 0.0)
                side = "left" if sign * forward > 0.0 else "right"
                out.append((f"step {m} {direction}to the {side}",
                            ((0.0, sign * w_turn, turn_s), (forward * v, 0.0, cruise_s))))
    return out


def _car_segments(vehicle: VehicleModel, steer_rad: float) -> list[tuple[str, tuple[Segment, ...]]]:
    v = SPEED_SHARE * vehicle.v_max_mps
    return [(f"{name} {v * cruise_s:.1f} m", ((sign * v, steer_rad, cruise_s),))
            for cruise_s in CRUISE_S for sign, name in ((-1.0, "back off"), (1.0, "drive on"))]


def candidate_motion(vehicle: VehicleModel, pose: np.ndarray, twist: tuple[float, float],
                     segments: tuple[Segment, ...]) -> Motion:
    """The motion from pose (x, y, θ) and twist (v, ω; for a car v and the steering angle): the
    twist held for HOLD_S, then each segment's commands in turn, ramped between them, then ramped
    to rest. A car's steering angle stays where it is (it is not ramped to rest)."""
    ramp_s = CAR_RAMP_S if vehicle.is_car else RAMP_S
    # The robot holds its twist until the motion's first command goes out (`HOLD_S`).
    knots_t, knots_u = [0.0, HOLD_S], [np.asarray(twist, dtype=float)] * 2
    for v, u, held_s in segments:
        knots_t += [knots_t[-1] + ramp_s, knots_t[-1] + ramp_s + held_s]
        knots_u += [np.array([v, u])] * 2
    rest = np.array([0.0, knots_u[-1][1] if vehicle.is_car else 0.0])
    knots_t.append(knots_t[-1] + ramp_s)
    knots_u.append(rest)
    times = np.unique(np.concatenate([np.arange(0.0, knots_t[-1], SAMPLE_STEP_S), knots_t]))
    signals = np.array([np.interp(times, knots_t, [u[k] for u in knots_u]) for k in range(2)])
    return rollout(vehicle, times, np.asarray(pose[:3], dtype=float), signals)


def _clipped(vehicle: VehicleModel, twist: tuple[float, float]) -> tuple[float, float]:
    """(v, ω) (a car: v and the steering angle) within their bounds."""
    bound = (vehicle.v_max_mps, vehicle.steer_max_rad if vehicle.is_car else vehicle.omega_max_radps)
    return float(np.clip(twist[0], -bound[0], bound[0])), float(np.clip(twist[1], -bound[1], bound[1]))


def _grown(vehicle: VehicleModel) -> VehicleModel:
    return dataclasses.replace(vehicle, footprint=tuple(map(tuple, inflate_convex(footprint_array(vehicle), CLEARANCE_M))))


def checked(obstacles: ObstaclesInForce, moving: ObstaclesInForce, vehicle: VehicleModel, description: str,
            motion: Motion, start_s: float, stand_s: float) -> Evasion:
    """The candidate motion from node time start_s, checked (moving: obstacles' moving items);
    then at rest at its end until stand_s after start_s."""
    grown = _grown(vehicle)
    hits = [hit[1] for hit in (obstacles.first_collision(motion, vehicle, start_s),
                               moving.first_collision(motion, grown, start_s)) if hit is not None]
    if hits:
        return Evasion(description, motion, min(hits))
    end_s = motion.t_final_s
    rest_s = moving.rest_contact_s(grown, motion.states[:3, -1], start_s + end_s, stand_s - end_s)
    return Evasion(description, motion, end_s + rest_s)


def stopped(obstacles: ObstaclesInForce, vehicle: VehicleModel, pose: np.ndarray, twist: tuple[float, float],
            start_s: float, stand_s: float) -> Evasion:
    """The stop from pose and twist at node time start_s, checked against the moving obstacles
    until stand_s after start_s (nothing moving: clear, unchecked)."""
    twist = _clipped(vehicle, twist)
    stop = candidate_motion(vehicle, pose, twist, ())
    if not obstacles.motions:
        return Evasion(STOP_DESCRIPTION, stop, math.inf, stop=True)
    found = checked(obstacles, obstacles.moving_only(), vehicle, STOP_DESCRIPTION, stop, start_s, stand_s)
    return dataclasses.replace(found, stop=True)


def way_out(obstacles: ObstaclesInForce, vehicle: VehicleModel, pose: np.ndarray, twist: tuple[float, float],
            start_s: float, stand_s: float) -> Evasion:
    """The stop (`stopped`) if it stays clear; else the first evasive candidate that stays clear
    over the whole prediction; else, of them all, the one whose contact comes latest."""
    best = stopped(obstacles, vehicle, pose, twist, start_s, stand_s)
    if best.clear:
        return best
    twist = _clipped(vehicle, twist)
    moving = obstacles.moving_only()
    segments = _car_segments(vehicle, twist[1]) if vehicle.is_car else _unicycle_segments(vehicle)
    # Backing off before a box that comes on only puts it off: of the clear candidates, the first
    # that stays clear of the predictions for LASTING_S, else the one that stays clear longest.
    lasting = dataclasses.replace(moving, horizon_s=max(moving.horizon_s, LASTING_S))
    clear: list[tuple[float, Evasion]] = []
    for description, segs in segments:
        found = checked(obstacles, lasting, vehicle, description, candidate_motion(vehicle, pose, twist, segs),
                        start_s, math.inf)
        if found.clear:
            return found
        if found.contact_s > found.motion.t_final_s + moving.horizon_s:  # clear over the prediction
            clear.append((found.contact_s, dataclasses.replace(found, contact_s=math.inf)))
        elif found.contact_s > best.contact_s:
            best = found
    return max(clear, key=lambda c: c[0])[1] if clear else best
