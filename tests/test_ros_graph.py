"""The ROS 2 graph end to end, driven through TrialClient.

A 5-robot world written here, the simulator (batch backend, lockstep), the trial manager and the LD
nodes as processes:

- end to end: a short trial through the action, its result, and its MCAP bag opened with `mcap`
  and `rosbags` (topics and message counts);
- fidelity: the graph's cost equals the batch engine's for the same world, parameters and seed;
- bad input on every service, the action and the parameters: refused with a reason, nodes stay
  up, the next valid request works; set_failure_rate changes the running trial's theta and is
  refused between trials;
- a killed LD node (its own process, SIGKILL mid-trial): the watchdog stops its robot, the trial
  still ends and is scored.
DDS traffic stays on this host on a ROS_DOMAIN_ID derived from this process's id; every wait is bounded.
"""
from __future__ import annotations

import json
import math
import os
import threading
import time
from pathlib import Path
from typing import Any

import pytest

WORLD_YAML = """\
name: tiny5
description: Five robots, a 4 m arena, one cylinder between A and B (test world).
arena_side: 4.0
robots: 5
start_area: {corner: [0.0, 0.0], size: 1.2}
goal_area: {corner: [2.8, 2.8], size: 1.2}
cylinders:
  - {x: 2.0, y: 2.0, radius: 0.24}
segments: []
"""
TRIAL_TIMEOUT = 40.0  # s of simulated time


@pytest.fixture(scope="module")
def ros_env(ros_env_factory):
    with ros_env_factory(41):
        yield


@pytest.fixture(scope="module")
def world_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("world") / "tiny5.yaml"
    path.write_text(WORLD_YAML, encoding="utf-8")
    return str(path)


def _start(config):
    from flock_bringup.graph import Graph
    from trial_manager.client import TrialClient

    graph = Graph(config).start()
    client = TrialClient(timeout=30.0)
    try:
        client.wait_ready(5, timeout=60.0)
    except Exception:
        client.close()
        graph.stop()
        raise
    return graph, client


@pytest.fixture(scope="module")
def graph(ros_env, world_file, tmp_path_factory):
    from flock_bringup.graph import GraphConfig

    record = tmp_path_factory.mktemp("bags")
    config = GraphConfig(world=world_file, record_dir=str(record), log_dir=str(record / "logs"), watchdog_timeout=3.0)
    graph, client = _start(config)
    yield graph, client, record
    client.close()
    graph.stop()


def _decode(reader: Any, raw: bytes, msgtype: str) -> Any:
    """Decode a bag message as its rosbags dataclass (its fields as in the .msg)."""
    return reader.deserialize(raw, msgtype)


def test_end_to_end_trial_and_bag(graph, world_file):
    from mcap.reader import make_reader
    from rosbags.highlevel import AnyReader

    proc, client, record = graph
    outcome = client.run_trial(world=world_file, theta=0.0, seed=2, timeout=TRIAL_TIMEOUT)
    assert 0 < outcome.T <= TRIAL_TIMEOUT
    assert math.isfinite(outcome.C) and outcome.C > 0
    assert outcome.failures == 0 and len(outcome.robots) == 5
    cycles = int(round(outcome.T / 0.1))
    assert outcome.completed == any(r["reached_goal"] for r in outcome.robots)
    # scored from the simulator's /robot_poses; the replay on its ground truth agrees to the last bit
    assert outcome.pose_source == "swarm_sim" and outcome.true_C == outcome.C
    assert outcome.tracking is not None and outcome.tracking["id_switches"] == 0

    bag = Path(outcome.bag_path)
    mcaps = list(bag.glob("*.mcap"))
    assert len(mcaps) == 1 and (bag / "metadata.yaml").exists()
    counts: dict[str, int] = {}
    with open(mcaps[0], "rb") as handle:
        for _, channel, _ in make_reader(handle).iter_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    assert counts["/sim/poses"] == cycles + 1  # the start poses and one per cycle
    for k in range(5):
        assert counts[f"/robot_{k}/cmd_wheels"] >= cycles  # re-sent inputs may be answered twice
    assert counts["/trial/result"] == 1 and counts["/trial/status"] >= 1

    with AnyReader([bag]) as reader:
        poses = [c for c in reader.connections if c.topic == "/sim/poses"]
        first = next(reader.messages(connections=poses))
        msg = _decode(reader, first[2], first[0].msgtype)
        assert len(msg.poses) == 5
        for k in range(5):  # one command per robot and cycle, told apart by its stamp
            commands = [c for c in reader.connections if c.topic == f"/robot_{k}/cmd_wheels"]
            stamps = {(m.header.stamp.sec, m.header.stamp.nanosec) for m in
                      (_decode(reader, raw, conn.msgtype) for conn, _, raw in reader.messages(connections=commands))}
            assert len(stamps) == cycles
        result = [c for c in reader.connections if c.topic == "/trial/result"]
        raw = next(reader.messages(connections=result))
        summary = json.loads(_decode(reader, raw[2], raw[0].msgtype).data)
    assert summary["C"] == pytest.approx(outcome.C, rel=1e-12)
    lines = (record / "results.jsonl").read_text(encoding="utf-8").splitlines()
    assert json.loads(lines[-1])["bag_path"] == outcome.bag_path


