"""Seeded scene families for tests and `bomp bench --cases hard`: parking lots, turn-rounds,
narrow passages, non-convex walls, cluttered TurtleBot3 rooms, and far-away copies.

Every generator takes a seed (anything `numpy.random.default_rng` accepts) and returns the same
`PlanningProblem` for the same arguments. Parked cars have the paper car's footprint; every
obstacle is placed so that the start and goal footprints clear it by at least the safety margin
(checked, `ValueError` otherwise). Non-convex walls are given as simple polygons and decomposed
with `bomp_core.geometry.decompose.obstacle_pieces`, as the scenario loader does.

    from bomp_core.bench.scenes import hard_set, perpendicular_parking
    problems = hard_set(seed=0)  # the fixed bench set
    lot = perpendicular_parking(50, seed=3)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import partial

import numpy as np
import shapely

from bomp_core.geometry.decompose import obstacle_pieces
from bomp_core.geometry.polygons import transform
from bomp_core.model.problem import Goal, PlanningProblem, Pose, Start
from bomp_core.model.vehicles import BURGER, PAPER_CAR, VehicleModel, footprint_array

FAR_OFFSET_M = 1.0e9


@dataclass(frozen=True)
class _Body:
    """A vehicle's footprint extent along its own axes (body origin at 0)."""

    rear_m: float  # ≤ 0
    front_m: float
    half_width_m: float

    @staticmethod
    def of(vehicle: VehicleModel) -> _Body:
        foot = footprint_array(vehicle)
        return _Body(float(foot[:, 0].min()), float(foot[:, 0].max()), float(np.abs(foot[:, 1]).max()))

    @property
    def length_m(self) -> float:
        return self.front_m - self.rear_m

    @property
    def width_m(self) -> float:
        return 2.0 * self.half_width_m

    @property
    def center_offset_m(self) -> float:
        """Distance from the body origin forward to the middle of the footprint."""
        return 0.5 * (self.front_m + self.rear_m)

    def origin_for(self, cx: float, cy: float, heading: float) -> Pose:
        """The body-origin pose that puts the footprint's middle at (cx, cy)."""
        c = self.center_offset_m
        return Pose(cx - c * math.cos(heading), cy - c * math.sin(heading), heading)


CAR = _Body.of(PAPER_CAR)


# ---------------------------------------------------------------------------- helpers
def box(cx: float, cy: float, length_m: float, width_m: float, heading: float) -> np.ndarray:
    """A CCW rectangle centred at (cx, cy), its length along heading."""
    half = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * np.array([length_m, width_m]) / 2.0
    return transform(half, cx, cy, heading)


def _parked_car(rng: np.random.Generator, cx: float, cy: float, heading: float, jitter_m: float,
                jitter_rad: float) -> np.ndarray:
    dx, dy = rng.uniform(-jitter_m, jitter_m, 2)
    return box(cx + dx, cy + dy, CAR.length_m, CAR.width_m, heading + rng.uniform(-jitter_rad, jitter_rad))


def _finish(vehicle: VehicleModel, start: Pose, goal: Goal, obstacles: list[np.ndarray], name: str,
            margin: float = 0.05) -> PlanningProblem:
    """The problem, after checking that both end footprints clear every obstacle by `margin`."""
    problem = PlanningProblem(vehicle, Start(start), goal, tuple(obstacles), margin, name=name)
    gaps = problem.obstacle_set().distances(np.vstack([start.as_array(), goal.pose.as_array()]))
    for label, end_gaps in zip(("start", "goal"), gaps):
        if len(end_gaps) and end_gaps.min() < margin:
            raise ValueError(f"{name}: {label} footprint within {end_gaps.min():.3f} m of an obstacle")
    return problem


def _pick_slots(rng: np.random.Generator, n_slots: int, goal: int, neighbours: list[int], n_cars: int) -> list[int]:
    """n_cars occupied slot indices: the goal's neighbours first, then random others."""
    if n_cars > n_slots - 1:
        raise ValueError(f"{n_cars} cars do not fit in {n_slots - 1} free slots")
    first = [s for s in neighbours if 0 <= s < n_slots and s != goal][:n_cars]
    rest = [s for s in rng.permutation(n_slots).tolist() if s != goal and s not in first]
    return first + rest[: n_cars - len(first)]


