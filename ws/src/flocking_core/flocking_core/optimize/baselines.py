"""Baselines for the racing optimiser: Optuna TPE and random search over the same design grids.

Choice (documented in the report): each suggestion (a full 8-parameter set on the grids) is scored
by the mean cost of ``trials_per_suggestion`` trials, since single trials are too noisy for a
model-based sampler to learn from. Both methods start from the racing run's random initial set
(same run number, same set) and spend the same trial budget: either a fixed number or ("match")
exactly the trials the racing run of the same (condition, run) used. The incumbent (lowest mean
cost seen) is evaluated with the experiment's ``eval_trials`` trials at checkpoints; for "match"
the checkpoints are the trial counts at the racing run's cycle ends, so the curves line up.
Evaluation trials are not counted in any method's budget. TPE parameters are design-point indices
(``suggest_int``), so any grid works; ``batch`` suggestions are asked at once (constant liar).
"""

from __future__ import annotations

import math
from typing import Any, Dict, Generator, List, Optional, Sequence, Tuple

import numpy as np

from .experiment import Condition, Experiment
from .keys import ResultRow, TrialKey, derive_seed
from .optimizer import Block, OptimisationRun, initial_indices

__all__ = ["BaselineRun", "checkpoints_for"]


def checkpoints_for(budget: int, n: int) -> List[int]:
    """``n`` evenly spaced trial counts in (0, budget], the last one = budget."""
    return sorted({max(1, int(round(budget * (c + 1) / n))) for c in range(n)})


class BaselineRun(OptimisationRun):
    """Optuna TPE (``method="tpe"``) or random search (``method="random"``) as an ask/tell run.

    budget: optimisation trials to spend; checkpoints: trial counts at which the incumbent is
    evaluated (evaluation 0, at 0 trials, is the initial set).
    """

    def __init__(
        self,
        exp: Experiment,
        condition: Condition,
        run: int,
        method: str,
        budget: int,
        checkpoints: Optional[Sequence[int]] = None,
    ) -> None:
        if method not in ("tpe", "random"):
            raise ValueError(f"unknown baseline method {method!r}")
        if exp.baselines is None:
            raise ValueError("the experiment has no baselines section")
        self.method = method
        super().__init__(exp, condition, run)
        cfg = exp.baselines
        self.per_suggestion = cfg.trials_per_suggestion
        self.batch = cfg.batch
        self.budget = int(budget)
        self.n_suggestions = max(1, self.budget // self.per_suggestion)
        cps = list(checkpoints) if checkpoints is not None else checkpoints_for(self.budget, cfg.checkpoints)
        self.checkpoints = sorted({int(c) for c in cps if c > 0})
        self.initial_index = initial_indices(exp.seed, run, self.grids)
        self.suggestions: List[dict] = []  # {"indices", "mean_C"} per told suggestion
        self.best_index: Optional[Dict[str, int]] = None
        self.best_cost_seen = math.inf
        self.trace: List[List[float]] = []  # [trials used, best mean cost seen] after each batch

    def _params(self, idx: Dict[str, int]):
        from flocking_core.ld.params import LDParams

        return LDParams.from_mapping({k: self.grids[k][i] for k, i in idx.items()})

    def _mainline(self) -> Generator[Block, Dict[TrialKey, ResultRow], None]:
        import optuna

        self._open_eval(0, self._params(self.initial_index), {"trials": 0, "target": 0})
        study = None
        rng = np.random.default_rng(derive_seed(self.exp.seed, self.method, self.condition.name, self.run))
        if self.method == "tpe":
            optuna.logging.set_verbosity(optuna.logging.WARNING)
            sampler = optuna.samplers.TPESampler(
                seed=derive_seed(self.exp.seed, "tpe-sampler", self.condition.name, self.run) % (2**32),
                constant_liar=True,
            )
            study = optuna.create_study(direction="minimize", sampler=sampler)
            study.enqueue_trial({k: int(v) for k, v in self.initial_index.items()})
        s, cp = 0, 0
        while s < self.n_suggestions:
            q = min(self.batch, self.n_suggestions - s)
            asked: List[Tuple[Any, Dict[str, int]]] = []  # (Optuna trial or None, design-point indices)
            for u in range(q):
                if study is not None:
                    trial = study.ask()
                    idx = {k: int(trial.suggest_int(k, 0, len(self.grids[k]) - 1)) for k in self.param_names}
                else:
                    trial = None
                    if s + u == 0:
                        idx = dict(self.initial_index)
                    else:
                        idx = {k: int(rng.integers(len(self.grids[k]))) for k in self.param_names}
                asked.append((trial, idx))
            block: Block = {}
            for u, (_, idx) in enumerate(asked):
                params = self._params(idx)
                for t in range(self.per_suggestion):
                    req = self._request(0, "suggest", s + u, t, params)
                    block[req.key] = req
            results = yield block
            for u, (trial, idx) in enumerate(asked):
                costs = [results[k][3] for k in block if k.point == s + u]
                mean_c = float(np.mean(costs))
                if study is not None:
                    study.tell(trial, mean_c)
                self.suggestions.append({"indices": idx, "mean_C": mean_c})
                if mean_c < self.best_cost_seen:
                    self.best_cost_seen, self.best_index = mean_c, dict(idx)
            s += q
            used = s * self.per_suggestion
            self.trials_used = used
            self.trace.append([used, self.best_cost_seen])
            while cp < len(self.checkpoints) and (used >= self.checkpoints[cp] or s >= self.n_suggestions):
                assert self.best_index is not None
                self._open_eval(cp + 1, self._params(self.best_index), {"trials": used, "target": self.checkpoints[cp]})
                cp += 1

    def summary(self) -> dict:
        """Budget, evaluations at checkpoints, noisy best-so-far trace, final incumbent."""
        return {
            **self._summary_head(),
            "budget": self.budget,
            "trials_per_suggestion": self.per_suggestion,
            "trials_used": self.trials_used,
            "eval_trials_used": self.eval_trials_used,
            "initial_indices": dict(self.initial_index),
            "checkpoints": list(self.checkpoints),
            "evals": [self.evals[c] for c in sorted(self.evals)],
            "trace": list(self.trace),
            "best_indices": self.best_index,
            "best_params": None if self.best_index is None else self._params(self.best_index).as_dict(),
            "n_suggestions": len(self.suggestions),
        }

    def progress_fraction(self) -> float:
        """Share of the budget spent, in [0, 1]."""
        return min(1.0, self.trials_used / max(1, self.n_suggestions * self.per_suggestion))