def test_fidelity_with_batch_engine(graph, world_file):
    from flocking_core.ld.params import LDParams
    from flocking_core.trial.engine import BatchEngine
    from flocking_core.trial.spec import TrialSpec

    _, client, _ = graph
    params = LDParams.default().replace(V=0.25, N=3)
    spec = TrialSpec(params=params, theta=0.05, seed=5, timeout=TRIAL_TIMEOUT)
    expected = BatchEngine(world_file).run([spec])[0]
    outcome = client.run_trial(world=world_file, theta=spec.theta, seed=spec.seed, timeout=spec.timeout, params=params)
    assert outcome.C == pytest.approx(expected.C, rel=1e-6)
    assert outcome.T == pytest.approx(expected.T, rel=1e-9)
    assert outcome.failures == expected.failures
    client.set_ld_parameters(**LDParams.default().as_dict())


def test_goal_without_parameters_runs_and_records_the_nodes_own(graph, world_file):
    """A goal without parameters runs with the LD nodes' ROS parameters, and the record says so."""
    from flocking_core.ld.params import LDParams
    from flocking_core.trial.engine import BatchEngine
    from flocking_core.trial.spec import TrialSpec

    _, client, record = graph
    params = LDParams.default().replace(V=0.25, N=3)
    try:
        assert all(r.success for r in client.set_ld_parameters(V=0.25, N=3))
        expected = BatchEngine(world_file).run([TrialSpec(params=params, theta=0.0, seed=7, timeout=TRIAL_TIMEOUT)])[0]
        outcome = client.run_trial(world=world_file, theta=0.0, seed=7, timeout=TRIAL_TIMEOUT)
        assert outcome.C == pytest.approx(expected.C, rel=1e-6)
        line = json.loads((record / "results.jsonl").read_text(encoding="utf-8").splitlines()[-1])
        assert line["params_source"] == "nodes" and line["params"] == params.as_dict()
        # robots that disagree: the record lists each robot's set
        assert all(r.success for r in client.set_ld_parameters(robots=[1], V=0.2))
        client.run_trial(world=world_file, theta=0.0, seed=7, timeout=TRIAL_TIMEOUT)
        line = json.loads((record / "results.jsonl").read_text(encoding="utf-8").splitlines()[-1])
        assert line["params"] is None and [p["V"] for p in line["params_by_robot"]] == [0.25, 0.2, 0.25, 0.25, 0.25]
    finally:
        client.set_ld_parameters(**LDParams.default().as_dict())


