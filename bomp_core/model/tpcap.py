"""Scene files of TPCAP, the public automated-parking benchmark (IEEE ITSC 2022), as scenarios.

Each case is one numeric CSV row (Li et al., IEEE T-IV 8(1):16–21, 2023; the 20 scenes are
published at github.com/libai1943/TPCAP_demo_Python):

    x0, y0, theta0, xf, yf, thetaf, m, n_1 … n_m, x, y of obstacle 1's n_1 vertices, … of obstacle m's

Poses are of the rear-axle centre, metres and radians. The benchmark's car has the body of the
paper's (wheelbase 2.8 m, overhangs 0.96 / 0.929 m, width 1.942 m), so a case becomes a scenario
mapping on the ``paper_car`` preset with the paper's limits and terminal tolerances; the mapping
goes through ``parse_scenario`` like any YAML file, with the same checks.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

# The paper's terminal set for its parking cases (bomp_core/scenarios/S*.yaml).
GOAL_TOLERANCES = {"position_tolerance_m": 0.1, "heading_tolerance_rad": 0.17}


def tpcap_mapping(path: Path) -> dict[str, Any]:
    """The scenario mapping of one TPCAP case file; ValueError says what is malformed, OSError
    that it cannot be read."""
    row = _row(path.read_text())
    if len(row) < 7:
        raise ValueError(f"expected at least 7 numbers (two poses and the obstacle count), got {len(row)}")
    x0, y0, th0, xf, yf, thf = row[:6]
    count = _count(row[6], "obstacle count (7th number)")
    if len(row) < 7 + count:
        raise ValueError(f"{count} obstacles need {count} vertex counts after the 7th number")
    sizes = [_count(v, f"vertex count of obstacle {i}", least=3) for i, v in enumerate(row[7:7 + count])]
    coords = row[7 + count:]
    if len(coords) != 2 * sum(sizes):
        raise ValueError(f"the vertex counts {sizes} need {2 * sum(sizes)} coordinates, got {len(coords)}")
    obstacles, k = [], 0
    for n in sizes:
        obstacles.append([[coords[k + 2 * j], coords[k + 2 * j + 1]] for j in range(n)])
        k += 2 * n
    return {
        "name": path.stem,
        "vehicle": {"model": "bicycle", "preset": "paper_car"},
        "start": {"x": x0, "y": y0, "theta": th0},
        "goal": {"x": xf, "y": yf, "theta": thf, **GOAL_TOLERANCES},
        "obstacles": obstacles,
    }


def _row(text: str) -> list[float]:
    fields = [f.strip() for f in text.replace("\n", ",").split(",") if f.strip()]
    values = []
    for i, field in enumerate(fields):
        try:
            value = float(field)
        except ValueError:
            raise ValueError(f"number {i + 1}: not a number ({field[:20]!r})") from None
        if not math.isfinite(value):
            raise ValueError(f"number {i + 1}: must be finite, got {field}")
        values.append(value)
    return values


def _count(value: float, what: str, least: int = 0) -> int:
    if value != int(value) or value < least:
        raise ValueError(f"{what}: must be a whole number ≥ {least}, got {value:g}")
    return int(value)
