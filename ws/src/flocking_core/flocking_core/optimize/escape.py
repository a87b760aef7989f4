"""A racing run that cannot be trapped: the paper's method plus an escape from uninformative cycles.

The paper's 1-D races can only leave a parameter set by a move of one parameter. On a plateau where
every one-parameter neighbour times out (every trial of every race of a cycle scored the timeout),
the races compare nothing but the noise of timed-out trials and the run stays there (issue 14:
Obs2F run 0 of the paper experiment). ``EscapingRun`` detects such a *trapped cycle* and escapes it
by a restart that keeps the budget honest: the current set and ``escape_candidates`` fresh random
sets (seeded by experiment seed, run and cycle) are scored with ``escape_trials`` trials each, the
lowest mean cost is kept (the current set on ties), and the run goes on from it. The escape's trials
count in the run's ``trials_used`` and in its cycle's race trials; the run keeps its number of cycles.

Until its first escape an ``EscapingRun`` asks exactly the trials (same keys, same seeds) of the
paper's method, so runs that are never trapped are identical to it, and trapped runs are paired
with the paper's method on the same seeds up to the trap. After an escape its keys are tagged
(``_request``), so they never name one of the paper method's trials.
"""

from __future__ import annotations

from typing import Any, Dict, Generator, List, Mapping, Sequence

import numpy as np

from .experiment import Condition, Experiment
from .keys import ResultRow, TrialKey, TrialRequest, derive_seed
from .optimizer import Block, RacingRun

__all__ = ["EscapingRun", "racing_run", "cycle_trapped", "fresh_indices", "TRAP_COMPLETION"]

# A cycle is trapped when no race of it completed more than this fraction of its trials.
TRAP_COMPLETION = 0.0


def cycle_trapped(races: Sequence[dict], completion: float = TRAP_COMPLETION) -> bool:
    """Tell whether a cycle's races were all uninformative (completed fraction <= ``completion``)."""
    return bool(races) and all(r.get("completed", 1.0) <= completion for r in races)


def fresh_indices(experiment_seed: int, run: int, cycle: int, k: int,
                  grids: Mapping[str, Sequence[float]]) -> Dict[str, int]:
    """Return the k-th fresh random design-point index per parameter of an escape at ``cycle``."""
    rng = np.random.default_rng(derive_seed(experiment_seed, "escape", run, cycle, k))
    return {name: int(rng.integers(len(grid))) for name, grid in grids.items()}


def racing_run(exp: Experiment, condition: Condition, run: int, lookahead: int = 1) -> RacingRun:
    """Return the racing run the experiment asks for: the paper's method, or ``EscapingRun``."""
    if exp.escape == "restart":
        return EscapingRun(exp, condition, run, lookahead)
    return RacingRun(exp, condition, run, lookahead)


class EscapingRun(RacingRun):
    """The paper's racing run, restarted from the best of a few random sets after a trapped cycle."""

    def __init__(self, exp: Experiment, condition: Condition, run: int, lookahead: int = 1) -> None:
        super().__init__(exp, condition, run, lookahead)
        self.escapes: List[dict] = []

    def _request(self, cycle: int, phase: str, point: int, iteration: int, params: Any,
                 value: float = float("nan")) -> TrialRequest:
        """Return the paper method's request, its key tagged after an escape (``V+e1``; eval point -2).

        After an escape the run simulates other parameter sets than the paper's method under the same
        (cycle, phase, point, iteration): the tag keeps their keys (and seeds) apart, so a store that
        also holds the paper method's trials never replays one of those for them.
        """
        n = len(self.escapes)
        if n and phase == "eval":
            point = -1 - n
        elif n:
            phase = f"{phase}+e{n}"
        return super()._request(cycle, phase, point, iteration, params, value)

    def _after_cycle(self, cycle: int) -> Generator[Block, Dict[TrialKey, ResultRow], int]:
        """Escape a trapped cycle; return the escape's trials (0 when the cycle was not trapped)."""
        from flocking_core.ld.params import LDParams

        if not cycle_trapped([r for r in self.races if r["cycle"] == cycle]):
            return 0
        ordered = {name: self.grids[name] for name in self.param_names}
        candidates = [dict(self.indices)]
        candidates += [fresh_indices(self.exp.seed, self.run, cycle, k, ordered)
                       for k in range(1, self.exp.escape_candidates + 1)]
        block: Block = {}
        owner: Dict[TrialKey, int] = {}
        for k, ind in enumerate(candidates):
            params = LDParams.from_mapping({n: self.grids[n][i] for n, i in ind.items()})
            for t in range(self.exp.escape_trials):
                req = self._request(cycle, "escape", k, t, params)
                block[req.key], owner[req.key] = req, k
        results = yield block
        costs = [[results[key][3] for key in block if owner[key] == k] for k in range(len(candidates))]
        means = [float(np.mean(c)) for c in costs]
        best = int(np.argmin(means))  # first (the current set) on ties
        self.indices = dict(candidates[best])
        self.params = LDParams.from_mapping({n: self.grids[n][i] for n, i in self.indices.items()})
        self.trials_used += len(block)
        self.escapes.append({"cycle": cycle, "chosen": best, "means": means, "trials": len(block),
                             "indices": dict(self.indices)})
        return len(block)

    def summary(self) -> dict:
        """Return the racing run's summary plus its escapes."""
        out: Dict[str, Any] = super().summary()
        out["escapes"] = list(self.escapes)
        return out
