"""Analysis of the real-robot protocol's trials (``real_protocol``): ANOVA rows and the Fig. 8 plot.

One-way ANOVA (``scipy.stats.f_oneway``) of C at N = 4 against N = 0 (per theta and pooled over
theta), and of F against NF (pooled over N and per N), each judged at p < .01. Figure: mean
performance -C with standard-deviation error bars against N, one line per condition. A record is
one trial line of the results file (keys ``theta``, ``N``, ``C``, ...).
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from flocking_core.trial.task import F_DEFAULT_THETA

ALPHA = 0.01  # significance level of every comparison

Record = dict[str, Any]


def costs(records: Iterable[Record], theta: float | None = None, n: int | None = None) -> list[float]:
    """Return the costs C of the trials at ``theta`` and ``N = n`` (None: any)."""
    return [r["C"] for r in records
            if (theta is None or r["theta"] == theta) and (n is None or r["N"] == n)]


def anova(name: str, a_label: str, a: list[float], b_label: str, b: list[float]) -> dict[str, Any]:
    """Return one ANOVA row comparing the costs ``a`` and ``b`` (F and p NaN when too few trials)."""
    from scipy.stats import f_oneway

    row: dict[str, Any] = {"comparison": name, "a": a_label, "b": b_label, "n_a": len(a), "n_b": len(b),
                           "mean_C_a": float(np.mean(a)) if a else math.nan,
                           "mean_C_b": float(np.mean(b)) if b else math.nan}
    if len(a) >= 2 and len(b) >= 2 and (np.ptp(a) > 0 or np.ptp(b) > 0):
        result = f_oneway(a, b)
        row.update(F=float(result.statistic), p=float(result.pvalue), significant=bool(result.pvalue < ALPHA))
    else:
        row.update(F=math.nan, p=math.nan, significant=None, note="too few trials (or no variance) for ANOVA")
    return row


def condition_name(theta: float) -> str:
    """Return NF, F or ``theta=<value>`` for a failure rate."""
    return "NF" if theta == 0 else ("F" if theta == F_DEFAULT_THETA else f"theta={theta:g}")


def analyse(records: list[Record]) -> list[dict[str, Any]]:
    """Return the ANOVA rows: N = 4 vs N = 0 (per theta, pooled), F vs NF (pooled over N, per N)."""
    thetas = sorted({r["theta"] for r in records})
    ns = sorted({r["N"] for r in records})
    rows = []
    if 0 in ns and 4 in ns:
        for theta in thetas:
            rows.append(anova(f"N=4 vs N=0 ({condition_name(theta)})", "N=4", costs(records, theta, 4),
                              "N=0", costs(records, theta, 0)))
        if len(thetas) > 1:
            rows.append(anova("N=4 vs N=0 (pooled over theta)", "N=4", costs(records, None, 4),
                              "N=0", costs(records, None, 0)))
    if 0.0 in thetas and len(thetas) > 1:
        for theta in thetas:
            if theta == 0.0:
                continue
            cond = condition_name(theta)
            rows.append(anova(f"{cond} vs NF (pooled over N)", cond, costs(records, theta), "NF",
                              costs(records, 0.0)))
            for n in ns:
                rows.append(anova(f"{cond} vs NF (N={n})", cond, costs(records, theta, n), "NF",
                                  costs(records, 0.0, n)))
    return rows


def p_text(p: float) -> str:
    """Format a p-value ("n/a" for NaN)."""
    if math.isnan(p):
        return "n/a"
    return f"{p:.2e}" if p < 1e-3 else f"{p:.4f}"


def plot(records: list[Record], path: str | Path, title: str = "") -> Path:
    """Draw Fig. 8: mean performance -C (error bars: one standard deviation) against N, a line per condition."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.0, 4.0), dpi=120)
    thetas = sorted({r["theta"] for r in records})
    for index, theta in enumerate(thetas):
        ns = sorted({r["N"] for r in records if r["theta"] == theta})
        perf = [-np.array(costs(records, theta, n)) for n in ns]
        means = [p.mean() for p in perf]
        stds = [p.std(ddof=1) if len(p) > 1 else 0.0 for p in perf]
        offset = (index - (len(thetas) - 1) / 2) * 0.08
        ax.errorbar(np.array(ns) + offset, means, yerr=stds, marker="os^v"[index % 4], capsize=3,
                    label=f"{condition_name(theta)} (theta = {theta:g})")
    ax.set_xlabel("N, maximum number of visible neighbours")
    ax.set_ylabel("performance -C (mean, error bars 1 std)")
    ax.set_xticks(sorted({r["N"] for r in records}))
    ax.grid(alpha=0.3)
    ax.legend()
    if title:
        ax.set_title(title, fontsize=9)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
