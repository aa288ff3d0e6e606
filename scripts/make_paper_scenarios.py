"""Write the paper's 12 parking cases (S1–S4 × C1–C3) as scenario files.

Run: .venv/bin/python scripts/make_paper_scenarios.py  (rewrites bomp_core/scenarios/S*.yaml)

The paper gives each obstacle as the pose (x, y, θ°) of a frame at its "blue corner" but not how
the car-sized rectangle (L = 4.689 m, W = 1.942 m) lies in that frame. The readings below are the
ones under which every start and the parking spot are free; each file's header records them.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import yaml

from bomp_core.geometry.polygons import transform
from bomp_core.collision.j2 import mj_at_pose
from bomp_core.model.vehicles import PAPER_CAR, footprint_array, footprint_center

L_M = 0.929 + 2.8 + 0.96
W_M = 1.942
SPOT_L_M, SPOT_W_M = 6.0, 2.5
# Rear-axle pose that centres the car in the spot: x = SL/2 − (L/2 − rear overhang).
PARALLEL_GOAL = (SPOT_L_M / 2 - (L_M / 2 - 0.929), SPOT_W_M / 2, 0.0)
PERPENDICULAR_GOAL = (SPOT_W_M / 2, SPOT_L_M / 2 - (L_M / 2 - 0.929), math.pi / 2)


def _rect(x0: float, x1: float, y0: float, y1: float) -> np.ndarray:
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])


UP = _rect(0, L_M, 0, W_M)  # [0, L] × [0, W]
DOWN = _rect(0, L_M, -W_M, 0)  # [0, L] × [−W, 0]
UPRIGHT = _rect(0, W_M, 0, L_M)  # [0, W] × [0, L]

SCENES = {
    "S1": ([(-5.6, 0.6, -10.0, UP, "[0,L]x[0,W]"), (5.8, -0.5, 13.0, DOWN, "[0,L]x[-W,0]")], PARALLEL_GOAL),
    "S2": ([(-7.0, 2.8, -55.0, UP, "[0,L]x[0,W]"), (5.8, -0.5, 13.0, DOWN, "[0,L]x[-W,0]")], PARALLEL_GOAL),
    "S3": ([(-2.2, 0.4, 0.0, UPRIGHT, "[0,W]x[0,L]"), (2.3, 0.3, -5.0, UPRIGHT, "[0,W]x[0,L]")], PERPENDICULAR_GOAL),
    "S4": (
        [
            (-6.3, 0.3, 20.0, DOWN, "[0,L]x[-W,0]"),
            (6.8, -1.0, 40.0, DOWN, "[0,L]x[-W,0]"),
            (2.0, 3.6, 60.0, DOWN, "[0,L]x[-W,0]"),
            (-1.5, -2.2, -3.0, DOWN, "[0,L]x[-W,0]"),
        ],
        PARALLEL_GOAL,
    ),
}

# Paper starts (x, y, θ°), and the moved start where the paper's overlaps an obstacle.
STARTS = {
    "S1": [(-6.0, -2.75, 0.0), (0.0, -2.75, 0.0), (0.0, -2.75, 180.0)],
    "S2": [(-6.0, -2.0, 0.0), (-8.0, 0.0, -30.0), (-4.0, -3.0, -36.0)],
    "S3": [(-6.0, -2.0, 0.0), (1.0, -2.0, 0.0), (-3.0, -2.0, 180.0)],
    "S4": [(-5.0, 7.5, 0.0), (-5.0, 5.0, -10.0), (-1.0, 6.0, 0.0)],
}
MIN_START_J = 0.06  # a moved start clears every obstacle by MJ ≥ δ + 0.01


def _obstacles(scene: str) -> list[np.ndarray]:
    return [transform(shape, x, y, math.radians(t)) for x, y, t, shape, _ in SCENES[scene][0]]


def _min_j(scene: str, pose: tuple[float, float, float]) -> float:
    fp = footprint_array(PAPER_CAR)
    cb = footprint_center(PAPER_CAR)
    return min(mj_at_pose(fp - cb, o, np.array(pose), cb).value for o in _obstacles(scene))


def _moved_start(scene: str, x: float, y: float, theta: float) -> tuple[float, float, float]:
    """The nearest start (5° directions, 1 cm rings) with MJ ≥ MIN_START_J against every obstacle."""
    if _min_j(scene, (x, y, theta)) >= MIN_START_J:
        return x, y, theta
    for r in np.arange(0.01, 0.131, 0.01):
        best = None
        for a in np.radians(np.arange(0, 360, 5)):
            cand = (round(float(x + r * math.cos(a)), 3), round(float(y + r * math.sin(a)), 3), theta)
            j = _min_j(scene, cand)
            if j >= MIN_START_J and (best is None or j > best[0]):
                best = (j, cand)
        if best:
            return best[1]
    raise RuntimeError(f"{scene}: no free start within 0.13 m of ({x}, {y})")


def main() -> None:
    out_dir = Path(__file__).resolve().parents[1] / "bomp_core" / "scenarios"
    for scene, (obs_spec, goal) in SCENES.items():
        obstacles = _obstacles(scene)
        for c, (x, y, t_deg) in enumerate(STARTS[scene], start=1):
            name = f"{scene}C{c}"
            theta = math.radians(t_deg)
            mx, my, _ = _moved_start(scene, x, y, theta)
            lines = [
                f"# {name}: the paper's scenario {scene[1]}, case {c} (Table of transformation parameters).",
                "# Obstacles are car-sized rectangles L x W = 4.689 x 1.942 m placed by (x, y, theta deg) of",
                "# their blue-corner frame; the paper does not say how the rectangle lies in that frame:",
            ]
            for i, (ox, oy, ot, _, reading) in enumerate(obs_spec, start=1):
                lines.append(f"#   O{i} ({ox}, {oy}, {ot}) read as {reading} in its own frame")
            if scene == "S3":
                lines.append("# S3: no horizontal reading leaves the 6 x 2.5 m spot free; upright cars leave a")
                lines.append("# perpendicular spot x in [0, 2.5], y in [0, 6], entered with final heading pi/2.")
            lines.append(f"# Paper start: ({x}, {y}, {t_deg} deg).")
            if (mx, my) != (x, y):
                moved = math.hypot(mx - x, my - y)
                lines.append(
                    f"# That start overlaps an obstacle (or clears it by MJ < {MIN_START_J}); moved by "
                    f"{moved:.3f} m to ({mx}, {my})."
                )
            data = {
                "name": name,
                "vehicle": {"model": "bicycle", "preset": "paper_car"},
                "limits": {"v_max_mps": 2.0, "steer_max_rad": 0.714, "steer_rate_max_radps": 1.0},
                "start": {"x": mx, "y": my, "theta": round(theta, 9)},
                "goal": {
                    "x": round(goal[0], 4), "y": round(goal[1], 4), "theta": round(goal[2], 9),
                    "position_tolerance_m": 0.1, "heading_tolerance_rad": 0.17,
                },
                "obstacles": [np.round(o, 6).tolist() for o in obstacles],
                "safety_margin": 0.05,
            }
            body = yaml.safe_dump(data, sort_keys=False, default_flow_style=None)
            (out_dir / f"{name}.yaml").write_text("\n".join(lines) + "\n" + body)
            print(f"wrote {name}.yaml")


if __name__ == "__main__":
    main()
