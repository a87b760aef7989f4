"""The real-robot protocol (Fig. 8) in short, through the real graph and TrialClient.

2 N values x 2 trials x NF/F, 20 s trials, the `real` world's 10 robots, the batch backend, the
simulator, trial manager and LD nodes as processes.

- the results file: a header and one line per trial, every cell once;
- resume: trials lost to a kill (and a torn last line) are run again, nothing else is repeated;
- the ANOVA rows and the figure; `flock real-protocol` on a finished run prints the ANOVA without
  starting a graph; user errors are one line, exit 2.
DDS traffic stays on this host on a ROS_DOMAIN_ID derived from this process's id.
"""
from __future__ import annotations

import json
import math
from pathlib import Path

import pytest

from flock_studies import real_protocol as rp
from flocking_core.trial.task import F_DEFAULT_THETA

TIMEOUT = 20.0  # s of simulated time per trial


@pytest.fixture(scope="module")
def client(ros_env_factory):
    from flock_bringup.graph import Graph, GraphConfig
    from trial_manager.client import TrialClient

    with ros_env_factory(67):
        graph = Graph(GraphConfig(world="real", backend="batch")).start()
        trial_client = None
        try:
            trial_client = TrialClient(timeout=30.0)
            trial_client.wait_ready(10, timeout=90.0)
            yield trial_client
        finally:
            if trial_client is not None:
                trial_client.close()
            graph.stop()


def _config(out: Path) -> rp.ProtocolConfig:
    return rp.ProtocolConfig(n_values=(0, 4), trials_per_n=2, thetas=(0.0, F_DEFAULT_THETA), timeout=TIMEOUT,
                             backend="batch", out=str(out))


def _lines(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text(encoding="utf-8").splitlines() if line.strip()]


def test_protocol_results_resume_analysis_and_figure(client, tmp_path, capsys):
    config = _config(tmp_path)
    progress: list[str] = []
    records = rp.run_protocol(config, client=client, progress=progress.append)
    path = tmp_path / rp.RESULTS_FILE
    lines = _lines(path)
    assert lines[0]["type"] == "header" and lines[0]["config"]["backend"] == "batch"
    trials = [e for e in lines if e["type"] == "trial"]
    assert len(trials) == len(records) == 8
    assert len({t["key"] for t in trials}) == 8
    assert {(t["theta"], t["N"]) for t in trials} == {(th, n) for th in (0.0, F_DEFAULT_THETA) for n in (0, 4)}
    assert all(t["seed"] == 1 + t["k"] and math.isfinite(t["C"]) and t["T"] <= TIMEOUT + 1e-6 for t in trials)
    assert sum(line.startswith("[") for line in progress) == 8

    # a kill after 6 trials, in the middle of writing the 7th line
    text = path.read_text(encoding="utf-8").splitlines(keepends=True)
    path.write_text("".join(text[:7]) + text[7][:25], encoding="utf-8")
    progress.clear()
    resumed = rp.run_protocol(config, client=client, progress=progress.append)
    ran = [line for line in progress if line.startswith("[")]
    assert len(ran) == 2, progress
    trials2 = [e for e in _lines(path) if e["type"] == "trial"]
    assert len(trials2) == 8 and len({t["key"] for t in trials2}) == 8
    assert trials2[:6] == trials[:6]  # the kept trials are untouched
    # same seed, same world, same parameters: the rerun trials give the same result (lockstep, batch)
    assert [t["C"] for t in trials2[6:]] == pytest.approx([t["C"] for t in trials[6:]])
    assert [r["key"] for r in resumed] == [r["key"] for r in records]

    progress.clear()
    rp.run_protocol(config, client=client, progress=progress.append)
    assert not [line for line in progress if line.startswith("[")]

    rows, figure = rp.finish(config, resumed)
    names = [r["comparison"] for r in rows]
    assert names[:3] == ["N=4 vs N=0 (NF)", "N=4 vs N=0 (F)", "N=4 vs N=0 (pooled over theta)"]
    assert "F vs NF (pooled over N)" in names and "F vs NF (N=4)" in names
    pooled = rows[names.index("F vs NF (pooled over N)")]
    assert pooled["n_a"] == pooled["n_b"] == 4
    for row in rows:
        assert row["significant"] is None or (0.0 <= row["p"] <= 1.0 and row["significant"] == (row["p"] < 0.01))
    assert figure.exists() and figure.stat().st_size > 5000 and figure.read_bytes()[:4] == b"\x89PNG"
    assert json.loads((tmp_path / rp.ANOVA_FILE).read_text()) == json.loads(json.dumps(rows))

    # the CLI on the finished run: prints the ANOVA; needs no graph (nothing left to run)
    from flock_cli.cli import main

    figure.unlink()
    status = main(["real-protocol", "--n-values", "0", "4", "--trials-per-n", "2", "--timeout", str(TIMEOUT),
                   "--backend", "batch", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert status == 0
    assert "0 to run" in out and "graph up" not in out
    assert "ANOVA" in out and "| N=4 vs N=0 (NF) |" in out and "| F vs NF (pooled over N) |" in out
    assert figure.exists()

    # resuming with another configuration is refused in one line
    status = main(["real-protocol", "--n-values", "0", "4", "--trials-per-n", "2", "--timeout", "30",
                   "--backend", "batch", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert status == 2 and len(err.strip().splitlines()) == 1 and "another configuration" in err


@pytest.mark.parametrize("argv, message", [
    (["--n-values", "12"], "integer in 0..9"),
    (["--trials-per-n", "0"], "at least 1"),
    (["--thetas", "1.5"], "in [0, 1]"),
    (["--timeout", "-1"], "positive"),
    (["--world", "nowhere"], "nowhere"),
])
def test_user_errors_are_one_line(tmp_path, capsys, argv, message):
    from flock_cli.cli import main

    status = main(["real-protocol", "--out", str(tmp_path), *argv])
    err = capsys.readouterr().err
    assert status == 2 and len(err.strip().splitlines()) == 1 and message in err
    assert not (tmp_path / rp.RESULTS_FILE).exists()
