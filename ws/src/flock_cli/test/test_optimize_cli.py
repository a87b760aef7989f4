"""The optimise command end to end on the batch engine (smoke.yaml).

Killed with SIGKILL part-way and resumed with the same command, it loses no finished trial, repeats
none and ends with the same result as an uninterrupted run; worker processes and batching change
nothing; user errors are one line and exit status 2.
"""
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

HERE = Path(__file__).resolve().parent.parent.parent / "flocking_core" / "test"  # the optimiser's test helpers
sys.path.insert(0, str(HERE))

from test_optimize_experiment import bad  # type: ignore[import-not-found]  # noqa: E402  (on sys.path above)
from test_optimize_runner import snapshot  # type: ignore[import-not-found]  # noqa: E402  (on sys.path above)


def env():
    """Return an environment whose subprocess imports the very files this process imported.

    Same import path order: numba caches compiled code per source path, so another path to the same
    file may load other code.
    """
    import flocking_core

    e = dict(os.environ)
    paths = [str(HERE), *e.get("PYTHONPATH", "").split(os.pathsep),
             str(Path(flocking_core.__file__).parent.parent)]  # last resort, not resolved
    e["PYTHONPATH"] = os.pathsep.join(dict.fromkeys(p for p in paths if p))
    return e


def optimize(db, *extra):
    return [sys.executable, "-m", "flock_cli", "optimize", "--experiment", "smoke", "--db", str(db),
            "--quiet", *extra]


def rows(db):
    try:
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=5)
        try:
            return con.execute("SELECT COUNT(*) FROM trials").fetchone()[0]
        finally:
            con.close()
    except sqlite3.Error:
        return 0


