"""Statistics of stored optimisation runs for the report, and their Markdown formatting.

Performance per cycle, frequency curves, one-way ANOVA. A run is the summary dict a ``ResultStore``
returns: its ``cycles`` list holds, per cycle, the chosen design-point ``indices`` and, once
evaluated, ``eval`` (``mean_C``, ``std_C``). Performance is -C (higher is better).
"""

from __future__ import annotations

import math
import warnings
from itertools import combinations
from typing import Any, Sequence

import numpy as np

FREQ_FIRST_CYCLE = 4  # frequency curves pool the values chosen in cycles 4..last (paper: 4-10)
ANOVA_P = 0.01  # significance level of every ANOVA of the report


def frequency_curves(runs: Sequence[dict[str, Any]], param: str, n_points: int,
                     first_cycle: int = FREQ_FIRST_CYCLE) -> np.ndarray:
    """Return per run (rows) the frequency of each design point (columns) of ``param``.

    Counted are the values chosen in cycles >= ``first_cycle`` (when a run has fewer cycles: all
    cycles >= 1). Rows sum to 1.
    """
    out = []
    for r in runs:
        cycles = [c for c in r["cycles"] if c["cycle"] >= 1]
        last = max((c["cycle"] for c in cycles), default=0)
        lo = first_cycle if last >= first_cycle else 1
        chosen = [c["indices"][param] for c in cycles if c["cycle"] >= lo]
        hist = np.bincount(np.asarray(chosen, dtype=int), minlength=n_points).astype(float)
        out.append(hist / max(1, len(chosen)))
    return np.array(out).reshape(len(out), n_points)


def oneway_p(groups: Sequence[np.ndarray]) -> float:
    """Return the one-way ANOVA p-value of ``groups``.

    Constant data: p = 1 if all means agree, else 0; nan if there are too few samples.
    """
    from scipy.stats import f_oneway

    groups = [np.asarray(g, dtype=float) for g in groups]
    n_total = sum(g.size for g in groups)
    if len(groups) < 2 or any(g.size < 1 for g in groups) or n_total - len(groups) < 1:
        return math.nan
    grand = np.concatenate(groups).mean()
    ss_between = sum(g.size * (g.mean() - grand) ** 2 for g in groups)
    ss_within = sum(((g - g.mean()) ** 2).sum() for g in groups)
    if ss_within <= 1e-15:
        return 0.0 if ss_between > 1e-15 else 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p = float(f_oneway(*groups).pvalue)
    return 1.0 if math.isnan(p) else p


def pointwise_anova(curves: dict[str, np.ndarray]) -> tuple[np.ndarray, dict[tuple[str, str], np.ndarray]]:
    """Return p-values per design point: across all conditions, and for every pair of conditions.

    ``curves``: condition -> (runs x points) frequency curves.
    """
    names = list(curves)
    n_points = next(iter(curves.values())).shape[1]
    all_p = np.array([oneway_p([curves[c][:, j] for c in names]) for j in range(n_points)])
    pairs = {}
    for a, b in combinations(names, 2):
        pairs[(a, b)] = np.array([oneway_p([curves[a][:, j], curves[b][:, j]]) for j in range(n_points)])
    return all_p, pairs


def perf_matrix(runs: Sequence[dict[str, Any]], n_cycles: int) -> np.ndarray:
    """Return the (runs x cycles 0..n) evaluated performance -C, NaN where not evaluated yet."""
    m = np.full((len(runs), n_cycles + 1), np.nan)
    for i, r in enumerate(runs):
        for c in r["cycles"]:
            if c.get("eval") is not None and c["cycle"] <= n_cycles:
                m[i, c["cycle"]] = -c["eval"]["mean_C"]
    return m


def nanmean_std(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return the mean and sample std over rows (columns), ignoring NaN; std 0 for one value."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        mean = np.nanmean(m, axis=0)
        cnt = np.sum(~np.isnan(m), axis=0)
        std = np.where(cnt > 1, np.nanstd(m, axis=0, ddof=1) if m.shape[0] > 1 else 0.0, 0.0)
    return mean, std


def step_curve(points: Sequence[tuple[float, float]], grid: np.ndarray) -> np.ndarray:
    """Return at each ``grid`` x the value of the latest point with x <= it (NaN before the first)."""
    pts = sorted(points)
    xs = np.array([p[0] for p in pts])
    ys = np.array([p[1] for p in pts])
    idx = np.searchsorted(xs, grid, side="right") - 1
    return np.where(idx >= 0, ys[np.clip(idx, 0, None)], np.nan)


def fmt(x: float | None, digits: int = 4) -> str:
    """Format a number with ``digits`` significant digits ("-" for None, NaN and infinities)."""
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "-"
    return f"{x:.{digits}g}"


def mean_std_n(values: np.ndarray) -> str:
    """Format "mean ± std (n)" of a sample (std 0 for one value)."""
    std = values.std(ddof=1) if values.size > 1 else 0.0
    return f"{fmt(float(values.mean()))} ± {fmt(float(std), 2)} ({values.size})"


def p_against(samples: dict[str, np.ndarray], reference: str, other: str) -> str:
    """Format the one-way ANOVA p of ``other`` against ``reference`` ("-" when missing or too small)."""
    if reference not in samples or other not in samples:
        return "-"
    p = oneway_p([samples[reference], samples[other]])
    return "-" if math.isnan(p) else f"{p:.3g}{' *' if p < ANOVA_P else ''}"


def table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    """Return the lines of a Markdown table (and a blank line after it)."""
    out = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return out + [""]
