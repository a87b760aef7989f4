"""The ``/run_trial`` goal intake: every goal gets an answer, every rejection its reason, a resend no second trial.

- The action's services keep every request and response (``ACTION_SERVICES``: reliable, KEEP_ALL).
  rclpy's default (the services profile, KEEP_LAST 10) drops all but the last 10 requests of a burst
  (20 goals at once: 11 answered, the rest never), and a client's last 10 responses likewise.
- A rejection's reason goes out on ``/trial_manager/rejected`` (``REASONS``: reliable, transient local,
  so a client matched late still reads it) as "<number> <goal id>: <reason>", the goal id in 32 hex
  digits: each client picks its own goal's reason (``parse_rejection``), however many clients send.
- A client that heard nothing resends its request with the same goal id (``trial_manager.goal_sender``).
  A goal id gets one decision: a resend of a rejected goal is rejected again with the same reason;
  rclpy answers a resend of an accepted goal with "rejected" without asking the node, and
  ``GoalServer`` gives it the reason ``ALREADY_ACCEPTED``, so the client knows its goal runs. A
  resend never starts a second trial.
"""
from __future__ import annotations

from collections import OrderedDict
from typing import Any, Callable

from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from flocking_ros.adapter import QUIET_PUB

ACTION_SERVICES = QoSProfile(depth=1000, history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
REASONS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
REJECTED = "/trial_manager/rejected"
ALREADY_ACCEPTED = "this goal id was already accepted (a resent request): the trial runs once"
INTERRUPTED_GOAL = ("this goal's trial was interrupted: the trial manager stopped during it and was restarted "
                    "(reported as aborted in results.jsonl); send a new goal to run it again")
REMEMBERED = 1000  # decisions remembered (rclpy keeps a finished goal for its result_timeout, 900 s)


def goal_hex(goal_id: Any) -> str:
    """Return a goal id (unique_identifier_msgs/UUID) as 32 hex digits."""
    return bytes(goal_id.uuid).hex()


def format_rejection(number: int, goal: str, reason: str) -> str:
    """Return the ``/trial_manager/rejected`` text of rejection ``number`` of goal ``goal`` (hex id)."""
    return f"{number} {goal}: {reason}"


def parse_rejection(text: str) -> tuple[str, str] | None:
    """Return (goal id in hex, reason) of a ``/trial_manager/rejected`` text; None when it is not one."""
    head, sep, reason = text.partition(": ")
    number, _, goal = head.partition(" ")
    if not sep or not number.isdigit() or len(goal) != 32:
        return None
    return goal, reason


class GoalServer(ActionServer):
    """rclpy's ``ActionServer`` with the services above; ``judge(goal)`` returns why to reject ("" = accept)."""

    def __init__(self, node: Node, action_type: Any, name: str, execute_callback: Callable[..., Any],
                 judge: Callable[[Any], str], **kwargs: Any) -> None:
        super().__init__(node, action_type, name, execute_callback, goal_callback=self._on_goal,
                         cancel_callback=lambda _: CancelResponse.ACCEPT, goal_service_qos_profile=ACTION_SERVICES,
                         result_service_qos_profile=ACTION_SERVICES, cancel_service_qos_profile=ACTION_SERVICES,
                         **kwargs)
        self.node, self.judge = node, judge
        self.reasons = node.create_publisher(String, REJECTED, REASONS, event_callbacks=QUIET_PUB)
        self.rejections = 0  # numbers the texts on /trial_manager/rejected
        self.decided: OrderedDict[str, str] = OrderedDict()  # goal id (hex) -> why it was rejected ("" = accepted)
        self.judging = ""  # hex id of the goal whose request is being answered

    async def execute(self, taken_data: Any) -> None:
        """Do the Waitable's work, noting a goal request's id first (rclpy hands the callback the goal only)."""
        request = taken_data.get("goal") if isinstance(taken_data, dict) else None
        if request is not None:
            self.judging = goal_hex(request[1].goal_id)
            if self.decided.get(self.judging) == "":
                self.reject(ALREADY_ACCEPTED)  # rclpy answers it "rejected" and never asks _on_goal
        await super().execute(taken_data)

    def reject(self, reason: str) -> None:
        """Log and publish why the goal being answered is rejected."""
        self.rejections += 1
        self.reasons.publish(String(data=format_rejection(self.rejections, self.judging, reason)))
        self.node.get_logger().warning(f"goal {self.judging} rejected: {reason}")

    def _on_goal(self, goal: Any) -> GoalResponse:
        reason = self.decided.get(self.judging)
        if reason == "":
            return GoalResponse.REJECT  # accepted before, its rclpy record expired: said so in execute
        if reason is None:
            reason = self.judge(goal)
            self.decided[self.judging] = reason
            while len(self.decided) > REMEMBERED:
                self.decided.popitem(last=False)
        if reason:
            self.reject(reason)
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT
