"""The charts of `bomp bench --plot` (matplotlib: the `plot` extra): the paper's total-time bars, and
the third-party peers' t_f against planning time."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def plot_totals(rows: list[dict], names: tuple[str, ...], path: Path) -> None:
    """T per case and method, log scale, × for failures."""
    cases = list(dict.fromkeys(r["case"] for r in rows))
    by = {(r["case"], r["method"]): r for r in rows}
    width = 0.8 / len(names)
    fig, ax = plt.subplots(figsize=(max(6.0, 0.9 * len(cases) * len(names) / 3), 4.0))
    x = np.arange(len(cases))
    for i, n in enumerate(names):
        cells = [by.get((c, n)) for c in cases]
        vals = [r["T_s"] if r and r["ok"] else np.nan for r in cells]
        pos = x + (i - (len(names) - 1) / 2) * width
        ax.bar(pos, vals, width, label=n)
        for p, r in zip(pos, cells):
            if r and not r["ok"]:
                ax.text(p, 0.0, "×", ha="center", va="bottom", fontsize=8, transform=ax.get_xaxis_transform())
    ax.set_yscale("log")
    ax.set_xticks(x, cases, rotation=45)
    ax.set_ylabel("total time T (s)")
    ax.set_title("planning time per case (× = failed or not validated)")
    ax.legend(ncol=len(names), fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_peers(rows: list[dict], path: Path) -> None:
    """t_f against planning time T per method (validated runs; one marker per scene family)."""
    labels = list(dict.fromkeys(r["method"] for r in rows))
    markers = {"paper": "o", "tb3": "s", "hard": "^"}
    fig, ax = plt.subplots(figsize=(7.5, 5.0))
    for i, label in enumerate(labels):
        named = False  # one legend entry per method, on its first family with a validated run
        for family, marker in markers.items():
            ok = [r for r in rows if r["method"] == label and r["ok"] and r.get("family") == family]
            if ok:
                ax.scatter([r["T_s"] for r in ok], [r["t_final_s"] for r in ok], s=14, marker=marker,
                           color=f"C{i % 10}", alpha=0.7, label=None if named else label)
                named = True
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("planning time T (s)")
    ax.set_ylabel("trajectory duration t_f (s)")
    ax.set_title("validated runs: t_f against T (o paper, s tb3, ^ hard)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
