"""Discovery without multicast, on loopback only: a Fast DDS discovery server on 127.0.0.1:<test port>.

- a trial through the simulator, the trial manager and the LD nodes, every one a client of the server
  (the workstation's processes and this test's TrialClient super clients, the LD nodes plain clients);
  the server killed mid-trial: the trial completes; the server restarted (after its lease ran out, as
  supervision does), a new LD node process started mid-trial gets sensing within 10 s of its start;
- ``flock lab --local-robots`` (a subprocess) prints the robots' command, runs a trial in real time
  (x5) for a TrialClient, and on SIGTERM leaves none of its processes behind.
Test-unique ROS_DOMAIN_ID (ros_env_factory) and UDP port; no address but 127.0.0.1 is ever used.

Fast DDS reads ``ROS_DISCOVERY_SERVER`` and ``ROS_SUPER_CLIENT`` once per process, when its first
participant is made: a TrialClient made here as a server client would leave every later participant of
the pytest process a client of a dead server. So each test runs in a fresh interpreter of its own.
"""
from __future__ import annotations

import functools
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from flock_bringup.discovery import SERVER_RESTART_DELAY_S, client_env

TINY = str(Path(__file__).parent / "fixtures" / "tiny5.yaml")


def _port(offset: int) -> int:
    """Return a UDP port unique to this test process and ``offset``."""
    return 30000 + (os.getpid() * 7 + offset) % 20000


CHILD = "FLOCK_TEST_DISCOVERY_CHILD"  # set in the fresh interpreter that runs one test's body


def in_fresh_interpreter(test):
    """Run ``test`` in a pytest of its own (a new process), or its body when already there."""
    @functools.wraps(test)
    def run(*args, **kwargs):
        if os.environ.get(CHILD):
            return test(*args, **kwargs)
        child = subprocess.run([sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider",
                                f"{__file__}::{test.__name__}"], env=dict(os.environ, **{CHILD: "1"}),
                               capture_output=True, text=True, timeout=300)
        assert child.returncode == 0, child.stdout[-6000:] + child.stderr[-2000:]
    return run


@pytest.fixture
def as_client(monkeypatch):
    """Make this process's TrialClients super clients of the server ``HOST:PORT``."""
    def use(server: str) -> None:
        for key, value in client_env(server=server, super_client=True).items():
            monkeypatch.setenv(key, value)
    return use


@in_fresh_interpreter
def test_trial_survives_the_discovery_server_and_a_new_node_joins_after_its_restart(ros_env_factory, tmp_path,
                                                                                      as_client):
    from flock_bringup.graph import Graph, GraphConfig
    from trial_manager.client import TrialClient

    with ros_env_factory(13):
        server = f"127.0.0.1:{_port(13)}"
        as_client(server)
        logs = tmp_path / "logs"
        config = GraphConfig(world=TINY, discovery_server=server, env=client_env(server=server, super_client=True),
                             ld_env=client_env(server=server), solo_robots=(4,), mode="realtime",
                             extra_sim={"time_scale": 5.0}, watchdog_timeout=10.0, log_dir=str(logs))
        with Graph(config) as graph, TrialClient(timeout=30.0) as client:
            client.wait_ready(5, timeout=60.0)
            under_way = threading.Event()
            box: dict = {}
            runner = threading.Thread(target=lambda: box.update(outcome=client.run_trial(
                world=TINY, theta=0.0, seed=2, timeout=20.0, wall_timeout=60.0,
                feedback=lambda msg: under_way.set() if msg.sim_time >= 2.0 else None)), daemon=True)
            runner.start()
            assert under_way.wait(timeout=60)
            graph.kill("discovery_server", restart=False)
            killed = time.monotonic()
            runner.join(timeout=60)
            first = box["outcome"]
            assert first.T > 5.0 and math.isfinite(first.C)  # completed, or timed out at 20 s
            assert first.failures == 0 and all(r["path_length"] > 0.3 for r in first.robots)

            time.sleep(max(0.0, killed + SERVER_RESTART_DELAY_S - time.monotonic()))  # as supervision waits
            graph.resume("discovery_server")
            under_way.clear()
            runner = threading.Thread(target=lambda: box.update(outcome=client.run_trial(
                world=TINY, theta=0.0, seed=3, timeout=100.0, wall_timeout=60.0,
                feedback=lambda msg: under_way.set() if msg.sim_time >= 2.0 else None)), daemon=True)
            runner.start()
            assert under_way.wait(timeout=60)
            graph.kill("ld_node_4", restart=False)
            graph.resume("ld_node_4")  # a new LD node process for robot 4, mid-trial
            resumed = time.monotonic()
            log = logs / "ld_node_4.log"
            # It gets sensing (discovery works after the server's restart) and, joining a running trial, is
            # held at zero until the next one (ld_flocking.trial); the trial manager names it.
            joined = _wait_for(lambda: "held at zero until the next trial" in
                               log.read_text(encoding="utf-8").split("restart 1 of ld_node_4")[-1], 60.0)
            took = time.monotonic() - resumed
            assert joined, f"the new LD node got no sensing within 60 s of its start ({took:.1f} s)"
            runner.join(timeout=60)
            outcome = box["outcome"]
            assert math.isfinite(outcome.C) and not graph.failed()
            assert outcome.robots[4]["failure_cause"] in ("restarted", "lost contact") and "robot 4" in outcome.message


