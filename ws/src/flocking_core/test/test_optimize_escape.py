"""The eta-rule readings and the trap-escape racing run, on tiny synthetic plateaus (issue 14)."""
import copy
from typing import Any

import numpy as np
import pytest

from flocking_core.optimize.escape import EscapingRun, cycle_trapped, fresh_indices, racing_run
from flocking_core.optimize.experiment_file import experiment_from_dict, load_experiment
from flocking_core.optimize.optimizer import RacingRun
from flocking_core.optimize.race import Race, removal_mask

BASE: dict[str, Any] = {
    "name": "trap",
    "seed": 5,
    "runs": 1,
    "timeout": 600.0,
    "optimizer": {"cycles": 3, "eta": 0.05, "gamma": 0.05, "epsilon": 3, "max_iterations": 8, "eval_trials": 4},
    "conditions": [{"name": "Obs2F", "world": "obs2", "theta": 0.0}],
    "grids": {"V": [0.05, 0.1, 0.3], "N": [0, 4], "C": [0.5, 1.0], "M": [1.0, 2.5], "K0": [0.01, 0.2],
              "K1": [0.5, 2.0], "K2": [0.0, 1.0], "P": [0.5, 1.5]},
}
TRAP = {"V": 0, "N": 0, "C": 0, "M": 0, "K0": 1, "K1": 0, "K2": 0, "P": 0}  # low V with high K0


def experiment(**optimizer: Any):
    data = copy.deepcopy(BASE)
    data["optimizer"].update(optimizer)
    return experiment_from_dict(data, source="trap.yaml")


def plateau_row(req) -> tuple:
    """Complete only with V = 0.3 and K0 = 0.01 together (a two-parameter move); else time out."""
    rng = np.random.default_rng(req.seed)
    if req.params.V > 0.2 and req.params.K0 < 0.05:
        c = 5.0 + 0.1 * req.params.N + 0.2 * rng.standard_normal()
        return (c * 10.0, 5.0, 1.0, c, True, 0)
    # timed out: the spread alone orders the points, and it favours low V and high K0 (the plateau)
    c = 20.0 + 5.0 * (req.params.V - 0.05) + 5.0 * (0.2 - req.params.K0) + 0.3 * rng.standard_normal()
    return (600.0, 0.0, 1.0, c, False, 0)


def drive(run: Any, start: dict[str, int]) -> Any:
    """Start ``run`` from design-point indices ``start`` and answer every trial it asks."""
    from flocking_core.ld.params import LDParams

    run.indices = dict(start)
    run.initial_index = dict(start)
    run.params = LDParams.from_mapping({k: run.grids[k][i] for k, i in start.items()})
    while not run.done:
        for req in run.ask():
            run.tell(req.key, plateau_row(req))
    return run


def test_eta_rule_readings_for_negative_performance():
    means = np.array([-10.0, -10.3, -12.0])
    # literal: removes where gap > D - eta*|P_max| = 1.0 - 0.5; gaps 0.3 and 2.0
    assert removal_mask(means, 1.0, 0.05)[0].tolist() == [False, False, True]
    # literal with D < eta*|P_max|: every other point goes, however close
    assert removal_mask(means, 0.4, 0.05)[0].tolist() == [False, True, True]
    # tukey: removes where gap > D only
    assert removal_mask(means, 0.4, 0.05, "tukey")[0].tolist() == [False, False, True]
    # intent: the remaining gap 0.3 + D 0.15 <= 0.5: all remaining are within the margin, the race ends
    assert removal_mask(means, 0.15, 0.05, "intent")[0].tolist() == [False, True, True]
    assert removal_mask(means, 0.4, 0.05, "intent")[0].tolist() == [False, False, True]
    with pytest.raises(ValueError):
        removal_mask(means, 0.4, 0.05, "other")


