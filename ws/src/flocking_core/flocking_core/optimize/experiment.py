"""A validated experiment: its conditions, racing parameters, design grids and baselines.

An experiment names the conditions (world, failure rate theta, controller), the number of runs,
the racing parameters (eta, gamma, epsilon, iteration cap, evaluation trials, cycles), the design
grids, an experiment seed and, optionally, the Optuna / random-search baselines. Experiments are
read from YAML by ``experiment_file``; times are in simulated seconds.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from typing import Any, Optional, Sequence, Union

BASELINE_METHODS: tuple[str, ...] = ("tpe", "random")


class ExperimentError(ValueError):
    """The experiment file is unreadable or invalid; the message names the file and field."""


@dataclass(frozen=True)
class Condition:
    """One experimental condition: a world, a failure rate theta (per robot per second), a controller.

    ``name`` is unique within the experiment (e.g. ``Obs1F`` or ``Obs1F-boids``); ``base_name`` is
    the name of the condition in the file (without the controller suffix).
    """

    name: str
    world: str
    theta: float
    controller: str = "ld"
    base_name: str = ""


@dataclass(frozen=True)
class BaselineConfig:
    """Optuna TPE / random search over the same grids.

    budget: trials per run (an int), or "match" = the trials the racing run of the same
    (condition, run) used. Each suggestion is scored by the mean cost of ``trials_per_suggestion``
    trials; ``batch`` suggestions are asked at once; the incumbent is evaluated with ``eval_trials``
    trials at ``checkpoints`` evenly spaced budgets ("match": at the racing run's cycle ends).
    ``controllers``: the controllers whose conditions get baselines (empty = all of them).
    """

    methods: tuple[str, ...]
    budget: Union[int, str]
    trials_per_suggestion: int = 5
    batch: int = 8
    checkpoints: int = 10
    controllers: tuple[str, ...] = ()

    def applies_to(self, condition: Condition) -> bool:
        """Tell whether ``condition`` gets baseline runs."""
        return not self.controllers or condition.controller in self.controllers

    def resolved(self) -> dict[str, Any]:
        """Return the baseline settings as plain JSON-ready data."""
        return {
            "methods": list(self.methods),
            "budget": self.budget,
            "trials_per_suggestion": self.trials_per_suggestion,
            "batch": self.batch,
            "checkpoints": self.checkpoints,
            **({"controllers": list(self.controllers)} if self.controllers else {}),
        }


@dataclass(frozen=True)
class Experiment:
    """A validated experiment; times in simulated seconds."""

    name: str
    description: str
    seed: int
    runs: int
    timeout: float
    cycles: int
    eta: float
    gamma: float
    epsilon: int
    max_iterations: int
    eval_trials: int
    conditions: tuple[Condition, ...]
    grids: dict[str, tuple[float, ...]]
    baselines: Optional[BaselineConfig] = None
    quantile: str = "fast"  # studentized range quantile: "fast" quadrature or "scipy" (tukey.py)
    chunk_size: int = 2048  # most trials per engine call (does not change results)
    lookahead: int = 1  # race iterations per block after epsilon; 0 = auto (does not change results)
    eta_rule: str = "literal"  # reading of eq. 9 (race.ETA_RULES); "literal" = the paper's method
    escape: str = "none"  # trapped-cycle escape (escape.py): "none" = the paper's method, or "restart"
    escape_candidates: int = 8  # fresh random sets tried by an escape (besides the current set)
    escape_trials: int = 10  # trials per candidate set of an escape (counted in the run's budget)
    timeout_cost: str = "paper"  # cost of a timed-out trial (task.TIMEOUT_COSTS): "paper" = eq. 1 alone
    source: str = "<dict>"
    yaml_text: str = ""

    def condition(self, name: str) -> Condition:
        """Return the condition called ``name`` (ExperimentError if none)."""
        for c in self.conditions:
            if c.name == name:
                return c
        known = ", ".join(c.name for c in self.conditions)
        raise ExperimentError(f"experiment '{self.name}' has no condition '{name}' (has: {known})")

    def resolved(self) -> dict[str, Any]:
        """Return everything that determines results, as plain JSON-ready data."""
        return {
            "name": self.name,
            "seed": self.seed,
            "runs": self.runs,
            "timeout": self.timeout,
            "cycles": self.cycles,
            "eta": self.eta,
            "gamma": self.gamma,
            "epsilon": self.epsilon,
            "max_iterations": self.max_iterations,
            "eval_trials": self.eval_trials,
            "quantile": self.quantile,
            "conditions": [
                {"name": c.name, "world": c.world, "theta": c.theta, "controller": c.controller,
                 "base_name": c.base_name}
                for c in self.conditions
            ],
            "grids": {k: list(v) for k, v in self.grids.items()},
            "baselines": None if self.baselines is None else self.baselines.resolved(),
            **self._variant_fields(),
        }

    def _variant_fields(self) -> dict[str, Any]:
        """Return the non-default method variants (absent for the paper's method: its hash stays)."""
        out: dict[str, Any] = {}
        if self.eta_rule != "literal":
            out["eta_rule"] = self.eta_rule
        if self.escape != "none":
            out.update(escape=self.escape, escape_candidates=self.escape_candidates,
                       escape_trials=self.escape_trials)
        if self.timeout_cost != "paper":
            out["timeout_cost"] = self.timeout_cost
        return out

    def config_hash(self) -> str:
        """Hash ``resolved()``: a results store refuses to mix different experiments."""
        blob = json.dumps(self.resolved(), sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:16]


def select(exp: Experiment, conditions: Optional[Sequence[str]] = None,
           runs: Optional[int] = None) -> tuple[list[Condition], int]:
    """Return the conditions and number of runs a command selects (all by default).

    Errors name the command-line option (``--runs``).
    """
    conds = list(exp.conditions)
    if conditions:
        conds = [exp.condition(n) for n in conditions]
    n_runs = exp.runs
    if runs is not None:
        if runs < 1 or runs > exp.runs:
            raise ExperimentError(f"--runs must lie in [1, {exp.runs}] for experiment '{exp.name}', got {runs}")
        n_runs = runs
    return conds, n_runs
