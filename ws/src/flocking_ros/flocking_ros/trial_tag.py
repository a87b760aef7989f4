"""Which trial a message belongs to, and whether its stamp is plausible: the guards against stray input.

The trial manager is the one authority on which trial runs: it announces each trial on
``TRIAL_CURRENT`` (``flocking_interfaces/TrialState``, reliable and transient local, so a node that
starts late reads the latest) and tags what belongs to the trial with its id (the go, failures);
the simulator and the tracker tag every sensing reading with the trial of the go it answers. A
receiver takes only what is tagged with the current trial (0 = outside any trial: a graph without a
trial manager) and stamped within ``max_skew`` of its own clock; anything else (a replayed bag, a
second simulator on the same domain, a stamp from the far future) is refused and counted.
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

TRIAL_CURRENT = "/trial/current"
TRIAL_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
MAX_STAMP_SKEW = 30.0  # s: default bound on |stamp - receiver's clock| for sensing and poses


def skew_error(stamp_ns: int, now_ns: int, max_skew: float) -> str:
    """Return why a message stamped ``stamp_ns`` is implausible at the receiver's ``now_ns`` ('' when it is not).

    ``max_skew`` (s, > 0) bounds the distance between the two clocks' readings in either direction.
    """
    offset = (stamp_ns - now_ns) / 1e9
    if abs(offset) <= max_skew:
        return ""
    side = "ahead of" if offset > 0 else "behind"
    return (f"stamped {abs(offset):.3g} s {side} this node's clock (more than max_stamp_skew {max_skew:g} s): "
            "a stray publisher, a replayed bag or unsynchronised clocks")


def foreign_trial_error(trial: int, current: int) -> str:
    """Return why a message tagged ``trial`` is not taken while ``current`` runs ('' when it is current)."""
    if trial == current:
        return ""
    return f"of trial {trial}, not of the current trial {current} (a replayed bag or another graph on this domain)"
