"""The flocking task (SPEC section 3): failures, the end condition, T, D, I and the cost C.

- Failures: at the end of every failure period (default 1 s) each working robot fails with
  probability theta, robots taken in index order, until the cap (half the robots) is reached.
- End: when ceil(goal_fraction * n) robots have entered B (a robot counts once it has ever been
  inside B), or at the timeout; a timed-out trial scores T = timeout.
- T: trial time (s). D: mean path length (m) over the whole trial of the robots that entered B
  (of all robots if none did). I: mean distance (m) over all pairs of working robots, averaged
  over the sensory cycles. C = alpha*T + beta*D + gamma*I; performance is -C.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from swarm_sim.rng import STREAM_FAILURE, uniform


@dataclass(frozen=True)
class CostWeights:
    """Weights of eq. 1: alpha per second, beta per metre travelled, gamma per metre of spread.

    Chosen so that for a typical finished Obs1 trial with default parameters (T ~ 50 s, D ~ 9 m,
    I ~ 1.5 m) each term contributes about a third of the cost; a timed-out trial's T term dominates.
    """

    alpha: float = 1.0 / 30.0
    beta: float = 0.2
    gamma: float = 1.0

    def as_array(self) -> np.ndarray:
        return np.array([self.alpha, self.beta, self.gamma], dtype=np.float64)


@dataclass(frozen=True)
class TaskConfig:
    """Task rules shared by the batch engine and the trial manager node."""

    failure_period: float = 1.0  # s
    max_failure_fraction: float = 0.5
    goal_fraction: float = 0.5
    weights: CostWeights = CostWeights()

    def failure_cap(self, robots: int) -> int:
        return int(math.floor(self.max_failure_fraction * robots))

    def goal_count(self, robots: int) -> int:
        return max(1, int(math.ceil(self.goal_fraction * robots - 1e-9)))


F_DEFAULT_THETA = 0.005  # failure probability per robot per 1 s period in the F condition: ~2-3 failures per typical trial


@njit(cache=True, error_model="numpy")
def draw_failures(seed: int, period: int, theta: float, failed: np.ndarray, cap: int) -> int:
    """Fail working robots at random for failure period ``period``; returns how many failed now."""
    already = 0
    for i in range(failed.shape[0]):
        if failed[i]:
            already += 1
    new = 0
    if theta <= 0.0:
        return 0
    for i in range(failed.shape[0]):
        if already + new >= cap:
            break
        if not failed[i] and uniform(seed, STREAM_FAILURE, period * 4096 + i) < theta:
            failed[i] = True
            new += 1
    return new


@njit(cache=True, error_model="numpy", inline="always")
def in_area(x: float, y: float, area: np.ndarray) -> bool:
    """Whether a point lies inside an axis-aligned area (x0, y0, x1, y1)."""
    return area[0] <= x <= area[2] and area[1] <= y <= area[3]


@njit(cache=True, error_model="numpy")
def mean_working_distance(d2: np.ndarray, failed: np.ndarray) -> float:
    """Mean distance (m) over all pairs of working robots; 0 with fewer than two."""
    n = failed.shape[0]
    working = 0
    total = 0.0
    for i in range(n):
        if failed[i]:
            continue
        working += 1
        row = 0.0
        for j in range(i + 1, n):
            row += math.sqrt(d2[i, j]) * (0.0 if failed[j] else 1.0)  # branch-free: vectorises
        total += row
    pairs = working * (working - 1) // 2
    return total / pairs if pairs > 0 else 0.0


@njit(cache=True, error_model="numpy")
def mean_success_path(path_length: np.ndarray, entered: np.ndarray) -> float:
    """D: mean path length (m) of the robots that entered B, or of all robots if none did."""
    total = 0.0
    count = 0
    for i in range(path_length.shape[0]):
        if entered[i]:
            total += path_length[i]
            count += 1
    if count == 0:
        return np.mean(path_length)
    return total / count


@njit(cache=True, error_model="numpy", inline="always")
def trial_cost(t: float, d: float, spread: float, weights: np.ndarray) -> float:
    """C = alpha*T + beta*D + gamma*I (eq. 1)."""
    return weights[0] * t + weights[1] * d + weights[2] * spread
