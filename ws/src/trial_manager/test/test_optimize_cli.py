"""The optimise command end to end: killed with SIGKILL part-way and resumed with the same command,
it loses no finished trial, repeats none and ends with the same result as an uninterrupted run
(real batch engine on smoke.yaml, and the synthetic objective through --evaluator); user errors
are one line and exit status 2."""
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
SRC = HERE.parent.parent  # ws/src
sys.path.insert(0, str(HERE))

from test_optimize_runner import snapshot  # noqa: E402


def env():
    e = dict(os.environ)
    paths = [str(HERE), str(SRC / "trial_manager"), str(SRC / "ld_flocking"), str(SRC / "swarm_sim")]
    e["PYTHONPATH"] = os.pathsep.join(paths + [e.get("PYTHONPATH", "")])
    return e


def optimize(db, *extra):
    return [sys.executable, "-m", "trial_manager.optimize", "optimize", "--experiment", "smoke", "--db", str(db),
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


def check_kill_and_resume(tmp_path, extra, at_rows):
    ref, cut = tmp_path / "ref.sqlite", tmp_path / "cut.sqlite"
    out = subprocess.run(optimize(ref, *extra), env=env(), capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    ref_trials, ref_runs, _ = snapshot(ref, "smoke")
    assert all(r["done"] for r in ref_runs.values())
    rc = kill_part_way(optimize(cut, *extra), cut, at_rows)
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


def test_kill_and_resume_with_the_synthetic_evaluator(tmp_path):
    check_kill_and_resume(tmp_path, ["--evaluator", "test_optimize_synthetic:slow_evaluate", "--chunk-size", "16"], 150)


def test_kill_and_resume_with_the_batch_engine(tmp_path):
    pytest.importorskip("trial_manager.engine")
    check_kill_and_resume(tmp_path, ["--chunk-size", "24"], 250)


def test_user_errors_are_one_line_with_status_2(tmp_path):
    cases = [
        (["optimize", "--experiment", "nope", "--db", str(tmp_path / "x.sqlite")], "no experiment 'nope'"),
        (["optimize", "--experiment", "smoke", "--conditions", "Mars", "--db", str(tmp_path / "x.sqlite")], "no condition 'Mars'"),
        (["optimize", "--experiment", "smoke", "--runs", "9", "--db", str(tmp_path / "x.sqlite")], "--runs must lie in"),
        (["optimize", "--experiment", "smoke", "--evaluator", "nomodule", "--db", str(tmp_path / "x.sqlite")], "--evaluator"),
        (["report", str(tmp_path / "missing.sqlite")], "no results database"),
    ]
    for argv, needle in cases:
        out = subprocess.run([sys.executable, "-m", "trial_manager.optimize", *argv], env=env(),
                             capture_output=True, text=True, timeout=120)
        assert out.returncode == 2, (argv, out.stderr)
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and needle in lines[0] and "Traceback" not in out.stderr, out.stderr
    out = subprocess.run([sys.executable, "-m", "trial_manager.optimize", "optimize", "--help"], env=env(),
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and "--workers" in out.stdout and "--ray" in out.stdout and "resume" in out.stdout


def test_register_adds_both_subcommands():
    import argparse

    from trial_manager.optimize.cli import register

    parser = argparse.ArgumentParser(prog="flock")
    register(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["optimize", "--experiment", "paper", "--workers", "3", "--ray", "auto", "--runs", "2",
                              "--conditions", "Obs1F", "Obs2F"])
    assert (args.experiment, args.workers, args.ray, args.runs, args.conditions) == ("paper", 3, "auto", 2, ["Obs1F", "Obs2F"])
    args = parser.parse_args(["report", "results/paper.sqlite", "--out", "rep"])
    assert args.db == "results/paper.sqlite" and args.out == "rep" and callable(args.func)
