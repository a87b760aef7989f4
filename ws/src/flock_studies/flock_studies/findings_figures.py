"""Figures of the findings study (issue 14): frequency curves with intervals, escape, profiles."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from flocking_core.optimize.analysis import frequency_curves
from flocking_core.optimize.figures import pyplot

from .findings_profiles import WEIGHTS, optimum

__all__ = ["fig_curves", "fig_escape", "fig_profiles"]


def fig_curves(groups: dict[str, dict[str, list[dict[str, Any]]]], param: str, grid: Sequence[float],
               conditions: Sequence[str], path: Path) -> None:
    """Draw ``param``'s frequency curves of ``conditions``, mean ± 95 % CI, one panel per run count."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(groups), figsize=(5.5 * len(groups), 4), squeeze=False)
    for ax, (label, runs) in zip(axes[0], groups.items()):
        for c in conditions:
            if c not in runs:
                continue
            f = frequency_curves(runs[c], param, len(grid))
            half = 1.96 * f.std(axis=0, ddof=1) / np.sqrt(f.shape[0])
            ax.errorbar(grid, f.mean(axis=0), yerr=half, marker="o", ms=4, capsize=3, label=f"{c} ({f.shape[0]})")
        ax.set_title(f"{param}: {label}")
        ax.set_xlabel(param)
        ax.set_ylabel("frequency (cycles 4-10), mean ± 95 % CI")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_escape(cmp: dict[str, Any], path: Path) -> None:
    """Draw per run the final cost and trials used of the paper's method and of the escape race."""
    plt = pyplot()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
    runs = [r["paper"]["run"] for r in cmp["rows"]]
    for name, mk in (("paper", "o"), ("escape", "x")):
        a1.plot(runs, [r[name]["cost"] for r in cmp["rows"]], mk, label=name)
        a2.plot(runs, [r[name]["trials"] for r in cmp["rows"]], mk, label=name)
    a1.set_yscale("log")
    a1.set_ylabel("final cost C (cycle 10, 30 trials)")
    a2.set_ylabel("optimisation trials used")
    for ax in (a1, a2):
        ax.set_xlabel("run")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_profiles(rows: Sequence[dict[str, Any]], labels: Sequence[str], grid: Sequence[float], path: Path) -> None:
    """Draw the cost profiles (mean over the sets, default weights) of ``labels``."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for label in labels:
        sub = [r for r in rows if r["label"] == label]
        if not sub:
            continue
        _, mean = optimum(sub, 1 + max(r["set"] for r in sub), len(grid), WEIGHTS["default"])
        ax.plot(grid, mean.mean(axis=0), marker="o", ms=4, label=label)
    ax.set_yscale("log")
    ax.set_xlabel("swept parameter")
    ax.set_ylabel("mean cost C over the optimised sets")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
