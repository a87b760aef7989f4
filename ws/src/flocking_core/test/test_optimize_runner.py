"""Runner, store and baselines on the synthetic objective.

Batching, chunking, lookahead and worker count do not change results; an interrupted experiment
resumes to the same result; the store rejects repeats and foreign configurations; Ray (local
instance) gives the same results.
"""
import copy
import importlib.util
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:  # worker processes inherit sys.path (spawn) and Ray gets PYTHONPATH
    sys.path.insert(0, str(HERE))

import test_optimize_synthetic as synth  # type: ignore[import-not-found]  # noqa: E402  (on sys.path above)

from flocking_core.optimize.backends import InlineBackend, ProcessBackend  # noqa: E402
from flocking_core.optimize.experiment_file import experiment_from_dict  # noqa: E402
from flocking_core.optimize.ray_backend import RayBackend  # noqa: E402
from flocking_core.optimize.runner import ExperimentRunner, run_experiment  # noqa: E402
from flocking_core.optimize.store import ResultStore, StoreError  # noqa: E402

BASE: dict[str, Any] = {
    "name": "syn",
    "seed": 11,
    "runs": 2,
    "timeout": 600.0,
    "optimizer": {"cycles": 2, "eta": 0.05, "gamma": 0.05, "epsilon": 3, "max_iterations": 10, "eval_trials": 4},
    "conditions": [{"name": "Obs1NF", "world": "obs1", "theta": 0.0}, {"name": "Obs2F", "world": "obs2", "theta": "F"}],
    "grids": {"V": [0.1, 0.2, 0.3], "N": [0, 4, 8], "C": [0.5, 1.0], "M": [1.0, 2.5], "K0": [0.03, 0.11],
              "K1": [0.5, 2.0], "K2": [0.0, 1.0], "P": [0.5, 1.5, 2.5]},
}


def experiment(**changes):
    data = copy.deepcopy(BASE)
    data.update(changes)
    return experiment_from_dict(data, source="syn.yaml", yaml_text=repr(data))


def snapshot(db, name, ignore=("trials_evaluated",)):
    """Return the stored trials (key -> seed and results), run summaries and sessions, without timestamps."""
    def clean(obj):
        if isinstance(obj, dict):
            return {k: clean(v) for k, v in obj.items() if k not in ignore and k != "told"}
        if isinstance(obj, list):
            return [clean(v) for v in obj]
        return obj

    with ResultStore(db, readonly=True) as s:
        trials = {r["key"]: (r["seed"], r["T"], r["D"], r["I"], r["C"], r["completed"], r["failures"])
                  for r in s.trials(name)}
        runs = {(r["condition"], r["run"], r["method"]): clean(r) for r in s.runs(name)}
        sessions = s.sessions(name)
    return trials, runs, sessions


def run(exp, db, backend=None, **kw):
    backend = backend or InlineBackend(synth.evaluate)
    try:
        return run_experiment(exp, str(db), backend, **kw)
    finally:
        backend.close()


def test_runs_finish_and_record_everything(tmp_path):
    exp = experiment()
    runner = run(exp, tmp_path / "a.sqlite")
    trials, runs, sessions = snapshot(tmp_path / "a.sqlite", "syn")
    assert len(runs) == 4 and all(r["done"] for r in runs.values())
    for r in runs.values():
        assert [c["cycle"] for c in r["cycles"]] == [0, 1, 2]
        assert all(c["eval"]["n"] == 4 for c in r["cycles"])
        assert len(r["races"]) == 16
        assert [x["param"] for x in r["races"][:8]] == ["V", "N", "C", "M", "K0", "K1", "K2", "P"]
        assert r["trials_used"] == sum(x["trials"] for x in r["races"])
        assert r["cycles"][-1]["cum_race_trials"] == r["trials_used"]
    assert len(trials) == sum(r["trials_used"] + r["eval_trials_used"] for r in runs.values())
    assert sessions[0]["trials_evaluated"] == len(trials) and sessions[0]["end"] is not None
    # the synthetic optimum is near V=0.2, P=1.5: the optimiser moves towards it
    last = runs[("Obs1NF", 0, "race")]["cycles"][-1]
    assert last["eval"]["mean_C"] < runs[("Obs1NF", 0, "race")]["cycles"][0]["eval"]["mean_C"]
    assert runner.stats.evaluated == len(trials) and runner.stats.replayed == 0


