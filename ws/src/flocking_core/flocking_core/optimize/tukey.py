"""Tukey's HSD critical difference (paper section III-B, step 3).

The critical difference D is the smallest difference between two group means that Tukey's honestly
significant difference procedure declares significant at level ``alpha``, for k groups of n samples
each (a balanced one-way layout, which is what a race produces: every active point has had one
trial per iteration)::

    D = q_{1-alpha}(k, df) * sqrt(MS_within / n),    df = k * (n - 1)

where q is the studentized range distribution and MS_within is the pooled within-group variance.
D has the units of the samples (here: performance, -cost).

Two ways to get q (``method``):
- ``"scipy"``: ``scipy.stats.studentized_range.ppf``, exact but ~0.1-0.2 s a call (nested adaptive
  quadrature), which made it 70 % of a whole optimisation run's time.
- ``"fast"`` (default): the same distribution by fixed Gauss-Legendre quadrature (~0.5 ms a call):
  the range CDF of k standard normals, R(w) = k * int phi(z) (Phi(z) - Phi(z - w))^(k-1) dz
  (400 nodes on [-10, 10], tabulated on w in [0, 16] and splined), integrated against the density
  of s = sqrt(chi2_df / df) (256 nodes between its 1e-15 quantiles), inverted with Brent's method.
  It agrees with scipy to a relative 1e-6 (5e-6 at the extreme k = 16, df = 1, alpha = 0.01); the
  tests check it.

The fast method's quantiles at alpha 0.05 for k = 2..10 groups of n = 2..60 samples (every race
of the shipped experiments) are tabulated in ``tukey_table.json`` (``quantile_table``; a test
recomputes every entry): a fresh process then needs neither scipy nor the quadrature nodes, whose
set-up took 2-4 s, a third of a lone optimisation run. Other quantiles are computed on first use.
"""

from __future__ import annotations

import json
from functools import lru_cache
from pathlib import Path
from typing import Dict, Sequence, Tuple, Union

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["critical_difference", "studentized_range_quantile", "studentized_range_cdf", "ms_within", "METHODS",
           "quantile_table", "quantile_lookup", "fast_quantile", "TABLE_FILE"]

Samples = Union[np.ndarray, Sequence[ArrayLike]]


METHODS = ("fast", "scipy")
_W_MAX = 16.0  # range beyond which R(w) = 1 to double precision for k <= 100
TABLE_FILE = Path(__file__).resolve().with_name("tukey_table.json")
TABLE_ALPHAS, TABLE_GROUPS, TABLE_SAMPLES = (0.05,), range(2, 11), range(2, 61)  # alpha, k, n of the table


@lru_cache(maxsize=None)
def _nodes(count: int, half_width: float = 1.0) -> Tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights on [-half_width, half_width] (computed once: ~0.1 s for 400)."""
    nodes, weights = np.polynomial.legendre.leggauss(count)
    return half_width * nodes, half_width * weights


@lru_cache(maxsize=None)
def _range_cdf_spline(k: int):
    """Cubic spline of R(w; k) = P(range of k standard normals <= w) on [0, 16]."""
    from scipy.interpolate import CubicSpline
    from scipy.special import ndtr

    z, z_weights = _nodes(400, 10.0)
    z_w = z_weights * np.exp(-0.5 * z * z) / np.sqrt(2.0 * np.pi)
    w = np.linspace(0.0, _W_MAX, 4001)
    diff = np.clip(ndtr(z)[None, :] - ndtr(z[None, :] - w[:, None]), 0.0, 1.0)
    r = np.clip(k * (diff ** (k - 1)) @ z_w, 0.0, 1.0)
    return CubicSpline(w, r)


@lru_cache(maxsize=None)
def _scale_nodes(df: int) -> Tuple[np.ndarray, np.ndarray]:
    """Quadrature nodes and weights (density included) of s = sqrt(chi2_df / df)."""
    from scipy.special import gammaln
    from scipy.stats import chi2

    s_nodes, s_weights = _nodes(256)
    lo = np.sqrt(chi2.ppf(1e-15, df) / df)
    hi = np.sqrt(chi2.isf(1e-15, df) / df)
    s = 0.5 * (hi + lo) + 0.5 * (hi - lo) * s_nodes
    log_f = (0.5 * df) * np.log(df) - gammaln(0.5 * df) - (0.5 * df - 1.0) * np.log(2.0) \
        + (df - 1.0) * np.log(s) - 0.5 * df * s * s
    return s, 0.5 * (hi - lo) * s_weights * np.exp(log_f)


def studentized_range_cdf(q: float, k: int, df: int) -> float:
    """P(Q <= q) for the studentized range Q of k groups with df degrees of freedom (fast method)."""
    spline = _range_cdf_spline(int(k))
    s, w = _scale_nodes(int(df))
    x = q * s
    r = np.where(x >= _W_MAX, 1.0, spline(np.minimum(x, _W_MAX)))
    return float(np.clip(r, 0.0, 1.0) @ w)


@lru_cache(maxsize=65536)
def studentized_range_quantile(k: int, df: int, alpha: float, method: str = "fast") -> float:
    """q_{1-alpha}(k, df): the upper-alpha quantile of the studentized range (cached)."""
    if not 2 <= k <= 100:
        raise ValueError(f"studentized range needs 2 <= k <= 100 groups, got {k}")
    if df < 1:
        raise ValueError(f"studentized range needs df >= 1, got {df}")
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must lie in (0, 1), got {alpha}")
    if method == "scipy":
        from scipy.stats import studentized_range

        return float(studentized_range.ppf(1.0 - alpha, k, df))
    if method != "fast":
        raise ValueError(f"unknown quantile method {method!r} (known: {', '.join(METHODS)})")
    tabulated = quantile_lookup().get((int(k), int(df), float(alpha)))
    return tabulated if tabulated is not None else fast_quantile(int(k), int(df), float(alpha))


def fast_quantile(k: int, df: int, alpha: float) -> float:
    """q_{1-alpha}(k, df) by the fast method: the quadrature CDF inverted with Brent's method."""
    from scipy.optimize import brentq

    p = 1.0 - alpha
    hi = 8.0
    while studentized_range_cdf(hi, k, df) < p:
        hi *= 2.0
    return float(brentq(lambda q: studentized_range_cdf(q, k, df) - p, 1e-9, hi, xtol=1e-12, rtol=1e-12))


