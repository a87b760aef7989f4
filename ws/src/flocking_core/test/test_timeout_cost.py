"""The remaining distance to B and the experiment option ``task.timeout_cost`` (issue 25 item 2).

The kernel and the stepped trial report the same remaining distance; the paper's rule leaves every
cost as it was (the configuration hash too); "distance_to_goal" adds alpha * timeout * R / R0 to
timed-out trials only; bad values fail on load naming the field.
"""
import copy
import math

import numpy as np
import pytest

from flocking_core.optimize.experiment import ExperimentError
from flocking_core.optimize.experiment_file import experiment_from_dict, load_experiment
from flocking_core.optimize.keys import charged_row, engine_row
from flocking_core.optimize.runner import run_experiment
from flocking_core.optimize.store import ResultStore
from flocking_core.trial.engine import BatchEngine
from flocking_core.trial.loop import remaining_distance
from flocking_core.trial.spec import TrialSpec
from flocking_core.trial.stepper import run_stepped_trial
from flocking_core.trial.task import CostWeights, timeout_charge

GOAL = np.array([4.0, -1.0, 6.0, 1.0])  # B = [4, 6] x [-1, 1] m

TINY = {
    "name": "tiny", "seed": 3, "runs": 1, "timeout": 40.0,
    "optimizer": {"cycles": 1, "epsilon": 3, "max_iterations": 4, "eval_trials": 2},
    "conditions": [{"name": "Obs2F", "world": "obs2", "theta": "F"}],
    "grids": {"V": [0.1, 0.3], "N": [2, 6], "C": [0.7], "M": [2.0], "K0": [0.05], "K1": [1.0], "K2": [0.5],
              "P": [1.0]},
}


def tiny(**task):
    data = copy.deepcopy(TINY)
    if task:
        data["task"] = task
    return experiment_from_dict(data, source="tiny.yaml", yaml_text=repr(data))


def test_remaining_distance_takes_the_robots_nearest_to_ending_the_trial():
    px = np.array([0.0, 3.0, 5.0, 7.0])  # 4 m, 1 m, inside, 1 m (beyond B) from B
    py = np.zeros(4)
    entered = np.array([False, False, True, False])
    failed = np.zeros(4, dtype=np.bool_)
    # goal 2 robots: one entered (0), the nearest of the others (1 m): mean 0.5 m
    assert remaining_distance(px, py, GOAL, entered, failed, 2) == pytest.approx(0.5)
    assert remaining_distance(px, py, GOAL, entered, failed, 3) == pytest.approx(2.0 / 3.0)
    assert remaining_distance(px, py, GOAL, entered, failed, 1) == 0.0  # over: enough robots in B
    failed[1] = failed[3] = True  # failed robots come last: robot 0 (4 m) before them
    assert remaining_distance(px, py, GOAL, entered, failed, 2) == pytest.approx(2.0)
    corner = remaining_distance(np.array([7.0]), np.array([2.0]), GOAL, np.zeros(1, dtype=np.bool_),
                                np.zeros(1, dtype=np.bool_), 1)
    assert corner == pytest.approx(math.sqrt(2.0))  # to the area's nearest point (its corner)


def test_engine_and_stepped_trial_report_the_same_remaining_distance():
    specs = [TrialSpec(theta=0.005, seed=s, timeout=60.0) for s in (1, 2)]
    for spec, batch in zip(specs, BatchEngine("obs2").run(specs)):
        stepped = run_stepped_trial(spec, "obs2")
        assert stepped.C == batch.C
        assert stepped.remaining == batch.remaining and stepped.start_remaining == batch.start_remaining
        assert batch.start_remaining > 3.0  # A is metres from B
        assert (batch.remaining == 0.0) == batch.completed


def test_timeout_charge_only_for_timed_out_trials_under_the_new_rule():
    w = CostWeights()
    assert timeout_charge("paper", False, 0.8, 600.0) == 0.0
    assert timeout_charge("distance_to_goal", True, 0.8, 600.0) == 0.0
    assert timeout_charge("distance_to_goal", False, 0.8, 600.0) == pytest.approx(w.alpha * 600.0 * 0.8)
    with pytest.raises(ValueError, match="did not report"):
        timeout_charge("distance_to_goal", False, float("nan"), 600.0)
    with pytest.raises(ValueError, match="unknown timeout cost"):
        timeout_charge("standing", False, 0.5, 600.0)


def test_paper_rule_is_the_default_and_keeps_the_configuration_hash():
    paper = load_experiment("paper")
    assert paper.timeout_cost == "paper"
    assert tiny().config_hash() == tiny(timeout_cost="paper").config_hash()
    new = tiny(timeout_cost="distance_to_goal")
    assert new.timeout_cost == "distance_to_goal" and new.config_hash() != tiny().config_hash()
    assert new.resolved()["timeout_cost"] == "distance_to_goal"


@pytest.mark.parametrize("task, message", [
    ({"timeout_cost": "stand_still"}, "task.timeout_cost: expected one of paper, distance_to_goal"),
    ({"timeout_costs": "paper"}, "timeout_costs"),
])
def test_bad_timeout_cost_fails_on_load_naming_the_field(task, message):
    with pytest.raises(ExperimentError, match=message):
        tiny(**task)


def test_runner_stores_the_charged_cost_of_timed_out_trials(tmp_path):
    runs = {}
    for rule in ("paper", "distance_to_goal"):
        exp = tiny(timeout_cost=rule)
        run_experiment(exp, str(tmp_path / f"{rule}.sqlite"))
        with ResultStore(str(tmp_path / f"{rule}.sqlite"), readonly=True) as store:
            runs[rule] = {r["key"]: r for r in store.trials(exp.name)}
    first = [k for k in runs["paper"] if "|race|1|V|" in k]  # the first race asks the same trials under both rules
    assert first and all(k in runs["distance_to_goal"] for k in first)
    reqs = [runs["paper"][k] for k in first]
    specs = [TrialSpec(params=_params(r), theta=r["theta"], seed=r["seed"], timeout=40.0) for r in reqs]
    timed_out = 0
    for key, result in zip(first, BatchEngine("obs2").run(specs)):
        paper, new = runs["paper"][key], runs["distance_to_goal"][key]
        assert paper["C"] == result.C  # the paper's rule: eq. 1 as the engine scores it
        assert new["C"] == charged_row(engine_row(result), "distance_to_goal", 40.0)[3]
        if not result.completed:
            timed_out += 1
            assert new["C"] > paper["C"]
        else:
            assert new["C"] == paper["C"]
    assert timed_out > 0  # 40 s is too short for most trials: the rule was exercised


def _params(row):
    from flocking_core.ld.params import LDParams

    return LDParams(V=row["V"], N=row["N"], C=row["C_param"], M=row["M"], K0=row["K0"], K1=row["K1"], K2=row["K2"],
                    P=row["P"])
