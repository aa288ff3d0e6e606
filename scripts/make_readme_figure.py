"""Redraw docs/img/demo.png, the README's figure: the scene plot of `make demo`.

    AMENT_PREFIX_PATH=$PWD/.venv .venv/bin/python scripts/make_readme_figure.py

It runs the demo's episode (`sim.demo`: the simulated TurtleBot3 and the planner node over DDS
on a private, localhost-only domain, with the demo's seeded odometry errors) without its bag, and
copies the scene figure. The exit status is the demo's.
"""

from __future__ import annotations

import shutil
import sys
import tempfile
from pathlib import Path

from sim.demo import main as demo

FIGURE = Path(__file__).resolve().parents[1] / "docs" / "img" / "demo.png"


def main() -> int:
    with tempfile.TemporaryDirectory() as out:
        status = demo(["--out", out, "--no-bag"])
        if status == 0:
            FIGURE.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(Path(out) / "demo.png", FIGURE)
            print(f"wrote {FIGURE}")
    return status


if __name__ == "__main__":
    sys.exit(main())
