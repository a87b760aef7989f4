"""A trial manager process SIGKILLed mid-trial leaves its bag readable up to the last second before the kill.

The graph (flock_bringup.graph.Graph: simulator in real time, the trial manager recording, five LD nodes) runs
a long trial; once the bag's streamed messages span two wall seconds the manager is SIGKILLed (not
restarted). The .mcap it leaves (no summary, no footer, no metadata.yaml) is read with the mcap library's
streaming reader: its newest message is less than a second older than the kill, and the cycles' /sim/poses
have no gap of half a second before that. ``recover_bags`` then makes the bag complete: the indexed reader and rosbags'
AnyReader read the same messages plus a /trial/result with the reason. DDS traffic stays on this host on
a ROS_DOMAIN_ID of this test's own; every wait is bounded.
"""
from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any

import pytest

WORLD = str(Path(__file__).resolve().parent / "fixtures" / "tiny5.yaml")
ROBOTS = 5
SPAN_BEFORE_KILL = 2.0  # wall s of poses in the file before the manager is killed


def _streamed(mcap: Path) -> list[tuple[str, int]]:
    """Return (topic, log time ns) of every message the mcap library's streaming reader gets out of ``mcap``."""
    from mcap.exceptions import EndOfFile
    from mcap.reader import NonSeekingReader

    found = []
    try:
        with mcap.open("rb") as stream:
            for _, channel, message in NonSeekingReader(stream).iter_messages(log_time_order=False):
                found.append((channel.topic, message.log_time))
    except (EndOfFile, FileNotFoundError):
        pass
    return found


def _pose_span(record: Path) -> float:
    """Wall seconds between the first and the last /sim/poses in the bag being written (0 when none yet)."""
    mcaps = list(record.glob("*/*.mcap"))
    if len(mcaps) != 1:
        return 0.0
    times = [t for topic, t in _streamed(mcaps[0]) if topic == "/sim/poses"]
    return (max(times) - min(times)) / 1e9 if times else 0.0


@pytest.fixture()
def graph(ros_env_factory, tmp_path: Path) -> Any:
    from flock_bringup.graph import Graph, GraphConfig
    from trial_manager.client import TrialClient

    record = tmp_path / "bags"
    with ros_env_factory(45):
        config = GraphConfig(world=WORLD, mode="realtime", record_dir=str(record), log_dir=str(tmp_path / "logs"),
                             watchdog_timeout=30.0)
        graph = Graph(config).start()
        client = TrialClient(timeout=30.0, lost_after=2.0)
        try:
            client.wait_ready(ROBOTS, timeout=60.0)
            yield graph, client, record
        finally:
            client.close()
            graph.stop()


def test_killed_manager_leaves_a_bag_readable_to_the_last_second(graph: Any) -> None:
    from rosbags.highlevel import AnyReader

    from trial_manager.bag import bag_complete, recover_bags, typestore
    from trial_manager.client import GraphLost

    proc, client, record = graph
    killed: list[int] = []

    def kill_when_recorded() -> None:
        deadline = time.monotonic() + 60.0
        while _pose_span(record) < SPAN_BEFORE_KILL and time.monotonic() < deadline:
            time.sleep(0.1)
        killed.append(time.time_ns())
        proc.kill("trial_manager", restart=False)

    killer = threading.Thread(target=kill_when_recorded, daemon=True)
    killer.start()
    with pytest.raises(GraphLost):
        client.run_trial(world=WORLD, seed=3, timeout=120.0)
    killer.join(timeout=30.0)
    assert killed, "the manager was not killed"
    bag = next(record.glob("*/*.mcap")).parent
    assert not bag_complete(bag) and not (bag / "metadata.yaml").exists()

    streamed = _streamed(bag / f"{bag.name}.mcap")
    newest = max(t for _, t in streamed)
    assert 0 <= killed[0] - newest < 1e9, (killed[0] - newest) / 1e9  # readable up to the last second
    poses = sorted(t for topic, t in streamed if topic == "/sim/poses")
    assert (poses[-1] - poses[0]) / 1e9 >= SPAN_BEFORE_KILL
    cycles = poses[1:]  # after the start poses (the first cycle comes when the trial is set up)
    assert max(b - a for a, b in zip(cycles, cycles[1:])) < 0.5e9  # every cycle's poses, no hole
    topics = {topic for topic, _ in streamed}
    assert {"/trial/status", *(f"/robot_{k}/cmd_wheels" for k in range(ROBOTS))} <= topics

    reason = {"completed": False, "aborted": True, "message": "interrupted: killed by the test"}
    assert recover_bags(record, reason) == [bag] and bag_complete(bag)
    with AnyReader([bag], default_typestore=typestore()) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        result = [c for c in reader.connections if c.topic == "/trial/result"]
        conn, _, raw = next(reader.messages(connections=result))
        message: Any = reader.deserialize(raw, conn.msgtype)
        summary = json.loads(message.data)
    assert counts.pop("/trial/result") == 1
    assert {t: n for t, n in counts.items() if n} == {topic: sum(1 for t, _ in streamed if t == topic)
                                                      for topic in topics}
    assert summary["message"] == "interrupted: killed by the test" and summary["last_message_ns"] == newest