def _rows_for(n_cars: int) -> int:
    return 2 if n_cars <= 24 else 4


# ---------------------------------------------------------------------------- perpendicular lot
@dataclass(frozen=True)
class _Lot:
    """Rows of perpendicular slots: rows 0|1 around aisle 0, rows 2|3 around aisle 1 (1 and 2
    back to back). Row r's slots span x ∈ [0, n · slot_w], y ∈ row_span(r)."""

    slot_w: float
    depth: float
    aisle: float
    n_rows: int
    n_slots: int

    def row_span(self, r: int) -> tuple[float, float]:
        base = {0: -self.depth, 1: self.aisle, 2: self.aisle + self.depth, 3: 2 * self.aisle + 2 * self.depth}[r]
        return base, base + self.depth

    def slot_center(self, r: int, i: int) -> tuple[float, float]:
        lo, hi = self.row_span(r)
        return (i + 0.5) * self.slot_w, 0.5 * (lo + hi)


def perpendicular_parking(n_cars: int, seed, turn_round: bool = False) -> PlanningProblem:
    """Park in a free perpendicular slot of row 0 with its neighbours taken, from aisle 0.

    Reverse-in or nose-in at random; turn_round: the start faces away from the slot, so the car
    has to reverse its heading in the aisle or back all the way."""
    rng = np.random.default_rng(seed)
    rows = _rows_for(n_cars)
    n_slots = max(5, math.ceil((n_cars + 1) / rows / 0.8))
    lot = _Lot(rng.uniform(2.6, 3.0), 5.2, rng.uniform(6.0, 7.0), rows, n_slots)
    goal_i = n_slots // 2 + int(rng.integers(-1, 2))
    slots = [(r, i) for r in range(rows) for i in range(n_slots)]
    goal_k = slots.index((0, goal_i))
    occupied = _pick_slots(rng, len(slots), goal_k, [goal_k - 1, goal_k + 1], n_cars)
    obstacles = []
    for k in occupied:
        r, i = slots[k]
        cx, cy = lot.slot_center(r, i)
        heading = math.pi / 2 * (1 if rng.random() < 0.5 else -1)
        obstacles.append(_parked_car(rng, cx, cy, heading, 0.12, math.radians(3.0)))
    gx, gy = lot.slot_center(0, goal_i)
    reverse_in = bool(rng.random() < 0.5)
    goal = Goal(CAR.origin_for(gx, gy, math.pi / 2 if reverse_in else -math.pi / 2))
    side = -1.0 if rng.random() < 0.5 else 1.0
    sx = gx + side * rng.uniform(7.0, 11.0)
    toward = 0.0 if side < 0 else math.pi
    heading = toward + (math.pi if turn_round else 0.0) + rng.uniform(-0.08, 0.08)
    start = CAR.origin_for(sx, 0.5 * lot.aisle + rng.uniform(-0.3, 0.3), heading)
    name = f"perp{n_cars:02d}" + ("_turn" if turn_round else "")
    return _finish(PAPER_CAR, start, goal, obstacles, name)


# ---------------------------------------------------------------------------- parallel street
def _parallel_row(rng: np.random.Generator, n_slots: int, goal_i: int | None, goal_gap_m: float) -> list[float]:
    """Slot lengths along a curb: parked-car slots L + 0.8…1.6 m, the goal slot L + goal_gap_m."""
    return [CAR.length_m + (goal_gap_m if i == goal_i else rng.uniform(0.8, 1.6)) for i in range(n_slots)]


