"""Tracking scores against ground truth: RMSE (mm, deg), ID switches, MOTA, IDF1, lost tracks.

Ground-truth object k is robot k; hypothesis k is track k. MOTA, IDF1 and ID switches come from
``motmetrics`` (1.4, CLEAR-MOT and identity metrics; a track matches an object within ``match_m``).
The pose errors are identity-correct: track k against robot k, over the frames where track k is TRACKED,
so a swap shows in the RMSE too.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import motmetrics
import numpy as np

from flocking_core.vision.track import LOST, TRACKED, TrackFrame


@dataclass(frozen=True)
class TrackingScore:
    """Scores over a run: RMSE in mm and deg, counts, MOTA and IDF1 in [.., 1]."""

    frames: int
    position_rmse_mm: float
    heading_rmse_deg: float
    id_switches: int
    mota: float
    idf1: float
    tracks_lost: int  # transitions into LOST
    lost_track_frames: int  # track-frames spent LOST
    coasting_track_frames: int
    extra_detections: int
    swapped_track_frames: int  # TRACKED track-frames nearer (within match_m) another robot than its own

    def as_dict(self) -> dict[str, Any]:
        """Return the scores as a plain dict (JSON-ready)."""
        return asdict(self)


def wrap(angle: np.ndarray) -> np.ndarray:
    """Wrap angles (rad) to [-pi, pi)."""
    return (np.asarray(angle) + math.pi) % (2.0 * math.pi) - math.pi


class TrackingScorer:
    """Accumulate (truth, TrackFrame) pairs of n robots and score them with ``score()``."""

    def __init__(self, n: int, match_m: float = 0.1) -> None:
        self.n = n
        self.match_m = match_m
        self.accumulator = motmetrics.MOTAccumulator(auto_id=True)
        self._position_sq: list[np.ndarray] = []
        self._heading_sq: list[np.ndarray] = []
        self._previous = np.zeros(n, dtype=np.int64)
        self._lost_events = 0
        self._lost_frames = 0
        self._coasting_frames = 0
        self._extra = 0
        self._swapped = 0
        self._frames = 0

    def add(self, truth: np.ndarray, frame: TrackFrame) -> None:
        """Score one frame: ``truth`` (n,3) world poses (m, rad) against ``frame``'s tracks."""
        truth = np.asarray(truth, dtype=float)
        if truth.shape != (self.n, 3):
            raise ValueError(f"truth must be ({self.n}, 3), got {truth.shape}")
        live = frame.state != LOST
        objects = np.arange(self.n)
        hypotheses = np.flatnonzero(live)
        dist = np.linalg.norm(truth[:, None, :2] - frame.poses[None, hypotheses, :2], axis=2)
        dist = np.where(dist <= self.match_m, dist, np.nan)
        self.accumulator.update(objects, hypotheses, dist)
        tracked = frame.state == TRACKED
        near = dist[:, np.searchsorted(hypotheses, np.flatnonzero(tracked))].T  # (tracked tracks, robots)
        wrong = np.nan_to_num(near, nan=np.inf).argmin(axis=1) != np.flatnonzero(tracked)
        self._swapped += int((wrong & np.isfinite(near).any(axis=1)).sum())
        self._position_sq.append(((frame.poses[tracked, :2] - truth[tracked, :2]) ** 2).sum(axis=1))
        heading = wrap(frame.poses[tracked, 2] - truth[tracked, 2])
        self._heading_sq.append(heading[np.isfinite(heading)] ** 2)
        state = np.asarray(frame.state)
        self._lost_events += int(((state == LOST) & (self._previous != LOST)).sum())
        self._previous = state.copy()
        self._lost_frames += int((state == LOST).sum())
        self._coasting_frames += int((state != LOST).sum() - tracked.sum())
        self._extra += frame.extra
        self._frames += 1

    def score(self) -> TrackingScore:
        """Return the scores of every frame added so far."""
        summary = motmetrics.metrics.create().compute(self.accumulator, metrics=["mota", "idf1", "num_switches"],
                                                      name="run")
        position = np.concatenate(self._position_sq) if self._position_sq else np.zeros(0)
        heading = np.concatenate(self._heading_sq) if self._heading_sq else np.zeros(0)
        return TrackingScore(
            frames=self._frames,
            position_rmse_mm=_rms(position) * 1000.0,
            heading_rmse_deg=math.degrees(_rms(heading)),
            id_switches=int(summary["num_switches"].iloc[0]),
            mota=float(summary["mota"].iloc[0]),
            idf1=float(summary["idf1"].iloc[0]),
            tracks_lost=self._lost_events,
            lost_track_frames=self._lost_frames,
            coasting_track_frames=self._coasting_frames,
            extra_detections=self._extra,
            swapped_track_frames=self._swapped,
        )


def _rms(squares: np.ndarray) -> float:
    """Root of the mean of squared errors; NaN when there are none."""
    return float(math.sqrt(squares.mean())) if squares.size else math.nan
