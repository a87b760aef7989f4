"""The one trial loop's task rules, cycle by cycle (numba).

The batch engine's kernel and the stepped ``TrialBook`` (trial manager node) both call these, so
each rule exists once. A trial is: ``mark_start`` once, then while not ``trial_over``:
``begin_cycle`` with the poses at the start of cycle ``step`` (random failures, spread), the
robots' commands and the motion, and ``end_cycle`` with the poses before and after the motion
(paths, entries into B); finally ``score_trial``. Poses are world-frame x, y (m) arrays of all
robots; ``failed``, ``entered`` (bool), ``fail_step``, ``goal_step`` (cycle index, -1 for never)
and ``path`` (m) are per robot.

The per-cycle rules are inlined into the engine's kernel and call no function that takes an
array (their helpers are inlined too, ``in_area`` takes scalars): either would make numba
reference-count the arrays at every cycle, which costs the engine a few per cent of its speed.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from flocking_core.trial.spec import Trajectory, TrialResult
from flocking_core.trial.task import (
    draw_failures,
    in_area,
    mean_success_path,
    mean_working_distance,
    spread_of_points,
    trial_cost,
)
from flocking_core.world.sensing import pairwise_d2

# Columns of a trial's result row (R_REMAINING, R_START_REMAINING: ``remaining_distance`` at the end, at the start).
R_T, R_D, R_I, R_C, R_COMPLETED, R_FAILURES, R_STEPS, R_REMAINING, R_START_REMAINING = range(9)
RESULT_SIZE = 9


@njit(cache=True, error_model="numpy")
def mark_start(px: np.ndarray, py: np.ndarray, goal_area: np.ndarray, entered: np.ndarray,
               goal_step: np.ndarray) -> int:
    """Robots that start inside B count as entered at step 0; returns how many have entered."""
    x0, y0, x1, y1 = goal_area[0], goal_area[1], goal_area[2], goal_area[3]
    count = 0
    for i in range(px.shape[0]):
        if not entered[i] and in_area(px[i], py[i], x0, y0, x1, y1):
            entered[i] = True
            goal_step[i] = 0
        if entered[i]:
            count += 1
    return count


@njit(cache=True, error_model="numpy", inline="always")
def begin_cycle(seed: int, step: int, period_steps: int, theta: float, cap: int, px: np.ndarray, py: np.ndarray,
                failed: np.ndarray, fail_step: np.ndarray, d2: np.ndarray) -> tuple[int, float]:
    """Start cycle ``step``: returns (robots failed now, spread of the working robots in m).

    First the random failures due now (``draw_failures``), then the squared distances ``d2`` (m^2)
    between all robots, from which the spread is computed.
    """
    new = draw_failures(seed, step, period_steps, theta, cap, failed, fail_step)
    pairwise_d2(px, py, d2)
    return new, mean_working_distance(d2, failed)


@njit(cache=True, error_model="numpy", inline="always")
def begin_cycle_points(seed: int, step: int, period_steps: int, theta: float, cap: int, px: np.ndarray,
                       py: np.ndarray, failed: np.ndarray, fail_step: np.ndarray, pairs: int,
                       working: np.ndarray) -> tuple[int, float]:
    """``begin_cycle`` without the (n, n) distances: the spread by ``task.spread_of_points`` (exact for pairs = 0)."""
    new = draw_failures(seed, step, period_steps, theta, cap, failed, fail_step)
    return new, spread_of_points(seed, step, px, py, failed, pairs, working)


@njit(cache=True, error_model="numpy", inline="always")
def end_cycle(step: int, before_x: np.ndarray, before_y: np.ndarray, after_x: np.ndarray, after_y: np.ndarray,
              failed: np.ndarray, goal_area: np.ndarray, path: np.ndarray, entered: np.ndarray,
              goal_step: np.ndarray) -> int:
    """End a cycle's motion, ``step`` cycles done; returns how many robots entered B now.

    Working robots' path lengths grow by their displacement; robots now inside B enter at ``step``.
    """
    x0, y0, x1, y1 = goal_area[0], goal_area[1], goal_area[2], goal_area[3]
    new = 0
    for i in range(after_x.shape[0]):
        if not failed[i]:
            path[i] += math.sqrt((after_x[i] - before_x[i]) ** 2 + (after_y[i] - before_y[i]) ** 2)
        if not entered[i] and in_area(after_x[i], after_y[i], x0, y0, x1, y1):
            entered[i] = True
            goal_step[i] = step
            new += 1
    return new


@njit(cache=True, error_model="numpy", inline="always")
def trial_over(step: int, max_steps: int, entered: int, goal_count: int) -> bool:
    """Tell whether the trial is over: ``goal_count`` robots entered B, or ``max_steps`` cycles done."""
    return entered >= goal_count or step >= max_steps


@njit(cache=True, error_model="numpy")
def remaining_distance(px: np.ndarray, py: np.ndarray, goal_area: np.ndarray, entered: np.ndarray,
                       failed: np.ndarray, goal_count: int) -> float:
    """Mean distance (m) to B of the ``goal_count`` robots nearest to ending the trial; 0 once it is over.

    A robot that has entered B counts 0; the rest are the robots still outside B nearest to it
    (straight line to the area's nearest point), working robots before failed ones.
    """
    x0, y0, x1, y1 = goal_area[0], goal_area[1], goal_area[2], goal_area[3]
    n = px.shape[0]
    key = np.empty(n)
    dist = np.empty(n)
    count = 0
    for i in range(n):
        if entered[i]:
            continue
        dx = max(x0 - px[i], 0.0, px[i] - x1)
        dy = max(y0 - py[i], 0.0, py[i] - y1)
        dist[count] = math.sqrt(dx * dx + dy * dy)
        key[count] = dist[count] + (1e9 if failed[i] else 0.0)
        count += 1
    need = min(goal_count - (n - count), count)
    if need <= 0 or goal_count <= 0:
        return 0.0
    nearest = np.argsort(key[:count])[:need]
    total = 0.0
    for k in range(need):
        total += dist[nearest[k]]
    return total / goal_count


@njit(cache=True, error_model="numpy")
def score_trial(step: int, dt: float, spread_sum: float, path: np.ndarray, entered: np.ndarray, goal_count: int,
                weights: np.ndarray, failures: int, result: np.ndarray) -> None:
    """Score a trial that ended after ``step`` cycles of ``dt`` s into its result row.

    The row's columns ``R_*`` are T, D, I, C, completed, failures and steps (the caller fills
    ``R_REMAINING`` and ``R_START_REMAINING``); ``spread_sum`` is the sum of the cycles' spreads (m).
    """
    t = step * dt
    d = mean_success_path(path, entered)
    spread = spread_sum / step if step > 0 else 0.0
    count = 0
    for i in range(entered.shape[0]):
        if entered[i]:
            count += 1
    result[R_T] = t
    result[R_D] = d
    result[R_I] = spread
    result[R_C] = trial_cost(t, d, spread, weights)
    result[R_COMPLETED] = 1.0 if count >= goal_count else 0.0
    result[R_FAILURES] = failures
    result[R_STEPS] = step


def trial_result(row: np.ndarray, fail_step: np.ndarray, goal_step: np.ndarray, path: np.ndarray, dt: float,
                 poses: np.ndarray | None = None) -> TrialResult:
    """Build the TrialResult of a result row and per-robot step indices.

    ``poses`` (steps + 1, n, 3) is the recorded trajectory, if any.
    """
    failed_at = np.where(fail_step >= 0, fail_step * dt, np.nan)
    entered_at = np.where(goal_step >= 0, goal_step * dt, np.nan)
    trajectory = None
    if poses is not None:
        trajectory = Trajectory(time=np.arange(int(row[R_STEPS]) + 1) * dt, poses=poses,
                                failed_at=failed_at, entered_at=entered_at)
    return TrialResult(T=float(row[R_T]), D=float(row[R_D]), I=float(row[R_I]), C=float(row[R_C]),
                       completed=bool(row[R_COMPLETED]), failures=int(row[R_FAILURES]),
                       failed_at=failed_at, entered_at=entered_at, path_length=path.copy(),
                       trajectory=trajectory, remaining=float(row[R_REMAINING]),
                       start_remaining=float(row[R_START_REMAINING]))
