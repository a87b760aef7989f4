"""Bags that survive their writer (trial_manager.bag, trial_manager.recorder), without a ROS graph.

- a writer process SIGKILLed mid-bag: every message it flushed is read back by the mcap library's
  streaming reader (NonSeekingReader); recover_bags makes the bag complete (summary, footer,
  metadata.yaml: make_reader's indexed reading and rosbags' AnyReader) with the same messages plus a
  /trial/result that carries the reason;
- a bag whose writer is alive (its flock held) is left alone; a bag cut inside its last chunk keeps
  the chunks before it; a complete bag is not touched;
- TrialRecorder.abort writes the result JSON with the abort reason and returns the bag's folder.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

WRITER = r"""
import sys, time
from pathlib import Path
from typing import Any
from rclpy.serialization import serialize_message
from std_msgs.msg import String
from trial_manager.bag import BagWriter, typestore

writer = BagWriter(Path(sys.argv[1]))
writer.open()
status = writer.add_connection("/chatter", "std_msgs/msg/String", typestore=typestore())
writer.add_connection("/trial/result", "std_msgs/msg/String", typestore=typestore())
for k in range(10 ** 9):
    writer.write(status, time.time_ns(), serialize_message(String(data=f"message {k}")))
    if k % 20 == 19:
        writer.flush()
        print(k + 1, flush=True)  # messages in the file so far
    time.sleep(0.001)
"""


def _streamed(mcap: Path) -> list[tuple[str, int, bytes]]:
    """Read an MCAP file with the mcap library's streaming reader: (topic, log time, data), up to its end."""
    from mcap.exceptions import EndOfFile
    from mcap.reader import NonSeekingReader

    found = []
    with mcap.open("rb") as stream:
        try:
            for _, channel, message in NonSeekingReader(stream).iter_messages(log_time_order=False):
                found.append((channel.topic, message.log_time, message.data))
        except EndOfFile:  # no summary, no footer: the writer died
            pass
    return found


def _indexed(mcap: Path) -> list[tuple[str, int, bytes]]:
    """Read a complete MCAP file through its summary and indexes."""
    from mcap.reader import make_reader

    with mcap.open("rb") as stream:
        reader = make_reader(stream)
        assert reader.get_summary() is not None
        return [(c.topic, m.log_time, m.data) for _, c, m in reader.iter_messages()]


def _killed_bag(folder: Path, flushed: int) -> int:
    """Run a writer process until it has flushed ``flushed`` messages, SIGKILL it; return how many it flushed."""
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(folder)], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None
    count = 0
    try:
        while count < flushed:
            line = proc.stdout.readline()
            assert line, "the writer died"
            count = int(line)
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    return count


def _decode_result(bag: Path) -> dict:
    from rosbags.highlevel import AnyReader

    from trial_manager.bag import typestore

    with AnyReader([bag], default_typestore=typestore()) as reader:
        result = [c for c in reader.connections if c.topic == "/trial/result"]
        raws = [(conn, raw) for conn, _, raw in reader.messages(connections=result)]
        assert len(raws) == 1
        message: Any = reader.deserialize(raws[0][1], raws[0][0].msgtype)
        return json.loads(message.data)


def test_killed_writer_leaves_flushed_messages_and_recovery_completes_the_bag(tmp_path: Path) -> None:
    from trial_manager.bag import bag_complete, recover_bags

    bag = tmp_path / "trial_1"
    flushed = _killed_bag(bag, 100)
    mcap = bag / "trial_1.mcap"
    assert not (bag / "metadata.yaml").exists() and not bag_complete(bag)
    streamed = _streamed(mcap)
    assert len(streamed) >= flushed
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import String

    texts = [deserialize_message(data, String).data for _, _, data in streamed]
    assert texts == [f"message {k}" for k in range(len(texts))]  # in order, none lost, none cut

    reason = {"completed": False, "aborted": True, "message": "interrupted: test"}
    assert recover_bags(tmp_path, reason) == [bag]
    assert bag_complete(bag) and not list(tmp_path.glob(".*"))
    indexed = _indexed(mcap)
    assert [m for m in indexed if m[0] == "/chatter"] == streamed
    result = _decode_result(bag)
    assert result["message"] == "interrupted: test" and result["aborted"] is True and result["recovered"] is True
    assert result["bag_path"] == str(bag) and result["last_message_ns"] == streamed[-1][1]
    assert recover_bags(tmp_path) == []  # complete now: left alone


def test_recovery_leaves_a_live_bag_alone_and_keeps_whole_chunks_of_a_cut_one(tmp_path: Path) -> None:
    from rclpy.serialization import serialize_message
    from std_msgs.msg import String

    from trial_manager.bag import BagWriter, recover_bags, typestore

    live = BagWriter(tmp_path / "live")
    live.open()
    chatter = live.add_connection("/chatter", "std_msgs/msg/String", typestore=typestore())
    sizes = []  # of the file after each flush (one chunk each)
    for k in range(30):
        live.write(chatter, 1_000 + k, serialize_message(String(data=f"m{k}")))
        if k % 10 == 9:
            live.flush()
            sizes.append((tmp_path / "live" / "live.mcap").stat().st_size)
    size = sizes[-1]
    assert recover_bags(tmp_path) == []  # its writer holds it
    assert (tmp_path / "live" / "live.mcap").stat().st_size == size

    cut = tmp_path / "cut"
    cut.mkdir()
    data = (tmp_path / "live" / "live.mcap").read_bytes()
    (cut / "cut.mcap").write_bytes(data[:(sizes[1] + sizes[2]) // 2])  # in the middle of the third chunk
    live.close()
    assert recover_bags(tmp_path) == [cut]
    times = [t for topic, t, _ in _indexed(cut / "cut.mcap") if topic == "/chatter"]
    assert times == list(range(1_000, 1_020))  # the first two chunks, nothing of the third
    assert _decode_result(cut)["message"].startswith("interrupted:")


def test_recorder_abort_writes_the_reason(tmp_path: Path) -> None:
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node

    from trial_manager.bag import bag_complete
    from trial_manager.recorder import TrialRecorder

    context = Context()
    rclpy.init(context=context)
    try:
        node = Node("recorder_abort_test", context=context)
        recorder = TrialRecorder(node, robots=2, taps=False)
        recorder.start(tmp_path, "tiny_seed3")
        assert recorder.recording
        path = recorder.abort({"world": "tiny", "seed": 3, "message": "no poses on /robot_poses for 3 s"})
        assert not recorder.recording and recorder.abort({"message": "again"}) == ""
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)
    bag = Path(path)
    assert bag.parent == tmp_path and bag_complete(bag)
    result = _decode_result(bag)
    assert result == {"aborted": True, "completed": False, "world": "tiny", "seed": 3,
                      "message": "no poses on /robot_poses for 3 s"}


@pytest.mark.parametrize("content", [b"", b"\x89MCAP0\r\n"])
def test_recovery_of_an_empty_bag(tmp_path: Path, content: bytes) -> None:
    from trial_manager.bag import bag_complete, recover_bags

    bag = tmp_path / "empty"
    bag.mkdir()
    (bag / "empty.mcap").write_bytes(content)  # what the old writer left when killed
    assert recover_bags(tmp_path) == [bag] and bag_complete(bag)
    assert _decode_result(bag)["aborted"] is True