def quantile_table() -> Dict[str, float]:
    """Return the fast method's quantiles of the table, keyed "alpha|k|df" (what ``tukey_table.json`` holds).

    Write it with ``TABLE_FILE.write_text(json.dumps(quantile_table(), indent=0))`` after changing the method.
    """
    return {f"{alpha!r}|{k}|{k * (n - 1)}": fast_quantile(k, k * (n - 1), alpha)
            for alpha in TABLE_ALPHAS for k in TABLE_GROUPS for n in TABLE_SAMPLES}


@lru_cache(maxsize=1)
def quantile_lookup() -> Dict[Tuple[int, int, float], float]:
    """Read ``tukey_table.json`` as {(k, df, alpha): q} (empty when the file is missing)."""
    try:
        items = json.loads(TABLE_FILE.read_text()).items()
    except FileNotFoundError:
        return {}
    out = {}
    for key, q in items:
        alpha, k, df = key.split("|")
        out[(int(k), int(df), float(alpha))] = float(q)
    return out


def _as_matrix(samples: Samples) -> np.ndarray:
    """Return the samples as a float64 (k groups x n samples) matrix; groups must have equal length."""
    if isinstance(samples, np.ndarray):
        mat = np.asarray(samples, dtype=np.float64)
    else:
        rows = [np.asarray(s, dtype=np.float64).ravel() for s in samples]
        lengths = {r.size for r in rows}
        if len(lengths) > 1:
            raise ValueError(f"all groups need the same number of samples, got lengths {sorted(lengths)}")
        mat = np.vstack(rows) if rows else np.empty((0, 0))
    if mat.ndim != 2:
        raise ValueError(f"samples must be 2-D (groups x samples), got shape {mat.shape}")
    if not np.all(np.isfinite(mat)):
        raise ValueError("samples contain NaN or infinite values")
    return mat


def ms_within(samples: Samples) -> float:
    """Pooled within-group variance (mean square error) of a balanced layout, sample units squared."""
    mat = _as_matrix(samples)
    k, n = mat.shape
    if n < 2:
        raise ValueError(f"need at least 2 samples per group, got {n}")
    resid = mat - mat.mean(axis=1, keepdims=True)
    return float(np.sum(resid * resid) / (k * (n - 1)))


def critical_difference(samples: Samples, alpha: float, method: str = "fast") -> float:
    """Tukey HSD critical difference D for k equal-size groups (rows), at significance ``alpha``.

    ``samples`` is a (k x n) array, one row per group (design point), or a list of k equal-length
    arrays. Returns D in the units of the samples; two means differing by at least D differ
    significantly. Zero within-group variance gives D = 0. ``method``: how q is computed
    ("fast" or "scipy", see the module docstring).
    """
    mat = _as_matrix(samples)
    k, n = mat.shape
    if k < 2:
        raise ValueError(f"need at least 2 groups, got {k}")
    q = studentized_range_quantile(int(k), int(k * (n - 1)), float(alpha), method)
    return q * float(np.sqrt(ms_within(mat) / n))
