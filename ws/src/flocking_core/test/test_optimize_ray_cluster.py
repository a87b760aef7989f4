"""A real Ray cluster: a head and a worker host started as separate ``ray start`` processes.

The worker host is killed (SIGKILL to its raylet and workers) a third of the way through a run and
another one joins: the store still equals a local run trial for trial, every trial was evaluated
once (sessions' counts), and the run summaries are the same. The hosts are started without our
code on their PYTHONPATH, so the trials reach them only through the job's runtime environment.
Ray advertises the machine's address even when given 127.0.0.1 (it resolves loopback to a
reachable address); the ports are random free ones. About 40 s.
"""
import importlib.util
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

import test_optimize_runner as local  # type: ignore[import-not-found]  # noqa: E402  (on sys.path above)
import test_optimize_synthetic as synth  # type: ignore[import-not-found]  # noqa: E402

from flocking_core.optimize.runner import run_experiment  # noqa: E402

pytestmark = pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="ray not installed")  # slow: conftest

RAY = str(Path(sys.executable).with_name("ray"))
# Node death noticed within ~2 s (Ray's defaults take 15-30 s); read by the head's GCS.
FAST_DEATH = {"RAY_health_check_initial_delay_ms": "1000", "RAY_health_check_period_ms": "500",
              "RAY_health_check_timeout_ms": "1000", "RAY_health_check_failure_threshold": "3"}


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Cluster:
    """``ray start`` processes (each its own process group, killed as a whole)."""

    def __init__(self, temp: str) -> None:
        self.temp, self.port = temp, free_port()
        self.nodes: list[subprocess.Popen] = []
        self.env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "RAY_ADDRESS")}
        self.env["RAY_USAGE_STATS_ENABLED"] = "0"

    @property
    def address(self) -> str:
        return f"127.0.0.1:{self.port}"

    def start(self, *args: str, env: dict = {}) -> subprocess.Popen:  # noqa: B006 (read only)
        log = open(Path(self.temp) / f"node{len(self.nodes)}.log", "w")
        proc = subprocess.Popen([RAY, "start", *args, "--node-ip-address", "127.0.0.1", "--disable-usage-stats",
                                 "--block"], env={**self.env, **env}, stdout=log, stderr=subprocess.STDOUT,
                                start_new_session=True)
        self.nodes.append(proc)
        return proc

    def head(self) -> None:
        self.start("--head", "--port", str(self.port), "--num-cpus", "0", "--include-dashboard", "false",
                   "--temp-dir", self.temp, env=FAST_DEATH)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", self.port)) == 0:
                    return
            time.sleep(0.2)
        raise TimeoutError("the Ray head did not open its port in 60 s")

    def worker(self) -> subprocess.Popen:
        return self.start("--address", self.address, "--num-cpus", "1")

    @staticmethod
    def kill(proc: subprocess.Popen) -> None:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait(timeout=30)

    def stop(self) -> None:
        for proc in reversed(self.nodes):
            self.kill(proc)


def wait_for_cpus(ray, count: int, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while ray.cluster_resources().get("CPU", 0) < count:
        if time.monotonic() > deadline:
            raise TimeoutError(f"the cluster did not reach {count} CPUs in {timeout} s")
        time.sleep(0.2)


def test_a_killed_worker_host_loses_and_repeats_no_trial(tmp_path):
    import ray

    from flocking_core.optimize.ray_backend import RayBackend

    exp = local.experiment()
    local.run(exp, tmp_path / "local.sqlite", chunk_size=8)
    ref_trials, ref_runs, _ = local.snapshot(tmp_path / "local.sqlite", "syn")
    with tempfile.TemporaryDirectory(prefix="fr", dir="/tmp") as temp:  # short: Ray's socket paths
        cluster = Cluster(temp)
        try:
            cluster.head()
            first = cluster.worker()
            backend = RayBackend(synth.slow_evaluate, cluster.address)
            wait_for_cpus(ray, 1)
            killed: dict = {}

            def kill_midway(runner):
                if not killed and runner.stats.evaluated > len(ref_trials) // 3:
                    killed["at"] = runner.stats.evaluated
                    cluster.kill(first)  # raylet and workers, chunks in flight with them
                    cluster.worker()
            try:
                run_experiment(exp, str(tmp_path / "ray.sqlite"), backend, progress=kill_midway, chunk_size=8)
            finally:
                backend.close()
        finally:
            cluster.stop()
    trials, runs, sessions = local.snapshot(tmp_path / "ray.sqlite", "syn")
    assert 0 < killed["at"] < len(ref_trials)
    assert trials == ref_trials and runs == ref_runs
    assert sum(s["trials_evaluated"] for s in sessions) == len(ref_trials)  # each trial evaluated once


def test_a_chunk_ray_gives_up_on_is_submitted_again(tmp_path):
    import functools

    import ray

    from flocking_core.optimize.backends import eval_chunk
    from flocking_core.optimize.ray_backend import RayBackend

    exp = local.experiment(runs=1)
    local.run(exp, tmp_path / "local.sqlite")
    backend = RayBackend(functools.partial(synth.crash_once, str(tmp_path / "crashed")), "local", num_cpus=1)
    backend._remote = ray.remote(num_cpus=1, max_retries=0)(eval_chunk)  # Ray retries nothing: we must
    try:
        run_experiment(exp, str(tmp_path / "ray.sqlite"), backend)
    finally:
        backend.close()
    assert backend.lost == 1  # the first chunk's worker died, and the chunk ran again
    assert local.snapshot(tmp_path / "ray.sqlite", "syn")[:2] == local.snapshot(tmp_path / "local.sqlite", "syn")[:2]
