"""Bit-identical behaviour across refactors: costs stored before the layered redesign.

``fixtures/reference_costs.json`` holds, as float hex strings, what the code computed before the
redesign (issue 8): T, D, I, C and failures of 300 seeds in each of obs1/obs2 x F/NF on the batch
engine, three stepped trials, every trial and run summary of one optimisation cycle (the smoke
experiment, one run per condition), and four 5-robot trials through the ROS graph (batch and
pybullet backends). Each is recomputed here and must match to the last bit.
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import pytest
import yaml

FIXTURES = Path(__file__).resolve().parent / "fixtures"
REFERENCE = json.loads((FIXTURES / "reference_costs.json").read_text(encoding="utf-8"))
SEEDS = range(1, 301)


@pytest.mark.parametrize("condition", sorted(REFERENCE["engine"]))
def test_batch_engine_costs_unchanged(condition):
    from flocking_core.trial.engine import BatchEngine
    from flocking_core.trial.spec import TrialSpec
    from flocking_core.trial.task import F_DEFAULT_THETA

    world, failures = condition[:4], condition[4:]
    theta = F_DEFAULT_THETA if failures == "F" else 0.0
    results = BatchEngine(world).run([TrialSpec(theta=theta, seed=s) for s in SEEDS])
    got = [[r.T.hex(), r.D.hex(), r.I.hex(), r.C.hex(), r.failures] for r in results]
    assert got == REFERENCE["engine"][condition]


def test_stepped_trials_unchanged():
    from flocking_core.trial.spec import TrialSpec
    from flocking_core.trial.stepper import run_stepped_trial
    from flocking_core.trial.task import F_DEFAULT_THETA

    got = {f"obs2F_{s}": run_stepped_trial(TrialSpec(theta=F_DEFAULT_THETA, seed=s), "obs2").C.hex() for s in (1, 2, 3)}
    assert got == REFERENCE["stepped"]


def test_one_optimisation_cycle_unchanged(tmp_path):
    from flocking_core.optimize.backends import InlineBackend, engine_evaluate
    from flocking_core.optimize.experiment_file import EXPERIMENTS_DIR, experiment_from_dict
    from flocking_core.optimize.runner import run_experiment
    from flocking_core.optimize.store import ResultStore

    data = yaml.safe_load((EXPERIMENTS_DIR / "smoke.yaml").read_text(encoding="utf-8"))
    data["optimizer"]["cycles"] = 1
    data["runs"] = 1
    exp = experiment_from_dict(data, source="smoke1.yaml", yaml_text=repr(data))
    db = str(tmp_path / "one_cycle.sqlite")
    run_experiment(exp, db, InlineBackend(engine_evaluate), None, 1, None)
    with ResultStore(db, readonly=True) as store:
        trials = {r["key"]: [r["seed"], r["C"].hex()] for r in store.trials(exp.name)}
        runs = {f'{r["condition"]}/{r["run"]}/{r["method"]}': {"cycles": r["cycles"], "races": r["races"]}
                for r in store.runs(exp.name)}
    assert trials == REFERENCE["optimize"]["trials"]
    assert _known_fields(json.loads(json.dumps(runs)), REFERENCE["optimize"]["runs"]) == REFERENCE["optimize"]["runs"]


def _known_fields(got, reference):
    """Return ``got`` cut down to the keys ``reference`` has (fields added to a record later are not changes)."""
    if isinstance(reference, dict) and isinstance(got, dict):
        return {key: _known_fields(got[key], value) if key in got else None for key, value in reference.items()}
    if isinstance(reference, list) and isinstance(got, list) and len(got) == len(reference):
        return [_known_fields(g, r) for g, r in zip(got, reference)]
    return got


@pytest.mark.parametrize("backend", ["batch", "pybullet"])
def test_graph_trials_unchanged(backend, ros_env_factory, tmp_path):
    from flock_bringup.graph import Graph, GraphConfig
    from flocking_core.ld.params import LDParams
    from trial_manager.client import TrialClient

    world = str(FIXTURES / "tiny5.yaml")
    params = LDParams.default().replace(V=0.25, N=3)
    with ros_env_factory(57 if backend == "batch" else 58):
        graph = Graph(GraphConfig(world=world, backend=backend, log_dir=os.fspath(tmp_path / "logs"))).start()
        try:
            with TrialClient(timeout=30.0) as client:
                client.wait_ready(5, timeout=60.0)
                for seed in (5, 6):
                    outcome = client.run_trial(world=world, theta=0.05, seed=seed, timeout=40.0, params=params)
                    got = [outcome.T.hex(), outcome.C.hex(), outcome.failures]
                    assert got == REFERENCE["graph"][f"{backend}_{seed}"]
        finally:
            graph.stop()
