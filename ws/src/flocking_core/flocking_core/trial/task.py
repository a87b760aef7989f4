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

from flocking_core.rng import STREAM_FAILURE, STREAM_SPREAD, uniform
from flocking_core.trial.spec import SpecError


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
        """Return (alpha, beta, gamma) as float64[3], the layout the kernels read."""
        return np.array([self.alpha, self.beta, self.gamma], dtype=np.float64)


@dataclass(frozen=True)
class TaskConfig:
    """Task rules shared by the batch engine and the trial manager node."""

    failure_period: float = 1.0  # s
    max_failure_fraction: float = 0.5
    goal_fraction: float = 0.5
    weights: CostWeights = CostWeights()

    def failure_cap(self, robots: int) -> int:
        """Return the most robots that may fail in one trial of ``robots`` robots."""
        return int(math.floor(self.max_failure_fraction * robots))

    def goal_count(self, robots: int) -> int:
        """Return how many robots must have entered B to end a trial of ``robots`` robots."""
        return max(1, int(math.ceil(self.goal_fraction * robots - 1e-9)))

    def period_steps(self, dt: float) -> int:
        """Sensory cycles of ``dt`` s in one failure period; SpecError unless it is a whole number."""
        period_steps = self.failure_period / dt
        if abs(period_steps - round(period_steps)) > 1e-9 or round(period_steps) < 1:
            raise SpecError(f"the failure period ({self.failure_period} s) must be a whole number of cycles of {dt} s")
        return int(round(period_steps))


# Rules for the cost of a timed-out trial (an experiment's ``task.timeout_cost``); "paper" = eq. 1 alone.
TIMEOUT_COSTS: tuple[str, ...] = ("paper", "distance_to_goal")


def timeout_charge(rule: str, completed: bool, remaining_share: float, timeout: float,
                   weights: CostWeights = CostWeights()) -> float:
    """Return the cost added to a trial's C by the timeout-cost rule ``rule`` (0 for "paper" and completed trials).

    "distance_to_goal": a timed-out trial adds alpha * timeout * R / R0, where R / R0
    (``remaining_share``) is the robots' remaining distance to B at the end over that at the start
    (``loop.remaining_distance``): the rest of the way charged at the time term's rate for the whole
    way. A swarm that stays at A pays a second timeout; one that got near B pays little more than
    the paper's cost. ValueError for an unknown rule or a timed-out trial without a finite share.
    """
    if rule not in TIMEOUT_COSTS:
        raise ValueError(f"unknown timeout cost {rule!r} (known: {', '.join(TIMEOUT_COSTS)})")
    if rule == "paper" or completed:
        return 0.0
    if not math.isfinite(remaining_share):
        raise ValueError("timeout cost 'distance_to_goal' needs the trial's remaining distance to B, which its "
                         "evaluator did not report (TrialResult.remaining, start_remaining)")
    return weights.alpha * timeout * remaining_share


def timeout_steps(timeout: float, dt: float) -> int:
    """Return the number of sensory cycles of ``dt`` s in a timeout of ``timeout`` s."""
    return int(math.ceil(timeout / dt - 1e-9))


# Failure probability per robot per 1 s period in the F condition: ~2-3 failures per typical trial.
F_DEFAULT_THETA = 0.005


@njit(cache=True, error_model="numpy", inline="always")
def draw_failures(seed: int, step: int, period_steps: int, theta: float, cap: int, failed: np.ndarray,
                  fail_step: np.ndarray) -> int:
    """Fail working robots at random at cycle ``step``; returns how many failed now.

    Failures are due at the end of every failure period of ``period_steps`` cycles (not at step 0):
    each working robot, in index order, fails with probability ``theta`` until ``cap`` robots have
    failed; a robot failed now gets ``fail_step = step``. Written without early exits so that,
    inlined, it leaves numba no reference counting to do (a measurable cost in the batch engine).
    """
    due = step > 0 and step % period_steps == 0 and theta > 0.0
    robots = failed.shape[0] if due else 0
    period = step // period_steps
    budget = cap
    for i in range(robots):
        budget -= 1 if failed[i] else 0
    new = 0
    for i in range(robots):
        draw = uniform(seed, STREAM_FAILURE, failure_counter(failed.shape[0], period, i)) if new < budget else 1.0
        if not failed[i] and draw < theta:
            failed[i] = True
            fail_step[i] = step
            new += 1
    return new


@njit(cache=True, error_model="numpy", inline="always")
def failure_counter(n: int, period: int, i: int) -> int:
    """Return the failure draw counter of robot ``i`` in failure period ``period`` of a swarm of ``n`` robots.

    Up to 4,096 robots: period * 4096 + i (the first layout, kept so that every seed keeps its
    trial); above: period * 2^24 + i (up to 2^24 robots).
    """
    return period * 4096 + i if n <= 4096 else period * 16_777_216 + i


@njit(cache=True, error_model="numpy", inline="always")
def in_area(x: float, y: float, x0: float, y0: float, x1: float, y1: float) -> bool:
    """Tell whether a point lies inside the axis-aligned area [x0, x1] x [y0, y1] (m)."""
    return x0 <= x <= x1 and y0 <= y <= y1


@njit(cache=True, error_model="numpy", inline="always")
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


@njit(cache=True, error_model="numpy", inline="always")
def spread_of_points(seed: int, step: int, px: np.ndarray, py: np.ndarray, failed: np.ndarray, pairs: int,
                     working: np.ndarray) -> float:
    """Spread (m) of the working robots at (px, py) without a distance matrix; ``working`` (n,) is scratch.

    ``pairs`` = 0, or at least the number of working pairs: exactly ``mean_working_distance`` (the
    same sums in the same order). Otherwise the mean over ``pairs`` pairs of distinct working
    robots drawn uniformly (stream ``STREAM_SPREAD``, fresh every cycle): an unbiased estimate in
    O(pairs) instead of O(n^2).
    """
    n = failed.shape[0]
    count = 0
    for i in range(n):
        if not failed[i]:
            working[count] = i
            count += 1
    if pairs <= 0 or count * (count - 1) // 2 <= pairs:
        total = 0.0
        for i in range(n):
            if failed[i]:
                continue
            row = 0.0
            for j in range(i + 1, n):
                ddx = px[j] - px[i]
                ddy = py[j] - py[i]
                row += math.sqrt(ddx * ddx + ddy * ddy) * (0.0 if failed[j] else 1.0)
            total += row
        all_pairs = count * (count - 1) // 2
        return total / all_pairs if all_pairs > 0 else 0.0
    total = 0.0
    base = step * 2 * pairs
    for k in range(pairs):
        a = int(uniform(seed, STREAM_SPREAD, base + 2 * k) * count)
        b = int(uniform(seed, STREAM_SPREAD, base + 2 * k + 1) * (count - 1))
        b += 1 if b >= a else 0
        ddx = px[working[b]] - px[working[a]]
        ddy = py[working[b]] - py[working[a]]
        total += math.sqrt(ddx * ddx + ddy * ddy)
    return total / pairs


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
