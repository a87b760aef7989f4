"""The report's PNG figures (matplotlib, Agg backend): performance, frequency curves, comparisons."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Optional, Sequence

import numpy as np

from .analysis import nanmean_std, perf_matrix

# method -> (trials used on the x axis, mean cost, std cost), per condition
BudgetCurves = dict[str, dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]]]


def pyplot() -> Any:
    """Return ``matplotlib.pyplot`` on the non-interactive Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def fig_performance(groups: dict[str, list[dict[str, Any]]], n_cycles: int, path: Path, title: str) -> None:
    """Draw Fig. 5: performance -C per cycle, mean ± std over the runs of each condition."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    x = np.arange(n_cycles + 1)
    for name, runs in groups.items():
        mean, std = nanmean_std(perf_matrix(runs, n_cycles))
        ax.errorbar(x, mean, yerr=std, marker="o", ms=4, capsize=3, label=f"{name} ({len(runs)} runs)")
    ax.set_xlabel("optimisation cycle (0 = random initial set)")
    ax.set_ylabel("performance -C (mean ± std over runs)")
    ax.set_title(title)
    ax.set_xticks(x)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def fig_frequency(param: str, grid: Sequence[float], curves: dict[str, np.ndarray], path: Optional[Path],
                  ax: Any = None) -> None:
    """Draw the mean frequency curve of each condition for ``param``: on ``ax``, or into ``path``."""
    plt = pyplot()
    own = ax is None
    if own:
        fig, ax = plt.subplots(figsize=(6, 4))
    for name, c in curves.items():
        ax.plot(grid, c.mean(axis=0), marker="o", ms=3, label=name)
    ax.set_xlabel(f"{param} design point")
    ax.set_ylabel("frequency (mean over runs)")
    ax.set_title(f"optimal result frequency: {param}")
    ax.grid(alpha=0.3)
    if own:
        ax.legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)


def fig_frequency_all(grids: dict[str, list[float]], curves: dict[str, dict[str, np.ndarray]], out: Path) -> None:
    """Draw ``freq_<param>.png`` for every parameter and ``freq_all.png`` with all of them (2 x 4)."""
    plt = pyplot()
    fig, axes = plt.subplots(2, 4, figsize=(20, 8), squeeze=False)
    for ax, (param, per_condition) in zip(axes.ravel(), curves.items()):
        fig_frequency(param, grids[param], per_condition, out / f"freq_{param}.png")
        fig_frequency(param, grids[param], per_condition, None, ax=ax)
    axes.ravel()[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "freq_all.png", dpi=100)
    plt.close(fig)


def fig_controllers(curves: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]], n_cycles: int, path: Path) -> None:
    """Draw cost C per cycle of each controller, one column per base condition (bottom: cycles >= 1).

    ``curves``: base condition -> controller -> (mean, std) of the performance -C per cycle.
    """
    plt = pyplot()
    fig, axes = plt.subplots(2, len(curves), figsize=(5 * len(curves), 7), squeeze=False)
    cycles = np.arange(n_cycles + 1)
    for col, (base, per_controller) in enumerate(curves.items()):
        top, zoom = axes[0, col], axes[1, col]
        for ctrl, (mean, std) in per_controller.items():
            top.errorbar(cycles, -mean, yerr=std, marker="o", ms=3, capsize=2, label=ctrl)
            zoom.errorbar(cycles[1:], -mean[1:], yerr=std[1:], marker="o", ms=3, capsize=2, label=ctrl)
        top.set_title(base)
        zoom.set_title(f"{base}, cycles 1-{n_cycles}")
        for ax in (top, zoom):
            ax.set_xlabel("cycle")
            ax.set_ylabel("cost C (mean ± std over runs)")
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def fig_budget(curves: BudgetCurves, path: Path) -> None:
    """Draw the evaluated cost of each method's current choice against trials used, per condition."""
    plt = pyplot()
    n = len(curves)
    cols = min(2, n)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(6 * cols, 4 * rows), squeeze=False)
    for ax, (cond, methods) in zip(axes.ravel(), curves.items()):
        for method, (x, mean, std) in methods.items():
            ax.plot(x, mean, label=method)
            ax.fill_between(x, mean - std, mean + std, alpha=0.15)
        ax.set_title(cond)
        ax.set_xlabel("optimisation trials used")
        ax.set_ylabel("evaluated cost C of the current choice")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    for ax in axes.ravel()[n:]:
        ax.set_visible(False)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