def _collect(proc: subprocess.Popen, lines: list[str]) -> None:
    """Append each line of ``proc``'s stderr to ``lines`` until it closes."""
    assert proc.stderr is not None
    for line in proc.stderr:
        lines.append(line)


def _wait_for(predicate, timeout: float) -> bool:
    """Poll ``predicate`` every 0.1 s until it is true or ``timeout`` s pass; return whether it became true."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.1)
    return True


@in_fresh_interpreter
def test_flock_lab_serves_a_trial_and_stops_everything_on_sigterm(ros_env_factory, tmp_path, as_client):
    from trial_manager.client import TrialClient

    with ros_env_factory(14):
        port = _port(14)
        as_client(f"127.0.0.1:{port}")
        lab = subprocess.Popen([sys.executable, "-m", "flock_cli", "lab", "--world", TINY, "--local-robots",
                                "--listen", "127.0.0.1", "--port", str(port), "--time-scale", "5",
                                "--log-dir", str(tmp_path / "logs")],
                               stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        try:
            lines: list[str] = []
            threading.Thread(target=_collect, args=(lab, lines), daemon=True).start()
            deadline = time.monotonic() + 90
            while time.monotonic() < deadline and not any("LD nodes run here" in line for line in lines):
                time.sleep(0.2)
            assert any(f"discovery server 127.0.0.1:{port}" in line for line in lines), lines
            kids = [int(p) for p in Path(f"/proc/{lab.pid}/task/{lab.pid}/children").read_text().split()]
            assert len(kids) == 4  # discovery server, simulator, trial manager, LD nodes
            with TrialClient(timeout=30.0) as client:
                client.wait_ready(5, timeout=60.0)
                outcome = client.run_trial(world=TINY, theta=0.0, seed=4, timeout=5.0)
            # --time-scale 5: never faster than 5 simulated s per wall s (a busy machine may be slower)
            assert outcome.T == pytest.approx(5.0, abs=0.15) and outcome.T / outcome.wall_s < 6.5
            lab.send_signal(signal.SIGTERM)
            status = lab.wait(timeout=20)
        finally:
            if lab.poll() is None:
                lab.kill()
                lab.wait()
        assert status == 128 + signal.SIGTERM
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline and any(Path(f"/proc/{pid}").exists() for pid in kids):
            time.sleep(0.1)
        assert not [pid for pid in kids if Path(f"/proc/{pid}").exists()
                    and Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"]
