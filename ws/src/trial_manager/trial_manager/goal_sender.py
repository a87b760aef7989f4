"""A client's ``/run_trial`` goals: sent until answered, each rejection with its own reason.

``GoalSender.send`` waits for the action server (bounded), sends the goal and, when no answer came
within ``resend_after`` s, sends the same request again with the same goal id, until ``timeout``.
A server that was killed is still seen for a while (its endpoints stay in discovery until their
lease runs out), so a request sent then reaches only the dead one and is never answered; the resend
reaches the restarted server. A goal id gets one decision (``trial_manager.goal_server``), so the
first answer counts and a resend never starts a second trial: a resend of a goal already accepted is
answered "rejected" with the reason ``ALREADY_ACCEPTED``, and the goal is followed as accepted. A
rejection's reason is the ``/trial_manager/rejected`` text carrying this goal's id.

``GoalSender.result`` waits for the result; it asks again when the goal has ended (its status, or
a ``/trial/status`` that says no trial runs) and no result came within ``resend_after`` s.
"""
from __future__ import annotations

import time
import uuid
from typing import Any, Callable

from action_msgs.msg import GoalStatus
from rclpy.action import ActionClient
from rclpy.action.client import ClientGoalHandle
from rclpy.executors import Executor
from rclpy.node import Node
from std_msgs.msg import String
from unique_identifier_msgs.msg import UUID

from flocking_interfaces.action import RunTrial
from flocking_interfaces.msg import TrialStatus
from flocking_ros.adapter import CLIENT

from .goal_server import ACTION_SERVICES, ALREADY_ACCEPTED, REASONS, REJECTED, goal_hex, parse_rejection
from .outcome import GraphLost, TrialRejected

RESEND_AFTER = 1.0  # s without an answer before a goal (or result) request is sent again
REASON_WAIT = 5.0  # s to wait for a rejection's reason after the rejection (its topic may match late)
ENDED = (GoalStatus.STATUS_SUCCEEDED, GoalStatus.STATUS_ABORTED, GoalStatus.STATUS_CANCELED)


class GoalSender:
    """The ``/run_trial`` action client of one node, spun by ``executor`` (see the module docstring)."""

    def __init__(self, node: Node, executor: Executor, resend_after: float = RESEND_AFTER) -> None:
        self.node, self.executor, self.resend_after = node, executor, resend_after
        self.action = ActionClient(node, RunTrial, "/run_trial", goal_service_qos_profile=ACTION_SERVICES,
                                   result_service_qos_profile=ACTION_SERVICES,
                                   cancel_service_qos_profile=ACTION_SERVICES)
        self.reasons: dict[str, str] = {}  # goal id (hex) -> why it was rejected
        self.heard = 0.0  # time.monotonic() of the last /trial/status or feedback
        self.idle_since = 0.0  # time.monotonic() of the last /trial/status that said no trial runs
        self.resends = 0  # requests sent again (goals and results), for the curious
        node.create_subscription(String, REJECTED, self._on_rejected, REASONS)
        node.create_subscription(TrialStatus, "/trial/status", self._on_status, CLIENT)

    def _on_rejected(self, msg: String) -> None:
        parsed = parse_rejection(msg.data)
        if parsed is not None:
            self.reasons.setdefault(*parsed)

    def _on_status(self, msg: TrialStatus) -> None:
        self.hear()
        if not msg.running:
            self.idle_since = self.heard

    def hear(self) -> None:
        """Note that the trial manager was heard from (status or feedback)."""
        self.heard = time.monotonic()

    def wait_for_server(self, timeout: float) -> None:
        """Block until the action server is seen; TimeoutError after ``timeout`` s."""
        if not self.action.wait_for_server(timeout_sec=timeout):
            raise TimeoutError("the trial manager's /run_trial action server is not available")

    def send(self, goal: Any, timeout: float, feedback: Callable[[Any], None] | None = None) -> Any:
        """Send ``goal`` until it is answered; return its accepted ClientGoalHandle (TrialRejected: why not)."""
        self.wait_for_server(timeout)
        goal_id = UUID(uuid=list(uuid.uuid4().bytes))
        deadline = time.monotonic() + timeout
        sent: list[Any] = []
        while True:
            sent.append(self.action.send_goal_async(goal, feedback_callback=feedback, goal_uuid=goal_id))
            self.resends += len(sent) > 1
            self._spin(lambda: any(f.done() for f in sent), min(deadline, time.monotonic() + self.resend_after))
            if any(f.done() for f in sent):
                break
            if time.monotonic() >= deadline:
                raise TimeoutError(f"the trial manager did not answer the goal within {timeout:g} s "
                                   f"({len(sent)} requests sent)")
        for future in sent:
            if future.done() and future.result().accepted:
                return future.result()
        reason = self._reason(goal_hex(goal_id))
        if reason == ALREADY_ACCEPTED:
            return ClientGoalHandle(self.action, goal_id, RunTrial.Impl.SendGoalService.Response(accepted=True))
        raise TrialRejected(f"goal rejected: {reason}")

    def _reason(self, goal: str) -> str:
        self._spin(lambda: goal in self.reasons, time.monotonic() + REASON_WAIT)
        return self.reasons.get(goal, "no reason received")

    def _spin(self, done: Callable[[], bool], until: float) -> None:
        while not done() and time.monotonic() < until:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, until - time.monotonic())))

    def result(self, handle: Any, wall_timeout: float, lost_after: float) -> Any:
        """Spin until the result of ``handle``; GraphLost when the manager went silent for ``lost_after`` s."""
        future = handle.get_result_async()
        self.hear()
        start = asked = self.heard
        deadline = start + wall_timeout
        while not future.done():
            now = time.monotonic()
            if now - self.heard > lost_after:
                raise GraphLost(f"the trial manager stopped answering: no /trial/status for {lost_after:.1f} s "
                                "during the trial")
            if now > deadline:
                raise TimeoutError(f"the trial did not end within {wall_timeout:g} wall seconds")
            ended = handle.status in ENDED or self.idle_since > start
            if ended and now - asked > self.resend_after:  # it ended, and our request may have been lost
                future, asked = handle.get_result_async(), now
                self.resends += 1
            self.executor.spin_once(timeout_sec=0.1)
        return future.result()
