"""Every ``/run_trial`` goal gets an answer, with a real trial manager process (issue 20, item 3).

The trial manager alone is the smallest graph that accepts a goal: its first goal is accepted and
runs (it waits for the LD nodes of obs1, then aborts), so every other goal meanwhile is rejected
with "a trial is already running".

- a burst: 20 goals at once from one rclpy ActionClient (rclpy's default QoS, as an outside tester
  has it), and 2 clients x 10 goals: every goal is answered within a bound, and every rejection has
  its reason on ``/trial_manager/rejected`` under its own goal id;
- a goal id gets one decision: the same request sent twice is not a second trial;
- a restart: the manager SIGKILLed and started again, a goal sent 1 s later by a ``TrialClient``
  that saw the old one is answered (the client resends; the first request reached only the dead
  server), and within a bound of the new server being up.
Every wait is bounded.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, Iterator

import pytest

BUSY = "a trial is already running"


def _start_manager(log: Path) -> subprocess.Popen:
    out = open(log, "a", encoding="utf-8")
    try:
        return subprocess.Popen([sys.executable, "-m", "trial_manager.manager_node", "--ros-args", "-p",
                                 "world:=obs1"], stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT,
                                start_new_session=True)
    finally:
        out.close()


def _stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=10)


class Senders:
    """``count`` raw rclpy ActionClients (default QoS) in one context, and a reader of the rejections."""

    def __init__(self, count: int) -> None:
        import rclpy
        from rclpy.action import ActionClient
        from rclpy.context import Context
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node
        from std_msgs.msg import String

        from flocking_interfaces.action import RunTrial
        from trial_manager.goal_server import REASONS, REJECTED

        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes = [Node(f"goal_sender_{k}", context=self.context) for k in range(count)]
        for node in self.nodes:
            self.executor.add_node(node)
        self.clients = [ActionClient(node, RunTrial, "/run_trial") for node in self.nodes]
        self.reasons: dict[str, str] = {}
        self.nodes[0].create_subscription(String, REJECTED, self._on_rejected, REASONS)

    def _on_rejected(self, msg: Any) -> None:
        from trial_manager.goal_server import parse_rejection

        goal_id, reason = parse_rejection(msg.data) or ("?", msg.data)
        self.reasons.setdefault(goal_id, reason)

    def spin_until(self, done: Any, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)
        return bool(done())

    def close(self) -> None:
        import rclpy

        self.executor.shutdown()
        for node in self.nodes:
            node.destroy_node()
        rclpy.try_shutdown(context=self.context)


@pytest.fixture(scope="module")
def manager(ros_env_factory, tmp_path_factory) -> Iterator[dict[str, Any]]:
    logs = tmp_path_factory.mktemp("goal_answers")
    with ros_env_factory(27):
        procs = {"manager": _start_manager(logs / "tm.log")}
        try:
            yield {"procs": procs, "logs": logs}
        finally:
            _stop(procs["manager"])


def _burst(senders: Senders, per_client: int, bound: float) -> tuple[list[Any], float]:
    """Send ``per_client`` goals from each client at once; return their answers and the time of the last."""
    from flocking_interfaces.action import RunTrial

    for client in senders.clients:
        assert client.wait_for_server(timeout_sec=30.0), "no /run_trial server"
    started = time.monotonic()
    futures = [client.send_goal_async(RunTrial.Goal(seed=k + 1, timeout=5.0))
               for client in senders.clients for k in range(per_client)]
    answered = senders.spin_until(lambda: all(f.done() for f in futures), bound)
    took = time.monotonic() - started
    assert answered, f"{sum(f.done() for f in futures)} of {len(futures)} goals answered within {bound} s"
    return [f.result() for f in futures], took


@pytest.mark.parametrize("clients, per_client", [(1, 20), (2, 10)])
def test_every_goal_of_a_burst_is_answered_with_its_reason(manager: dict[str, Any], clients: int,
                                                           per_client: int) -> None:
    from trial_manager.goal_server import goal_hex

    senders = Senders(clients)
    try:
        # every goal answered (liveness), not how fast: 30 s is the figure on a quiet machine (the run prints
        # it); a CI machine with other jobs on its 2 cores answered 13 of 20 within 30 s
        handles, took = _burst(senders, per_client, bound=120.0)
        rejected = [goal_hex(h.goal_id) for h in handles if not h.accepted]
        assert len(handles) - len(rejected) <= 1  # one trial at a time (the first goal, unless one still runs)
        assert senders.spin_until(lambda: all(g in senders.reasons for g in rejected), 30.0), \
            f"{sum(g in senders.reasons for g in rejected)} of {len(rejected)} rejections with a reason"
        assert {senders.reasons[g] for g in rejected} == {BUSY}
        print(f"{clients} x {per_client} goals: all answered in {took:.2f} s, {len(rejected)} rejected with reasons")
    finally:
        senders.close()


def test_a_goal_id_gets_one_decision(manager: dict[str, Any]) -> None:
    from flocking_interfaces.action import RunTrial
    from trial_manager.goal_server import ALREADY_ACCEPTED, goal_hex

    senders = Senders(1)
    try:
        client = senders.clients[0]
        assert client.wait_for_server(timeout_sec=30.0)
        first = client.send_goal_async(RunTrial.Goal(world="nosuch", seed=1))
        assert senders.spin_until(first.done, 10.0)
        goal_id = first.result().goal_id
        again = client.send_goal_async(RunTrial.Goal(seed=1), goal_uuid=goal_id)  # valid now, same id: still no
        assert senders.spin_until(again.done, 10.0) and not again.result().accepted
        assert senders.spin_until(lambda: goal_hex(goal_id) in senders.reasons, 10.0)
        assert "world" in senders.reasons[goal_hex(goal_id)]
        # An accepted goal's resend: rclpy answers "rejected", the reason says it runs (once).
        accepted = None
        for seed in range(2, 40):  # the previous trial (no LD nodes) may still run: wait for the next accept
            future = client.send_goal_async(RunTrial.Goal(seed=seed, timeout=5.0))
            assert senders.spin_until(future.done, 10.0)
            if future.result().accepted:
                accepted = future.result()
                break
            time.sleep(1.0)
        assert accepted is not None, "no goal accepted"
        resend = client.send_goal_async(RunTrial.Goal(seed=99, timeout=5.0), goal_uuid=accepted.goal_id)
        assert senders.spin_until(resend.done, 10.0) and not resend.result().accepted
        assert senders.spin_until(lambda: goal_hex(accepted.goal_id) in senders.reasons, 10.0)
        assert senders.reasons[goal_hex(accepted.goal_id)] == ALREADY_ACCEPTED
    finally:
        senders.close()


def _watch_server(seen: list[float]) -> None:
    """Append the time.monotonic() at which a fresh node sees a /run_trial server (it knew no killed one)."""
    senders = Senders(1)
    try:
        if senders.clients[0].wait_for_server(timeout_sec=30.0):
            seen.append(time.monotonic())
    finally:
        senders.close()


def test_goal_sent_1_s_after_a_manager_restart_is_answered(manager: dict[str, Any]) -> None:
    from trial_manager.client import TrialClient, TrialRejected

    procs, logs = manager["procs"], manager["logs"]
    with TrialClient(timeout=20.0) as client:
        with pytest.raises(TrialRejected, match="world"):
            client.run_trial(world="nosuch")  # the client knows the first manager
        os.killpg(procs["manager"].pid, signal.SIGKILL)
        procs["manager"].wait(timeout=10)
        procs["manager"] = _start_manager(logs / "tm2.log")
        seen: list[float] = []
        watcher = threading.Thread(target=_watch_server, args=(seen,), daemon=True)
        watcher.start()
        time.sleep(1.0)
        sent = time.monotonic()
        with pytest.raises(TrialRejected, match="world"):
            client.run_trial(world="nosuch")
        answered = time.monotonic()
        watcher.join(timeout=30.0)
    assert seen, "the restarted manager was never seen"
    up = seen[0] - sent  # when the new manager's server was up, from the sending (its boot, on this machine)
    print(f"answered {answered - sent:.2f} s after sending, 1 s after the restart (the new server up at {up:.2f} s; "
          f"{client.goals.resends} resends)")
    # Within 5 s, unless the manager's own boot took longer: then within one resend (and discovery) of it.
    assert answered - sent < max(5.0, up + 2.0), (answered - sent, up)