def test_batching_chunking_lookahead_and_selection_do_not_change_results(tmp_path):
    exp = experiment()
    run(exp, tmp_path / "ref.sqlite")
    ref_trials, ref_runs, _ = snapshot(tmp_path / "ref.sqlite", "syn")
    run(exp, tmp_path / "chunks.sqlite", chunk_size=5)
    assert snapshot(tmp_path / "chunks.sqlite", "syn")[:2] == (ref_trials, ref_runs)
    run(exp, tmp_path / "look.sqlite", lookahead=4)
    la_trials, la_runs, _ = snapshot(tmp_path / "look.sqlite", "syn")
    assert la_runs == ref_runs
    assert set(ref_trials) <= set(la_trials)  # lookahead adds speculative trials, changes none
    assert all(la_trials[k] == v for k, v in ref_trials.items())
    # one condition and one run alone (smaller batches) give the same as inside the full experiment
    run(exp, tmp_path / "one.sqlite", conditions=["Obs2F"], runs=1)
    one_trials, one_runs, _ = snapshot(tmp_path / "one.sqlite", "syn")
    assert one_runs == {("Obs2F", 0, "race"): ref_runs[("Obs2F", 0, "race")]}
    assert all(ref_trials[k] == v for k, v in one_trials.items())


def test_worker_processes_do_not_change_results(tmp_path):
    exp = experiment(runs=1)
    run(exp, tmp_path / "ref.sqlite")
    run(exp, tmp_path / "pool.sqlite", ProcessBackend(synth.evaluate, 2), chunk_size=16)
    assert snapshot(tmp_path / "pool.sqlite", "syn")[:2] == snapshot(tmp_path / "ref.sqlite", "syn")[:2]


class Crash(Exception):
    pass


def crashing(after):
    """Return an evaluate that dies (like a kill) after ``after`` chunks."""
    calls = {"n": 0}

    def evaluate(world, specs):
        calls["n"] += 1
        if calls["n"] > after:
            raise Crash()
        return synth.evaluate(world, specs)
    return evaluate


@pytest.mark.parametrize("crash_after", [1, 7, 40])
def test_interrupted_experiment_resumes_to_the_same_result(tmp_path, crash_after):
    exp = experiment()
    run(exp, tmp_path / "ref.sqlite", chunk_size=8)
    ref_trials, ref_runs, _ = snapshot(tmp_path / "ref.sqlite", "syn")
    db = tmp_path / "cut.sqlite"
    with pytest.raises(Crash):
        run(exp, db, InlineBackend(crashing(crash_after)), chunk_size=8)
    stored = len(snapshot(db, "syn")[0])
    assert 0 < stored < len(ref_trials)
    runner = run(exp, db, chunk_size=8)
    trials, runs, sessions = snapshot(db, "syn")
    assert trials == ref_trials and runs == ref_runs
    assert runner.stats.replayed == stored
    assert runner.stats.evaluated == len(ref_trials) - stored  # nothing repeated
    assert sum(s["trials_evaluated"] for s in sessions) == len(ref_trials)


def test_store_rejects_repeats_and_foreign_configurations(tmp_path):
    exp = experiment(runs=1)
    db = tmp_path / "a.sqlite"
    run(exp, db)
    other = experiment(runs=1, seed=12)
    with pytest.raises(StoreError, match="different configuration"):
        run(other, db)
    from flocking_core.optimize.optimizer import RacingRun

    job = RacingRun(exp, exp.conditions[0], 0)
    req = job.ask()[0]
    with ResultStore(db) as store, pytest.raises(StoreError, match="stored twice"):
        store.add_trials("syn", [(req, (1.0, 1.0, 1.0, 1.0, True, 0))])


