"""Every trial that started leaves one line in ``results.jsonl``, with its status and reason, and a readable bag.

Real graph (``flock_bringup.graph.Graph``), DDS on this host, a test-unique domain:
- a trial whose simulator is killed mid-trial is aborted with the reason, has its ``aborted`` line and a
  bag whose ``/trial/result`` carries the reason (read with the standard ``mcap`` reader);
- a trial cancelled through the action (a plain rclpy ActionClient) has its ``cancelled`` line;
- completed and timed-out trials say so; each line names the trial's id.
"""
from __future__ import annotations

import json
import threading
import time
from pathlib import Path
from typing import Any

TINY = str(Path(__file__).parent / "fixtures" / "tiny5.yaml")


def _lines(record: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (record / "results.jsonl").read_text(encoding="utf-8").splitlines()]


def _wait_for(predicate: Any, timeout: float, what: str) -> Any:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.05)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def _bag_result(bag: str) -> dict[str, Any]:
    """Return the JSON on ``/trial/result`` of the bag folder ``bag`` (standard mcap reader)."""
    from mcap.reader import make_reader

    (path,) = Path(bag).glob("*.mcap")
    with open(path, "rb") as stream:
        for _, channel, message in make_reader(stream).iter_messages(topics=["/trial/result"]):
            assert channel.topic == "/trial/result"
            data = message.data[4:]  # CDR header, then std_msgs/String: length (4), text, NUL
            length = int.from_bytes(data[:4], "little")
            return json.loads(data[4:4 + length - 1].decode("utf-8"))
    raise AssertionError(f"no /trial/result in {path}")


def _cancel_one(world: str, seed: int, at: float) -> tuple[int, Any]:
    """Send a RunTrial goal with a plain ActionClient, cancel it ``at`` s into the trial; (status, result)."""
    import rclpy
    from rclpy.action import ActionClient
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from flocking_interfaces.action import RunTrial

    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node("canceller", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        client = ActionClient(node, RunTrial, "/run_trial")
        assert client.wait_for_server(timeout_sec=30.0)
        far = threading.Event()
        goal = RunTrial.Goal(world=world, theta=0.0, seed=seed, timeout=300.0)

        def on_feedback(msg: Any) -> None:
            if msg.feedback.sim_time >= at:
                far.set()

        sent = client.send_goal_async(goal, feedback_callback=on_feedback)
        executor.spin_until_future_complete(sent, timeout_sec=30.0)
        handle = sent.result()
        assert handle is not None and handle.accepted
        deadline = time.monotonic() + 60.0
        while not far.is_set() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        assert far.is_set()
        cancel = handle.cancel_goal_async()
        executor.spin_until_future_complete(cancel, timeout_sec=30.0)
        result = handle.get_result_async()
        executor.spin_until_future_complete(result, timeout_sec=60.0)
        assert result.done()
        return result.result().status, result.result().result
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_aborted_cancelled_and_finished_trials_each_leave_one_line(ros_env_factory: Any, tmp_path: Path) -> None:
    from action_msgs.msg import GoalStatus

    from flock_bringup.graph import Graph, GraphConfig
    from trial_manager.client import TrialClient, TrialRejected

    record = tmp_path / "record"
    config = GraphConfig(world=TINY, record_dir=str(record), log_dir=str(tmp_path / "logs"),
                         extra_manager={"sim_timeout": 3.0})
    with ros_env_factory(64), Graph(config) as graph, TrialClient(timeout=30.0) as client:
        client.wait_ready(5, timeout=90.0)
        done = client.run_trial(world=TINY, theta=0.0, seed=2, timeout=2.0)
        assert not done.completed
        status, result = _cancel_one(TINY, 3, 1.0)
        assert status == GoalStatus.STATUS_CANCELED and "canceled" in result.message
        box: dict[str, Any] = {}
        under_way = threading.Event()

        def run() -> None:
            try:
                with TrialClient(timeout=30.0) as other:
                    other.run_trial(world=TINY, theta=0.0, seed=4, timeout=120.0, wall_timeout=120.0,
                                    feedback=lambda f: under_way.set() if f.sim_time >= 1.0 else None)
            except TrialRejected as error:
                box["error"] = str(error)
        runner = threading.Thread(target=run, daemon=True)
        runner.start()
        assert under_way.wait(timeout=60.0)
        graph.kill("swarm_sim", restart=False)
        runner.join(timeout=120.0)
        assert "no poses on /robot_poses" in box.get("error", ""), box
        lines = _wait_for(lambda: len(_lines(record)) >= 3 and _lines(record), 30.0, "three lines")
    assert [line["status"] for line in lines] == ["timed out", "cancelled", "aborted"]
    assert [line["seed"] for line in lines] == [2, 3, 4]
    assert all(isinstance(line["trial_id"], int) and line["trial_id"] > 0 for line in lines)
    assert len({line["trial_id"] for line in lines}) == 3
    aborted = lines[-1]
    assert "no poses on /robot_poses" in aborted["message"] and aborted["aborted"] is True
    assert _bag_result(aborted["bag_path"])["message"] == aborted["message"]
    assert _bag_result(lines[0]["bag_path"])["status"] == "timed out"
