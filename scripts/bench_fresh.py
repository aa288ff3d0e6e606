"""`bomp plan` from a fresh process on whole scene sets: what a new user meets, one process a scene.

Run: .venv/bin/python scripts/bench_fresh.py --sets paper,rooms,parking,tpcap=DIR [--passes 2]
         [--plans OUT] [--checker ../shared/tools/check_plan.py]

Sets: `paper` (the 12 bundled cases), `rooms` (20 TurtleBot3 rooms, `tb3_room` with 10–50 boxes,
seeds 0–3), `parking` (the hard set's 16 perpendicular and parallel rows and its far copies of two),
`tpcap=DIR` (the public TPCAP cases DIR/Case*.csv), or any directory of scenario files. Every pass
runs every scene once; the table is of the last pass, so with `--passes 2` the NLPs come from the
on-disk cache as they do for a user's second plan. A scene counts as valid only when `bomp plan`
exits 0 (a validated plan); "solved in" is the planner's own time, the wall time the process's.
`--plans OUT` keeps each plan and its scene as YAML (OUT/SET/SCENE.json, .yaml; a TPCAP case
converted); `--checker` runs an independent checker (`CHECKER SCENE.yaml PLAN.json`, exit 0: the
plan holds) on every plan of the last pass and counts what it accepts. A second table splits the
planners' time over each set by the plans' own stage lists: the search, stage 1, stage 2, the
waits for NLPs (loads from the cache or builds the plan could not start ahead), and the rest.
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

from bomp_core.bench.scenes import hard_set, far_copy, tb3_room
from bomp_core.model.scenario import bundled_scenarios, load_scenario, save_scenario
from bomp_core.planner.result import StageKind

BOMP = Path(sys.executable).with_name("bomp")
SOLVED = re.compile(r"(?:solved )?in (\d+\.\d+) s")
PARTS = (*(kind.value for kind in StageKind), "nlp_waits")  # the time table's columns, then "rest"
PART_LABELS = {"stage1": "stage 1", "stage2": "stage 2", "nlp_waits": "waits for NLPs", "rest": "the rest"}
ROOM_BOXES = (10, 20, 30, 40, 50)
NAMED_SETS = ("paper", "rooms", "parking")


@dataclass(frozen=True)
class Run:
    scene: str
    valid: bool
    solved_s: float
    wall_s: float
    line: str
    checked: bool | None = None  # the independent checker's verdict, when it ran
    parts: dict[str, float] | None = None  # `time_parts` of the plan it wrote, when it wrote one


def time_parts(plan: dict) -> dict[str, float] | None:
    """A written plan's time by `PARTS` (seconds), from its stage list, and "rest", what its
    total has besides them (validation, set-up); None for a file without a stage list."""
    stats = plan.get("stats")
    if not isinstance(stats, dict) or "stages" not in stats:
        return None
    parts = dict.fromkeys(PARTS, 0.0)
    for stage in stats["stages"]:
        if stage["kind"] in parts:
            parts[stage["kind"]] += stage["solve_s"]
        parts["nlp_waits"] += stage["build_s"]
    parts["rest"] = stats["total_s"] - sum(parts.values())
    return parts


def _write(problems, directory: Path) -> list[Path]:
    directory.mkdir(parents=True, exist_ok=True)
    return [save_scenario(problem, directory / f"{problem.name}.yaml") for problem in problems]


def scene_set(name: str, workdir: Path) -> list[Path]:
    if name == "paper":
        return bundled_scenarios("S")
    if name == "rooms":
        rooms = [replace(tb3_room(n, seed=[s, n]), name=f"tb3room{n:02d}_{s}") for n in ROOM_BOXES for s in range(4)]
        return _write(rooms, workdir / "rooms")
    if name == "parking":
        rows = [p for p in hard_set() if p.name.startswith(("perp", "para")) and not p.name.endswith("_far")]
        return _write(rows + [far_copy(rows[1]), far_copy(rows[9])], workdir / "parking")
    directory = Path(name.split("=", 1)[-1])
    found = [p for p in directory.iterdir() if p.suffix in (".yaml", ".csv")]
    return sorted(found, key=lambda p: [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", p.stem)])


def run_one(path: Path, out: Path, extra: list[str]) -> Run:
    out.unlink(missing_ok=True)  # an earlier scene's
    start = time.perf_counter()
    proc = subprocess.run([str(BOMP), "plan", str(path), "-o", str(out), *extra], capture_output=True, text=True)
    wall = time.perf_counter() - start
    line = (proc.stdout + proc.stderr).strip().splitlines()[-1] if (proc.stdout + proc.stderr).strip() else ""
    found = SOLVED.search(line)
    parts = time_parts(json.loads(out.read_text())) if out.is_file() else None
    return Run(path.stem, proc.returncode == 0, float(found.group(1)) if found else float("nan"), wall, line,
               parts=parts)


def checked(run: Run, scene: Path, plan: Path, keep: Path, checker: Path | None) -> Run:
    """The run with its plan and scene kept in `keep`, and the checker's verdict on a valid one."""
    keep.mkdir(parents=True, exist_ok=True)
    if not run.valid:
        return run
    kept_plan = keep / f"{scene.stem}.json"
    plan.replace(kept_plan)
    kept_scene = save_scenario(load_scenario(scene), keep / f"{scene.stem}.yaml")
    if checker is None:
        return run
    proc = subprocess.run([sys.executable, str(checker), str(kept_scene), str(kept_plan)], capture_output=True)
    return replace(run, checked=proc.returncode == 0)


