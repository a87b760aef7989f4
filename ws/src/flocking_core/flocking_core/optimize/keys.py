"""Trial keys, deterministic trial seeds and the trial requests optimisers hand to the runner.

A trial is named by its key (condition, run, method, cycle, phase, design point, iteration); its
seed is a hash of the experiment seed and the key, so a trial's result depends on nothing but its
key and the experiment: not on batching, worker count, ordering or interruptions.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Any, Tuple

__all__ = ["TrialKey", "TrialRequest", "ResultRow", "EngineRow", "trial_seed", "derive_seed", "result_row",
           "engine_row", "charged_row"]


@dataclass(frozen=True, order=True)
class TrialKey:
    """Unique name of one trial within an experiment.

    method: "race", "tpe" or "random". cycle: optimisation cycle (0 = initial set) or baseline
    checkpoint. phase: the raced parameter name, "eval" (an evaluation trial) or "suggest" (a
    baseline suggestion). point: design point index (race), suggestion number (baseline) or -1
    (eval). iteration: race iteration j >= 1, or the trial's index within an eval / suggestion.
    """

    condition: str
    run: int
    method: str
    cycle: int
    phase: str
    point: int
    iteration: int

    def as_str(self) -> str:
        """Canonical text form, e.g. ``Obs1F|3|race|2|K1|4|12`` (the store's primary key)."""
        return f"{self.condition}|{self.run}|{self.method}|{self.cycle}|{self.phase}|{self.point}|{self.iteration}"


def derive_seed(*parts: Any) -> int:
    """Return a 63-bit non-negative seed from a hash (BLAKE2b) of the parts' text forms."""
    text = "|".join(str(p) for p in parts).encode()
    return int.from_bytes(hashlib.blake2b(text, digest_size=8).digest(), "little") & (2**63 - 1)


def trial_seed(experiment_seed: int, key: TrialKey) -> int:
    """Return the seed of trial ``key`` in an experiment with seed ``experiment_seed``."""
    return derive_seed(experiment_seed, "trial", key.as_str())


@dataclass(frozen=True)
class TrialRequest:
    """One trial an optimiser asks for.

    params: an ``LDParams``; value: the raced parameter's value (NaN for evaluations); theta per
    robot per second; timeout in simulated seconds.
    """

    key: TrialKey
    seed: int
    world: str
    theta: float
    timeout: float
    controller: str
    params: Any
    value: float = float("nan")

    def to_spec(self) -> Any:
        """Return the engine's ``TrialSpec`` for this request."""
        from flocking_core.trial.spec import TrialSpec

        return TrialSpec(
            params=self.params,
            theta=self.theta,
            seed=self.seed,
            timeout=self.timeout,
            record=False,
            controller=self.controller,
        )


# (T [s], D [m], I [m], C [-], completed, failures): what the store keeps of a TrialResult.
ResultRow = Tuple[float, float, float, float, bool, int]


def result_row(result: Any) -> ResultRow:
    """Return the stored fields of a TrialResult-like object (attributes T, D, I, C, completed, failures)."""
    return (
        float(result.T),
        float(result.D),
        float(result.I),
        float(result.C),
        bool(result.completed),
        int(result.failures),
    )


# A ResultRow and the remaining share R / R0 of the way to B (NaN when the evaluator did not report it):
# what an evaluation returns before the experiment's timeout-cost rule (``charged_row``).
EngineRow = Tuple[float, float, float, float, bool, int, float]


def engine_row(result: Any) -> EngineRow:
    """Return ``result_row(result)`` and the remaining share (``remaining / start_remaining``; 0 at R0 = 0)."""
    remaining = float(getattr(result, "remaining", float("nan")))
    start = float(getattr(result, "start_remaining", float("nan")))
    share = remaining / start if start > 0.0 else (0.0 if start == 0.0 else float("nan"))
    return (*result_row(result), share)


def charged_row(row: EngineRow, rule: str, timeout: float) -> ResultRow:
    """Return the stored row of an evaluation: C plus ``task.timeout_charge`` of ``rule`` (s of ``timeout``)."""
    from flocking_core.trial.task import timeout_charge

    t, d, i, c, completed, failures, share = row
    return (t, d, i, c + timeout_charge(rule, completed, share, timeout), completed, failures)
