"""How far a car gets out of a tight slot with short moves: a diagnosis for a goal (or start) the
search cannot reach.

From the scene's goal pose, a beam search over moves that are each the longest collision-free
full-lock or straight piece (forward or reverse, up to a quarter turn), or half of it, with the
search's footprint inflated by --clearance. It stops at the first pose from which one of the
search's own primitives is free (the search could go on from there) and prints the moves, or
prints how far the car had turned when no move led further.

    .venv/bin/python scripts/slot_exit.py DIR/Case7.csv --clearance 0
    .venv/bin/python scripts/slot_exit.py DIR/Case7.csv --clearance 0 --steer-max-rad 0.75
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import replace

import numpy as np

from bomp_core.geometry.polygons import wrap_angle
from bomp_core.model.scenario import load_scenario
from bomp_core.search.config import SearchConfig
from bomp_core.search.pieces import Piece, max_vertex_motion, sample_piece
from bomp_core.search.tree import Context, moved

KEY_CELL_M, KEY_HEADING_RAD = 0.02, 0.01  # poses this close count as visited
MIN_MOVE_M = 0.01


def primitive_free(ctx: Context, pose: np.ndarray) -> bool:
    """Some primitive of the search is free from pose: its tree could expand there."""
    starts = list(ctx.prim_starts) + [len(ctx.prim_poses)]
    world = moved(pose, ctx.prim_poses)
    hit = ctx.obstacles.overlaps(world)
    return any(not hit[a:b].any() for a, b in zip(starts, starts[1:]))


def longest(ctx: Context, pose: np.ndarray, piece: Piece, step_m: float) -> tuple[Piece, np.ndarray] | None:
    """The longest free prefix of piece from pose, sampled every step_m of vertex motion."""
    n = max(2, math.ceil(max_vertex_motion(ctx.obstacles.footprint, piece) / step_m))
    poses = sample_piece(pose, piece, n)
    hit = ctx.obstacles.overlaps(poses)
    k = int(np.argmax(hit)) if hit.any() else n
    if k == 0:
        return None
    return Piece(piece.curvature_per_m, piece.length_m * k / n), poses[k - 1]


def moves_from(ctx: Context, pose: np.ndarray, k_max: float, step_m: float) -> list[tuple[Piece, np.ndarray]]:
    out = []
    reach = 0.5 * math.pi / k_max
    for direction in (1, -1):
        for k in (-k_max, 0.0, k_max):
            found = longest(ctx, pose, Piece(k, direction * reach), step_m)
            if found is None or abs(found[0].length_m) < MIN_MOVE_M:
                continue
            half = Piece(found[0].curvature_per_m, 0.5 * found[0].length_m)
            out += [found, (half, sample_piece(pose, half, 1)[0])]
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario")
    ap.add_argument("--clearance", type=float, default=None, help="m (default: the search's own)")
    ap.add_argument("--steer-max-rad", type=float, default=None, help="instead of the vehicle's")
    ap.add_argument("--beam", type=int, default=80)
    ap.add_argument("--depth", type=int, default=40)
    args = ap.parse_args()
    problem = load_scenario(args.scenario)
    if not problem.vehicle.is_car:
        raise SystemExit("slot_exit: the scene's vehicle is not a car")
    if args.steer_max_rad is not None:
        problem = replace(problem, vehicle=replace(problem.vehicle, steer_max_rad=args.steer_max_rad))
    config = SearchConfig() if args.clearance is None else SearchConfig().with_clearance(args.clearance)
    ctx = Context(problem.static_part(), config)
    k_max = math.tan(problem.vehicle.steer_max_rad) / problem.vehicle.wheelbase_m
    step_m = ctx.sc.check_step / 5.0
    goal = ctx.goal
    t0 = time.perf_counter()
    beam: list[tuple[np.ndarray, list[Piece]]] = [(goal, [])]
    seen = set()
    turned = 0.0
    for depth in range(1, args.depth + 1):
        children = []
        for pose, moves in beam:
            for piece, end in moves_from(ctx, pose, k_max, step_m):
                key = (round(end[0] / KEY_CELL_M), round(end[1] / KEY_CELL_M), round(end[2] / KEY_HEADING_RAD))
                if key not in seen:
                    seen.add(key)
                    children.append((end, moves + [piece]))
        if not children:
            break
        for end, moves in children:
            if primitive_free(ctx, end):
                lengths = ", ".join(f"{m.length_m:+.2f}" for m in moves)
                print(f"out after {depth} moves (m: {lengths}), turned "
                      f"{abs(float(wrap_angle(end[2] - goal[2]))):.2f} rad, in {time.perf_counter() - t0:.1f} s")
                return 0
        # the most turned and moved first: getting out of a slot means turning out of it
        score = [abs(float(wrap_angle(e[2] - goal[2]))) + 0.3 * math.hypot(*(e[:2] - goal[:2])) for e, _ in children]
        order = np.argsort(score)[::-1][: args.beam]
        beam = [children[i] for i in order]
        turned = max(turned, max(abs(float(wrap_angle(e[2] - goal[2]))) for e, _ in beam))
    print(f"no way out within {args.depth} moves (beam {args.beam}): turned at most {turned:.2f} rad, "
          f"clearance {ctx.sc.clearance:.3f} m, in {time.perf_counter() - t0:.1f} s")
    return 1


if __name__ == "__main__":
    raise SystemExit(main())
