"""The lane engine (``BatchEngine(exact=False)``) against the exact engine: the same trials in distribution.

Seeded and deterministic: every figure below is a fixed number for these seeds (the lane engine's
results depend only on the spec), so a test passes or fails the same way every run. The full
reference set (4 conditions x 300 seeds) is compared in docs/SCALE.md.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from numba import njit
from scipy import stats

from flocking_core.ld.law import vector_angle as exact_angle
from flocking_core.trial.engine import BatchEngine
from flocking_core.trial.lane_math import sincos, vector_angle
from flocking_core.trial.spec import TrialSpec
from flocking_core.trial.task import F_DEFAULT_THETA


@njit(cache=True, error_model="numpy")
def _lane_math(x: np.ndarray, y: np.ndarray, out: np.ndarray) -> None:
    """sin, cos and the vector angle of every (x, y) into out[0..2] (a loop over lanes, as the kernels run them)."""
    for w in range(x.shape[0]):
        out[0, w], out[1, w] = sincos(x[w])
        out[2, w] = vector_angle(x[w], y[w])


@njit(cache=True, error_model="numpy")
def _exact_angles(x: np.ndarray, y: np.ndarray, out: np.ndarray) -> None:
    """``law.vector_angle`` of every (x, y) into ``out``."""
    for w in range(x.shape[0]):
        out[w] = exact_angle(x[w], y[w])


def test_lane_math_within_four_float32_ulp_of_pi():
    rng = np.random.default_rng(7)
    x = np.concatenate([rng.uniform(-10.0, 10.0, 20_000), [0.0, 0.0, -1.0, 1.0, math.pi, -math.pi]]).astype(np.float32)
    y = np.concatenate([rng.normal(0.0, 3.0, 20_000), [0.0, 1.0, 0.0, 0.0, 1e-30, -2.0]]).astype(np.float32)
    out = np.zeros((3, x.size), dtype=np.float32)
    _lane_math(x, y, out)
    angles = np.zeros(x.size)
    _exact_angles(x.astype(np.float64), y.astype(np.float64), angles)
    for got, want in ((out[0], np.sin(x.astype(np.float64))), (out[1], np.cos(x.astype(np.float64))), (out[2], angles)):
        assert np.max(np.abs(got - want)) <= 1e-6  # 4 float32 ulp of pi
    assert out[2, -6] == 0.0 and out[2, -4] == np.float32(math.pi)  # the zero vector, straight behind


def _costs(results):
    return [(r.T, r.D, r.I, r.C, r.failures) for r in results]


def test_lane_results_depend_only_on_the_spec():
    specs = [TrialSpec(theta=F_DEFAULT_THETA, seed=s) for s in range(1, 81)]  # 2 blocks of 64 lanes, narrowing to 32
    wide = BatchEngine("obs2", exact=False, threads=2).run(specs)
    narrow = BatchEngine("obs2", exact=False, lanes=3, threads=1).run(specs[::-1])
    assert _costs(wide) == _costs(narrow[::-1])
    for r, q in zip(wide, narrow[::-1]):
        assert np.array_equal(r.failed_at, q.failed_at, equal_nan=True)
        assert np.array_equal(r.entered_at, q.entered_at, equal_nan=True)
        assert np.array_equal(r.path_length, q.path_length)


def test_noise_and_recorded_trials_run_exactly():
    specs = [TrialSpec(theta=F_DEFAULT_THETA, seed=3, range_noise=0.05), TrialSpec(seed=4, record=True),
             TrialSpec(seed=5)]
    exact = BatchEngine("obs1").run(specs)
    lanes = BatchEngine("obs1", exact=False).run(specs)
    assert _costs(lanes[:2]) == _costs(exact[:2])
    recorded, reference = lanes[1].trajectory, exact[1].trajectory
    assert recorded is not None and reference is not None
    assert np.array_equal(recorded.poses, reference.poses)


@pytest.mark.parametrize("world, theta", [("obs2", F_DEFAULT_THETA), ("obs1", 0.0)])
def test_lane_costs_match_in_distribution(world, theta):
    specs = [TrialSpec(theta=theta, seed=s) for s in range(1, 121)]
    exact = np.array([r.C for r in BatchEngine(world).run(specs)])
    lanes = np.array([r.C for r in BatchEngine(world, exact=False).run(specs)])
    assert stats.ks_2samp(exact, lanes).pvalue > 0.05  # obs2 F: p = 0.13 for these seeds (0.59 at 300 seeds)
    assert stats.ttest_ind(exact, lanes, equal_var=False).pvalue > 0.05  # the means
    assert not np.array_equal(exact, lanes)  # a different engine, not the exact one by another name
