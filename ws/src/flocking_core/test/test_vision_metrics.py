"""Tracking metrics on hand-made track frames: perfect, noisy, swapped, lost."""
from __future__ import annotations

import math

import numpy as np
import pytest

from flocking_core.vision.metrics import TrackingScorer, wrap
from flocking_core.vision.track import COASTING, LOST, TRACKED, TrackFrame


def frame(poses: np.ndarray, state: list[int] | None = None, extra: int = 0) -> TrackFrame:
    """Make a TrackFrame of ``poses`` (n,3), all TRACKED unless ``state`` says otherwise."""
    n = len(poses)
    states = np.array(state if state is not None else [TRACKED] * n)
    poses = poses.copy()
    poses[states == LOST] = np.nan
    return TrackFrame(0.0, poses, states, np.zeros(n), np.arange(n), extra)


def truth_at(f: int) -> np.ndarray:
    """Three robots moving apart along x, 1 m apart in y."""
    return np.array([[0.01 * f, 0.0, 0.0], [0.01 * f, 1.0, 0.5], [0.01 * f, 2.0, -3.0]])


def test_perfect_tracks():
    scorer = TrackingScorer(3)
    for f in range(20):
        scorer.add(truth_at(f), frame(truth_at(f)))
    score = scorer.score()
    assert score.position_rmse_mm == 0.0 and score.heading_rmse_deg == 0.0
    assert score.id_switches == 0 and score.mota == 1.0 and score.idf1 == 1.0 and score.tracks_lost == 0
    assert score.swapped_track_frames == 0


def test_known_errors():
    scorer = TrackingScorer(3)
    for f in range(10):
        poses = truth_at(f) + np.array([0.003, 0.004, math.radians(2.0)])
        scorer.add(truth_at(f), frame(poses, extra=1))
    score = scorer.score()
    assert score.position_rmse_mm == pytest.approx(5.0)
    assert score.heading_rmse_deg == pytest.approx(2.0)
    assert score.extra_detections == 10


def test_swap_is_an_id_switch():
    scorer = TrackingScorer(3)
    for f in range(20):
        poses = truth_at(f)
        if f >= 10:
            poses = poses[[1, 0, 2]]
        scorer.add(truth_at(f), frame(poses))
    score = scorer.score()
    assert score.id_switches == 2 and score.swapped_track_frames == 20
    assert score.idf1 < 1.0 and score.mota < 1.0
    assert score.position_rmse_mm > 100.0


def test_lost_and_coasting_counts():
    scorer = TrackingScorer(3)
    states = [[TRACKED] * 3] * 5 + [[COASTING, TRACKED, TRACKED]] * 5 + [[LOST, TRACKED, TRACKED]] * 5
    for f, state in enumerate(states):
        scorer.add(truth_at(f), frame(truth_at(f), state))
    score = scorer.score()
    assert score.tracks_lost == 1 and score.lost_track_frames == 5 and score.coasting_track_frames == 5
    assert score.mota == pytest.approx(1.0 - 5 / 45)
    assert score.id_switches == 0


def test_wrap_and_shape_check():
    assert wrap(np.array([3 * math.pi / 2]))[0] == pytest.approx(-math.pi / 2)
    with pytest.raises(ValueError, match="truth"):
        TrackingScorer(3).add(np.zeros((2, 3)), frame(truth_at(0)))
