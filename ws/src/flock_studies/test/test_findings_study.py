"""The findings study (issue 14): power against known values, the paper's curve test, verdicts, replay."""
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from flock_studies.findings import ORDER, judge_findings, judge_obs2
from flock_studies.findings_escape import compare_escape
from flock_studies.findings_stats import (
    anova_power,
    at_least_power,
    cohens_f,
    curve_pair_test,
    first_settled_rm,
    holm,
    mean_ci,
    min_detectable_f,
    rm_anova,
    tost,
    welch_ci,
)
from flocking_core.ld.params import DEFAULT_GRIDS

GRIDS = {k: tuple(v) for k, v in DEFAULT_GRIDS.items()}


def test_power_matches_known_values():
    # two groups of 10, Cohen's d = 1 (f = 0.5), alpha .05: 0.5620 (the two-sample t test's power)
    assert anova_power(0.5, 2, 10, 0.05) == pytest.approx(0.5620, abs=1e-4)
    # Cohen's table: k = 4, f = 0.25, alpha .05 needs n = 45 per group for power 0.80
    assert anova_power(0.25, 4, 45, 0.05) == pytest.approx(0.80, abs=0.01)
    assert anova_power(0.0, 2, 10, 0.01) == pytest.approx(0.01)
    f = min_detectable_f(2, 10, 0.01)
    assert anova_power(f, 2, 10, 0.01) == pytest.approx(0.8, abs=1e-6)
    assert min_detectable_f(2, 30, 0.01) < f


def test_intervals_effects_and_the_criterion_power():
    a, b = np.array([1.0, 2.0, 3.0, 4.0]), np.array([0.0, 1.0, 2.0, 3.0])
    d, lo, hi = welch_ci(a, b)
    assert d == 1.0 and lo < 1.0 < hi and math.isclose(1.0 - lo, hi - 1.0)
    assert mean_ci(np.array([2.0, 2.0])) == (2.0, 2.0, 2.0)
    assert cohens_f([a, b]) == pytest.approx(math.sqrt(2.0 / 10.0))  # SS_between 2, SS_within 10
    assert at_least_power([0.5, 0.5]) == pytest.approx(0.25)
    assert at_least_power([1.0, 1.0, 0.0]) == pytest.approx(1.0)
    assert at_least_power([0.5, 0.5, 0.5], m=1) == pytest.approx(0.875)


def test_tost_is_two_one_sided_welch_tests():
    from scipy.stats import ttest_ind

    rng = np.random.default_rng(4)
    a, b = rng.normal(0.1, 1.0, 30), rng.normal(0.0, 1.5, 25)
    t = tost(a, b, 0.8)
    low = ttest_ind(a + 0.8, b, equal_var=False, alternative="greater").pvalue
    high = ttest_ind(a - 0.8, b, equal_var=False, alternative="less").pvalue
    assert t["p"] == pytest.approx(max(low, high))
    lo, hi = t["ci90"]
    assert t["equivalent"] == (-0.8 < lo and hi < 0.8) and t["bound"] == pytest.approx(max(-lo, hi))
    assert not tost(a, b, 0.05)["equivalent"]  # a margin far inside the noise is not shown


def test_repeated_measures_anova_is_the_paired_test():
    from scipy.stats import ttest_rel

    rng = np.random.default_rng(5)
    runs = rng.normal(0.0, 3.0, (12, 1))  # large differences between runs, small ones between cycles
    m = runs + np.array([0.0, 0.3]) + rng.normal(0.0, 0.2, (12, 2))
    r = rm_anova(m)
    t = ttest_rel(m[:, 1], m[:, 0])
    assert r["F"] == pytest.approx(t.statistic ** 2) and r["p"] == pytest.approx(t.pvalue)
    assert r["eps_gg"] == pytest.approx(1.0) and r["p_gg"] == pytest.approx(r["p"])
    cycles = runs + np.concatenate([[5.0], np.zeros(10)]) + rng.normal(0.0, 0.2, (12, 11))
    assert first_settled_rm(cycles) == 1  # a paired test sees the runs' own levels: stable from cycle 1


def test_holm_adjusts_step_down():
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.5]) == [0.5] and holm([0.2, 0.9]) == pytest.approx([0.4, 0.9])


