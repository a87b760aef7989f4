"""One 1-D optimisation over design points: the paper's race (section III-B, steps 1-4).

Active set B = all design points. Iteration j runs one trial at every active point and stores its
performance y = -C. Once j > epsilon the Tukey HSD critical difference D (significance gamma) is
computed over the active points, P_max = the best mean, and every other active point x_i with
``(1 - eta) * P_max - mean_i > D`` is removed. The race stops when one point remains, or at the
iteration cap (ties), where it picks the best mean and records ``cap_hit``.

The formula is applied literally. With y = -C < 0, ``(1 - eta) * P_max = P_max + eta * |P_max|``
lies *above* P_max, so the rule removes x_i when ``P_max - mean_i > D - eta * |P_max|``: once
``D < eta * |P_max|`` every other point goes, the best one included-by-margin, and the race stops
(SPEC section 4: intended).

``eta_rule`` selects a reading of the rule (the paper's method, and the default, is ``literal``):

- ``literal``: eq. 9 as written, above.
- ``tukey``: Tukey HSD only, no margin: remove x_i when ``P_max - mean_i > D``.
- ``intent``: the paper's stated intent ("if all remaining design points are determined to be less
  than eta worse than the maximum, the optimization stops"): remove x_i when ``P_max - mean_i > D``,
  and stop (best mean) once every remaining gap satisfies ``P_max - mean_i + D <= eta * |P_max|``.

Ask/tell: ``ask()`` returns the (design point index, iteration) pairs still needed before the next
decision; no decision is taken before iteration epsilon + 1, so the first ask returns iterations
1..epsilon+1 for every point at once (larger batches, same result). ``tell`` takes performances.
(This generalises the brief's ``ask() -> list[point index]`` of one iteration: the pairs of a block.)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from .tukey import critical_difference

__all__ = ["Race", "RaceOutcome", "removal_mask", "ETA_RULES"]

ETA_RULES = ("literal", "tukey", "intent")

PointIter = Tuple[int, int]  # (design point index, iteration j >= 1)


def removal_mask(means: np.ndarray, d: float, eta: float, rule: str = "literal") -> Tuple[np.ndarray, int]:
    """Points removed by eq. 9, and the index m of P_max (the best mean, first on ties).

    ``means`` are the active points' mean performances (y = -C). Returns (mask, m): mask[i] is
    True where ``(1 - eta) * P_max - means[i] > d`` (rule ``literal``) or ``P_max - means[i] > d``
    (``tukey``, ``intent``) and i != m. Under ``intent`` every other point is removed as well once
    all of them lie demonstrably within the margin (``P_max - means[i] + d <= eta * |P_max|``).
    """
    means = np.asarray(means, dtype=np.float64)
    m = int(np.argmax(means))
    p_max = means[m]
    if rule == "literal":
        mask = (1.0 - eta) * p_max - means > d
    elif rule in ("tukey", "intent"):
        mask = p_max - means > d
        if rule == "intent" and np.all(p_max - means[~mask] + d <= eta * abs(p_max)):
            mask = np.ones_like(mask)
    else:
        raise ValueError(f"unknown eta rule {rule!r} (known: {', '.join(ETA_RULES)})")
    mask[m] = False
    return mask, m


@dataclass
class RaceOutcome:
    """Result of a finished race: chosen design point, cost of the race in trials, tie flag."""

    chosen_index: int
    chosen_value: float
    iterations: int
    trials: int
    cap_hit: bool
    told: int = 0  # trials evaluated for the race, speculative ones included (>= trials)
    eliminated_at: Dict[int, int] = field(default_factory=dict)  # point index -> iteration removed
    final_active: List[int] = field(default_factory=list)
    means: Dict[int, float] = field(default_factory=dict)  # point index -> mean y at the end

    def as_dict(self) -> dict:
        """JSON-ready form."""
        return {
            "chosen_index": self.chosen_index,
            "chosen_value": self.chosen_value,
            "iterations": self.iterations,
            "trials": self.trials,
            "cap_hit": self.cap_hit,
            "told": self.told,
            "eliminated_at": {str(k): v for k, v in self.eliminated_at.items()},
            "final_active": list(self.final_active),
            "means": {str(k): v for k, v in self.means.items()},
        }


class Race:
    """Racing 1-D optimisation over ``values`` (design points) as an ask/tell object.

    eta: margin (fraction of |P_max|) inside which further optimisation is not worth it, in (0, 1).
    gamma: significance of the Tukey HSD critical difference, in (0, 1).
    epsilon: iterations before the first elimination test (tests run once j > epsilon), >= 2.
    max_iterations: the iteration cap for ties (>= epsilon + 1).
    quantile: how the studentized range quantile is computed ("fast" or "scipy", see tukey).
    eta_rule: the reading of eq. 9 (``ETA_RULES``; "literal" is the paper's method).
    lookahead: iterations asked per block after the first test (1 = the paper's one at a time; the
    first block, iterations 1..epsilon + 1, never speculates).
    Asking L > 1 speculatively gives bigger batches when few races run; the decisions, and so
    the outcome, do not change (results are consumed in iteration order); the trials of points
    removed inside a block are wasted (``told - trials``).
    """

    def __init__(
        self,
        values: Sequence[float],
        eta: float,
        gamma: float,
        epsilon: int,
        max_iterations: int,
        lookahead: int = 1,
        quantile: str = "fast",
        eta_rule: str = "literal",
    ) -> None:
        if len(values) < 1:
            raise ValueError("a race needs at least one design point")
        if not 0.0 < eta < 1.0:
            raise ValueError(f"eta must lie in (0, 1), got {eta}")
        if not 0.0 < gamma < 1.0:
            raise ValueError(f"gamma must lie in (0, 1), got {gamma}")
        if epsilon < 2:
            raise ValueError(f"epsilon must be >= 2, got {epsilon}")
        if max_iterations < epsilon + 1:
            raise ValueError(f"max_iterations ({max_iterations}) must be >= epsilon + 1 ({epsilon + 1})")
        self.values = tuple(float(v) for v in values)
        self.eta, self.gamma, self.epsilon = float(eta), float(gamma), int(epsilon)
        self.max_iterations = int(max_iterations)
        if lookahead < 1:
            raise ValueError(f"lookahead must be >= 1, got {lookahead}")
        self.lookahead = int(lookahead)
        self.quantile = quantile
        if eta_rule not in ETA_RULES:
            raise ValueError(f"unknown eta rule {eta_rule!r} (known: {', '.join(ETA_RULES)})")
        self.eta_rule = eta_rule
        self.told = 0  # results received, speculative ones included
        self.active: List[int] = list(range(len(self.values)))
        self.samples: Dict[int, List[float]] = {i: [] for i in self.active}
        self.iteration = 0  # iterations completed
        self.trials = 0
        self.eliminated_at: Dict[int, int] = {}
        self.outcome: Optional[RaceOutcome] = None
        self._pending: Dict[PointIter, Optional[float]] = {}
        if len(self.active) == 1:  # nothing to race
            self._finish(cap_hit=False)

    @property
    def done(self) -> bool:
        """True once the race has chosen a point."""
        return self.outcome is not None

    def _next_decision_iteration(self) -> int:
        """Return the last iteration of the next block.

        That is the next elimination test (or the cap), plus ``lookahead - 1`` speculative iterations
        once a test has been passed without ending the race: the first block (iterations 1..epsilon + 1)
        speculates nothing: most races end at their first test (Obs1NF races at a median of 11 iterations
        in ``docs/paper_report``), where speculation would waste ``lookahead - 1`` iterations of every point.
        """
        if self.iteration <= self.epsilon:
            return min(self.epsilon + 1, self.max_iterations)
        return min(self.iteration + self.lookahead, self.max_iterations)

    def ask(self) -> List[PointIter]:
        """(point, iteration) pairs whose performances are needed before the next decision."""
        if self.done:
            return []
        if not self._pending:
            upto = self._next_decision_iteration()
            for j in range(self.iteration + 1, upto + 1):
                for i in self.active:
                    self._pending[(i, j)] = None
        return [pi for pi, y in self._pending.items() if y is None]

    def tell(self, results: Mapping[PointIter, float]) -> None:
        """Record performances y = -C for asked (point, iteration) pairs; decides when complete."""
        for pi, y in results.items():
            if pi not in self._pending:
                raise KeyError(f"race was not waiting for point/iteration {pi}")
            y = float(y)
            if not np.isfinite(y):
                raise ValueError(f"performance for {pi} is not finite: {y}")
            self._pending[pi] = y
        if self._pending and all(y is not None for y in self._pending.values()):
            self._advance()

    def _advance(self) -> None:
        """Consume the pending results (all are in) iteration by iteration, testing after each.

        Results of points removed earlier in the block (lookahead) are discarded.
        """
        last = max(j for (_, j) in self._pending)
        self.told += len(self._pending)
        for j in range(self.iteration + 1, last + 1):
            if self.done:
                break
            for i in self.active:
                self.samples[i].append(self._pending[(i, j)])  # type: ignore[arg-type]
            self.trials += len(self.active)
            self.iteration = j
            if j > self.epsilon:
                mat = np.array([self.samples[i] for i in self.active])
                d = critical_difference(mat, self.gamma, self.quantile)
                mask, _ = removal_mask(mat.mean(axis=1), d, self.eta, self.eta_rule)
                for i, gone in zip(list(self.active), mask):
                    if gone:
                        self.eliminated_at[i] = j
                self.active = [i for i, gone in zip(self.active, mask) if not gone]
            if len(self.active) == 1:
                self._finish(cap_hit=False)
            elif j >= self.max_iterations:
                self._finish(cap_hit=True)
        self._pending = {}

    def means(self) -> Dict[int, float]:
        """Mean performance per design point that has samples."""
        return {i: float(np.mean(s)) for i, s in self.samples.items() if s}

    def _finish(self, cap_hit: bool) -> None:
        means = self.means()
        if len(self.active) == 1:
            best = self.active[0]
        else:  # cap: best mean among the active points, lowest index on ties
            best = max(self.active, key=lambda i: (means[i], -i))
        self.outcome = RaceOutcome(
            chosen_index=best,
            chosen_value=self.values[best],
            iterations=self.iteration,
            trials=self.trials,
            cap_hit=cap_hit,
            told=self.told,
            eliminated_at=dict(self.eliminated_at),
            final_active=list(self.active),
            means=means,
        )