def test_baselines_match_budget_and_resume(tmp_path):
    exp = experiment(runs=1, conditions=[BASE["conditions"][0]],
                     baselines={"methods": ["tpe", "random"], "budget": "match", "trials_per_suggestion": 3,
                                "batch": 4})
    db = tmp_path / "b.sqlite"
    run(exp, db)
    trials, runs, _ = snapshot(db, "syn")
    race, tpe, rnd = runs[("Obs1NF", 0, "race")], runs[("Obs1NF", 0, "tpe")], runs[("Obs1NF", 0, "random")]
    for b in (tpe, rnd):
        assert b["done"] and b["budget"] == race["trials_used"]
        assert race["trials_used"] - 3 * 4 < b["trials_used"] <= race["trials_used"]
        assert [e["target"] for e in b["evals"]] == [0] + [c["cum_race_trials"] for c in race["cycles"][1:]]
        assert b["initial_indices"] == race["initial_indices"]
    # resume from a cut inside the baselines gives the same
    db2 = tmp_path / "b2.sqlite"
    with pytest.raises(Crash):
        run(exp, db2, InlineBackend(crashing(60)))
    run(exp, db2)
    assert snapshot(db2, "syn")[:2] == (trials, runs)
    # and a fixed budget works too
    exp3 = experiment(runs=1, conditions=[BASE["conditions"][0]],
                      baselines={"methods": ["random"], "budget": 60, "trials_per_suggestion": 5, "checkpoints": 3})
    run(exp3, tmp_path / "b3.sqlite")
    b3 = snapshot(tmp_path / "b3.sqlite", "syn")[1][("Obs1NF", 0, "random")]
    assert b3["trials_used"] == 60 and [e["target"] for e in b3["evals"]] == [0, 20, 40, 60]


def test_report_from_a_results_database(tmp_path):
    from flocking_core.optimize.report import write_report

    exp = experiment(runs=2, controllers=["ld", "boids"],
                     baselines={"methods": ["tpe", "random"], "budget": "match", "trials_per_suggestion": 4, "batch": 4,
                                "controllers": ["ld"]})
    db = tmp_path / "r.sqlite"
    run(exp, db)
    runs = snapshot(db, "syn")[1]
    expected = {(c, m) for c in ("Obs1NF", "Obs2F") for m in ("tpe", "random")}
    assert {(c, m) for c, _, m in runs if m != "race"} == expected
    md = write_report(db, tmp_path / "rep")
    text = md.read_text()
    for needle in ("Per-cycle performance (Fig. 5)", "frequency curves", "Pointwise one-way ANOVA",
                   "Final optimised parameter sets", "How the races ended", "Controllers compared", "Optuna TPE",
                   "Trials used and wall time", "p, boids vs ld", "p, Optuna TPE vs racing",
                   "p, random search vs racing"):
        assert needle in text
    for png in ["fig5_performance.png", "freq_all.png", "controllers.png", "baselines.png"] + \
               [f"freq_{p}.png" for p in ("V", "N", "C", "M", "K0", "K1", "K2", "P")]:
        assert (tmp_path / "rep" / png).stat().st_size > 1000, png


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray not installed")
def test_ray_backend_on_a_local_instance_gives_the_same_results(tmp_path):
    exp = experiment(runs=1, conditions=[BASE["conditions"][1]])
    run(exp, tmp_path / "ref.sqlite")
    backend = RayBackend(synth.evaluate, "local", num_cpus=1)
    run(exp, tmp_path / "ray.sqlite", backend, chunk_size=32)
    assert snapshot(tmp_path / "ray.sqlite", "syn")[:2] == snapshot(tmp_path / "ref.sqlite", "syn")[:2]