def test_curve_pair_test_needs_more_than_one_significant_point():
    rng = np.random.default_rng(1)
    base = rng.dirichlet(np.ones(4), size=10)
    shifted = base.copy()
    shifted[:, 0] += 0.6
    shifted[:, 1] -= 0.6
    one = curve_pair_test(base, base + rng.normal(0, 0.01, base.shape), [1, 2, 3, 4])
    two = curve_pair_test(base, shifted, [1, 2, 3, 4])
    assert not one["differ"] and two["differ"] and set(two["significant"]) == {1, 2}
    assert two["power_n"] > 0.99 and one["mdd_80"] > 0


def fake_run(cond: str, run: int, cost: float, n_index: int, rng: np.random.Generator) -> dict[str, Any]:
    """Return a run summary of 10 cycles choosing N at ``n_index`` and costing about ``cost``."""
    cycles = []
    for c in range(11):
        idx = {k: int(rng.integers(len(v))) for k, v in GRIDS.items()}
        idx["N"] = n_index
        mean_c = cost * (2.0 if c == 0 else 1.0) + 0.01 * rng.standard_normal()
        cycles.append({"cycle": c, "indices": idx, "eval": {"mean_C": mean_c, "completed": 1.0}})
    return {"condition": cond, "run": run, "cycles": cycles, "trials_used": 1000, "cap_hits": 0, "done": True}


def fake_runs(trap: bool = False) -> dict[str, list[dict[str, Any]]]:
    rng = np.random.default_rng(2)
    cost = dict(zip(ORDER, (3.8, 4.0, 4.9, 5.7)))
    n_of = {"Obs1NF": 7, "Obs1F": 7, "Obs2NF": 2, "Obs2F": 2}
    runs = {c: [fake_run(c, r, cost[c], n_of[c] + (r % 2), rng) for r in range(10)] for c in ORDER}
    if trap:
        runs["Obs2F"][0] = fake_run("Obs2F", 0, 21.3, 2, rng)
    return runs


def test_verdicts_on_synthetic_runs():
    res = judge_findings(fake_runs(), GRIDS)
    assert res["order"]["held"] and res["order"]["all_significant"]
    assert res["convergence"]["held"]
    assert res["not_trapped"]["held"]
    assert res["obs2_smaller_n"]["held"]
    assert all(v["mean_held"] and v["curve_held"] for v in res["obs2_smaller_n"]["per_pair"].values())
    assert res["obs1_f_vs_nf_same"]["tost"]["N"]["margin"] == 0.2 and "tost" in res["obs2_failures_raise_p"]["mean_p"]
    assert "N" in res["obs1_vs_obs2_curves"]["differ_in_both_pairs"]
    json.dumps(res, default=float)
    trapped = judge_findings(fake_runs(trap=True), GRIDS)
    assert not trapped["not_trapped"]["held"]
    assert trapped["not_trapped"]["per_condition"]["Obs2F"]["trapped_runs"] == [0]
    obs2 = judge_obs2(fake_runs(trap=True), GRIDS)
    assert obs2["trapped"]["per_condition"]["Obs2F"]["trapped_runs"] == [0] and obs2["order"]["diff"] > 0
    assert not obs2["failures_raise_p"]


def test_escape_comparison_is_paired_by_run():
    rng = np.random.default_rng(3)
    paper = [fake_run("Obs2F", r, 6.0, 3, rng) for r in range(4)]
    paper[0]["cycles"][-1]["eval"] = {"mean_C": 21.3, "completed": 0.0}
    escape = [dict(r) for r in paper]
    escape[0] = {**fake_run("Obs2F", 0, 6.0, 3, rng), "escapes": [{"cycle": 1}], "trials_used": 1090}
    cmp = compare_escape(paper, escape)
    assert cmp["paper"]["trapped"] == 1 and cmp["escape"]["trapped"] == 0
    assert cmp["escape"]["runs_escaping"] == 1 and cmp["identical_runs"] == 3
    assert cmp["escape"]["trials_total"] == cmp["paper"]["trials_total"] + 90