def parallel_parking(n_cars: int, seed, turn_round: bool = False) -> PlanningProblem:
    """Parallel-park into a gap of the curb row (row 0, y < 0) between two parked cars.

    The street has parked rows on both sides of a lane; above 24 cars a second street is added.
    The start is in the lane ahead of the gap facing along the street (a classic reverse-in), or
    with turn_round facing back the other way (the car must turn round in the lane)."""
    rng = np.random.default_rng(seed)
    rows = _rows_for(n_cars)
    n_slots = max(4, math.ceil((n_cars + 1) / rows / 0.8))
    lane = rng.uniform(6.5, 7.5) if turn_round else rng.uniform(5.0, 6.0)
    curb = 2.4
    row_y = [-0.5 * curb, lane + 0.5 * curb, lane + 2.5 * curb, 2 * lane + 3.5 * curb][:rows]
    goal_i = n_slots // 2
    lengths = [_parallel_row(rng, n_slots, goal_i if r == 0 else None, rng.uniform(2.2, 3.0)) for r in range(rows)]
    centres = [(r, float(np.cumsum(ls)[i] - 0.5 * ls[i])) for r, ls in enumerate(lengths) for i in range(n_slots)]
    goal_k = goal_i
    occupied = _pick_slots(rng, len(centres), goal_k, [goal_k - 1, goal_k + 1], n_cars)
    obstacles = [_parked_car(rng, centres[k][1], row_y[centres[k][0]], 0.0, 0.1, math.radians(2.0)) for k in occupied]
    gx = centres[goal_k][1]
    goal = Goal(CAR.origin_for(gx, row_y[0], 0.0))
    sx = gx + rng.uniform(5.0, 8.0)
    heading = (math.pi if turn_round else 0.0) + rng.uniform(-0.05, 0.05)
    start = CAR.origin_for(sx, rng.uniform(1.4, 2.0), heading)
    name = f"para{n_cars:02d}" + ("_turn" if turn_round else "")
    return _finish(PAPER_CAR, start, goal, obstacles, name)


# ---------------------------------------------------------------------------- narrow passage
def _room_walls(x0: float, y0: float, x1: float, y1: float, t: float) -> list[np.ndarray]:
    """Four walls of thickness t just outside [x0, x1] × [y0, y1]."""
    w, h = x1 - x0, y1 - y0
    return [
        box(0.5 * (x0 + x1), y0 - 0.5 * t, w + 2 * t, t, 0.0), box(0.5 * (x0 + x1), y1 + 0.5 * t, w + 2 * t, t, 0.0),
        box(x0 - 0.5 * t, 0.5 * (y0 + y1), h, t, math.pi / 2), box(x1 + 0.5 * t, 0.5 * (y0 + y1), h, t, math.pi / 2),
    ]


def narrow_passage(seed, vehicle: VehicleModel = PAPER_CAR, slack_fraction: tuple[float, float] = (0.1, 0.25)
                   ) -> PlanningProblem:
    """Two rooms joined by a passage barely wider than the footprint (width + 2 margins + a
    slack of 10–25 % of the width) through a partition one to one and a half vehicle lengths
    thick; start and goal are offset sideways from the passage, so the vehicle must line up."""
    rng = np.random.default_rng(seed)
    body, margin = _Body.of(vehicle), 0.05
    length, width = body.length_m, body.width_m
    gap = width + 2 * margin + rng.uniform(*slack_fraction) * width
    thick = rng.uniform(1.0, 1.5) * length
    half_h = 2.5 * length
    x_wall = 2.0 * length
    x_end = x_wall + thick + 2.5 * length
    y_gap = rng.uniform(-1.0, 1.0) * 0.8 * length
    t = 0.3 * width
    obstacles = _room_walls(-1.5 * length, -half_h, x_end, half_h, t)
    lower, upper = y_gap - 0.5 * gap, y_gap + 0.5 * gap
    obstacles.append(box(x_wall + 0.5 * thick, 0.5 * (lower - half_h), thick, lower + half_h, 0.0))
    obstacles.append(box(x_wall + 0.5 * thick, 0.5 * (upper + half_h), thick, half_h - upper, 0.0))
    start = body.origin_for(0.0, rng.uniform(-1.0, 1.0) * 1.2 * length, rng.uniform(-0.35, 0.35))
    goal = Goal(body.origin_for(x_end - 1.0 * length, rng.uniform(-1.0, 1.0) * 1.2 * length, rng.uniform(-0.35, 0.35)))
    return _finish(vehicle, start, goal, obstacles, f"passage_{vehicle.name}")


# ---------------------------------------------------------------------------- non-convex walls
def u_wall(inner_w: float, inner_d: float, t: float) -> np.ndarray:
    """A U-shaped wall (simple, CCW) around [t, t + inner_d] × [−inner_w/2, inner_w/2], open to +x."""
    hi, ho, x1 = 0.5 * inner_w, 0.5 * inner_w + t, t + inner_d
    return np.array([[0, -ho], [x1, -ho], [x1, -hi], [t, -hi], [t, hi], [x1, hi], [x1, ho], [0, ho]], dtype=float)


