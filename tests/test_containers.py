"""The simulated swarm in containers (docker/): one container per robot, on a network this test creates.

Runs only where a Docker daemon answers and the image (``flock containers build``) exists; otherwise skipped with
the reason. The swarm's network has a subnet the test names and is removed afterwards with every container.
Checks: a fully matched graph; a lockstep trial scoring exactly what the batch engine scores for the seed, from a
container and from this host (a client of the swarm's discovery server over the bridge); a robot
container killed mid-trial (its robot stops, the trial is scored, the restart policy brings it back and the next
trial has every robot); ``compose stop`` stopping each robot cleanly, before the simulator.
"""
from __future__ import annotations

import os
from typing import Iterator

import pytest

from flock_bench.containers import Swarm, kill_check, stop_check
from flock_testbeds.containers import docker_cli
from flock_testbeds.containers.compose import DEFAULT_IMAGE, SwarmSpec, swarm_graph

ROBOTS = 4
IMAGE = os.environ.get("FLOCK_TEST_IMAGE", DEFAULT_IMAGE)


def _skip_reason() -> str:
    reason = docker_cli.available()
    if reason:
        return reason
    if docker_cli.run(["docker", "image", "inspect", IMAGE], check=False).returncode != 0:
        return f"image {IMAGE} not built (flock containers build)"
    try:
        docker_cli.compose_command()
    except docker_cli.DockerError as error:
        return str(error)
    return ""


pytestmark = pytest.mark.skipif(bool(_skip_reason()), reason=_skip_reason() or "docker ready")


@pytest.fixture(scope="module")
def swarm() -> Iterator[Swarm]:
    """Yield a 4-robot obs1 swarm (batch physics, lockstep) on subnet 172.28.<pid>.0/24; remove it afterwards."""
    subnet = f"172.28.{100 + os.getpid() % 100}.0/24"
    graph = swarm_graph(robots=ROBOTS, world="obs1", backend="batch", mode="lockstep")
    spec = SwarmSpec(graph=graph, subnet=subnet, image=IMAGE)
    running = Swarm(spec, f"flocktest{os.getpid()}")
    try:
        running.compose("up", "-d", timeout=600)
        ready = running.probe("ready", "--robots", str(ROBOTS), "--timeout", "90")
        assert ready["ready"], ready
        yield running
    finally:
        running.compose("down", "--volumes", "--timeout", "5", timeout=600)
        networks = docker_cli.run(["docker", "network", "ls", "--format", "{{.Name}}"]).stdout.split()
        assert not [n for n in networks if n.startswith(running.project)], "the test's network was not removed"


def test_lockstep_trial_in_containers_scores_what_the_batch_engine_scores(swarm: Swarm) -> None:
    from flocking_core.ld.params import LDParams
    from flocking_core.trial.engine import BatchEngine
    from flocking_core.trial.spec import TrialSpec
    from flocking_core.world.layout import with_robot_count

    result = swarm.probe("trial", "--world", "obs1", "--seed", "3", "--theta", "0.005")
    assert result["ok"], result
    engine = BatchEngine(with_robot_count("obs1", ROBOTS))
    expected = engine.run([TrialSpec(params=LDParams.default(), theta=0.005, seed=3)])[0]
    assert result["C"] == expected.C
    assert result["T"] == pytest.approx(expected.T)


def test_a_trial_run_from_the_host_joins_the_containerised_graph(swarm: Swarm) -> None:
    import json
    import subprocess
    import sys

    from flock_bringup.discovery import client_env

    env = dict(os.environ, **client_env(server=swarm.spec.server_address(), super_client=True),
               FASTDDS_BUILTIN_TRANSPORTS="UDPv4")
    done = subprocess.run([sys.executable, "-m", "flock_cli", "run-trial", "--world", "obs1", "--seed", "3",
                           "--theta", "0.005", "--json", "--find-timeout", "15"], env=env, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["graph"] == "running" and result["completed"] is not None
    assert result["C"] == swarm.probe("trial", "--world", "obs1", "--seed", "3", "--theta", "0.005")["C"]


def test_a_killed_robot_container_stops_its_robot_and_rejoins(swarm: Swarm) -> None:
    figures = kill_check(swarm, robot=1, seed=11, theta=0.0)
    assert figures["trial_scored"], figures
    assert figures["killed_robot_failed"] and figures["killed_robot_cause"] == "watchdog", figures
    assert figures["restart_count"] >= 1 and figures["rejoined"], figures
    assert figures["next_trial_completed"] and figures["next_trial_watchdog_failures"] == 0, figures


def test_compose_stop_stops_each_robot_cleanly_before_the_simulator(swarm: Swarm) -> None:
    figures = stop_check(swarm)
    assert figures["exit_codes"] == [0], figures
    assert figures["robots_stopped_before_sim"], figures
    assert figures["robots_logged_stop"] == ROBOTS, figures
    assert figures["stop_s"] < swarm.spec.grace_s * 3, figures
