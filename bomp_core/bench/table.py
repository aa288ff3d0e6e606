"""What `bomp bench` prints: the machine, a progress line per run, the measured table in the
paper's layout beside the paper's own, per-method statistics and the issue's targets, and the
hard set's summary. Rows are the dicts of `bomp_core.bench.suite.result_row`."""

from __future__ import annotations

import math
import os
import platform
import statistics
from pathlib import Path

from bomp_core.bench.paper import PAPER_AC, PAPER_BOMP, PAPER_MJAC, paper_total_s

FAIL = "✗"
HARD_VALID_FRACTION = 0.9
HARD_MEDIAN_S = 1.0
HARD_MAX_S = 5.0


def print_machine() -> None:
    print(f"machine: {_cpu_model()}, {os.cpu_count()} CPUs, python {platform.python_version()}, load {_load()}")


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass  # no /proc (not Linux): the platform's own name below
    return platform.processor() or platform.machine()


def _load() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        return "n/a"


def num(value: float | None, width: int = 7, digits: int = 2) -> str:
    """value right-aligned in width, '-' for None or nan."""
    missing = value is None or (isinstance(value, float) and math.isnan(value))
    return f"{'-':>{width}}" if missing else f"{value:>{width}.{digits}f}"


def print_line(row: dict) -> None:
    """Progress line per (case, method), with the paper's T beside where it has one."""
    paper = paper_total_s(row["method"], row["case"])
    mark = "yes" if row["ok"] else FAIL
    print(
        f"  {row['case']:<{max(7, len(row['case']) + 1)}}{row['method']:<{max(8, len(row['method']) + 1)}}{mark:<4}I{num(row['I_s'])} F{num(row['F_s'])} T{num(row['T_s'])}"
        f" build{num(row['build_s'], 6)} it{row['iterations']:>5} rnd{row['rounds']:>2} v*{num(row['v_star'])}"
        f" nx{row['n_variables']:>6} ng{row['n_constraints']:>6} | paper T {num(paper, 6)}"
        + (f"  {row['reason'][:70]}" if row["reason"] else ""),
        flush=True,
    )


def _cell(row: dict | None) -> str:
    """I F T v* of one method and case, ✗ throughout where it did not validate."""
    if row is None:
        return f"{'':>27}"
    if not row["ok"]:
        return f"{FAIL:>6} {FAIL:>6} {FAIL:>6} {FAIL:>6}"
    return f"{num(row['I_s'], 6)} {num(row['F_s'], 6)} {num(row['T_s'], 6)} {num(row['v_star'], 6)}"


def print_table(rows: list[dict], names: tuple[str, ...]) -> None:
    """The paper's layout: per case, I, F, T and v* for each method; then the paper's own."""
    cases = list(dict.fromkeys(r["case"] for r in rows))
    by = {(r["case"], r["method"]): r for r in rows}
    w = max([6] + [len(c) + 1 for c in cases])
    head = f"{'case':<{w}}" + "".join(f" | {n:^27}" for n in names)
    sub = f"{'':<{w}}" + " | ".join([""] + [f"{'I':>6} {'F':>6} {'T':>6} {'v*':>6}"] * len(names))
    print("\nmeasured (s; ✗ = failed or did not validate; I '-' = single-stage method)")
    print(head)
    print(sub)
    print("-" * len(head))
    for case in cases:
        print(f"{case:<{w}}" + "".join(f" | {_cell(by.get((case, n)))}" for n in names))
    paper_cases = [c for c in cases if c in PAPER_BOMP]
    if paper_cases:
        _print_paper_table(paper_cases)


def _print_paper_table(cases: list[str]) -> None:
    print("\npaper (C++, i7-7700K, MA86; MJAC's I is BOMP's)")
    print(f"{'case':<6} | {'BOMP':^27} | {'MJAC':^20} | {'AC':^27}")
    for c in cases:
        b, m, a = PAPER_BOMP[c], PAPER_MJAC[c], PAPER_AC[c]
        ac = " ".join(f"{v:>6.2f}" for v in a) if a else f"{FAIL:>6} {FAIL:>6} {FAIL:>6} {FAIL:>6}"
        print(f"{c:<6} | {' '.join(f'{v:>6.2f}' for v in b)} | {' '.join(f'{v:>6.2f}' for v in m)} | {ac}")


def summary_stats(rows: list[dict], names: tuple[str, ...]) -> dict[str, dict]:
    """Per method: cases, solver-converged and validated counts, median and max T over the
    validated cases, and the ratio of its median T to BOMP's on the cases both validated."""
    ok_t = {n: {r["case"]: r["T_s"] for r in rows if r["method"] == n and r["ok"]} for n in names}
    out = {}
    for n in names:
        mine = [r for r in rows if r["method"] == n]
        times = list(ok_t[n].values())
        both = sorted(set(ok_t[n]) & set(ok_t.get("bomp", {})))
        ratio = (
            statistics.median(ok_t[n][c] for c in both) / statistics.median(ok_t["bomp"][c] for c in both)
            if both and "bomp" in ok_t else math.nan
        )
        out[n] = {
            "cases": len(mine), "solved": sum(r["solved"] for r in mine), "validated": len(times),
            "median_s": statistics.median(times) if times else math.nan, "max_s": max(times) if times else math.nan,
            "ratio_to_bomp": ratio, "n_both": len(both),
        }
    return out


