"""Seeded scenes with moving obstacles, for tests and `bomp bench --cases moving`.

TurtleBot3 (burger) in a 1.2 m corridor, 3.4 m from start to goal:
- `corridor_crossing`: a person (0.35 m box) crosses the corridor through a side passage about
  when the robot gets there;
- `corridor_head_on`: a box comes head-on along the corridor;
- `corridor_slow_ahead`: a box drives slowly ahead of the robot, the same way;
- `corridor_goal_crossing`: a person crosses the corridor over the goal about when the robot
  would arrive.
The car (the paper's): `parking_pedestrian`, a perpendicular park (`scenes.perpendicular_parking`)
with a pedestrian crossing the aisle between the car and its slot.

Every obstacle's motion is a constant velocity; each scene clears the start footprint at t = 0.

    from bomp_core.bench.moving_scenes import moving_set
    problems = moving_set()  # the bench's 20 + 20 scenes
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from bomp_core.bench.scenes import CAR, box, perpendicular_parking
from bomp_core.geometry.motion import STATIC, ConstantVelocity
from bomp_core.model.problem import Goal, PlanningProblem, Pose, Start, endpoint_collision
from bomp_core.model.vehicles import BURGER

CORRIDOR_HALF_WIDTH_M = 0.6
START_X_M, GOAL_X_M = 0.3, 3.7
NOMINAL_SPEED_MPS = 0.2  # the burger's cruise, for timing the meetings
WALL_M = 0.1


def _walls(gaps: list[tuple[float, float]]) -> list[np.ndarray]:
    """Both corridor walls from x = −0.5 to 4.5, with passages [a, b] through both."""
    edges = sorted([-0.5, 4.5] + [v for gap in gaps for v in gap])
    out = []
    for a, b in zip(edges[::2], edges[1::2]):
        for y in (CORRIDOR_HALF_WIDTH_M + WALL_M / 2, -CORRIDOR_HALF_WIDTH_M - WALL_M / 2):
            out.append(box(0.5 * (a + b), y, b - a, WALL_M, 0.0))
    return out


Mover = tuple[np.ndarray, tuple[float, float]]  # a polygon at t = 0 and its velocity


def _corridor(name: str, walls: list[np.ndarray], movers: list[Mover]) -> PlanningProblem:
    obstacles = walls + [m for m, _ in movers]
    motions = [STATIC] * len(walls) + [ConstantVelocity(v) for _, v in movers]
    start = Start(Pose(START_X_M, 0.0, 0.0))
    goal = Goal(Pose(GOAL_X_M, 0.0, 0.0), 0.05, 0.1)
    problem = PlanningProblem(BURGER, start, goal, tuple(obstacles), 0.05, name=name, motions=tuple(motions))
    blocked = endpoint_collision(problem)
    if blocked is not None:
        raise ValueError(f"{name}: {blocked}")
    return problem


def _crosser(rng: np.random.Generator, x_c: float, size_m: float) -> Mover:
    """A box crossing the corridor at x_c, at the centre line about when the robot gets there."""
    speed = rng.uniform(0.15, 0.3)
    meet = (x_c - START_X_M) / NOMINAL_SPEED_MPS + rng.uniform(-2.0, 2.0)
    side = 1.0 if rng.random() < 0.5 else -1.0
    y0 = side * speed * meet
    return box(x_c, y0, size_m, size_m, 0.0), (0.0, -side * speed)


def corridor_crossing(seed) -> PlanningProblem:
    rng = np.random.default_rng(seed)
    x_c = rng.uniform(1.3, 2.7)
    return _corridor(f"corr_cross_{seed}", _walls([(x_c - 0.45, x_c + 0.45)]), [_crosser(rng, x_c, 0.35)])


def corridor_goal_crossing(seed) -> PlanningProblem:
    rng = np.random.default_rng(seed)
    x_c = GOAL_X_M + rng.uniform(-0.1, 0.1)
    return _corridor(f"corr_goal_{seed}", _walls([(x_c - 0.45, x_c + 0.45)]), [_crosser(rng, x_c, 0.35)])


def corridor_head_on(seed) -> PlanningProblem:
    rng = np.random.default_rng(seed)
    mover = box(4.3 + rng.uniform(0.0, 0.5), rng.uniform(-0.15, 0.15), 0.3, 0.3, 0.0)
    return _corridor(f"corr_headon_{seed}", _walls([]), [(mover, (-rng.uniform(0.1, 0.2), 0.0))])


def corridor_slow_ahead(seed) -> PlanningProblem:
    rng = np.random.default_rng(seed)
    mover = box(0.9 + rng.uniform(0.0, 0.3), rng.uniform(-0.1, 0.1), 0.3, 0.3, 0.0)
    return _corridor(f"corr_slow_{seed}", _walls([]), [(mover, (rng.uniform(0.04, 0.1), 0.0))])


def parking_pedestrian(seed, n_cars: int = 8) -> PlanningProblem:
    """A perpendicular park with a pedestrian (0.6 m) crossing the aisle between car and slot,
    about when the car gets there."""
    rng = np.random.default_rng(seed)
    lot = perpendicular_parking(n_cars, seed)
    sx, gx = lot.start.pose.x, lot.goal.pose.x
    aisle_y = lot.start.pose.y
    # Ahead of the car's front (not through the car where it stands), before the slot.
    ahead = CAR.front_m + rng.uniform(1.5, max(1.5, min(4.0, abs(gx - sx) - CAR.front_m - 0.5)))
    x_c = sx + math.copysign(ahead, gx - sx)
    speed = rng.uniform(1.0, 1.4)
    meet = ahead / 1.0 + rng.uniform(-1.0, 1.0)
    side = 1.0 if rng.random() < 0.5 else -1.0
    pedestrian = box(x_c, aisle_y + side * speed * meet, 0.6, 0.6, 0.0)
    problem = replace(lot, obstacles=lot.obstacles + (pedestrian,), name=f"park_ped_{seed}",
                      motions=(STATIC,) * len(lot.obstacles) + (ConstantVelocity((0.0, -side * speed)),))
    blocked = endpoint_collision(problem)
    if blocked is not None:
        raise ValueError(f"{problem.name}: {blocked}")
    return problem


TB3_FAMILIES = (corridor_crossing, corridor_head_on, corridor_slow_ahead, corridor_goal_crossing)


def moving_set(seeds: int = 5, car_seeds: int = 20) -> list[PlanningProblem]:
    """The bench's scenes: every TurtleBot3 family on `seeds` seeds, the car on `car_seeds`."""
    tb3 = [family(seed) for seed in range(seeds) for family in TB3_FAMILIES]
    return tb3 + [parking_pedestrian(seed) for seed in range(car_seeds)]


def family_of(name: str) -> str:
    return "car" if name.startswith("park_") else "tb3"


def max_speed_mps(problem: PlanningProblem) -> float:
    """The fastest obstacle's speed (for tables)."""
    return max((math.hypot(*m.velocity_mps) for m in problem.motions if isinstance(m, ConstantVelocity)), default=0.0)
