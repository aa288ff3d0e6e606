"""Space-time edges timed as they are driven, for the OMPL space-time peer (`ompl_spacetime`).

An edge from (a, t_a) to (b, t_b) means: stand at a until t_b − D, then drive the project's
shortest Reeds–Shepp path from a to b exactly as `bomp_core.search.drive` drives it (rest to rest
on every piece, under the vehicle's limits), arriving at t_b; D is that drive's duration. A car
begins and ends every edge with its wheels straight, turning them while standing (at the
steer-rate limit; the footprint does not move meanwhile), so that an edge's timing does not
depend on the edge before it; those turns count in D. `Checker.edge_free` checks exactly that
timeline against the obstacles where they are at each instant (`TimedObstacles`, the inflated
footprint of the static OMPL peers), sampled so that no vertex moves more than the check step
relative to any moving obstacle; it rejects an edge whose drive takes longer than t_b − t_a, or
that goes back in time. `timed_motion` drives the same edges one after another, so the plan is
what was checked, at the times it was checked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bomp_core.bench.methods.ompl import Setting, setting
from bomp_core.geometry.motion import speed_bound_mps
from bomp_core.geometry.spacetime import TimedObstacles
from bomp_core.model.problem import PlanningProblem
from bomp_core.model.vehicles import footprint_radius
from bomp_core.ocp.rollout import SAMPLE_STEP_S, Motion, rollout
from bomp_core.search.drive import DriveConfig, UndrivablePath, drive
from bomp_core.search.pieces import Piece
from bomp_core.search.reeds_shepp import reeds_shepp_paths
from bomp_core.search.warmstart import cruise_speed_mps

ARRIVAL_GRID_S = 0.1  # the grid of arrival times on which the goal's rest is checked
TIME_BOUND_FACTOR = 2.0  # t_max: this many times the earliest arrival, plus TIME_BOUND_EXTRA_S
TIME_BOUND_EXTRA_S = 20.0


@dataclass(frozen=True)
class SpaceTime:
    """What the checker needs beyond the static peers' setting: the inflated footprint at the same
    instant, the speed bound (the cruise speed), the earliest and latest arrival searched, the
    drive's sample step (no vertex moves more than the check step relative to a moving obstacle
    between samples), the step of standing samples, and the time the plan starts from (a car
    first turns its wheels straight from the start's steer)."""

    static: Setting
    timed: TimedObstacles
    v_max_mps: float
    t_min_s: float
    t_max_s: float
    drive: DriveConfig
    rest_step_s: float
    t_start_s: float


def space_time(problem: PlanningProblem) -> SpaceTime:
    s = setting(problem)
    timed = TimedObstacles(s.obstacles.footprint, problem.obstacles, problem.motions)
    vehicle = problem.vehicle
    cruise = cruise_speed_mps(vehicle, problem.beta, 1.0)
    reach = footprint_radius(vehicle)
    spin = vehicle.omega_max_radps if not vehicle.is_car else cruise / s.radius_m
    t_min = _shortest_m(problem, s.radius_m) / cruise
    t_max = TIME_BOUND_FACTOR * t_min + TIME_BOUND_EXTRA_S
    far = reach + float(np.max(np.abs(np.concatenate([s.lo, s.hi]))))
    obstacle = max((speed_bound_mps(m, far, t_max) for m in problem.motions), default=0.0)
    step = min(SAMPLE_STEP_S, s.check_step_m / (cruise + spin * reach + obstacle))
    t_start = abs(problem.start.steer_rad or 0.0) / vehicle.steer_rate_max_radps if vehicle.is_car else 0.0
    return SpaceTime(s, timed, cruise, t_min, t_max, DriveConfig(step_s=step),
                     s.check_step_m / obstacle if obstacle > 0 else SAMPLE_STEP_S, t_start)


def _shortest_m(problem: PlanningProblem, radius_m: float) -> float:
    a, b = problem.start.pose.as_array(), problem.goal.pose.as_array()
    return float(reeds_shepp_paths(tuple(a), tuple(b), radius_m)[0].length_m)


def edge_pieces(a: np.ndarray, b: np.ndarray, radius_m: float) -> list[Piece]:
    """The project's shortest Reeds–Shepp path from pose a to pose b."""
    return [Piece(k, d) for k, d in reeds_shepp_paths(tuple(a), tuple(b), radius_m)[0].pieces()]


@dataclass(frozen=True)
class Leg:
    """An edge's drive from its own time 0, and the seconds a car then stands turning its wheels
    straight (0 for a differential drive)."""

    motion: Motion
    straighten_s: float

    @property
    def duration_s(self) -> float:
        return self.motion.t_final_s + self.straighten_s


class Checker:
    """States and edges (see the module doc) against the obstacles at the same instant; counts
    its calls."""

    def __init__(self, problem: PlanningProblem, st: SpaceTime) -> None:
        self.problem, self.st, self.calls = problem, st, 0

    def state_free(self, pose: np.ndarray, t_s: float) -> bool:
        self.calls += 1
        return not self.st.timed.overlaps(np.asarray(pose, dtype=float)[None, :3], t_s)[0]

    def leg(self, a: np.ndarray, b: np.ndarray) -> Leg:
        """The drive from a to b; raises UndrivablePath."""
        p = self.problem
        car = p.vehicle.is_car
        motion = drive(p.vehicle, a, edge_pieces(a, b, self.st.static.radius_m), p.beta, 0.0 if car else None,
                       self.st.drive)
        return Leg(motion, abs(float(motion.commanded[1][-1])) / p.vehicle.steer_rate_max_radps if car else 0.0)

    def edge_free(self, a: np.ndarray, t_a: float, b: np.ndarray, t_b: float) -> bool:
        self.calls += 1
        if not t_b > t_a:
            return False
        try:
            leg = self.leg(a, b)
        except UndrivablePath:
            return False
        go = t_b - leg.duration_s
        if go < t_a:
            return False
        timed, step = self.st.timed, self.st.static.check_step_m
        before = timed.rest_sweep(a, t_a, step, horizon_s=go - t_a)
        after = timed.rest_sweep(b, go + leg.motion.t_final_s, step, horizon_s=leg.straighten_s)
        poses = np.vstack([before.poses, leg.motion.states[:3].T, after.poses])
        times = np.concatenate([before.times_s, go + leg.motion.times_s, after.times_s])
        return not timed.overlaps(poses, times).any()

    def rest_free(self, pose: np.ndarray, t_s: float, horizon_s: float | None = None) -> bool:
        """The footprint at rest at pose from t_s stays clear for horizon_s (REST_HORIZON_S)."""
        step = self.st.static.check_step_m
        rest = (self.st.timed.rest_sweep(np.asarray(pose, dtype=float), t_s, step) if horizon_s is None else
                self.st.timed.rest_sweep(np.asarray(pose, dtype=float), t_s, step, horizon_s=horizon_s))
        return not self.st.timed.overlaps(rest.poses, rest.times_s).any()

    def arrivals(self) -> np.ndarray:
        """The grid times in [t_min, t_max] at which the footprint may come to rest at the goal."""
        goal = self.problem.goal.pose.as_array()
        grid = np.arange(max(self.st.t_min_s, self.st.t_start_s), self.st.t_max_s, ARRIVAL_GRID_S)
        return np.array([t for t in grid if self.state_free(goal, float(t)) and self.rest_free(goal, float(t))])

    def start_free(self) -> bool:
        """The start stays clear while a car turns its wheels straight there."""
        return self.rest_free(self.problem.start.pose.as_array(), 0.0, self.st.t_start_s)

    def path_free(self, states: np.ndarray) -> bool:
        return all(self.edge_free(a[:3], a[3], b[:3], b[3]) for a, b in zip(states, states[1:]))


class _Signals:
    """Commanded samples (time, v, and steer or ω) appended in time order."""

    def __init__(self, t0: float, steer: float) -> None:
        self.times, self.v, self.second = [np.array([t0])], [np.zeros(1)], [np.array([steer])]

    @property
    def now_s(self) -> float:
        return float(self.times[-1][-1])

    @property
    def steer(self) -> float:
        return float(self.second[-1][-1])

    def stand(self, until_s: float, steer_to: float, step_s: float) -> None:
        """At rest until until_s, the second signal moving linearly to steer_to."""
        n = int(math.ceil((until_s - self.now_s) / step_s - 1e-9))
        if n > 0:
            self.times.append(np.linspace(self.now_s, until_s, n + 1)[1:])
            self.v.append(np.zeros(n))
            self.second.append(np.linspace(self.steer, steer_to, n + 1)[1:])

    def drive(self, go_s: float, motion: Motion) -> None:
        self.times.append(go_s + motion.times_s[1:])
        self.v.append(motion.commanded[0][1:])
        self.second.append(motion.commanded[1][1:])


def timed_motion(checker: Checker, states: np.ndarray) -> Motion:
    """The edges between states (x, y, θ, t) driven one after another from the start: standing
    until each edge's drive must begin, then the drive (a car turning its wheels straight
    before the first edge and after each drive, at the steer-rate limit)."""
    problem, st = checker.problem, checker.st
    car = problem.vehicle.is_car
    signals = _Signals(0.0, float(problem.start.steer_rad or 0.0) if car else 0.0)
    signals.stand(st.t_start_s, 0.0, st.drive.step_s)
    for a, b in zip(states, states[1:]):
        leg = checker.leg(a[:3], b[:3])
        go = float(b[3]) - leg.duration_s
        signals.stand(go, 0.0, st.drive.step_s)
        signals.drive(go, leg.motion)
        signals.stand(go + leg.duration_s, 0.0, st.drive.step_s)
    commanded = np.vstack([np.concatenate(signals.v), np.concatenate(signals.second)])
    return rollout(problem.vehicle, np.concatenate(signals.times), problem.start.pose.as_array(), commanded)
