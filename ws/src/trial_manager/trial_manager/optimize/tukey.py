"""Tukey's HSD critical difference (paper section III-B, step 3).

The critical difference D is the smallest difference between two group means that Tukey's honestly
significant difference procedure declares significant at level ``alpha``, for k groups of n samples
each (a balanced one-way layout, which is what a race produces: every active point has had one
trial per iteration)::

    D = q_{1-alpha}(k, df) * sqrt(MS_within / n),    df = k * (n - 1)

where q is the studentized range distribution (``scipy.stats.studentized_range``) and MS_within is
the pooled within-group variance. D has the units of the samples (here: performance, -cost).
"""

from __future__ import annotations

from functools import lru_cache
from typing import Sequence, Union

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["critical_difference", "studentized_range_quantile", "ms_within"]

Samples = Union[np.ndarray, Sequence[ArrayLike]]


@lru_cache(maxsize=65536)
def studentized_range_quantile(k: int, df: int, alpha: float) -> float:
    """q_{1-alpha}(k, df): the upper-alpha quantile of the studentized range (cached: ~0.1 s a call)."""
    from scipy.stats import studentized_range

    if k < 2:
        raise ValueError(f"studentized range needs k >= 2 groups, got {k}")
    if df < 1:
        raise ValueError(f"studentized range needs df >= 1, got {df}")
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must lie in (0, 1), got {alpha}")
    return float(studentized_range.ppf(1.0 - alpha, k, df))


def _as_matrix(samples: Samples) -> np.ndarray:
    """Samples as a float64 (k groups x n samples) matrix; groups must have equal length."""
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


def critical_difference(samples: Samples, alpha: float) -> float:
    """Tukey HSD critical difference D for k equal-size groups (rows), at significance ``alpha``.

    ``samples`` is a (k x n) array, one row per group (design point), or a list of k equal-length
    arrays. Returns D in the units of the samples; two means differing by at least D differ
    significantly. Zero within-group variance gives D = 0.
    """
    mat = _as_matrix(samples)
    k, n = mat.shape
    if k < 2:
        raise ValueError(f"need at least 2 groups, got {k}")
    q = studentized_range_quantile(int(k), int(k * (n - 1)), float(alpha))
    return q * float(np.sqrt(ms_within(mat) / n))
