"""Experiment YAML: shipped files load; bad files fail with the field named, before any trial."""
import copy
from typing import Any

import pytest

from flocking_core.ld.params import DEFAULT_GRIDS, PARAM_NAMES
from flocking_core.optimize.experiment import ExperimentError
from flocking_core.optimize.experiment_file import (
    EXPERIMENTS_DIR,
    experiment_from_dict,
    list_experiments,
    load_experiment,
)
from flocking_core.trial.task import F_DEFAULT_THETA

GOOD = {
    "name": "t",
    "seed": 1,
    "runs": 2,
    "timeout": 30.0,
    "optimizer": {"cycles": 2, "eta": 0.05, "gamma": 0.05, "epsilon": 3, "max_iterations": 8, "eval_trials": 3},
    "conditions": [{"name": "A", "world": "obs1", "theta": 0.0}, {"name": "B", "world": "obs2", "theta": "F"}],
    "grids": {"V": [0.1, 0.2], "P": {"min": 0.5, "max": 2.5, "points": 3}},
}


def test_shipped_experiments_load():
    assert {"paper", "smoke", "beyond"} <= set(list_experiments())
    paper = load_experiment("paper")
    assert [c.name for c in paper.conditions] == ["Obs1NF", "Obs1F", "Obs2NF", "Obs2F"]
    assert [c.theta for c in paper.conditions] == [0.0, F_DEFAULT_THETA, 0.0, F_DEFAULT_THETA]
    assert (paper.runs, paper.cycles, paper.eta, paper.gamma, paper.epsilon, paper.eval_trials) == \
        (10, 10, 0.05, 0.05, 10, 30)
    assert paper.timeout == 600.0
    assert paper.grids == {k: tuple(DEFAULT_GRIDS[k]) for k in PARAM_NAMES}
    assert paper.max_iterations == 30 and paper.lookahead == 0  # 0 = auto
    smoke = load_experiment(EXPERIMENTS_DIR / "smoke.yaml")
    assert len(smoke.conditions) == 2 and smoke.runs == 2 and smoke.cycles == 2
    beyond = load_experiment("beyond")
    assert {c.controller for c in beyond.conditions} == {"ld", "centring", "boids"}
    baselines = beyond.baselines
    assert baselines is not None and len(beyond.conditions) == 12 and baselines.budget == "match"
    assert [c.name for c in beyond.conditions if baselines.applies_to(c)] == ["Obs1NF", "Obs1F", "Obs2NF", "Obs2F"]


def test_good_dict_and_grid_forms():
    exp = experiment_from_dict(GOOD)
    assert exp.grids["V"] == (0.1, 0.2)
    assert exp.grids["P"] == (0.5, 1.5, 2.5)
    assert exp.grids["N"] == tuple(DEFAULT_GRIDS["N"])
    assert exp.conditions[1].theta == F_DEFAULT_THETA
    assert exp.config_hash() == experiment_from_dict(copy.deepcopy(GOOD)).config_hash()


def bad(path, value):
    data = copy.deepcopy(GOOD)
    node: Any = data
    for key in path[:-1]:
        node = node[key]
    if value is KeyError:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return data


@pytest.mark.parametrize("path, value, field", [
    (("grids", "Q"), [1.0], "grids.Q: unknown parameter 'Q'"),
    (("grids", "V"), [], "grids.V: the grid is empty"),
    (("grids", "V"), [0.1, 5.0], "grids.V[1]"),
    (("grids", "N"), [1.0, 2.5], "grids.N[1]"),
    (("grids", "V"), [0.2, 0.1], "strictly increasing"),
    (("optimizer", "eta"), 1.2, "optimizer.eta: must lie in the open interval (0, 1)"),
    (("optimizer", "eta"), 0.0, "optimizer.eta"),
    (("optimizer", "gamma"), 1.0, "optimizer.gamma"),
    (("optimizer", "epsilon"), 1, "optimizer.epsilon: must be >= 2"),
    (("optimizer", "max_iterations"), 3, "optimizer.max_iterations"),
    (("optimizer", "eval_trials"), 0, "optimizer.eval_trials"),
    (("optimizer", "etta"), 0.1, "optimizer: unknown field(s) etta"),
    (("conditions", 0, "world"), "obs9", "conditions[0].world: unknown or invalid world 'obs9'"),
    (("conditions", 1, "theta"), 1.5, "conditions[1].theta"),
    (("conditions", 1, "controller"), "pid", "conditions[1].controller"),
    (("conditions", 1, "name"), "A", "duplicate condition name"),
    (("conditions",), [], "conditions: expected a non-empty list"),
    (("runs",), 0, "runs: must be >= 1"),
    (("seed",), KeyError, "seed: missing"),
    (("controllers",), ["ld", "pid"], "controllers[1]"),
    (("baselines",), {"methods": ["tpe"], "controllers": ["boids"]},
     "baselines.controllers[0]: controller 'boids' is not one"),
    (("baselines",), {"methods": ["tpe"], "controllers": []}, "baselines.controllers: expected a non-empty list"),
    (("baselines",), {"methods": ["cmaes"]}, "baselines.methods[0]: unknown method 'cmaes'"),
    (("colour",), "red", "top level: unknown field(s) colour"),
])
def test_bad_experiment_names_the_field(path, value, field):
    with pytest.raises(ExperimentError) as err:
        experiment_from_dict(bad(path, value), source="bad.yaml")
    assert str(err.value).startswith("bad.yaml: ")
    assert field in str(err.value)


def test_unknown_experiment_and_unreadable_yaml(tmp_path):
    with pytest.raises(ExperimentError, match="no experiment 'nope'"):
        load_experiment("nope")
    f = tmp_path / "x.yaml"
    f.write_text("name: [unclosed")
    with pytest.raises(ExperimentError, match="not valid YAML"):
        load_experiment(f)