def print_summary(rows: list[dict], names: tuple[str, ...], paper_targets: bool = True) -> None:
    stats = summary_stats(rows, names)
    print("\nsummary (T over validated cases; ratio = median T / BOMP's median T on the cases both validated)")
    print(f"{'method':<9}{'solved':>8}{'valid':>7}{'median T':>10}{'max T':>9}{'× BOMP':>8}{'on':>4} | {'paper median T':>14}")
    for n in names:
        s = stats[n]
        paper = [t for c in PAPER_BOMP if (t := paper_total_s(n, c)) is not None]
        paper_med = statistics.median(paper) if paper else None
        print(
            f"{n:<9}{s['solved']:>4}/{s['cases']:<3}{s['validated']:>3}/{s['cases']:<3}{num(s['median_s'], 10, 3)}"
            f"{num(s['max_s'], 9, 3)}{num(s['ratio_to_bomp'], 8)}{s['n_both']:>4} | {num(paper_med, 14)}"
        )
    if paper_targets:
        _print_targets(stats)


def _print_targets(stats: dict[str, dict]) -> None:
    """The issue's targets, each marked met or missed on this run."""
    if "bomp" not in stats:
        return
    b = stats["bomp"]
    others = [n for n in stats if n != "bomp"]
    most = all(b["validated"] >= stats[n]["validated"] for n in others)
    print(f"target: BOMP validates at least as many cases as every other method: {'met' if most else 'MISSED'}")
    if "obca15" in stats:
        met = b["median_s"] <= stats["obca15"]["median_s"]
        print(f"target: BOMP median T <= OBCA-15 median T ({b['median_s']:.3f} vs {stats['obca15']['median_s']:.3f} s): "
              f"{'met' if met else 'MISSED'}")
    if "ac" in stats and stats["ac"]["n_both"]:
        r = stats["ac"]["ratio_to_bomp"]
        print(f"target: AC median T >= 20 x BOMP's on the cases both solve ({r:.2f} x): {'met' if r >= 20 else 'MISSED'}")


def hard_stats(rows: list[dict], method: str) -> dict:
    """A method on the hard scenes that the search solves: validated count and fraction, median
    and max T (and T + build) over those it validated, and how many needed refinement rounds."""
    mine = [r for r in rows if r["method"] == method and r["search"]]
    ok = [r for r in mine if r["ok"]]
    t = [r["T_s"] for r in ok]
    tb = [r["T_s"] + r["build_s"] for r in ok]
    return {
        "scenes": len(mine), "validated": len(ok), "fraction": len(ok) / len(mine) if mine else math.nan,
        "median_s": statistics.median(t) if t else math.nan, "max_s": max(t) if t else math.nan,
        "median_build_s": statistics.median(tb) if tb else math.nan, "max_build_s": max(tb) if tb else math.nan,
        "refined": sum(r["refinements"] > 0 for r in ok),
        "refine_rounds": [sum(r["refinements"] == k for r in ok) for k in (1, 2, 3)],
        "multi": sum(r["segments"] >= 2 for r in ok), "max_segments": max((r["segments"] for r in ok), default=0),
        "no_search_ok": sum(r["ok"] for r in rows if r["method"] == method and not r["search"]),
        "no_search": sum(1 for r in rows if r["method"] == method and not r["search"]),
    }


def print_hard_summary(rows: list[dict], names: tuple[str, ...]) -> bool:
    """Per scene: obstacles, search, and per method validated / T / refinement rounds; then the
    targets on the scenes the search solves. True when BOMP's validation target is met."""
    cases = list(dict.fromkeys(r["case"] for r in rows))
    by = {(r["case"], r["method"]): r for r in rows}
    print("\nhard set (search = the warm-start search alone finds a path; T s; rf = refinement rounds;"
          " sg = direction segments)")
    print(f"{'scene':<26}{'obs':>4}{'search':>7}" + "".join(f" | {n:^22}" for n in names))
    for c in cases:
        first = by[(c, names[0])]
        cells = "".join(f" | {_hard_cell(by.get((c, n)))}" for n in names)
        print(f"{c:<26}{first['n_obstacles']:>4}{'yes' if first['search'] else 'no':>7}{cells}")
    met = True
    for n in names:
        s = hard_stats(rows, n)
        print(_hard_line(n, s))
        if n == "bomp":
            met = s["fraction"] >= HARD_VALID_FRACTION
            print(f"target: BOMP validates >= {HARD_VALID_FRACTION:.0%} of the search-solved scenes:"
                  f" {'met' if met else 'MISSED'}; median T <= {HARD_MEDIAN_S:g} s:"
                  f" {'met' if s['median_s'] <= HARD_MEDIAN_S else 'MISSED'}; max T <= {HARD_MAX_S:g} s:"
                  f" {'met' if s['max_s'] <= HARD_MAX_S else 'MISSED'}")
    return met


def _hard_line(method: str, s: dict) -> str:
    return (f"{method}: validates {s['validated']}/{s['scenes']} ({100 * s['fraction']:.1f} %) of the scenes the search"
            f" solves; median T {s['median_s']:.2f} s, max T {s['max_s']:.2f} s (with NLP build:"
            f" {s['median_build_s']:.2f} / {s['max_build_s']:.2f} s); refinement rounds needed on"
            f" {s['refined']}/{s['validated']} (1/2/3 rounds: {'/'.join(map(str, s['refine_rounds']))});"
            f" {s['multi']}/{s['validated']} with >= 2 direction segments (max {s['max_segments']});"
            f" {s['no_search_ok']}/{s['no_search']} validated where the search found nothing")


def _hard_cell(row: dict | None) -> str:
    if row is None:
        return f"{'':>22}"
    mark = "yes" if row["ok"] else FAIL
    return f"{mark:<4}{num(row['T_s'], 7)} rf{row['refinements']:>2} sg{row['segments']:>2}"
