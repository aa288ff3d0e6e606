"""Growth with the obstacle count: seeded corridor scenes with 1 … 64 parked cars, each method's
solve time and NLP size against the count, and the log-log growth exponent.

The scene is a parking row on both sides of a straight lane, lengthened with the count: cars
alternate sides every `pitch_m`, jittered (seeded) in position and heading, and the lane stays
clear by construction, so every scene is feasible for every method (also for the three-disc
cover, whose discs stay out of the lane too) and the straight line to the goal is collision-free.
"""

from __future__ import annotations

import csv
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bomp_core.geometry.polygons import transform
from bomp_core.bench.methods import make_method
from bomp_core.bench.methods.runner import MethodConfig
from bomp_core.bench.table import FAIL, num, print_machine
from bomp_core.planner import PlannerConfig, StageKind
from bomp_core.model.problem import Goal, PlanningProblem, Pose, Start
from bomp_core.model.vehicles import PAPER_CAR, footprint_array

COUNTS = (1, 2, 4, 8, 16, 32, 64)
# Largest obstacle count per method in the default `--scaling` run, so that the whole run stays
# within about ten minutes on a 2-core machine; --scaling-max N overrides them all.
SCALING_MAX = {"bomp": 64, "mjac": 64, "ac": 32, "obca15": 64, "obca30": 32, "circles": 64}
SCALING_FIT_MIN = 4
CAR_LENGTH_M = 4.689
CAR_WIDTH_M = 1.942


@dataclass(frozen=True)
class CorridorSpec:
    pitch_m: float = 3.0  # along-lane distance between consecutive parked cars (alternating sides)
    lane_half_m: float = 1.6  # lane centre to the nearest point of a parked car, before jitter
    jitter_out_m: float = 0.3  # extra outward offset, uniform in [0, jitter_out_m]
    jitter_along_m: float = 0.4
    jitter_heading_rad: float = math.radians(6.0)
    lead_m: float = 6.0  # lane before the first and after the last car
    seed: int = 7


