"""A cheap deterministic stand-in for the batch engine, for the optimiser tests only.

``evaluate(world_name, specs)`` returns, per spec, a noisy quadratic cost in the parameters
(normalised by their bounds) whose noise is drawn from the spec's seed: the same spec always gives
the same result, whatever the batch. Importable by worker processes, Ray workers and the CLI's
``--evaluator test_optimize_synthetic:evaluate`` (with this folder on PYTHONPATH).
"""
from __future__ import annotations

import os
from typing import List, NamedTuple

import numpy as np

OPTIMUM = {"V": 0.2, "N": 4.0, "C": 0.7, "M": 2.0, "K0": 0.08, "K1": 1.0, "K2": 0.5, "P": 1.5}
WEIGHTS = {"V": 3.0, "N": 2.0, "C": 1.0, "M": 1.0, "K0": 2.0, "K1": 1.0, "K2": 0.5, "P": 2.0}
WORLD_OFFSET = {"obs1": 0.0, "obs2": 0.5, "real": 0.2}


class SyntheticResult(NamedTuple):
    T: float
    D: float
    I: float  # noqa: E741 (the paper's name)
    C: float
    completed: bool
    failures: int


def cost_of(spec) -> SyntheticResult:
    from flocking_core.ld.params import PARAM_BOUNDS

    rng = np.random.default_rng(int(spec.seed))
    mean = 2.0
    for name, opt in OPTIMUM.items():
        lo, hi = PARAM_BOUNDS[name]
        mean += WEIGHTS[name] * ((getattr(spec.params, name) - opt) / (hi - lo)) ** 2
    noise = 0.25 * rng.standard_normal()
    failures = int(rng.binomial(5, min(1.0, spec.theta * 30)))
    c = mean + noise + 0.1 * failures + {"ld": 0.0, "centring": 0.3, "boids": 0.2}[spec.controller]
    t = 60.0 * c
    return SyntheticResult(T=t, D=5.0 * c, I=1.0, C=c, completed=t < spec.timeout, failures=failures)


def evaluate(world_name: str, specs) -> List[SyntheticResult]:
    off = WORLD_OFFSET.get(os.path.basename(world_name).split(".")[0], 0.0)
    return [r._replace(C=r.C + off) for r in map(cost_of, specs)]


def test_synthetic_is_deterministic_and_batch_independent():
    from flocking_core.ld.params import LDParams
    from flocking_core.trial.spec import TrialSpec

    specs = [TrialSpec(params=LDParams.default(), seed=s) for s in range(10)]
    whole = evaluate("obs1", specs)
    parts = evaluate("obs1", specs[:3]) + evaluate("obs1", specs[3:])
    assert whole == parts
    assert len({r.C for r in whole}) == 10


def slow_evaluate(world_name: str, specs) -> List[SyntheticResult]:
    """``evaluate``, taking 2 ms a trial: a run lasts long enough to kill a Ray host in the middle of it."""
    import time

    time.sleep(0.002 * len(specs))
    return evaluate(world_name, specs)


def crash_once(marker: str, world_name: str, specs) -> List[SyntheticResult]:
    """``evaluate``, but the first call (no file ``marker`` yet) kills its own process, like a lost worker."""
    if not os.path.exists(marker):
        open(marker, "w").close()
        os._exit(1)
    return evaluate(world_name, specs)
