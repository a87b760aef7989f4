"""When the tracker may give a tracked frame's sensing to the robots: the trial manager's go.

With gate ``go`` (a lab: robots flock only during a trial) a frame's sensing goes out when the trial
manager's ``/sim/go`` for the frame's stamp arrives (its failures are then decided, as in the
simulator's order), numbered with the go's cycle (cycle 0 starts a trial on every LD node). The
trial manager answers ``/robot_poses``, which the tracker publishes per frame, so the go for a
frame follows it; the last few frames wait here for theirs. A frame tracked again with the stamp of
a go already received (a lockstep re-render) goes out at once. Between trials (after a go with
``stop``, or before the first go) no sensing goes out, so the robots' LD nodes go stale and stop and
the trial manager may drive them. With gate ``always`` every tracked frame goes out, numbered from
the last initialisation (a tracker demo without a trial manager).
"""
from __future__ import annotations

from collections import OrderedDict
from typing import Generic, TypeVar

GATES = ("go", "always")
KEEP_FRAMES = 8  # tracked frames that wait for their go

Frame = TypeVar("Frame")


class SensingRelease(Generic[Frame]):
    """Tracked frames awaiting their go, and the gos awaiting a (re-)tracked frame."""

    def __init__(self, gate: str) -> None:
        if gate not in GATES:
            raise ValueError(f"sensing_gate must be one of {', '.join(GATES)}, got '{gate}'")
        self.gate = gate
        self.waiting: OrderedDict[int, Frame] = OrderedDict()  # stamp (ns) -> tracked frame
        self.released: tuple[int, int] | None = None  # (stamp ns, cycle) of the latest go of a running trial

    def tracked(self, stamp: int, frame: Frame) -> int | None:
        """Take a frame tracked at ``stamp`` (ns): return the cycle to send its sensing with now, or None (wait)."""
        if self.released is not None and self.released[0] == stamp:
            return self.released[1]
        if self.gate == "always":
            return -1  # the caller numbers it
        self.waiting[stamp] = frame
        while len(self.waiting) > KEEP_FRAMES:
            self.waiting.popitem(last=False)
        return None

    def go(self, stamp: int, cycle: int, stop: bool) -> Frame | None:
        """Take the trial manager's go for ``stamp`` (ns): return the waiting frame to send now, or None."""
        if stop:
            self.released = None
            self.waiting.clear()
            return None
        self.released = (stamp, cycle)
        frame = self.waiting.pop(stamp, None)
        for old in [s for s in self.waiting if s < stamp]:
            del self.waiting[old]
        return frame
