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
from collections import OrderedDict, deque
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseArray
from rclpy.node import Node

from flocking_core.trial.book import TrialBook
from flocking_core.vision.metrics import TrackingScorer
from flocking_core.vision.track import LOST, TRACKED, TrackFrame
from flocking_ros.adapter import QUIET_SUB, RELIABLE, poses_from_pose_array, stamp_ns

from .waiting import SteadyWait, in_thread

KEEP = 64  # /sim/poses messages kept to match frames against
TRUTH_KEYS = ("true_t", "true_d", "true_i", "true_cost")


class GroundTruth:
    """``/sim/poses`` by stamp, and the true book and tracked frames of the running trial.

    The scored book's cycles are queued (``record``) and replayed on the true poses as these arrive:
    a ``/sim/poses`` message may come after the ``/robot_poses`` of the same stamp.
    """

    def __init__(self, node: Node, dt_ns: int) -> None:
        self.dt_ns = dt_ns
        self.poses: OrderedDict[int, np.ndarray] = OrderedDict()  # stamp (ns) -> (n, 3)
        node.create_subscription(PoseArray, "/sim/poses", self._on_poses, RELIABLE, event_callbacks=QUIET_SUB)
        self.book: TrialBook | None = None
        self.previous: np.ndarray | None = None
        self.queue: deque[tuple[str, int, np.ndarray, bool, np.ndarray, np.ndarray]] = deque()
        self.frames: list[tuple[np.ndarray, np.ndarray]] = []  # (scored poses, true poses) per cycle
        self.missing = 0  # cycles without a true pose
        self.identical = True  # every scored frame so far is the ground truth itself (sensing sim)

    def _on_poses(self, msg: PoseArray) -> None:
        self.poses[stamp_ns(msg.header.stamp)] = poses_from_pose_array(msg)
        while len(self.poses) > KEEP:
            self.poses.popitem(last=False)
        self._drain()

    def at(self, stamp: int) -> np.ndarray | None:
        """Return the true poses (n, 3) at ``stamp`` (ns): same stamp, else the nearest within half a cycle."""
        exact = self.poses.get(stamp)
        if exact is not None or not self.poses:
            return exact
        nearest = min(self.poses, key=lambda s: abs(s - stamp))
        return self.poses[nearest] if abs(nearest - stamp) <= self.dt_ns // 2 else None

    def start(self, book: TrialBook | None) -> None:
        """Follow a new trial in ``book`` (a fresh book of the same world and spec)."""
        self.book, self.previous = book, None
        self.queue.clear()
        self.frames, self.missing = [], 0
        self.identical = True  # every scored frame so far is the ground truth itself (sensing sim)

    def record(self, kind: str, stamp: int, scored: np.ndarray, frame: bool, main: TrialBook) -> None:
        """Queue one scored cycle: ``kind`` first (cycle 0 begun), cycle (ended, next begun) or end (ended).

        ``scored`` (n, 3, NaN = not seen) is the frame stamped ``stamp`` (ns) if ``frame``; ``main``'s
        failures (after its begin) are copied for the true book's begin.
        """
        if self.book is None:
            return
        self.queue.append((kind, stamp, scored.copy(), frame, main.failed.copy(), main.fail_step.copy()))
        if len(self.queue) > KEEP and not self.poses:
            self.book = None  # no ground truth in this graph (a lab)
            self.queue.clear()
        self._drain()

    def _drain(self, force: bool = False) -> None:
        """Replay the queued cycles whose true poses came (or will not come: a later one did)."""
        while self.queue and self.book is not None:
            kind, stamp, scored, frame, failed, fail_step = self.queue[0]
            truth = self.at(stamp)
            late = bool(self.poses) and max(self.poses) > stamp + self.dt_ns // 2
            if truth is None and not (late or force):
                return
            self.queue.popleft()
            self._replay(kind, truth, scored, frame, failed, fail_step)

    def _replay(self, kind: str, truth: np.ndarray | None, scored: np.ndarray, frame: bool, failed: np.ndarray,
                fail_step: np.ndarray) -> None:
        """One queued cycle on the true poses ``truth`` (None: missing)."""
        book = self.book
        assert book is not None
        if truth is not None and truth.shape != scored.shape:
            truth = None
        if kind == "first":
            if truth is None:
                self.book = None  # no truth for the start: no true score
                self.queue.clear()
                return
            book.mark_start(truth)
        else:
            assert self.previous is not None
            if truth is None:
                self.missing += 1
                truth = self.previous
            book.end_cycle(self.previous, truth)
        if frame and truth is not None:
            self.frames.append((scored, truth))
            self.identical = self.identical and np.array_equal(scored, truth)
        self.previous = truth
        if kind != "end":
            book.failed[:] = failed
            book.fail_step[:] = fail_step
            book.begin_cycle(truth)

    def result(self) -> dict[str, float]:
        """Return the true T, D, I and cost (NaN without ground truth)."""
        self._drain(force=True)
        if self.book is None or self.previous is None:
            return dict.fromkeys(TRUTH_KEYS, math.nan)
        outcome = self.book.result()
        return dict(zip(TRUTH_KEYS, (outcome.T, outcome.D, outcome.I, outcome.C)))

    def tracking(self) -> dict[str, Any] | None:
        """Return the tracking scores of the scored frames against the truth (None without ground truth)."""
        frames = self.frames_to_score()
        return None if frames is None else score_frames(*frames)

    async def tracking_in_thread(self, wait: SteadyWait) -> dict[str, Any] | None:
        """``tracking``, scored in a worker thread (motmetrics takes ~0.7 ms a frame: seconds for a long trial)."""
        frames = self.frames_to_score()
        return None if frames is None else await wait.result(in_thread(score_frames, *frames))

    def frames_to_score(self) -> tuple[list[tuple[np.ndarray, np.ndarray]], int, bool] | None:
        """Return the (scored, true) frames, the cycles without truth and whether all were the truth (or None)."""
        self._drain(force=True)
        if self.book is None or not self.frames:
            return None
        return list(self.frames), self.missing, self.identical


def score_frames(frames: list[tuple[np.ndarray, np.ndarray]], missing: int, identical: bool) -> dict[str, Any]:
    """Score tracked frames (scored poses, NaN = not seen; true poses) as ``GroundTruth.tracking`` returns them."""
    n = frames[0][1].shape[0]
    if identical:  # scored from ground truth: nothing to score (and motmetrics costs ~0.7 ms a frame)
        return {"frames": len(frames), "position_rmse_mm": 0.0, "heading_rmse_deg": 0.0, "id_switches": 0,
                "mota": 1.0, "idf1": 1.0, "tracks_lost": 0, "lost_track_frames": 0, "coasting_track_frames": 0,
                "extra_detections": 0, "swapped_track_frames": 0, "frames_without_truth": missing,
                "identical_to_truth": True}
    scorer = TrackingScorer(n)
    for scored, truth in frames:
        seen = np.all(np.isfinite(scored), axis=1)
        state = np.where(seen, TRACKED, LOST).astype(np.int64)
        scorer.add(truth, TrackFrame(0.0, scored, state, np.zeros(n), np.zeros(n, dtype=np.int64), 0))
    score = scorer.score().as_dict()
    score.update(frames_without_truth=missing, identical_to_truth=False)
    return score


def tracking_json(score: dict[str, Any] | None) -> str:
    """Return the tracking scores as the result's JSON text ("" without ground truth)."""
    return "" if score is None else json.dumps(score)