def corridor_scene(n_obstacles: int, spec: CorridorSpec = CorridorSpec()) -> PlanningProblem:
    """n parked cars along a lane from (0, 0) to the goal (L, 0), heading 0."""
    rng = np.random.default_rng(spec.seed + n_obstacles)
    rect = np.array([[-CAR_LENGTH_M / 2, -CAR_WIDTH_M / 2], [CAR_LENGTH_M / 2, -CAR_WIDTH_M / 2],
                     [CAR_LENGTH_M / 2, CAR_WIDTH_M / 2], [-CAR_LENGTH_M / 2, CAR_WIDTH_M / 2]])
    obstacles = []
    for i in range(n_obstacles):
        side = 1.0 if i % 2 == 0 else -1.0
        x = spec.lead_m + (i // 2) * 2.0 * spec.pitch_m + (i % 2) * spec.pitch_m
        x += rng.uniform(-spec.jitter_along_m, spec.jitter_along_m)
        car = transform(rect, 0.0, 0.0, rng.uniform(-spec.jitter_heading_rad, spec.jitter_heading_rad))
        # Shift outward so that the car's nearest point to the lane axis lies at lane_half + jitter.
        near = np.min(side * car[:, 1])
        offset = spec.lane_half_m + rng.uniform(0.0, spec.jitter_out_m) - near
        obstacles.append(car + np.array([x, side * offset]))
    length = 2.0 * spec.lead_m + max(n_obstacles - 1, 0) * spec.pitch_m
    return PlanningProblem(
        PAPER_CAR, Start(Pose(0.0, 0.0, 0.0)), Goal(Pose(length, 0.0, 0.0)), tuple(obstacles),
        name=f"corridor{n_obstacles}",
    )


def lane_clearance_m(problem: PlanningProblem) -> float:
    """Clearance between the car driving the lane axis and the nearest parked car: the
    feasibility-by-construction margin (checked in the tests)."""
    half_width = float(np.max(footprint_array(problem.vehicle)[:, 1]))
    return min(float(np.min(np.abs(o[:, 1]))) for o in problem.obstacles) - half_width


@dataclass(frozen=True)
class ScalingRow:
    method: str
    n_obstacles: int
    ok: bool  # validated
    solved: bool  # final-stage solver converged
    total_s: float  # planning time without NLP builds
    build_s: float
    stage1_variables: int  # initial-stage NLP (BOMP/MJAC: MAKKT, AC: AC at 15 nodes); 0 if none
    stage1_constraints: int
    final_variables: int  # the last final-stage NLP solved (after any refinement rounds)
    final_constraints: int


def run_scaling(
    methods: tuple[str, ...], max_count: dict[str, int], counts: tuple[int, ...] = COUNTS,
    max_solve_s: float | None = 120.0, progress=None,
) -> list[ScalingRow]:
    """Each method on each count up to its max_count (default: all), one fresh method per count
    so that every row pays, and reports, its own NLP build."""
    rows = []
    config = MethodConfig(max_solve_s=max_solve_s)
    planner = PlannerConfig(solver_options=PlannerConfig().solver_options + (("ipopt.max_wall_time", float(max_solve_s or 1e9)),))
    for n in counts:
        problem = corridor_scene(n)
        for name in methods:
            if n > max_count.get(name, max(counts)):
                continue
            t0 = time.perf_counter()
            result = make_method(name, config, planner).plan(problem)
            build = sum(s.build_s for s in result.stages)
            first = next((s for s in result.stages if s.kind is StageKind.STAGE1), None)
            final = [s for s in result.stages if s.kind is not StageKind.STAGE1]
            rows.append(ScalingRow(
                name, n, result.ok, bool(final) and final[-1].converged, (time.perf_counter() - t0) - build,
                build, first.n_variables if first else 0, first.n_constraints if first else 0,
                final[-1].n_variables if final else 0, final[-1].n_constraints if final else 0,
            ))
            if progress:
                progress(rows[-1])
    return rows


def growth_exponent(counts: list[float], values: list[float], min_count: float = 0) -> float:
    """Slope of the least-squares line through (log n, log value) over n ≥ min_count; nan for
    fewer than 2 points. An affine count a + b n has slope < 1 over small n, so the bench fits
    the tail (n ≥ 4), where the slope is close to the asymptotic exponent."""
    pts = [(math.log(c), math.log(v)) for c, v in zip(counts, values) if c >= min_count and c > 0 and v > 0]
    if len(pts) < 2:
        return math.nan
    x, y = np.array(pts).T
    return float(np.polyfit(x, y, 1)[0])


def appendix_stage1_variables(n_pairs: int, k_prime: int = 15) -> int:
    """The paper's appendix count for stage 1 with n rectangle pairs: 6K′ + 1 + 19nK′."""
    return 6 * k_prime + 1 + 19 * n_pairs * k_prime


@dataclass(frozen=True)
class ScalingOptions:
    methods: tuple[str, ...]  # expanded bench names
    max_count: int | None = None  # largest obstacle count for every method (None: SCALING_MAX)
    max_solve_s: float = 120.0  # IPOPT wall-time cap per NLP
    csv_path: Path | None = None


def run_scaling_report(options: ScalingOptions) -> int:
    """`bomp bench --scaling`: a progress line per run, then each method's growth exponents."""
    names = options.methods
    limits = {n: options.max_count or SCALING_MAX.get(n, max(COUNTS)) for n in names}
    print_machine()
    print("scaling: corridor scenes (bomp_core.bench.scaling.corridor_scene), caps per method:",
          ", ".join(f"{n} <= {limits[n]}" for n in names))
    print(f"  {'method':<9}{'n':>4}{'ok':>4}{'T (s)':>9}{'build':>8}{'vars1':>8}{'cons1':>8}{'varsF':>8}{'consF':>8}")
    rows = run_scaling(names, limits, max_solve_s=options.max_solve_s, progress=_print_scaling_row)
    print(f"\ngrowth exponents: log-log least squares over n >= {SCALING_FIT_MIN} (time: validated runs only);"
          " 1 = initial-stage NLP, F = final-stage NLP")
    print(f"  {'method':<9}{'valid':>7}{'time':>8}{'vars1':>8}{'cons1':>8}{'varsF':>8}{'consF':>8}")
    for n in names:
        print(_growth_line(n, [r for r in rows if r.method == n]))
    if options.csv_path:
        with open(options.csv_path, "w", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=list(rows[0].__dict__))
            writer.writeheader()
            writer.writerows(r.__dict__ for r in rows)
    return 0


def _growth_line(method: str, mine: list[ScalingRow]) -> str:
    ok = [r for r in mine if r.ok]
    counts = [r.n_obstacles for r in mine]

    def fit(xs, ys):
        return num(growth_exponent(xs, ys, SCALING_FIT_MIN), 8)

    return (
        f"  {method:<9}{len(ok):>3}/{len(mine):<3}{fit([r.n_obstacles for r in ok], [r.total_s for r in ok])}"
        + "".join(fit(counts, [getattr(r, f) for r in mine])
                  for f in ("stage1_variables", "stage1_constraints", "final_variables", "final_constraints"))
    )


def _print_scaling_row(r: ScalingRow) -> None:
    mark = "yes" if r.ok else FAIL
    print(
        f"  {r.method:<9}{r.n_obstacles:>4}{mark:>4}{r.total_s:>9.2f}{r.build_s:>8.2f}{r.stage1_variables:>8}"
        f"{r.stage1_constraints:>8}{r.final_variables:>8}{r.final_constraints:>8}",
        flush=True,
    )
