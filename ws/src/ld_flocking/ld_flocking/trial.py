"""The trial an LD node is in, as the trial manager announces it, and the rule for a node that joins late.

The node follows ``/trial/current`` (``flocking_ros.trial_tag``): a new trial id there resets the
controller and clears a failure or a hold (nothing else can: sensing, a replayed bag or a second
simulator never does). Readings and failures tagged with another trial are refused and counted.

Late join: a node whose first sensing of a running trial is numbered above ``late_join_cycles``
did not start the trial with the others (its process restarted mid-trial, or it came up late): it
is *held*, commanding zero (and answering a lockstep simulator with zero, like a failed robot),
until the next trial; the trial manager sees ``held`` in its RobotStatus and fails it (cause
``restarted``). A robot never drives blind into a trial whose start it did not see.
"""
from __future__ import annotations

from typing import Callable

from rclpy.node import Node

from flocking_interfaces.msg import TrialState
from flocking_ros.adapter import QUIET_SUB
from flocking_ros.trial_tag import TRIAL_CURRENT, TRIAL_QOS, foreign_trial_error, skew_error


class RobotTrial:
    """The current trial of one LD node ``node``; ``on_new`` is called when a new trial is announced."""

    def __init__(self, node: Node, on_new: Callable[[], None], late_join_cycles: int, max_skew: float) -> None:
        self.node = node
        self.on_new = on_new
        self.late_join_cycles = late_join_cycles
        self.max_skew = max_skew  # s
        self.current = 0  # id of the current trial (0 = none announced: a graph without a trial manager)
        self.running = False  # the current trial is announced and not over
        self.joined = False  # this node's first sensing of the current trial came near its start
        self.held = False  # joined the running trial late: zero until the next one
        self.foreign = 0  # readings refused: another trial's, or implausibly stamped
        node.create_subscription(TrialState, TRIAL_CURRENT, self._on_state, TRIAL_QOS, event_callbacks=QUIET_SUB)

    def _on_state(self, msg: TrialState) -> None:
        if msg.trial != self.current:
            self.current = int(msg.trial)
            self.joined = self.held = False
            self.running = bool(msg.running)
            self.on_new()
        else:
            self.running = bool(msg.running)

    def refusal(self, trial: int, stamp_ns: int | None = None) -> str:
        """Why a reading tagged ``trial`` (and stamped ``stamp_ns``, if given) is refused; '' if it is taken."""
        reason = foreign_trial_error(trial, self.current)
        if not reason and stamp_ns is not None:
            reason = skew_error(stamp_ns, self.node.get_clock().now().nanoseconds, self.max_skew)
        if reason:
            self.foreign += 1
        return reason

    def sensed(self, cycle: int) -> bool:
        """Note a taken range_bearing numbered ``cycle``; True when it makes this node held (it joined late)."""
        if self.joined or self.held or not self.current or not self.running:
            return False
        if cycle <= self.late_join_cycles:
            self.joined = True
            return False
        self.held = True
        return True