def kill_part_way(cmd, db, at_rows, limit_s=120.0):
    proc = subprocess.Popen(cmd, env=env(), stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    t0 = time.time()
    try:
        while proc.poll() is None and time.time() - t0 < limit_s:
            if rows(db) >= at_rows:
                proc.send_signal(signal.SIGKILL)
                break
            time.sleep(0.01)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    return proc.returncode


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """smoke.yaml run to the end, uninterrupted, in this process on the batch engine."""
    pytest.importorskip("flocking_core.trial.engine")
    from flocking_core.optimize.backends import InlineBackend, engine_evaluate
    from flocking_core.optimize.experiment_file import load_experiment
    from flocking_core.optimize.runner import run_experiment

    db = tmp_path_factory.mktemp("ref") / "ref.sqlite"
    run_experiment(load_experiment("smoke"), str(db), InlineBackend(engine_evaluate), chunk_size=4096)
    return snapshot(db, "smoke")


def test_kill_and_resume_with_the_batch_engine(tmp_path, reference):
    """SIGKILL part-way through ``optimize --experiment smoke``, then the same command again."""
    ref_trials, ref_runs, _ = reference
    assert all(r["done"] for r in ref_runs.values())
    cut = tmp_path / "cut.sqlite"
    extra = ["--chunk-size", "24"]
    rc = kill_part_way(optimize(cut, *extra), cut, len(ref_trials) // 3)
    assert rc == -signal.SIGKILL, f"the run ended (rc {rc}) before it could be killed"
    stored = rows(cut)
    assert 0 < stored < len(ref_trials)
    out = subprocess.run(optimize(cut, *extra), env=env(), capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    trials, runs, sessions = snapshot(cut, "smoke")
    assert set(trials) == set(ref_trials)  # nothing lost
    assert trials == ref_trials and runs == ref_runs  # same trials, same final result
    assert len(sessions) == 2 and sessions[0]["end"] is None  # the killed session never ended
    assert sessions[1]["trials_replayed"] == stored
    assert sessions[0]["trials_evaluated"] + sessions[1]["trials_evaluated"] == len(ref_trials)  # none repeated


def test_batching_and_workers_do_not_change_results_on_the_batch_engine(tmp_path, reference):
    from flocking_core.optimize.backends import ProcessBackend, engine_evaluate
    from flocking_core.optimize.experiment_file import load_experiment
    from flocking_core.optimize.runner import run_experiment

    ref_trials, ref_runs, _ = reference
    pool = ProcessBackend(engine_evaluate, 2)
    try:  # small chunks, two worker processes, speculative race iterations
        run_experiment(load_experiment("smoke"), str(tmp_path / "b.sqlite"), pool, chunk_size=5, lookahead=3)
    finally:
        pool.close()
    trials, runs, _ = snapshot(tmp_path / "b.sqlite", "smoke")
    assert runs == ref_runs
    assert set(ref_trials) <= set(trials) and all(trials[k] == v for k, v in ref_trials.items())


def test_user_errors_are_one_line_with_status_2(tmp_path, capsys):
    from flock_cli.optimize_cli import main

    db = str(tmp_path / "x.sqlite")
    cases = [
        (["optimize", "--experiment", "nope", "--db", db], "no experiment 'nope'"),
        (["optimize", "--experiment", "smoke", "--conditions", "Mars", "--db", db], "no condition 'Mars'"),
        (["optimize", "--experiment", "smoke", "--runs", "9", "--db", db], "--runs must lie in"),
        (["optimize", "--experiment", "smoke", "--workers", "0", "--db", db], "--workers must be >= 1"),
        (["optimize", "--experiment", "smoke", "--evaluator", "nomodule", "--db", db], "--evaluator"),
        (["report", str(tmp_path / "missing.sqlite")], "no results database"),
    ]
    for argv, needle in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        lines = err.strip().splitlines()
        assert len(lines) == 1 and needle in lines[0] and lines[0].startswith("flock "), err
    assert not (tmp_path / "x.sqlite").exists()
    out = subprocess.run([sys.executable, "-m", "flock_cli", "optimize", "--help"], env=env(),
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "--workers" in out.stdout and "--ray" in out.stdout and "resume" in out.stdout


def test_register_adds_both_subcommands():
    import argparse

    from flock_cli.optimize_cli import register

    parser = argparse.ArgumentParser(prog="flock")
    register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["optimize", "--experiment", "paper", "--workers", "3", "--ray", "auto", "--runs", "2",
                              "--conditions", "Obs1F", "Obs2F"])
    assert (args.experiment, args.workers, args.ray, args.runs, args.conditions) == \
        ("paper", 3, "auto", 2, ["Obs1F", "Obs2F"])
    args = parser.parse_args(["report", "results/paper.sqlite", "--out", "rep"])
    assert args.db == "results/paper.sqlite" and args.out == "rep" and callable(args.func)


def test_evaluator_plug_in_and_report_command(tmp_path, capsys):
    from flock_cli.optimize_cli import main

    db = tmp_path / "s.sqlite"
    argv = ["optimize", "--experiment", "smoke", "--db", str(db), "--evaluator", "test_optimize_synthetic:evaluate",
            "--runs", "1"]
    assert main(argv) == 0
    assert "trials evaluated, 0 replayed" in capsys.readouterr().out
    assert main(argv) == 0  # the same command again: everything replayed, nothing evaluated
    assert " 0 trials evaluated" in capsys.readouterr().out
    assert main(["report", str(db), "--out", str(tmp_path / "rep")]) == 0
    assert (tmp_path / "rep" / "report.md").is_file() and (tmp_path / "rep" / "fig5_performance.png").is_file()


def test_bad_file_errors_before_any_trial(tmp_path, monkeypatch):
    """The CLI validates the file before it opens the store or evaluates anything."""
    import yaml

    import flocking_core.optimize.backends as backends
    from flock_cli.optimize_cli import main

    calls: list[tuple[Any, ...]] = []

    def record(*args: Any) -> list[Any]:
        calls.append(args)
        return []

    monkeypatch.setattr(backends, "eval_chunk", record)
    for path, value in ((("grids", "Q"), [1.0]), (("grids", "V"), []), (("optimizer", "eta"), 1.5),
                        (("optimizer", "epsilon"), 1)):
        f = tmp_path / "bad.yaml"
        f.write_text(yaml.safe_dump(bad(path, value)))
        db = tmp_path / "r.sqlite"
        assert main(["optimize", "--experiment", str(f), "--db", str(db), "--quiet"]) == 2
        assert not db.exists() and not calls
