"""The task rules of one trial applied cycle by cycle: what the trial manager node keeps.

``TrialBook`` holds one trial's per-robot arrays and calls the same ``flocking_core.trial.loop``
rules as the batch engine's kernel, so a stepped trial scores exactly as a batch one.
"""
from __future__ import annotations

import numpy as np

from flocking_core.trial.loop import (
    R_REMAINING,
    R_START_REMAINING,
    RESULT_SIZE,
    begin_cycle,
    end_cycle,
    mark_start,
    remaining_distance,
    score_trial,
    trial_over,
    trial_result,
)
from flocking_core.trial.spec import TrialResult, TrialSpec
from flocking_core.trial.task import TaskConfig, timeout_steps
from flocking_core.world.layout import World


def _column(poses: np.ndarray, k: int) -> np.ndarray:
    """Column ``k`` of poses (n, >= 2) as a contiguous float64 array."""
    return np.ascontiguousarray(np.asarray(poses, dtype=np.float64)[:, k])


class TrialBook:
    """The task rules of one trial applied cycle by cycle (what the trial manager node keeps).

    Call ``begin_cycle`` with the poses (n, >= 2: world-frame x, y in m) at the start of cycle
    ``step`` (before sensing) and ``end_cycle`` with the poses before and after the cycle's motion.
    ``spec`` may be replaced while the trial runs (its theta applies from the next cycle).
    """

    def __init__(self, world: World, spec: TrialSpec, dt: float, task: TaskConfig | None = None) -> None:
        self.world = world
        self.spec = spec
        self.dt = dt
        self.task = task or TaskConfig()
        self.n = world.robots
        self.period_steps = self.task.period_steps(dt)
        self.max_steps = timeout_steps(spec.timeout, dt)
        self.cap = self.task.failure_cap(self.n)
        self.goal_count = self.task.goal_count(self.n)
        self.failed = np.zeros(self.n, dtype=np.bool_)
        self.entered = np.zeros(self.n, dtype=np.bool_)
        self.fail_step = np.full(self.n, -1, dtype=np.int64)
        self.goal_step = np.full(self.n, -1, dtype=np.int64)
        self.path = np.zeros(self.n)
        self.spread_sum = 0.0
        self.step = 0
        self._goal_area = world.area_array("goal")
        self._d2 = np.empty((self.n, self.n))
        self._start_remaining = float("nan")
        self._last: tuple[np.ndarray, np.ndarray] | None = None  # x, y (m) after the latest cycle

    def mark_start(self, poses: np.ndarray) -> None:
        """Robots that start inside B count as entered at step 0."""
        x, y = _column(poses, 0), _column(poses, 1)
        mark_start(x, y, self._goal_area, self.entered, self.goal_step)
        self._start_remaining = remaining_distance(x, y, self._goal_area, self.entered, self.failed, self.goal_count)
        self._last = (x, y)

    def fail(self, robot: int) -> bool:
        """Fail one robot now (on request); False if it had already failed."""
        if not 0 <= robot < self.n:
            raise IndexError(f"robot {robot} does not exist (robots 0..{self.n - 1})")
        if self.failed[robot]:
            return False
        self.failed[robot] = True
        self.fail_step[robot] = self.step
        return True

    def begin_cycle(self, poses: np.ndarray) -> list[int]:
        """Random failures due at this cycle (returned), then the spread of the working robots."""
        before = self.failed.copy()
        _, spread = begin_cycle(int(self.spec.seed), self.step, self.period_steps, float(self.spec.theta), self.cap,
                                _column(poses, 0), _column(poses, 1), self.failed, self.fail_step, self._d2)
        self.spread_sum += spread
        return [int(i) for i in np.flatnonzero(self.failed & ~before)]

    def end_cycle(self, before: np.ndarray, after: np.ndarray) -> bool:
        """Path lengths and entries into B after the cycle's motion; True when the trial is over."""
        self.step += 1
        self._last = (_column(after, 0), _column(after, 1))
        end_cycle(self.step, _column(before, 0), _column(before, 1), self._last[0], self._last[1],
                  self.failed, self._goal_area, self.path, self.entered, self.goal_step)
        return self.done

    @property
    def done(self) -> bool:
        """Whether the trial is over (enough robots in B, or the timeout)."""
        return bool(trial_over(self.step, self.max_steps, int(self.entered.sum()), self.goal_count))

    def result(self) -> TrialResult:
        """Score the trial after the cycles so far."""
        row = np.zeros(RESULT_SIZE)
        score_trial(self.step, self.dt, self.spread_sum, self.path, self.entered, self.goal_count,
                    self.task.weights.as_array(), int(self.failed.sum()), row)
        if self._last is not None:
            row[R_REMAINING] = remaining_distance(self._last[0], self._last[1], self._goal_area, self.entered,
                                                  self.failed, self.goal_count)
        row[R_START_REMAINING] = self._start_remaining
        return trial_result(row, self.fail_step, self.goal_step, self.path, self.dt)


def warm_book(world: World, poses: np.ndarray, dt: float) -> None:
    """Run one cycle of a scratch book from ``poses`` (n, 3) and score it: numba compiles or loads the rules now.

    A node keeping books (the trial manager) calls it before it reports ready (see ``flocking_core.world.warm``).
    """
    book = TrialBook(world, TrialSpec(seed=0, theta=0.5, timeout=1.0), dt)
    book.mark_start(poses)
    book.begin_cycle(poses)
    book.end_cycle(poses, poses)
    book.result()