def l_wall(arm_x: float, arm_y: float, t: float) -> np.ndarray:
    """An L-shaped wall (simple, CCW) with its corner at the origin, arms along +x and +y."""
    return np.array([[0, 0], [arm_x, 0], [arm_x, t], [t, t], [t, arm_y], [0, arm_y]], dtype=float)


def _placed(points: np.ndarray, x: float, y: float, theta: float) -> list[np.ndarray]:
    return obstacle_pieces(transform(points, x, y, theta), "wall")


def u_bay(seed, vehicle: VehicleModel = PAPER_CAR, turn_round: bool = False) -> PlanningProblem:
    """Drive round a U-shaped wall and into the bay it encloses (nose-in or reverse-in); the
    start lies behind the closed end. Rotated at random as a whole."""
    rng = np.random.default_rng(seed)
    body = _Body.of(vehicle)
    length, width = body.length_m, body.width_m
    t = 0.2 * width
    inner_w = width + 0.1 + rng.uniform(0.5, 0.8) * width  # 0.1: both sides' safety margins
    inner_d = length + 0.1 + rng.uniform(0.15, 0.3) * length
    phi = rng.uniform(-math.pi, math.pi)
    walls = _placed(u_wall(inner_w, inner_d, t), 0.0, 0.0, phi)
    cx, cy = transform(np.array([[t + 0.5 * inner_d, 0.0]]), 0.0, 0.0, phi)[0]
    nose_in = bool(rng.random() < 0.5)
    goal = Goal(body.origin_for(cx, cy, phi + (math.pi if nose_in else 0.0)))
    behind = transform(np.array([[-rng.uniform(1.2, 2.0) * length, rng.uniform(-1.0, 1.0) * length]]), 0.0, 0.0, phi)[0]
    heading = phi + (0.0 if turn_round else math.pi) + rng.uniform(-0.3, 0.3)
    start = body.origin_for(behind[0], behind[1], heading)
    return _finish(vehicle, start, goal, walls, f"ubay_{vehicle.name}" + ("_turn" if turn_round else ""))


def l_corner(seed, vehicle: VehicleModel = PAPER_CAR, n_cars: int = 2) -> PlanningProblem:
    """Park in the inner corner of an L-shaped wall, coming from its outer side, with a few
    parked cars (or boxes the vehicle's size) scattered outside the L."""
    rng = np.random.default_rng(seed)
    body = _Body.of(vehicle)
    length, width = body.length_m, body.width_m
    t = 0.2 * width
    arm_x, arm_y = rng.uniform(2.0, 2.6) * length, rng.uniform(1.6, 2.2) * length
    obstacles = obstacle_pieces(l_wall(arm_x, arm_y, t), "L wall")
    gap = rng.uniform(0.2, 0.4) * width
    goal = Goal(body.origin_for(t + gap + body.half_width_m, t + gap + 0.5 * length + rng.uniform(0.0, 0.5) * length,
                                math.pi / 2 * (1 if rng.random() < 0.5 else -1)))
    start = body.origin_for(-rng.uniform(1.0, 1.6) * length, -rng.uniform(1.0, 1.6) * length,
                            rng.uniform(-math.pi, math.pi))
    taken = [shapely.Polygon(p) for p in obstacles]
    obstacles += _scatter(rng, n_cars, (-3.5 * length, -3.5 * length, -0.5 * length, arm_y), start, goal.pose,
                          vehicle, partial(_random_box, (length, length), (width, width)), taken)
    return _finish(vehicle, start, goal, obstacles, f"lcorner_{vehicle.name}")


# ---------------------------------------------------------------------------- scattered clutter
def _scatter(rng: np.random.Generator, n: int, bounds: tuple[float, float, float, float], start: Pose, goal: Pose,
             vehicle: VehicleModel, make, taken: list, clearance_m: float | None = None,
             max_tries: int = 4000) -> list[np.ndarray]:
    """n shapes made by make(rng) (centred at 0) at random places in bounds = (x0, y0, x1, y1),
    clear of each other, of `taken` and of the start and goal footprints by clearance_m."""
    foot = footprint_array(vehicle)
    clear = clearance_m if clearance_m is not None else 0.5 * float(np.ptp(foot[:, 0]))
    ends = [shapely.Polygon(transform(foot, p.x, p.y, p.theta)).buffer(clear) for p in (start, goal)]
    placed: list[np.ndarray] = []
    blocked = list(taken) + ends
    for _ in range(max_tries):
        if len(placed) == n:
            return placed
        shape = make(rng) + rng.uniform(bounds[:2], bounds[2:])
        poly = shapely.Polygon(shape)
        if any(poly.intersects(b) for b in blocked):
            continue
        placed.append(shape)
        blocked.append(poly.buffer(0.05))
    if len(placed) < n:
        raise ValueError(f"could place only {len(placed)} of {n} obstacles")
    return placed