def _run(scene: Path, work: Path, keep: Path, extra: list[str], args: argparse.Namespace, last: bool) -> Run:
    run = run_one(scene, work / "plan.json", extra)
    if last and (args.plans or args.checker):
        return checked(run, scene, work / "plan.json", keep, args.checker)
    return run


def _row(name: str, runs: list[Run]) -> str:
    solved = [r for r in runs if r.solved_s == r.solved_s]
    worst = max(solved, key=lambda r: r.solved_s) if solved else None
    med = statistics.median(r.solved_s for r in solved) if solved else float("nan")
    wall = statistics.median(r.wall_s for r in runs)
    worst_text = f"{worst.solved_s:.2f} s ({worst.scene})" if worst else "-"
    verdicts = [r.checked for r in runs if r.checked is not None]
    check = f" {sum(verdicts)}/{len(verdicts)} |" if verdicts else ""
    return f"| {name} | {sum(r.valid for r in runs)}/{len(runs)} | {med:.2f} s | {worst_text} | {wall:.2f} s |{check}"


def _parts_row(name: str, runs: list[Run]) -> str:
    """The set's planning time in all, by `time_parts`, over the runs that wrote a plan."""
    written = [r.parts for r in runs if r.parts is not None]
    sums = {part: sum(p[part] for p in written) for part in (*PARTS, "rest")}
    cells = " | ".join(f"{s:.2f} s" for s in sums.values())
    return f"| {name} | {len(written)} | {cells} | {sum(sums.values()):.2f} s |"


def _table_head(columns: list[str]) -> str:
    return "| " + " | ".join(columns) + " |\n" + "| --- " * len(columns) + "|"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sets", default="paper,rooms,parking", help="comma-separated sets (see the module doc)")
    parser.add_argument("--passes", type=int, default=2, help="passes over every set; the last is reported")
    parser.add_argument("--plan-args", default="", help="extra `bomp plan` arguments, e.g. '--time-limit 0'")
    parser.add_argument("--plans", type=Path, help="keep the last pass's plans and scenes here")
    parser.add_argument("--checker", type=Path, help="an independent plan checker: CHECKER SCENE.yaml PLAN.json")
    args = parser.parse_args(argv)
    if args.checker is not None and not args.checker.is_file():
        parser.error(f"--checker: no file {args.checker} (the checker's path; it runs with this Python)")
    for name in filter(None, args.sets.split(",")):
        if name not in NAMED_SETS and not Path(name.split("=", 1)[-1]).is_dir():
            parser.error(f"--sets: {name} is neither {', '.join(NAMED_SETS)} nor a directory of scenes")
    extra = args.plan_args.split()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        keep = args.plans or work / "plans"
        sets = {name: scene_set(name, work) for name in args.sets.split(",") if name}
        runs: dict[str, list[Run]] = {}
        for left in range(args.passes, 0, -1):
            runs = {name: [_run(p, work, keep / name.split("=")[0], extra, args, left == 1) for p in paths]
                    for name, paths in sets.items()}
    for name, set_runs in runs.items():
        for r in set_runs:
            verdict = {None: "", True: "  [checker: holds]", False: "  [checker: REJECTED]"}[r.checked]
            print(f"{name.split('=')[0]:<8} {r.scene:<22} wall {r.wall_s:6.2f} s  {r.line}{verdict}")
    columns = ["set", "valid", "median \"solved in\"", "max", "process wall median"]
    print("\n" + _table_head(columns + (["checker accepts"] if args.checker else [])))
    for name, set_runs in runs.items():
        print(_row(name.split("=")[0], set_runs))
    parts = [PART_LABELS.get(part, part) for part in (*PARTS, "rest")]
    print("\n" + _table_head(["set", "plans", *parts, "in all"]))
    for name, set_runs in runs.items():
        print(_parts_row(name.split("=")[0], set_runs))
    return 0 if all(r.valid for rs in runs.values() for r in rs) else 1


if __name__ == "__main__":
    sys.exit(main())