def test_tukey_reading_does_not_stop_on_the_margin():
    rng = np.random.default_rng(0)
    for rule, capped in (("literal", False), ("tukey", True)):
        race = Race([1, 2, 3], 0.05, 0.05, 3, 40, eta_rule=rule)
        while not race.done:
            race.tell({pi: -100.0 + 0.01 * rng.standard_normal() for pi in race.ask()})
        assert race.outcome is not None and race.outcome.cap_hit is capped


def test_the_paper_method_stays_the_default_and_keeps_its_hash():
    exp = load_experiment("paper")
    assert exp.eta_rule == "literal" and exp.escape == "none"
    assert "eta_rule" not in exp.resolved() and "escape" not in exp.resolved()
    assert type(racing_run(exp, exp.conditions[0], 0)) is RacingRun
    with pytest.raises(ValueError, match="optimizer.escape"):
        experiment(escape="jump")


def test_trapped_cycle_detection():
    assert cycle_trapped([{"completed": 0.0}, {"completed": 0.0}])
    assert not cycle_trapped([{"completed": 0.0}, {"completed": 0.02}])
    assert not cycle_trapped([])


def test_the_paper_method_stays_on_the_plateau_and_the_escape_leaves_it():
    exp_paper, exp_escape = experiment(), experiment(escape="restart", escape_candidates=8, escape_trials=3)
    cond = exp_paper.conditions[0]
    paper = drive(RacingRun(exp_paper, cond, 0), TRAP)
    assert paper.evals[3]["stats"]["completed"] == 0.0  # trapped: no one-parameter move completes
    esc = drive(EscapingRun(exp_escape, cond, 0), TRAP)
    assert esc.escapes and esc.escapes[0]["cycle"] == 1
    assert esc.evals[3]["stats"]["completed"] == 1.0
    assert esc.evals[3]["stats"]["mean_C"] < 10.0 < paper.evals[3]["stats"]["mean_C"]
    spent = sum(e["trials"] for e in esc.escapes)
    assert spent == len(esc.escapes) * 9 * 3
    assert esc.trials_used == sum(r["trials"] for r in esc.races) + spent
    assert esc.cycle_records[-1]["cum_race_trials"] == esc.trials_used
    assert esc.summary()["escapes"] == esc.escapes
    # after an escape the keys are tagged: a store holding the paper method's trials never replays them
    n = len(esc.escapes)
    assert esc._request(3, "V", 0, 1, esc.params).key.phase == f"V+e{n}"
    assert esc._request(3, "eval", -1, 0, esc.params).key.point == -1 - n


def test_an_untrapped_run_is_identical_to_the_paper_method():
    exp_paper, exp_escape = experiment(), experiment(escape="restart")
    cond = exp_paper.conditions[0]
    basin = dict(TRAP, V=2, K0=0)
    paper = drive(RacingRun(exp_paper, cond, 0), basin).summary()
    esc = drive(EscapingRun(exp_escape, cond, 0), basin).summary()
    assert esc.pop("escapes") == []
    assert esc == paper


def test_fresh_sets_are_seeded_and_on_the_grids():
    grids = {k: tuple(v) for k, v in BASE["grids"].items()}
    a = fresh_indices(5, 0, 1, 1, grids)
    assert a == fresh_indices(5, 0, 1, 1, grids) != fresh_indices(5, 0, 1, 2, grids)
    assert all(0 <= i < len(grids[k]) for k, i in a.items())


def test_the_escape_does_not_depend_on_the_lookahead():
    exp = experiment(escape="restart", escape_trials=3)
    cond = exp.conditions[0]

    def clean(s):
        return {k: v for k, v in s.items() if k != "trials_evaluated"} | {
            "races": [{k: v for k, v in r.items() if k != "told"} for r in s["races"]]}

    one = drive(EscapingRun(exp, cond, 0, lookahead=1), TRAP).summary()
    three = drive(EscapingRun(exp, cond, 0, lookahead=3), TRAP).summary()
    assert one["escapes"] and clean(one) == clean(three)
