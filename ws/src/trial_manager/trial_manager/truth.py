"""The simulator's ground truth beside the poses a trial is scored from: true cost and tracking scores.

The trial manager scores a trial from ``/robot_poses`` (whoever publishes them); when a simulator
also publishes its ground truth on ``/sim/poses`` the same trial is scored again from it, cycle by
cycle in a second ``TrialBook`` that shares the first one's failures and end (same T by construction;
D and I from the true paths), and every scored frame is kept with its true poses so that the tracking
is scored at the end (``flocking_core.vision.metrics.TrackingScorer``: ID switches, lost tracks,
RMSE). A frame's truth is the ``/sim/poses`` message of the same stamp or, in real time, the nearest
one within half a cycle. Without ground truth (a lab) the true cost is NaN and the tracking "".
"""
from __future__ import annotations

import json
import math
from collections import OrderedDict
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseArray
from rclpy.node import Node

from flocking_core.trial.book import TrialBook
from flocking_core.vision.metrics import TrackingScorer
from flocking_core.vision.track import LOST, TRACKED, TrackFrame
from flocking_ros.adapter import QUIET_SUB, RELIABLE, poses_from_pose_array, stamp_ns

KEEP = 64  # /sim/poses messages kept to match frames against
TRUTH_KEYS = ("true_t", "true_d", "true_i", "true_cost")


class GroundTruth:
    """``/sim/poses`` by stamp, and the true book and tracked frames of the running trial."""

    def __init__(self, node: Node, dt_ns: int) -> None:
        self.dt_ns = dt_ns
        self.poses: OrderedDict[int, np.ndarray] = OrderedDict()  # stamp (ns) -> (n, 3)
        node.create_subscription(PoseArray, "/sim/poses", self._on_poses, RELIABLE, event_callbacks=QUIET_SUB)
        self.book: TrialBook | None = None
        self.previous: np.ndarray | None = None
        self.frames: list[tuple[np.ndarray, np.ndarray]] = []  # (scored poses, true poses) per cycle
        self.missing = 0  # cycles without a true pose

    def _on_poses(self, msg: PoseArray) -> None:
        self.poses[stamp_ns(msg.header.stamp)] = poses_from_pose_array(msg)
        while len(self.poses) > KEEP:
            self.poses.popitem(last=False)

    def at(self, stamp: int) -> np.ndarray | None:
        """The true poses (n, 3) at ``stamp`` (ns): same stamp, else the nearest within half a cycle."""
        exact = self.poses.get(stamp)
        if exact is not None or not self.poses:
            return exact
        nearest = min(self.poses, key=lambda s: abs(s - stamp))
        return self.poses[nearest] if abs(nearest - stamp) <= self.dt_ns // 2 else None

    def start(self, book: TrialBook | None, stamp: int, scored: np.ndarray) -> None:
        """Follow a new trial whose first scored poses ``scored`` (n, 3) are stamped ``stamp`` (ns)."""
        truth = self.at(stamp)
        self.frames, self.missing = [], 0
        self.book = book if truth is not None and truth.shape == scored.shape else None
        self.previous = truth
        if self.book is not None and truth is not None:
            self.book.mark_start(truth)
            self.frames.append((scored.copy(), truth))

    def end_cycle(self, stamp: int, scored: np.ndarray, frame: bool = True) -> None:
        """End the true book's cycle at ``stamp`` (ns); ``scored`` (n, 3, NaN = not seen) is its frame, if ``frame``.

        A cycle without a frame of its own (a gap in real time) is ended too but not scored for tracking.
        """
        if self.book is None or self.previous is None:
            return
        truth = self.at(stamp)
        if truth is None or truth.shape != self.previous.shape:
            self.missing += 1
            truth = self.previous
        elif frame:
            self.frames.append((scored.copy(), truth))
        self.book.end_cycle(self.previous, truth)
        self.previous = truth

    def begin_cycle(self, main: TrialBook) -> None:
        """Start the true book's next cycle with the scored book's failures (the same draws, the true spread)."""
        if self.book is None or self.previous is None:
            return
        self.book.failed[:] = main.failed
        self.book.fail_step[:] = main.fail_step
        self.book.begin_cycle(self.previous)

    def result(self) -> dict[str, float]:
        """The true T, D, I and cost (NaN without ground truth)."""
        if self.book is None:
            return dict.fromkeys(TRUTH_KEYS, math.nan)
        outcome = self.book.result()
        return dict(zip(TRUTH_KEYS, (outcome.T, outcome.D, outcome.I, outcome.C)))

    def tracking(self) -> dict[str, Any] | None:
        """Tracking scores of the scored frames against the truth (None without ground truth)."""
        if self.book is None or not self.frames:
            return None
        n = self.frames[0][1].shape[0]
        scorer = TrackingScorer(n)
        for scored, truth in self.frames:
            seen = np.all(np.isfinite(scored), axis=1)
            state = np.where(seen, TRACKED, LOST).astype(np.int64)
            scorer.add(truth, TrackFrame(0.0, scored, state, np.zeros(n), np.zeros(n, dtype=np.int64), 0))
        score = scorer.score().as_dict()
        score["frames_without_truth"] = self.missing
        return score


def tracking_json(score: dict[str, Any] | None) -> str:
    """The tracking scores as the result's JSON text ("" without ground truth)."""
    return "" if score is None else json.dumps(score)