def test_a_variant_store_replays_the_paper_methods_trials(tmp_path):
    test_dir = Path(__file__).resolve().parents[2] / "flocking_core" / "test"
    sys.path.insert(0, str(test_dir))
    import test_optimize_synthetic as synth  # type: ignore[import-not-found]

    from flock_studies.findings import load_runs
    from flock_studies.findings_replay import seed_store
    from flocking_core.optimize.backends import InlineBackend
    from flocking_core.optimize.experiment_file import load_experiment
    from flocking_core.optimize.runner import run_experiment

    data: dict[str, Any] = {"name": "syn", "seed": 3, "runs": 1, "timeout": 600.0,
            "optimizer": {"cycles": 2, "epsilon": 3, "max_iterations": 8, "eval_trials": 3},
            "conditions": [{"name": "Obs1NF", "world": "obs1", "theta": 0.0}],
            "grids": {"V": [0.1, 0.2], "N": [0, 4], "C": [0.5, 1.0], "M": [1.0, 2.5], "K0": [0.03, 0.11],
                      "K1": [0.5, 2.0], "K2": [0.0, 1.0], "P": [0.5, 1.5]}}
    (tmp_path / "syn.yaml").write_text(yaml.safe_dump(data))
    (tmp_path / "esc.yaml").write_text(yaml.safe_dump({**data, "name": "esc",
                                                       "optimizer": {**data["optimizer"], "escape": "restart"}}))
    run_experiment(load_experiment(tmp_path / "syn.yaml"), str(tmp_path / "a.sqlite"), InlineBackend(synth.evaluate))
    copied = seed_store(str(tmp_path / "a.sqlite"), "syn", str(tmp_path / "esc.yaml"), str(tmp_path / "b.sqlite"),
                        ["Obs1NF"])
    assert copied > 0

    def refuse(world, specs):
        raise AssertionError("a replayed trial was simulated again")

    runner = run_experiment(load_experiment(tmp_path / "esc.yaml"), str(tmp_path / "b.sqlite"), InlineBackend(refuse))
    assert runner.stats.evaluated == 0
    a = load_runs(str(tmp_path / "a.sqlite"), "syn", 1)["Obs1NF"][0]
    b = load_runs(str(tmp_path / "b.sqlite"), "esc", 1)["Obs1NF"][0]
    assert b.pop("escapes") == [] and a["cycles"] == b["cycles"]


def test_the_report_retests_every_finding_on_a_second_store(tmp_path):
    """``--retest DB EXPERIMENT``: the findings table of a second four-condition store beside the first's."""
    import argparse

    test_dir = Path(__file__).resolve().parents[2] / "flocking_core" / "test"
    sys.path.insert(0, str(test_dir))
    import test_optimize_synthetic as synth

    from flock_studies.findings_study import write_findings
    from flocking_core.optimize.backends import InlineBackend
    from flocking_core.optimize.experiment_file import load_experiment
    from flocking_core.optimize.runner import run_experiment

    data: dict[str, Any] = {"name": "retest", "seed": 5, "runs": 3, "timeout": 600.0,
                            "optimizer": {"cycles": 4, "epsilon": 3, "max_iterations": 6, "eval_trials": 3},
                            "conditions": [{"name": c, "world": "obs1" if c.startswith("Obs1") else "obs2",
                                            "theta": 0.0 if c.endswith("NF") else "F"} for c in ORDER],
                            "grids": {"V": [0.1, 0.2], "N": [0, 4], "C": [0.5, 1.0], "M": [1.0, 2.5],
                                      "K0": [0.03, 0.11], "K1": [0.5, 2.0], "K2": [0.0, 1.0], "P": [0.5, 1.5]}}
    (tmp_path / "retest.yaml").write_text(yaml.safe_dump(data))
    db = str(tmp_path / "retest.sqlite")
    run_experiment(load_experiment(tmp_path / "retest.yaml"), db, InlineBackend(synth.evaluate))
    args = argparse.Namespace(out=str(tmp_path / "out"), db=None, experiment="findings30", runs=[3], escape_db=None,
                              escape_experiment="escape30", profiles=None, races=None, variant=None, trap=None,
                              trap_db=None, trap_run=0, timeout_db=None, earlier=None, retest=(db, "retest"),
                              report="retest")
    assert write_findings(args) == 0
    res = json.loads((tmp_path / "out" / "retest.json").read_text())["retest_runs_3"]
    assert res["runs_per_condition"] == {c: 3 for c in ORDER}
    assert set(res["obs2_smaller_n"]["per_pair"]) == {"NF", "F"}
    assert all(v["tost"]["margin"] == 1.0 for v in res["obs2_smaller_n"]["per_pair"].values())
    text = (tmp_path / "out" / "retest.md").read_text()
    assert "re-tested on runs that are not trapped (retest)" in text and "TOST within +-1" in text
    assert (tmp_path / "out" / "findings_retest_N.png").exists()