def _random_box(length_m: tuple[float, float], width_m: tuple[float, float], rng: np.random.Generator) -> np.ndarray:
    """A box centred at 0 with length and width drawn from the ranges, at a random heading."""
    return box(0.0, 0.0, rng.uniform(*length_m), rng.uniform(*width_m), rng.uniform(-math.pi, math.pi))


def tb3_room(n_boxes: int, seed, turn_round: bool = False, shelf: bool = True) -> PlanningProblem:
    """A TurtleBot3 burger crossing a square room cluttered with n_boxes small boxes (10–35 cm,
    rotated at random), corner to corner; with shelf, an L-shaped (non-convex) shelf in the
    middle. The room grows with the box count. turn_round: the start faces away from the goal."""
    rng = np.random.default_rng(seed)
    side = 2.2 + 0.07 * n_boxes
    walls = _room_walls(0.0, 0.0, side, side, 0.1)
    taken = [shapely.Polygon(w) for w in walls]
    pieces: list[np.ndarray] = []
    if shelf:
        pieces = _placed(l_wall(0.25 * side, 0.2 * side, 0.12), 0.45 * side, 0.35 * side, rng.uniform(-math.pi, math.pi))
        taken += [shapely.Polygon(p) for p in pieces]
    sx, sy = rng.uniform(0.3, 0.6, 2)
    gx, gy = side - rng.uniform(0.3, 0.6, 2)
    toward = math.atan2(gy - sy, gx - sx)
    start = Pose(sx, sy, toward + (math.pi if turn_round else rng.uniform(-1.0, 1.0)))
    goal = Pose(gx, gy, rng.uniform(-math.pi, math.pi))
    boxes = _scatter(rng, n_boxes, (0.1, 0.1, side - 0.1, side - 0.1), start, goal, BURGER,
                     partial(_random_box, (0.1, 0.35), (0.1, 0.35)), taken, 0.12)
    name = f"tb3room{n_boxes:02d}" + ("_turn" if turn_round else "")
    return _finish(BURGER, start, Goal(goal, 0.05, 0.1), walls + pieces + boxes, name)


# ---------------------------------------------------------------------------- far copies, the set
def far_copy(problem: PlanningProblem, offset_m: float = FAR_OFFSET_M) -> PlanningProblem:
    """The same scene with every coordinate shifted by offset_m in x and y."""
    return replace(problem.translated(offset_m, offset_m), name=f"{problem.name}_far")


def _named(problem: PlanningProblem, suffix: str) -> PlanningProblem:
    return replace(problem, name=f"{problem.name}_{suffix}")


def hard_set(seed: int = 0) -> list[PlanningProblem]:
    """The fixed seeded set of `bomp bench --cases hard`: 36 scenes, each with its own seed
    derived from (seed, index)."""
    recipes = [
        *[partial(perpendicular_parking, n) for n in (2, 6, 12, 24, 40, 60)],
        *[partial(perpendicular_parking, n, turn_round=True) for n in (4, 30)],
        *[partial(parallel_parking, n) for n in (2, 6, 12, 24, 40, 60)],
        *[partial(parallel_parking, n, turn_round=True) for n in (4, 30)],
        *[narrow_passage] * 3,
        *[partial(narrow_passage, vehicle=BURGER)] * 2,
        *[u_bay] * 2,
        partial(u_bay, turn_round=True),
        partial(u_bay, vehicle=BURGER),
        *[l_corner] * 2,
        *[partial(tb3_room, n) for n in (10, 25, 50)],
        partial(tb3_room, 20, turn_round=True),
    ]
    scenes = [_named(make([seed, i]), f"{i:02d}") for i, make in enumerate(recipes)]
    far = [far_copy(scenes[k]) for k in (1, 9, 16, 21, 28)]
    return scenes + far
