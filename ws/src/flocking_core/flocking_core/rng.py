"""Counter-based random numbers (splitmix64): a draw depends only on (seed, stream, counter).

This is what makes a trial's result independent of batch size, batch order and thread count.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_TO_UNIT = 1.0 / 9007199254740992.0  # 2**-53

# Streams: one per purpose, so that adding a new consumer never shifts another's draws.
STREAM_START = 1
STREAM_FAILURE = 2
STREAM_RANGE_NOISE = 3
STREAM_BEARING_NOISE = 4
STREAM_SPREAD = 5  # pairs drawn for a sampled spread (BatchEngine spread_pairs)


@njit(cache=True, error_model="numpy", inline="always")
def _splitmix(value: np.uint64) -> np.uint64:
    z = value + _GOLDEN
    z = (z ^ (z >> np.uint64(30))) * _MIX1
    z = (z ^ (z >> np.uint64(27))) * _MIX2
    return z ^ (z >> np.uint64(31))


@njit(cache=True, error_model="numpy")
def uniform(seed: int, stream: int, counter: int) -> float:
    """Draw uniformly in [0, 1) for (seed, stream, counter)."""
    state = _splitmix(np.uint64(seed))
    state = _splitmix(state ^ np.uint64(stream))
    state = _splitmix(state ^ np.uint64(counter))
    return float(state >> np.uint64(11)) * _TO_UNIT


@njit(cache=True, error_model="numpy")
def normal(seed: int, stream: int, counter: int) -> float:
    """Draw a standard normal for (seed, stream, counter) by Box-Muller."""
    u1 = uniform(seed, stream, 2 * counter)
    u2 = uniform(seed, stream, 2 * counter + 1)
    return math.sqrt(-2.0 * math.log(1.0 - u1)) * math.cos(2.0 * math.pi * u2)