def test_sessions_record_the_simulation_code_and_warn_when_it_changed(tmp_path, monkeypatch, capsys):
    import flocking_core.optimize.runner as runner_mod

    exp = experiment(runs=1, conditions=[BASE["conditions"][0]])
    db = tmp_path / "c.sqlite"
    first = run(exp, db)
    assert not first.code_changed
    assert run(exp, db).stats.replayed > 0 and "warning" not in capsys.readouterr().err
    monkeypatch.setattr(runner_mod, "code_fingerprint", lambda: "0123456789abcdef")
    assert run(exp, db).code_changed
    assert "other simulation code" in capsys.readouterr().err
    codes = [s["code"] for s in snapshot(db, "syn")[2]]
    assert codes[0] == codes[1] != codes[2] == "0123456789abcdef"


def test_auto_lookahead_depends_on_the_number_of_racing_runs(tmp_path):
    from flocking_core.optimize.runner import auto_lookahead

    assert [auto_lookahead(n) for n in (1, 2, 3, 8, 40)] == [8, 4, 3, 1, 1]
    exp = experiment(runner={"lookahead": "auto"})
    with ResultStore(tmp_path / "x.sqlite") as store:
        assert ExperimentRunner(exp, store).lookahead == 2  # 2 conditions x 2 runs
        assert ExperimentRunner(exp, store, runs=1, conditions=["Obs1NF"]).lookahead == 8
        assert ExperimentRunner(exp, store, lookahead=3).lookahead == 3


def test_race_endings_recompute_the_critical_difference(tmp_path):
    """Diagnostics: every race is listed; for a capped race D/|P_max| is the Tukey critical difference.

    That is, over its final active points, recomputed here from the stored trials.
    """
    from flocking_core.optimize.diagnostics import race_endings, summarise_endings
    from flocking_core.optimize.tukey import critical_difference

    exp = experiment(runs=1, conditions=[BASE["conditions"][0]])
    db = tmp_path / "d.sqlite"
    run(exp, db)
    endings = race_endings(db, "syn", exp.gamma)
    with ResultStore(db, readonly=True) as s:
        race_run = s.runs("syn", "race")[0]
        capped = [r for r in race_run["races"] if r["cap_hit"]]
        assert capped, "the synthetic objective should produce ties"
        r = capped[0]
        rows = [[-t["C"] for t in sorted(s.trials("syn", method="race", cycle=r["cycle"], phase=r["param"], point=i),
                                         key=lambda t: t["iteration"])] for i in r["final_active"]]
    assert len(endings) == len(race_run["races"]) == 16
    assert sum(e["cap_hit"] for e in endings) == len(capped) == race_run["cap_hits"]
    mat = np.array(rows)
    expected = critical_difference(mat, exp.gamma) / abs(mat.mean(axis=1).max())
    first_capped = next(e for e in endings if e["cap_hit"])
    assert first_capped["d_over_pmax"] == pytest.approx(expected, rel=1e-12)
    summary = summarise_endings(endings, exp.eta, exp.max_iterations)["Obs1NF"]
    assert summary["races"] == 16 and summary["capped"] == len(capped)
    assert summary["iterations_needed_median"] == pytest.approx(
        exp.max_iterations * (summary["ratio_median"] / exp.eta) ** 2)


def test_chunks_keep_a_runs_trials_together_for_worker_processes():
    from types import SimpleNamespace

    from flocking_core.optimize.backends import split_chunks

    def req(world, run, i):
        return SimpleNamespace(world=world, key=SimpleNamespace(condition="C", run=run, method="race"), i=i)

    reqs = [req("obs1", run, i) for run in range(6) for i in range(5)] + [req("obs2", 9, i) for i in range(7)]
    chunks = split_chunks(reqs, chunk_size=2048, workers=2)
    obs1 = [c for w, c in chunks if w == "obs1"]
    assert len(obs1) == 2 and all(len({r.key.run for r in c}) == 3 for c in obs1)  # whole runs, 15 + 15
    assert [len(c) for w, c in chunks if w == "obs2"] == [4, 3]  # one run alone: split across the workers
    assert [r for _, c in chunks for r in c] == reqs  # every request once, in order
    assert all(len(c) <= 4 for _, c in split_chunks(reqs, chunk_size=4, workers=2))
    assert len(split_chunks(reqs, chunk_size=2048, workers=1)) == 2  # in-process: one call per world
