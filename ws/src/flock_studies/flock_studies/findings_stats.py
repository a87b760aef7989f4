"""Statistics of the findings study (issue 14): power, effect sizes, intervals, the curve criterion.

The paper tests its frequency-curve findings by pointwise one-way ANOVA (p < .01) and calls two
curves different when more than one design point is significant. These helpers give, beside that
count, the effect size at each point (Cohen's f), the power a given number of runs per condition
has to find it, the smallest effect it finds with 80 % power, the chance that the "> 1 significant
point" criterion fires (points taken as independent), and Welch confidence intervals. For the null findings an
equivalence test (TOST: "no difference larger than a margin"); for convergence a repeated-measures ANOVA (the same
runs at every cycle); Holm's adjustment for a family of tests (issue 25).
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from flocking_core.optimize.analysis import ANOVA_P, oneway_p

__all__ = ["anova_power", "min_detectable_f", "cohens_f", "welch_ci", "mean_ci", "at_least_power", "curve_pair_test",
           "tost", "rm_anova", "first_settled_rm", "holm"]


def anova_power(f: float, k: int, n: int, alpha: float = ANOVA_P) -> float:
    """Return the power of a one-way ANOVA of ``k`` groups of ``n`` for effect size ``f`` (Cohen's f)."""
    from scipy.stats import f as f_dist
    from scipy.stats import ncf

    dfn, dfd = k - 1, k * (n - 1)
    if dfd < 1 or not math.isfinite(f):
        return math.nan
    crit = f_dist.ppf(1.0 - alpha, dfn, dfd)
    lam = f * f * k * n
    if lam <= 0.0:
        return float(alpha)
    return float(ncf.sf(crit, dfn, dfd, lam))


def min_detectable_f(k: int, n: int, alpha: float = ANOVA_P, power: float = 0.8) -> float:
    """Return the smallest Cohen's f a one-way ANOVA (k groups of n) finds with ``power`` (bisection)."""
    lo, hi = 0.0, 10.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if anova_power(mid, k, n, alpha) < power:
            lo = mid
        else:
            hi = mid
    return hi


def cohens_f(groups: Sequence[np.ndarray]) -> float:
    """Return Cohen's f of the groups, sqrt(SS_between / SS_within) (inf when within is 0 but not between)."""
    groups = [np.asarray(g, dtype=float) for g in groups]
    grand = np.concatenate(groups).mean()
    between = sum(g.size * (g.mean() - grand) ** 2 for g in groups)
    within = sum(((g - g.mean()) ** 2).sum() for g in groups)
    if within <= 1e-15:
        return 0.0 if between <= 1e-15 else math.inf
    return math.sqrt(between / within)


def welch_ci(a: np.ndarray, b: np.ndarray, level: float = 0.95) -> tuple[float, float, float]:
    """Return mean(a) - mean(b) and its Welch confidence interval (lo, hi)."""
    from scipy.stats import t as t_dist

    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    diff = float(a.mean() - b.mean())
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    se = math.sqrt(va + vb)
    if se <= 1e-15:
        return diff, diff, diff
    dof = (va + vb) ** 2 / (va * va / (a.size - 1) + vb * vb / (b.size - 1))
    half = float(t_dist.ppf(0.5 + level / 2.0, dof)) * se
    return diff, diff - half, diff + half


def mean_ci(x: np.ndarray, level: float = 0.95) -> tuple[float, float, float]:
    """Return the mean of ``x`` and its t confidence interval (lo, hi), e.g. of paired differences."""
    from scipy.stats import t as t_dist

    x = np.asarray(x, dtype=float)
    m = float(x.mean())
    if x.size < 2 or x.std() <= 1e-15:
        return m, m, m
    half = float(t_dist.ppf(0.5 + level / 2.0, x.size - 1)) * float(x.std(ddof=1)) / math.sqrt(x.size)
    return m, m - half, m + half


def at_least_power(powers: Sequence[float], m: int = 2) -> float:
    """Return P(at least ``m`` of independent events with probabilities ``powers`` happen)."""
    dist = np.zeros(len(powers) + 1)
    dist[0] = 1.0
    for p in powers:
        p = 0.0 if not math.isfinite(p) else p
        dist[1:] = dist[1:] * (1.0 - p) + dist[:-1] * p
        dist[0] *= 1.0 - p
    return float(dist[m:].sum())


def curve_pair_test(a: np.ndarray, b: np.ndarray, values: Sequence[float], alpha: float = ANOVA_P) -> dict:
    """Compare two conditions' frequency curves (runs x points) the paper's way, with effect sizes and power.

    Returns the significant points, whether the curves differ (> 1 significant point), the point of
    the largest effect with its frequency difference and 95 % interval, the power of the criterion
    at the observed effects for these runs and for 30 runs, and the smallest frequency difference
    one point detects with 80 % power.
    """
    n = min(a.shape[0], b.shape[0])
    ps = [oneway_p([a[:, j], b[:, j]]) for j in range(a.shape[1])]
    fs = [cohens_f([a[:, j], b[:, j]]) for j in range(a.shape[1])]
    sig = [values[j] for j, p in enumerate(ps) if p < alpha]
    finite = [f if math.isfinite(f) else 10.0 for f in fs]
    j = int(np.argmax(finite))
    diff, lo, hi = welch_ci(a[:, j], b[:, j])
    pooled_sd = math.sqrt(0.5 * (a[:, j].var(ddof=1) + b[:, j].var(ddof=1)))
    return {
        "significant": sig,
        "differ": len(sig) > 1,
        "max_point": values[j],
        "max_f": fs[j],
        "max_diff": diff,
        "max_ci": (lo, hi),
        "power_n": at_least_power([anova_power(f, 2, n, alpha) for f in finite]),
        "power_30": at_least_power([anova_power(f, 2, 30, alpha) for f in finite]),
        "mdd_80": 2.0 * min_detectable_f(2, n, alpha) * pooled_sd,
    }

def tost(a: np.ndarray, b: np.ndarray, margin: float, alpha: float = 0.05) -> dict:
    """Return the TOST of mean(a) - mean(b) within +-``margin`` (Welch): p, equivalent, and the supported bound.

    ``bound`` is the smallest margin equivalence would be shown at (the largest end of the 1 - 2 alpha interval in
    absolute value): "no difference larger than ``bound``".
    """
    from scipy.stats import t as t_dist

    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    diff = float(a.mean() - b.mean())
    va, vb = a.var(ddof=1) / a.size, b.var(ddof=1) / b.size
    se = math.sqrt(va + vb)
    if se <= 1e-15:
        inside = abs(diff) < margin
        return {"diff": diff, "margin": margin, "p": 0.0 if inside else 1.0, "equivalent": inside, "bound": abs(diff),
                "ci90": (diff, diff)}
    dof = (va + vb) ** 2 / (va * va / (a.size - 1) + vb * vb / (b.size - 1))
    p_low = float(t_dist.sf((diff + margin) / se, dof))  # H0: diff <= -margin
    p_high = float(t_dist.cdf((diff - margin) / se, dof))  # H0: diff >= +margin
    half = float(t_dist.ppf(1.0 - alpha, dof)) * se
    p = max(p_low, p_high)
    return {"diff": diff, "margin": margin, "p": p, "equivalent": p < alpha, "bound": abs(diff) + half,
            "ci90": (diff - half, diff + half)}


def rm_anova(m: np.ndarray) -> dict[str, float]:
    """Return the repeated-measures ANOVA of ``m`` (subjects x levels).

    F, its degrees of freedom, p (sphericity assumed) and the Greenhouse-Geisser p (epsilon from the levels'
    covariance).
    """
    from scipy.stats import f as f_dist

    m = np.asarray(m, dtype=float)
    n, k = m.shape
    grand = m.mean()
    ss_levels = n * float(((m.mean(axis=0) - grand) ** 2).sum())
    ss_subjects = k * float(((m.mean(axis=1) - grand) ** 2).sum())
    ss_total = float(((m - grand) ** 2).sum())
    ss_error = ss_total - ss_levels - ss_subjects
    df1, df2 = k - 1, (k - 1) * (n - 1)
    if ss_error <= 1e-15 * max(ss_total, 1.0):
        p = 1.0 if ss_levels <= 1e-15 else 0.0
        return {"F": math.inf if p == 0.0 else 0.0, "df1": df1, "df2": df2, "p": p, "p_gg": p, "eps_gg": 1.0}
    F = (ss_levels / df1) / (ss_error / df2)
    cov = np.cov(m, rowvar=False)
    centre = np.eye(k) - 1.0 / k
    dc = centre @ cov @ centre
    eps = float(np.trace(dc) ** 2 / ((k - 1) * np.sum(dc * dc))) if np.sum(dc * dc) > 0 else 1.0
    eps = min(max(eps, 1.0 / (k - 1)), 1.0)
    return {"F": F, "df1": df1, "df2": df2, "p": float(f_dist.sf(F, df1, df2)),
            "p_gg": float(f_dist.sf(F, df1 * eps, df2 * eps)), "eps_gg": eps}


def first_settled_rm(m: np.ndarray, alpha: float = 0.01) -> int:
    """Return the first cycle c from which the repeated-measures ANOVA over cycles c..last finds no difference.

    ``m``: runs x cycles 0..last; no difference = Greenhouse-Geisser p >= ``alpha``; the last cycle if none.
    """
    cycles = m.shape[1] - 1
    for c in range(1, cycles):
        if rm_anova(m[:, c:])["p_gg"] >= alpha:
            return c
    return cycles


def holm(ps: Sequence[float]) -> list[float]:
    """Return Holm's adjusted p-values (same order as ``ps``)."""
    order = sorted(range(len(ps)), key=lambda i: ps[i])
    m = len(ps)
    out = [0.0] * m
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * ps[i]))
        out[i] = running
    return out
