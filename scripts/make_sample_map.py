"""Draw the sample map: a 4 m × 4 m room with furniture at 5 cm, in the ROS map_server format.

Run: .venv/bin/python scripts/make_sample_map.py  (writes bomp_core/maps/room.{yaml,pgm})
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml

from bomp_core.geometry.gridmap import write_pgm

RES_M = 0.05
SIZE_M = 4.0
FREE, OCCUPIED, UNKNOWN = 254, 0, 205  # map_saver's trinary pixel values


def _cells(x0: float, y0: float, x1: float, y1: float) -> tuple[slice, slice]:
    """Row/column slices of a world rectangle, rows counted from the bottom."""
    return slice(round(y0 / RES_M), round(y1 / RES_M)), slice(round(x0 / RES_M), round(x1 / RES_M))


def draw() -> np.ndarray:
    n = round(SIZE_M / RES_M)
    grid = np.full((n, n), FREE, dtype=np.uint8)
    walls = [(0, 0, 4, 0.1), (0, 3.9, 4, 4), (0, 0, 0.1, 4), (3.9, 0, 4, 4)]
    furniture = [
        (1.2, 1.4, 2.0, 2.2),  # table
        (2.8, 0.1, 3.9, 0.6), (3.4, 0.6, 3.9, 1.6),  # L-shaped sofa in the corner
        (0.1, 2.9, 0.9, 3.9),  # wardrobe
        (2.2, 3.0, 2.5, 3.9),  # shelf sticking out of the top wall
        (2.9, 2.3, 3.2, 2.6),  # plant
    ]
    for rect in walls + furniture:
        grid[_cells(*rect)] = OCCUPIED
    grid[_cells(3.9, 3.9, 4.0, 4.0)] = UNKNOWN  # a corner the SLAM never saw
    return np.flipud(grid)  # PGM row 0 is the top of the map


def main() -> None:
    out = Path(__file__).resolve().parents[1] / "bomp_core" / "maps"
    write_pgm(out / "room.pgm", draw())
    meta = {
        "image": "room.pgm", "resolution": RES_M, "origin": [0.0, 0.0, 0.0],
        "negate": 0, "occupied_thresh": 0.65, "free_thresh": 0.196, "mode": "trinary",
    }
    (out / "room.yaml").write_text(yaml.safe_dump(meta, sort_keys=False))
    print(f"wrote {out / 'room.yaml'}")


if __name__ == "__main__":
    main()