def test_bad_input_refused_and_graph_stays_up(graph, world_file):
    from trial_manager.client import TrialRejected

    proc, client, record = graph
    # services, no trial running
    assert not client.inject_failure(99).success
    for theta in (1.5, -0.1, float("nan")):
        reply = client.set_failure_rate(theta)
        assert not reply.success and "theta must be" in reply.message
    reply = client.set_failure_rate(0.5)  # a goal carries its own theta: nothing to change between trials
    assert not reply.success and "no trial is running" in reply.message
    with pytest.raises(TrialRejected, match="world"):
        client.reposition(1, world="no_such_world")
    # parameters on every LD node
    for values in ({"V": float("nan")}, {"V": 99.0}, {"K0": -1.0}, {"N": 2.5}, {"Q": 1.0}):
        replies = client.set_ld_parameters(**values)
        assert replies and not any(r.success for r in replies), values
        assert all(r.message for r in replies)
    # the action
    for goal, reason in (({"world": "no_such_world"}, "world"), ({"theta": 2.0}, "theta"),
                         ({"theta": float("nan")}, "theta"), ({"timeout": -1.0}, "timeout"), ({"seed": -1}, "seed"),
                         ({"params": {"V": 5.0}}, "V"),
                         ({"params": {"C": float("nan")}}, "C")):
        args = {"world": world_file, "theta": 0.0, "seed": 1, "timeout": 5.0, **goal}
        with pytest.raises(TrialRejected, match=reason):
            client.run_trial(**args)
    assert not proc.failed()
    # the next valid requests work
    assert all(r.success for r in client.set_ld_parameters(V=0.2))
    assert client.reposition(3).shape == (5, 3)
    # an injected failure during a trial (a second client runs the trial), unknown id refused
    box: dict = {}
    runner = threading.Thread(target=lambda: box.update(outcome=_run_with_new_client(world_file)), daemon=True)
    runner.start()
    deadline = time.monotonic() + 30
    reply = client.inject_failure(1)
    while not reply.success and "no trial" in reply.message and time.monotonic() < deadline:
        time.sleep(0.05)
        reply = client.inject_failure(1)
    assert reply.success, reply.message
    rate = client.set_failure_rate(1.0)  # the running trial's theta: every working robot fails, up to the cap
    assert rate.success, rate.message
    bad = client.inject_failure(7)
    assert not bad.success and "does not exist" in bad.message
    runner.join(timeout=120)
    outcome = box["outcome"]
    # robot 1 injected, then robot 0 (first by index) at the next failure period; the cap is 2 of 5
    assert outcome.failures == 2 and outcome.robots[1]["failed"] and outcome.robots[0]["failed"]
    line = json.loads((record / "results.jsonl").read_text(encoding="utf-8").splitlines()[-1])
    assert line["theta"] == 0.0 and [theta for _, theta in line["theta_changes"]] == [1.0]  # the record says so
    assert not proc.failed()


def _run_with_new_client(world_file):
    from trial_manager.client import TrialClient

    with TrialClient() as other:
        return other.run_trial(world=world_file, theta=0.0, seed=4, timeout=TRIAL_TIMEOUT)


def test_killed_ld_node_is_stopped_by_watchdog(ros_env, world_file, tmp_path, monkeypatch):
    from flock_bringup.graph import GraphConfig

    # A domain of its own: the module's graph is still up.
    monkeypatch.setenv("ROS_DOMAIN_ID", str(1 + (int(os.environ["ROS_DOMAIN_ID"]) + 50) % 100))
    config = GraphConfig(world=world_file, log_dir=str(tmp_path / "logs"), watchdog_timeout=1.0, solo_robots=(3,))
    graph, client = _start(config)
    try:
        box: dict = {}
        under_way = threading.Event()

        def feedback(msg) -> None:
            if msg.sim_time >= 3.0:
                under_way.set()

        runner = threading.Thread(target=lambda: box.update(outcome=client.run_trial(
            world=world_file, theta=0.0, seed=6, timeout=TRIAL_TIMEOUT, feedback=feedback)), daemon=True)
        runner.start()
        assert under_way.wait(timeout=60)
        graph.kill("ld_node_3")
        runner.join(timeout=120)
        outcome = box["outcome"]
        assert outcome.robots[3]["failed"] and outcome.robots[3]["failure_time"] > 0
        assert outcome.failures >= 1 and math.isfinite(outcome.C) and outcome.T > 0
        log = (tmp_path / "logs" / "swarm_sim.log").read_text(encoding="utf-8")
        assert "watchdog: robot 3" in log
        assert not [name for name in graph.failed() if name != "ld_node_3"]
    finally:
        client.close()
        graph.stop()


def test_realtime_mode_runs_at_wall_clock_pace(ros_env, world_file, tmp_path, monkeypatch):
    """Real time: the simulator steps every dt of wall time with the latest commands.

    The robots drive and the trial is scored (paper-style flocking on a clock, as on the real robots).
    """
    from flock_bringup.graph import GraphConfig

    monkeypatch.setenv("ROS_DOMAIN_ID", str(1 + (int(os.environ["ROS_DOMAIN_ID"]) + 25) % 100))
    config = GraphConfig(world=world_file, log_dir=str(tmp_path / "logs"), mode="realtime", watchdog_timeout=1.0)
    graph, client = _start(config)
    try:
        outcome = client.run_trial(world=world_file, theta=0.0, seed=3, timeout=6.0)
        assert outcome.T == pytest.approx(6.0, abs=0.15) and math.isfinite(outcome.C)
        assert outcome.T / outcome.wall_s < 1.3  # paced by the wall clock, not as fast as possible (or slower: busy)
        assert all(r["path_length"] > 0.3 for r in outcome.robots), [r["path_length"] for r in outcome.robots]
        assert outcome.failures == 0 and not graph.failed()
    finally:
        client.close()
        graph.stop()
